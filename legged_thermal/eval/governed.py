"""The thermal governor in an evaluation: between the scenario's command and the policy, every step.

A :class:`GovernedCommand` belongs to a :class:`~legged_thermal.scenario.tally.Tally` whose scenario has a
``governor`` (``--governor`` of the evaluation tools): after each control step it gives the
:class:`~legged_thermal.thermal.governor.ThermalGovernor` the robots' readings
(:meth:`~legged_thermal.envs.a1_thermal.A1ThermalEnv.measured_temperature`: lagged, in whole degrees), RMS
torques and joint speeds, and commands each robot the scenario's command times its scale from the next
step on. A robot the governor lies down goes on: :class:`~legged_thermal.eval.resting.RestPostures` lays
it on its belly, lets its motors cool and stands it up again when the governor lets it walk (as the
controller on the robot does), and the policy's actions wait meanwhile (:meth:`GovernedCommand.policy`).
The rest is statistics: the governed command, the time in each mode and the rests, the estimates after 5
minutes and at the end, and their trace over the run (the bins of the tally's timeline).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import torch

from legged_thermal.config import to_dict
from legged_thermal.eval.resting import RestPostures
from legged_thermal.thermal.governor import LIE, MODE_NAMES, STAND, GovernorConfig, ThermalGovernor

ESTIMATE_CHECK_MIN = 5.0
"""When the estimates are reported besides the end of the run [min]."""


class GovernedCommand:
    """The governor of an evaluation's robots and its statistics.

    Args:
        env: The :class:`~legged_thermal.envs.a1_thermal.A1ThermalEnv`.
        command: The operator's command (v_x, v_y [m/s], yaw rate [rad/s]), the same for every robot.
        t_protect: Protection temperature [C], the governor's T_max.
        config: The governor's parameters.
        bin_steps: Control steps per bin of the trace.
        num_steps: Control steps of the run.
    """

    def __init__(
        self,
        env: Any,
        command: tuple[float, float, float],
        t_protect: float,
        config: GovernorConfig,
        *,
        bin_steps: int,
        num_steps: int,
    ) -> None:
        self.env, self.config = env, config
        dev, n = env.device, env.num_envs
        self.command = torch.tensor(command, device=dev, dtype=torch.float32)
        self.governor = ThermalGovernor(
            env.thermal.params,
            n,
            dt=env.dt,
            t_max=t_protect,
            gamma_T=env.thermal.gamma_T,
            config=config,
            device=dev,
        )
        self.governor.reset(env.all_envs, env.measured_temperature())
        self.postures = RestPostures(env, config.rest)
        self.bin_steps = bin_steps
        self.check_step = round(ESTIMATE_CHECK_MIN * 60.0 / env.dt) - 1
        f64 = {"device": dev, "dtype": torch.float64}
        bins = -(-num_steps // bin_steps)
        self.scale_sum, self.samples = torch.zeros(n, **f64), torch.zeros(n, **f64)
        self.mode_steps = torch.zeros(n, len(MODE_NAMES), **f64)
        self.bin_scale, self.bin_samples = torch.zeros(bins, **f64), torch.zeros(bins, **f64)
        self.bin_estimate = torch.full((bins,), math.nan, **f64)
        self.bin_minutes = torch.full((bins,), math.nan, **f64)
        self.checked: dict[str, Any] | None = None

    def policy(
        self, policy: Callable[[torch.Tensor], torch.Tensor]
    ) -> Callable[[torch.Tensor], torch.Tensor]:
        """``policy`` with the joints of the robots that lie down, rest or stand up held by the postures."""
        return lambda obs: self.postures.actions(policy(obs))

    def step(self, step: int, walking: torch.Tensor, dones: torch.Tensor) -> None:
        """After control step ``step``: the governor's update, the postures and the next step's commands;
        the statistics of the ``walking`` (N,) bool robots. Robots the env restarted (``dones``) start a
        new fit."""
        env, governor = self.env, self.governor
        if bool(dones.any()):
            governor.reset(dones, env.measured_temperature())
        scale = governor.update(env.measured_temperature(), env.sim.torque_rms, env.sim.joint_vel)
        env.set_commands(self.command * scale.unsqueeze(1).to(self.command))
        state = governor.state
        self.postures.update((state.mode == LIE) & walking, dones)
        counted = walking.double()
        self.scale_sum += counted * scale
        self.samples += counted
        self.mode_steps += counted.unsqueeze(1) * torch.nn.functional.one_hot(state.mode, len(MODE_NAMES))
        b = step // self.bin_steps
        self.bin_scale[b] += (counted * scale).sum()
        self.bin_samples[b] += counted.sum()
        if (step + 1) % self.bin_steps == 0:
            self.bin_estimate[b] = torch.where(walking, state.joule_scale_pooled, math.nan).nanmean()
            minutes = governor.minutes_to_t_max()
            finite = walking & torch.isfinite(minutes)
            self.bin_minutes[b] = torch.where(finite, minutes, math.nan).nanmean()
        if step == self.check_step:
            self.checked = self.estimates(walking)

    def snapshot(self) -> dict[str, torch.Tensor]:
        """The governor's state for the telemetry: per env (N, ...) tensors, keyed as the governor channel."""
        state = self.governor.state
        return {
            "scale": state.scale,
            "mode": state.mode,
            "command": self.command.expand(self.env.num_envs, 3),
            "violation_C": state.violation_C,
            "predicted_peak_C": state.predicted_peak_C,
            "minutes_to_t_max": self.governor.minutes_to_t_max(),
            "joule_scale": state.joule_scale,
            "joule_scale_pooled": state.joule_scale_pooled,
            "ambient_C": state.ambient_C,
        }

    def estimates(self, robots: torch.Tensor) -> dict[str, Any] | None:
        """The estimates now, mean over ``robots`` (N,) bool: ``joule_scale_pooled`` and its range,
        ``joule_scale`` per motor and ``ambient_C``; None without robots."""
        if not bool(robots.any()):
            return None
        state = self.governor.state
        pooled = state.joule_scale_pooled[robots]
        names = list(self.env.sim.joint_names)
        per_motor = state.joule_scale[robots].mean(dim=0).tolist()
        return {
            "joule_scale_pooled": round(float(pooled.mean()), 4),
            "joule_scale_pooled_range": [round(float(pooled.min()), 4), round(float(pooled.max()), 4)],
            "joule_scale": {name: round(v, 4) for name, v in zip(names, per_motor, strict=True)},
            "ambient_C": round(float(state.ambient_C[robots].mean()), 3),
        }

    def lay_down(self) -> torch.Tensor:
        """The robots the governor lay down at least once (N,) bool."""
        return self.postures.rests > 0

    def summary(self, walking: torch.Tensor, scenario_vx: float) -> dict[str, Any]:
        """The governor's part of the result, ``walking`` the robots not stopped at the end (N,) bool;
        statistics without samples are null.

        Keys: ``config``; ``scale_mean`` (mean factor on the command over the robot-steps walked) and
        ``vx_command_mean`` [m/s]; ``command_given_up`` (1 - scale_mean); ``lay_down`` (robots that lay
        down at least once) and ``rests_mean`` (lie-downs per robot); ``mode_minutes_mean`` (per mode,
        mean over robots [min]); ``estimate_5min`` and ``estimate_end``
        (:meth:`estimates` of the robots walking then); ``trace`` of ``vx_command`` (the governed command,
        mean over walking robots [m/s]), ``joule_scale_pooled`` and ``minutes_to_t_max`` (mean over the
        walking robots with a finite one) at each bin's end.
        """
        samples = float(self.samples.sum())
        scale = float(self.scale_sum.sum()) / samples if samples > 0 else None
        minutes = (self.mode_steps.mean(dim=0) * self.env.dt / 60.0).tolist()

        def finite(values: torch.Tensor, digits: int) -> list[float | None]:
            return [round(v, digits) if math.isfinite(v) else None for v in values.tolist()]

        bin_scale = self.bin_scale / self.bin_samples.clamp(min=1.0)
        bin_scale = torch.where(self.bin_samples > 0, bin_scale, math.nan)
        return {
            "config": to_dict(self.config),
            "scale_mean": None if scale is None else round(scale, 4),
            "vx_command_mean": None if scale is None else round(scale * scenario_vx, 4),
            "command_given_up": None if scale is None else round(1.0 - scale, 4),
            "lay_down": int(self.lay_down().sum()),
            "rests_mean": round(float(self.postures.rests.double().mean()), 3),
            "mode_minutes_mean": {name: round(m, 3) for name, m in zip(MODE_NAMES, minutes, strict=True)},
            "stood_robots": int((self.mode_steps[:, STAND] > 0).sum()),
            "estimate_5min": self.checked,
            "estimate_end": self.estimates(walking),
            "trace": {
                "vx_command": finite(bin_scale * scenario_vx, 4),
                "joule_scale_pooled": finite(self.bin_estimate, 4),
                "minutes_to_t_max": finite(self.bin_minutes, 2),
            },
        }


def summary_text(governor: dict[str, Any]) -> str:
    """A result's ``governor`` section in a few words: the mean factor on the command, the robots laid
    down (and the lie-downs per robot) and the pooled Joule estimate after 5 minutes and at the end
    (``n/a``: none walked then)."""

    def estimate(key: str) -> str:
        value = governor[key]
        return "n/a" if value is None else f"{value['joule_scale_pooled']:.3f}"

    scale = governor["scale_mean"]
    return (
        f"governor: command x {'n/a' if scale is None else f'{scale:.3f}'}, "
        f"lay down {governor['lay_down']} ({governor['rests_mean']:.1f} rests per robot), "
        f"Joule scale estimate {estimate('estimate_5min')} at 5 min, {estimate('estimate_end')} at the end"
    )


__all__ = ["ESTIMATE_CHECK_MIN", "GovernedCommand", "summary_text"]
