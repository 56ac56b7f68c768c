"""What the robots are asked to do in an evaluation, and how a policy is run through it.

The shared layer of play, the endurance evaluation and the calibration:

- :class:`Scenario`: payload, command, ambient and initial temperature, robots, seed, duration, backend;
- :func:`policy_path`, :func:`load_policy_for_eval`, :func:`load_checkpoint_for_eval`: a policy and the
  env of its task set up for a scenario (:func:`make_env`);
- :func:`rollout`: the control loop, with a callback after each step;
- :func:`run`: a rollout with overheat protection as on the robot (the first motor to reach the protection
  temperature stops that robot, a fall stops it too) and the statistics over the time each robot was in
  the run, rests included (:func:`summarise`);
- :func:`open_telemetry`: MCAP telemetry of a rollout.

Light to import: torch and the simulator load inside the functions.
"""

from __future__ import annotations

import contextlib
import json
import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from legged_thermal.progress import SimProgress
    from legged_thermal.thermal.governor import GovernorConfig

WINDOW_STEPS = 50
"""Forward velocity is averaged over this many control steps (1 s, a few strides) for the tracking error."""
CURVE_YAW_RATE = 0.05
"""A straight command walked with a larger yaw-rate error [rad/s] is a curve: 0.05 rad/s at 1 m/s is a
circle of 20 m radius."""
POLICY_HELP = (
    "exported policy.pt (with the policy.json beside it), or a shipped policy's name (a1_baseline, "
    "a1_thermal); default: a1_thermal when shipped, else a1_baseline"
)

TERRAINS = ("flat", "rough")
"""The grounds of a :class:`Scenario`."""
THERMAL_SCALES = {
    "joule_scale": "thermal_joule_scale",
    "capacitance_scale": "thermal_capacitance_scale",
    "ambient_resistance_scale": "thermal_ambient_resistance_scale",
}
"""The :class:`Scenario` fields that scale the thermal network, and the randomisation term that applies each
(with the range [F, F] at startup, every robot and motor alike)."""

StepCallback = Callable[[int, Any, Any, dict[str, Any]], bool | None]
"""``on_step(step, obs, dones, extras)`` of :func:`rollout`; True ends the rollout."""


def policy_path(arg: str | None) -> Path:
    """The ``policy.pt`` that a ``--policy`` argument names (see :data:`POLICY_HELP`).

    Raises:
        InputError: ``arg`` is a name (no ``/``, no ``.pt``) but no shipped policy's.
    """
    from legged_thermal.errors import InputError
    from legged_thermal.resources import default_policy, shipped_policy, shipped_policy_names

    if arg is None:
        return default_policy()
    if "/" not in arg and not arg.endswith(".pt"):
        if not shipped_policy(arg).is_file():
            names = shipped_policy_names()
            raise InputError(
                f"--policy {arg!r}: no shipped policy of that name; expected one of {', '.join(names)} or "
                "the path of an exported policy.pt (with its policy.json beside it)"
            )
        return shipped_policy(arg)
    return Path(arg)


