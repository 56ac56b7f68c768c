"""The statistics of a scenario's run: which robots stopped and why, and sums over the time each walked.

A :class:`Tally` is fed after every control step (:meth:`Tally.update`) by whoever steps the robots (the
evaluations' rollouts, the emulated robot of the deployment) and read once by :func:`summarise`. It reads
only what an env exposes (``num_envs``, ``device``, ``dt``, ``thermal.motor_temperature``, the simulator's
trunk and joint state), so anything with those attributes can be tallied. A scenario's governor is the
evaluation's (:func:`legged_thermal.eval.scenario.make_tally` gives it).

Light to import: torch loads inside the functions.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from legged_thermal.scenario.config import Scenario

WINDOW_STEPS = 50
"""Forward velocity is averaged over this many control steps (1 s, a few strides) for the tracking error."""
CURVE_YAW_RATE = 0.05
"""A straight command walked with a larger yaw-rate error [rad/s] is a curve: 0.05 rad/s at 1 m/s is a
circle of 20 m radius."""


class Tally:
    """Per-env state of a scenario's run: which robots stopped and why, and float64 sums over the steps each
    robot was walking, after warm-up.

    Args:
        env: The robots (an env, or anything with the attributes the module docstring lists).
        scenario: What they are asked to do.
        t_protect: Protection temperature [C]: a motor reaching it stops its robot.
        governed: Builds the scenario's governor from the tally (needed when ``scenario.governor`` is set).
    """

    def __init__(
        self,
        env: Any,
        scenario: Scenario,
        t_protect: float,
        *,
        governed: Callable[[Tally], Any] | None = None,
    ) -> None:
        import torch

        from legged_thermal.scenario.timeline import Timeline

        n, dev = env.num_envs, env.device

        def zeros(*shape: int) -> Any:
            return torch.zeros(n, *shape, device=dev, dtype=torch.float64)

        self.env, self.scenario, self.t_protect = env, scenario, t_protect
        self.num_steps = round(scenario.minutes * 60.0 / env.dt)
        self.warmup_steps = round(scenario.warmup_s / env.dt)
        self.stopped = torch.zeros(n, dtype=torch.bool, device=dev)
        self.tripped = torch.zeros(n, dtype=torch.bool, device=dev)
        self.fell = torch.zeros(n, dtype=torch.bool, device=dev)
        self.blown_up = torch.zeros(n, dtype=torch.bool, device=dev)
        """Robots whose simulation became non-finite, restarted by the env: stopped, counted apart."""
        self.stop_step = torch.full((n,), self.num_steps, dtype=torch.long, device=dev)
        """Control steps each robot walked (``num_steps`` if it never stopped)."""
        self.max_temperature = env.thermal.motor_temperature.clone()
        """Hottest temperature of each motor while walking [C]."""
        self.steps, self.vx, self.height, self.pitch = zeros(), zeros(), zeros(), zeros()
        self.vx_abs_err, self.vx_abs_err_instant = zeros(), zeros()
        self.yaw_rate, self.yaw_rate_abs_err = zeros(), zeros()
        self.tau_sq = zeros(len(env.sim.joint_names))
        self.vx_window = zeros(WINDOW_STEPS)
        self.yaw_rate_window = zeros(WINDOW_STEPS)
        """Forward velocity of the last WINDOW_STEPS steps, a ring buffer [m/s]."""
        self.timeline = Timeline(self.num_steps, env.dt, dev)
        self.governed = None
        """The governor between the scenario's command and the policy, ``governed(self)``; None without."""
        if scenario.governor is not None:
            if governed is None:
                raise ValueError(
                    "a scenario with a governor needs the Tally's governed (the evaluation's "
                    "GovernedCommand: legged_thermal.eval.scenario.make_tally)"
                )
            self.governed = governed(self)

    def policy(self, policy: Callable) -> Callable:
        """The policy to roll out: ``policy``, with a governor's rests
        (:meth:`~legged_thermal.eval.governed.GovernedCommand.policy`)."""
        return policy if self.governed is None else self.governed.policy(policy)

    def lay_down(self) -> int:
        """Robots the governor lay down at least once (0 without one)."""
        return 0 if self.governed is None else int(self.governed.lay_down().sum())

    def update(self, step: int, dones: Any, time_outs: Any, nonfinite: Any = None) -> Any:
        """Stop the robots that fell, tripped protection or blew up (``nonfinite``, the env's mask of
        robots restarted for a non-finite state; None: none) at control step ``step``; add the robots
        still in the run (walking, standing or resting). With a governor, set the next step's commands.

        Returns:
            The robots that were walking before this step (num_envs,) [bool].
        """
        import torch

        env = self.env
        temperature = env.thermal.motor_temperature
        walking = ~self.stopped
        blown_up = walking & nonfinite if nonfinite is not None else torch.zeros_like(walking)
        newly_fell = walking & dones & ~time_outs
        over = walking & ~newly_fell & ~blown_up & (temperature >= self.t_protect).any(dim=1)
        if self.governed is not None:
            self.governed.step(step, walking & ~newly_fell & ~blown_up & ~over, dones)
        self.fell |= newly_fell
        self.tripped |= over
        self.blown_up |= blown_up
        now_stopped = newly_fell | over | blown_up
        self.stop_step = torch.where(now_stopped, torch.full_like(self.stop_step, step + 1), self.stop_step)
        self.stopped |= now_stopped
        active = walking & ~newly_fell & ~blown_up
        self.max_temperature = torch.where(
            active.unsqueeze(1), torch.maximum(self.max_temperature, temperature), self.max_temperature
        )
        self.vx_window[:, step % WINDOW_STEPS] = env.sim.base_lin_vel_b[:, 0]
        self.yaw_rate_window[:, step % WINDOW_STEPS] = env.sim.base_ang_vel_b[:, 2]
        if step >= max(self.warmup_steps, WINDOW_STEPS):
            self._accumulate(step, active & ~over)
        self.timeline.record(step, ~self.stopped, temperature)
        return walking

    def _accumulate(self, step: int, mask: Any) -> None:
        import torch

        sim = self.env.sim
        m = mask.double()
        vx, yaw_rate = sim.base_lin_vel_b[:, 0].double(), sim.base_ang_vel_b[:, 2].double()
        self.timeline.add_speed(step, m, vx, yaw_rate)
        g = sim.projected_gravity_b.double()
        vx_cmd = self.scenario.vx
        self.steps += m
        self.vx += m * vx
        self.vx_abs_err += m * torch.abs(vx_cmd - self.vx_window.mean(dim=1))
        self.vx_abs_err_instant += m * torch.abs(vx_cmd - vx)
        self.yaw_rate += m * yaw_rate
        self.yaw_rate_abs_err += m * torch.abs(self.scenario.command[2] - self.yaw_rate_window.mean(dim=1))
        self.tau_sq += m.unsqueeze(1) * sim.torque_rms.double() ** 2
        self.height += m * sim.base_height.double()
        self.pitch += m * torch.atan2(g[:, 0], -g[:, 2])