@dataclass(frozen=True)
class Scenario:
    """What the robots are asked to do, and in which simulator."""

    minutes: float = 30.0
    """Simulated duration [min]."""
    payload: float = 3.0
    """Payload mass on the back [kg]."""
    payload_com: tuple[float, float, float] = (0.0, 0.0, 0.03)
    """Shift of the trunk's centre of mass by the payload [m] (3 kg strapped on top of a 4.7 kg trunk)."""
    command: tuple[float, float, float] = (1.0, 0.0, 0.0)
    """v_x, v_y [m/s], yaw rate [rad/s]."""
    ambient: float = 25.0
    """Ambient temperature [C]."""
    init_temp: float = 35.0
    """Initial temperature of every motor and the PC [C]."""
    t_protect: float | None = None
    """Protection temperature [C]; None = the policy's T_max."""
    num_envs: int = 16
    """Robots evaluated in parallel (different noise seeds)."""
    warmup_s: float = 3.0
    """Start-up time excluded from the tracking statistics [s]."""
    seed: int = 0
    """Seed of the simulator and sensor noise."""
    stop_when_all_stopped: bool = True
    """End early once every robot has stopped."""
    backend: str = "newton"
    """Simulator: ``newton`` (Warp, batched) or ``mujoco`` (plain MuJoCo, CPU only)."""
    terrain: str = "flat"
    """Ground: ``flat`` (the plane) or ``rough`` (the training heightfield, periodic, with every robot
    moved back by whole periods when it walks off the tile, so that it stays on it for any duration)."""
    robot: str = "a1"
    """The robot's model (``SimConfig.robot``): ``a1``, the project's, or ``a1_menagerie``, MuJoCo Menagerie's
    (plain MuJoCo only: the sim-to-sim check)."""
    joule_scale: float = 1.0
    """Factor on every motor's Joule coefficient k [-]: above 1 the motors heat faster than the model."""
    capacitance_scale: float = 1.0
    """Factor on every motor's heat capacity [-]."""
    ambient_resistance_scale: float = 1.0
    """Factor on every motor's thermal resistance to the ambient [-]."""
    governor: GovernorConfig | None = None
    """The run-time thermal governor between the command and the policy (:mod:`.governed`); None: the
    command as given."""

    def __post_init__(self) -> None:
        from legged_thermal.config import check_fields
        from legged_thermal.sim.robot import ROBOT_MODELS

        check_fields(self, positive=("minutes", "num_envs"), non_negative=("payload", "warmup_s"))
        check_fields(self, positive=tuple(THERMAL_SCALES))
        if self.terrain not in TERRAINS:
            raise ValueError(f"Scenario.terrain must be one of {', '.join(TERRAINS)}, got {self.terrain!r}")
        if self.robot not in ROBOT_MODELS:
            raise ValueError(f"Scenario.robot must be one of {', '.join(ROBOT_MODELS)}, got {self.robot!r}")

    @property
    def vx(self) -> float:
        """Forward command [m/s]."""
        return self.command[0]


def scenario_overrides(scenario: Scenario) -> list[str]:
    """Config overrides that turn a training task into the evaluation scenario."""
    from legged_thermal.envs.randomisation import RANDOMISATION_TERMS

    vx, vy, yaw = scenario.command
    ground = ['sim.terrain="plane"']
    if scenario.terrain == "rough":
        ground = ['sim.terrain="heightfield"', "sim.terrain_wrap=true"]
    return [
        f"env.num_envs={scenario.num_envs}",
        f"seed={scenario.seed}",
        *ground,
        f'sim.robot="{scenario.robot}"',
        f"env.episode_length_s={scenario.minutes * 60.0 + 60.0}",
        f"env.commands.lin_vel_x=[{vx}, {vx}]",
        f"env.commands.lin_vel_y=[{vy}, {vy}]",
        f"env.commands.ang_vel_yaw=[{yaw}, {yaw}]",
        "env.commands.resample_time_s=0.0",
        "env.commands.standing_fraction=0.0",
        "env.commands.turning_fraction=0.0",
        "env.commands.small_command_threshold=0.0",
        f"env.thermal.initial_temperature={scenario.init_temp}",
        f"env.thermal.ambient={scenario.ambient}",
        *[f"randomisation.{name}.enabled=false" for name in RANDOMISATION_TERMS.names()],
        *thermal_scale_overrides(scenario),
    ]


def thermal_scale_overrides(scenario: Scenario) -> list[str]:
    """Overrides that scale the thermal network as ``scenario`` says (:data:`THERMAL_SCALES`); none for a
    factor of 1, so that the nominal scenario keeps the network that all envs share."""
    overrides = []
    for name, term in THERMAL_SCALES.items():
        factor = getattr(scenario, name)
        if factor != 1.0:
            overrides += [
                f"randomisation.{term}.enabled=true",
                f'randomisation.{term}.mode="startup"',
                f"randomisation.{term}.range=[{factor!r}, {factor!r}]",
            ]
    return overrides