def lower_median(values: list[float | None]) -> float | None:
    """The median of the values that are not None (the lower middle one for an even count), or None when
    there are none: a robot that did not trip (or fall) gives no time to count."""
    ranked = sorted(v for v in values if v is not None)
    return ranked[(len(ranked) - 1) // 2] if ranked else None


def curve(command: Sequence[float], yaw_rate_error: float | None) -> bool | None:
    """Whether a straight command (yaw rate 0) was walked as a curve: a yaw-rate error over
    :data:`CURVE_YAW_RATE` [rad/s]; None for a turning command or without samples."""
    if command[2] != 0.0 or yaw_rate_error is None:
        return None
    return yaw_rate_error > CURVE_YAW_RATE


def summarise(tally: Tally) -> dict[str, Any]:
    """The result: times to protection, temperatures, tracking, torques and posture while walking.

    Keys: ``minutes_to_protection`` (the median over the robots that tripped protection, the lower
    middle one for an even count; null when none tripped: read it with ``tripped``),
    ``minutes_to_protection_per_env`` (null where it did not trip), ``tripped``, ``minutes_to_fall``,
    ``minutes_to_fall_per_env`` and ``falls`` (the same of the robots that fell), ``hottest_motor``,
    ``max_temperature_C`` per motor, ``vx_mean``, ``vx_error_mean`` [m/s] (mean |v_x^cmd - v_x| of the
    1 s moving average of v_x, so the velocity swing within a stride is not counted as error),
    ``vx_error_instant_mean`` (the same of the raw v_x), ``yaw_rate_command``, ``yaw_rate_mean`` and
    ``yaw_rate_error_mean`` [rad/s] (the heading: the same moving average of the trunk's yaw rate),
    ``curve`` (:func:`curve`: a straight command walked on a circle), ``torque_rms_Nm`` per joint,
    ``base_height_mean_m``, ``pitch_mean_rad`` (positive = nose down), ``samples`` (robot-steps behind the
    statistics over the walking time: 0 when no robot walked past the warm-up, and then those are null),
    ``nonfinite_resets`` (robots stopped because their simulation became non-finite and the env restarted
    them; 0 in a healthy run), and from the :class:`~legged_thermal.scenario.timeline.Timeline`
    ``vx_first_5min``, ``vx_last_5min`` and the ``trace`` of speed and hottest motor over time;
    ``lay_down`` (robots the governor lay down at least once) and ``governor`` (its statistics,
    :meth:`~legged_thermal.eval.governed.GovernedCommand.summary`; null without one).
    """
    import torch

    env, scenario, tripped = tally.env, tally.scenario, tally.tripped
    names = list(env.sim.joint_names)
    minutes = [round(m, 3) for m in (tally.stop_step.double() * env.dt / 60.0).cpu().tolist()]
    trip_minutes = [m if t else None for m, t in zip(minutes, tripped.cpu().tolist(), strict=True)]
    fall_minutes = [m if f else None for m, f in zip(minutes, tally.fell.cpu().tolist(), strict=True)]
    samples = float(tally.steps.sum())

    def mean(total: Any, digits: int) -> float | None:
        """``total`` per sample, rounded; None (no data) without samples, never a made-up 0."""
        return round(float(total) / samples, digits) if samples > 0 else None

    yaw_rate_error = mean(tally.yaw_rate_abs_err.sum(), 4)
    motor_max = tally.max_temperature.max(dim=0).values.cpu()
    hottest = names[int(torch.argmax(tally.max_temperature.mean(dim=0)))]
    tau_sq = tally.tau_sq.sum(dim=0).cpu()
    return {
        "minutes_to_protection": lower_median(trip_minutes),
        "minutes_to_protection_per_env": trip_minutes,
        "tripped": int(tripped.sum()),
        "minutes_to_fall": lower_median(fall_minutes),
        "minutes_to_fall_per_env": fall_minutes,
        "falls": int(tally.fell.sum()),
        "num_envs": env.num_envs,
        "minutes": scenario.minutes,
        "t_protect_C": tally.t_protect,
        "hottest_motor": hottest,
        "max_temperature_C": {n: round(float(t), 2) for n, t in zip(names, motor_max, strict=True)},
        "vx_command": scenario.vx,
        "vx_mean": mean(tally.vx.sum(), 4),
        "vx_error_mean": mean(tally.vx_abs_err.sum(), 4),
        "vx_error_instant_mean": mean(tally.vx_abs_err_instant.sum(), 4),
        "yaw_rate_command": scenario.command[2],
        "yaw_rate_mean": mean(tally.yaw_rate.sum(), 4),
        "yaw_rate_error_mean": yaw_rate_error,
        "curve": curve(scenario.command, yaw_rate_error),
        "torque_rms_Nm": {
            n: None if samples == 0 else round(math.sqrt(float(t) / samples), 3)
            for n, t in zip(names, tau_sq, strict=True)
        },
        "base_height_mean_m": mean(tally.height.sum(), 4),
        "pitch_mean_rad": mean(tally.pitch.sum(), 4),
        "walking_minutes_mean": round(float(tally.steps.mean()) * env.dt / 60.0, 3),
        "samples": int(samples),
        "nonfinite_resets": int(tally.blown_up.sum()),
        **tally.timeline.summary(),
        "lay_down": tally.lay_down(),
        "governor": None if tally.governed is None else tally.governed.summary(~tally.stopped, scenario.vx),
    }


__all__ = ["CURVE_YAW_RATE", "WINDOW_STEPS", "Tally", "curve", "lower_median", "summarise"]