def make_env(task: str, scenario: Scenario, device: str, *, extra: list[str] = ()) -> Any:  # type: ignore[assignment]
    """The env of ``task`` set up for ``scenario`` (``extra``: further config overrides), payload on.

    On the CPU this sets torch to one thread unless ``OMP_NUM_THREADS`` says otherwise: the simulators step
    on one, an evaluation's few robots give a second nothing to share, and where the cores are busy (runs
    side by side) intra-op threads wait on each other, a hundredfold slower (``docs/BENCHMARKS.md``, CPU).
    """
    import os

    import torch

    if torch.device(device).type == "cpu" and "OMP_NUM_THREADS" not in os.environ:
        torch.set_num_threads(1)

    from legged_thermal.config import build
    from legged_thermal.envs.a1_thermal import A1ThermalEnv
    from legged_thermal.envs.config import TaskConfig
    from legged_thermal.envs.tasks import TASKS

    cfg = build(TaskConfig, TASKS.get(task).files(), [*scenario_overrides(scenario), *extra])
    env = A1ThermalEnv(cfg, device=device, backend=scenario.backend)
    env.payload_mass[:] = scenario.payload
    env.com_offset[:] = torch.tensor(scenario.payload_com, device=env.device)
    env.sim.set_payload(env.all_envs, env.payload_mass, env.com_offset)
    return env


def load_policy_for_eval(
    policy_path: Path,
    scenario: Scenario,
    device: str,
    *,
    extra: list[str] = (),  # type: ignore[assignment]
) -> tuple[Any, Callable, dict[str, Any]]:
    """(env, policy, spec) for an exported ``policy.pt``: the env of the policy's task in ``scenario``.

    The policy's ``policy.json`` must match the env's observation layout, or this raises.
    """
    from legged_thermal.learning.export import load_exported_policy, read_policy_spec

    task = read_policy_spec(policy_path)[1].get("task", "a1_thermal")
    env = make_env(task, scenario, device, extra=extra)
    module, spec = load_exported_policy(policy_path, env.policy_spec())
    module = module.to(env.device)
    return env, module, spec


def load_checkpoint_for_eval(
    checkpoint: Path, task: str, scenario: Scenario, device: str
) -> tuple[Any, Callable, dict[str, Any]]:
    """(env, policy, spec) for a training checkpoint of ``task``."""
    from legged_thermal.learning.runner import load_inference_policy

    env = make_env(task, scenario, device)
    policy = load_inference_policy(env, env.cfg.train, checkpoint, device=str(env.device))
    return env, policy, env.policy_spec()


@contextlib.contextmanager
def open_telemetry(
    path: str | Path | None,
    env: Any,
    env_ids: list[int] = (0,),  # type: ignore[assignment]
    *,
    live: Any = None,
    governor: bool = False,
) -> Iterator[Any]:
    """A :class:`RobotTelemetry` with the robot's 3D scene writing ``path`` for ``env_ids`` (closed on
    exit), or None; ``live`` (a :class:`~legged_thermal.telemetry.live.LiveServer`) serves it too;
    ``governor``: with the governor's channel."""
    if path is None:
        yield None
        return
    from legged_thermal.provenance import run_info
    from legged_thermal.telemetry import McapWriter, RobotTelemetry
    from legged_thermal.telemetry.live import TelemetryTee
    from legged_thermal.telemetry.scene import env_scene

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    metadata = {"run_info": json.dumps(run_info(str(env.device), env.cfg.seed))}
    with McapWriter(path, metadata=metadata) as writer:
        sink = writer if live is None else TelemetryTee(writer, live)
        joints, links = list(env.sim.joint_names), list(env.sim.body_names)
        scene = env_scene(env)
        yield RobotTelemetry(sink, joints, links, list(env_ids), scene=scene, governor=governor)


def rollout(env: Any, policy: Callable, steps: int, on_step: StepCallback) -> None:
    """Step ``policy`` in ``env`` for up to ``steps`` control steps.

    ``on_step(step, obs, dones, extras)`` is called after each with the env's outputs of control step
    ``step`` (0-based); the env holds the state after that step. It ends the rollout by returning True.
    All of it runs in ``torch.inference_mode`` (as rsl-rl's rollouts do), which cuts torch's overhead per
    operation, the larger part of a step of a few robots on a CPU; tensors made in the loop are inference
    tensors, which may be read but not changed in place after it.
    """
    import torch

    with torch.inference_mode():
        obs = env.get_observations()
        for step in range(steps):
            obs, _, dones, extras = env.step(policy(obs["policy"]))
            if on_step(step, obs, dones, extras):
                return


class Tally:
    """Per-env state of a :func:`run`: which robots stopped and why, and float64 sums over the steps each
    robot was walking, after warm-up."""

    def __init__(self, env: Any, scenario: Scenario, t_protect: float) -> None:
        import torch

        from legged_thermal.eval.timeline import Timeline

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
        if scenario.governor is not None:
            from legged_thermal.eval.governed import GovernedCommand

            self.governed = GovernedCommand(
                env,
                scenario.command,
                t_protect,
                scenario.governor,
                bin_steps=self.timeline.bin_steps,
                num_steps=self.num_steps,
            )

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
        vx = sim.base_lin_vel_b[:, 0].double()
        self.timeline.add_speed(step, m, vx)
        g = sim.projected_gravity_b.double()
        vx_cmd = self.scenario.vx
        self.steps += m
        self.vx += m * vx
        self.vx_abs_err += m * torch.abs(vx_cmd - self.vx_window.mean(dim=1))
        self.vx_abs_err_instant += m * torch.abs(vx_cmd - vx)
        self.yaw_rate += m * sim.base_ang_vel_b[:, 2].double()
        self.yaw_rate_abs_err += m * torch.abs(self.scenario.command[2] - self.yaw_rate_window.mean(dim=1))
        self.tau_sq += m.unsqueeze(1) * sim.torque_rms.double() ** 2
        self.height += m * sim.base_height.double()
        self.pitch += m * torch.atan2(g[:, 0], -g[:, 2])


def run(
    env: Any,
    policy: Callable,
    scenario: Scenario,
    *,
    t_protect: float,
    telemetry: Any = None,
    log_every: int = 1,
    progress: SimProgress | None = None,
    perturb: Callable[[Any, int], None] | None = None,
) -> dict[str, Any]:
    """Run ``policy`` in ``env`` for the scenario, protection at ``t_protect`` [C]; see :func:`summarise`.

    ``telemetry`` (from :func:`open_telemetry`) logs every ``log_every``-th step; ``progress`` gets the
    simulated time, the robots' temperatures and which robots walk after every step;
    ``perturb(env, step)``, called after each control step ``step``, may set disturbances for the steps
    that follow (pushes).
    """
    tally = Tally(env, scenario, t_protect)
    simulated_s = 0.0

    def on_step(step: int, obs: Any, dones: Any, extras: dict[str, Any]) -> bool:
        nonlocal simulated_s
        walking = tally.update(step, dones, extras["time_outs"], extras.get("nonfinite"))
        sim_s = (step + 1) * env.dt
        if telemetry is not None and step % log_every == 0:
            snapshot = env.snapshot()
            if tally.governed is not None:
                snapshot["governor"] = tally.governed.snapshot()
            telemetry.log_step(sim_s, snapshot)
        if perturb is not None:
            perturb(env, step)
        simulated_s = sim_s
        if progress is not None:
            progress.update(sim_s, env, walking)
        return scenario.stop_when_all_stopped and step % 50 == 0 and bool(tally.stopped.all())

    rollout(env, tally.policy(policy), tally.num_steps, on_step)
    if progress is not None:
        progress.finish(simulated_s, env, ~tally.stopped)
    return summarise(tally)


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
    them; 0 in a healthy run), and from the :class:`~legged_thermal.eval.timeline.Timeline`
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
        "yaw_rate_error_mean": mean(tally.yaw_rate_abs_err.sum(), 4),
        "curve": curve(scenario.command, mean(tally.yaw_rate_abs_err.sum(), 4)),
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
