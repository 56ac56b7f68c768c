"""The robustness evaluation: one exported policy under each of a list of conditions, as a table.

Each condition is the endurance scenario (:mod:`legged_thermal.eval.endurance`: 1 m/s forward, 3 kg on
the back, overheat protection at the policy's T_max, a fall ends a robot's run) for ``--seconds`` (60)
over ``--num-envs`` (16) robots, with one thing changed (:data:`CONDITIONS`): rough ground, joint
friction and damping, weaker motors, latency, payload, lateral pushes, or the independent A1 model of
:mod:`legged_thermal.eval.sim2sim`. The controller is set from ``policy.json`` in every condition
(:func:`legged_thermal.scenario.config.controller_overrides`).

Pushes: a lateral force of ``push_N`` on the trunk's centre of mass, along the trunk's left axis in the
horizontal plane, for :data:`PUSH_DURATION_S` every :data:`PUSH_PERIOD_S` from :data:`PUSH_START_S` on,
alternating left and right (60 N for 0.2 s: 12 N s, about 0.8 m/s sideways on the 15.5 kg robot).

Per condition: falls, the forward tracking error (mean |v_x^cmd - v_x| of the 1 s moving average, over
the time each robot walked after the 3 s warm-up, as the endurance evaluation defines it), and the
hottest motor with its peak temperature [C]. A condition that cannot run has its error in its row; a
statistic without samples (no robot walked past the warm-up) is null.

    python -m legged_thermal.eval.robustness --policy a1_thermal --json

Progress: a bar over the conditions' simulated time on stderr when it is a terminal
(:class:`~legged_thermal.progress.SimProgress`; ``--quiet``: none). The table goes to stdout; with
``--json`` the last line is one JSON object (the rows, the push schedule and the run's provenance).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from legged_thermal.eval.tables import run_rows, table_parser
from legged_thermal.scenario.config import Scenario

if TYPE_CHECKING:
    from legged_thermal.progress import SimProgress

PUSH_START_S = 4.0
"""Time of the first push [s], after the warm-up."""
PUSH_PERIOD_S = 4.0
"""Time between the starts of two pushes [s]."""
PUSH_DURATION_S = 0.2
"""How long each push lasts [s]."""


@dataclass(frozen=True)
class Condition:
    """One row of the table: what differs from the nominal scenario."""

    name: str
    """Key of the condition (``--condition``)."""
    description: str
    """What it changes, in words."""
    scenario: dict[str, Any] = field(default_factory=dict)
    """:class:`~legged_thermal.scenario.config.Scenario` fields that differ (payload, terrain, robot,
    backend)."""
    overrides: tuple[str, ...] = ()
    """Task config overrides (``--set`` strings)."""
    joint_friction_Nm: float | None = None
    """Coulomb friction of every joint [N m] (None: the model's)."""
    joint_damping_Nms: float | None = None
    """Viscous damping of every joint [N m s/rad] (None: the model's)."""
    motor_strength: float | None = None
    """Factor on every motor's PD torque [-] (None: 1)."""
    latency_s: float = 0.0
    """Delay of the joint targets [s], a whole number of control steps."""
    push_N: float = 0.0
    """Lateral push force [N] (0: no pushes)."""


def _joints(level: int, friction: float, damping: float) -> Condition:
    """Condition ``joints_<level>``: friction [N m] and damping [N m s/rad] of every joint together."""
    return Condition(
        f"joints_{level}",
        f"joint friction {friction:.2g} N m, damping {damping:.2g} N m s/rad",
        joint_friction_Nm=friction,
        joint_damping_Nms=damping,
    )


CONDITIONS: tuple[Condition, ...] = (
    Condition("nominal", "flat ground, 3 kg, the model's joints"),
    Condition("rough", "rough ground (+-2 cm noise, 2 % slopes)", scenario={"terrain": "rough"}),
    # The task files' joint_friction and joint_damping ranges (0-0.3 N m, 0-0.5 N m s/rad) at a third, two
    # thirds and their top.
    _joints(1, 0.1, 0.5 / 3),
    _joints(2, 0.2, 1.0 / 3),
    _joints(3, 0.3, 0.5),
    Condition("strength_0.8", "motor strength 0.8", motor_strength=0.8),
    Condition("latency_20ms", "latency 20 ms", latency_s=0.02),
    Condition("latency_40ms", "latency 40 ms", latency_s=0.04),
    Condition("payload_0kg", "no payload", scenario={"payload": 0.0}),
    Condition("payload_5kg", "5 kg payload", scenario={"payload": 5.0}),
    Condition("push_40N", "lateral pushes of 40 N", push_N=40.0),
    Condition("push_50N", "lateral pushes of 50 N", push_N=50.0),
    Condition("push_60N", "lateral pushes of 60 N", push_N=60.0),
    Condition(
        "menagerie",
        "independent model (MuJoCo Menagerie's A1, plain MuJoCo)",
        scenario={"robot": "a1_menagerie", "backend": "mujoco"},
    ),
)
"""The conditions of the table, in order; add one here to extend it."""


def apply_condition(condition: Condition, env: Any) -> None:
    """Set the joint, motor and latency settings of ``condition`` on every robot of ``env``'s simulator.

    Raises:
        ValueError: A latency that is not a whole number of control steps within the delay buffer.
    """
    import torch

    from legged_thermal.sim.robot import DELAY_SLOTS

    sim, n, mask = env.sim, env.num_envs, env.all_envs

    def per_joint(value: float) -> torch.Tensor:
        return torch.full((n, 12), value, device=env.device)

    if condition.joint_friction_Nm is not None:
        sim.set_joint_friction(mask, per_joint(condition.joint_friction_Nm))
    if condition.joint_damping_Nms is not None:
        sim.set_joint_damping(mask, per_joint(condition.joint_damping_Nms))
    if condition.motor_strength is not None:
        sim.set_motor_strength(mask, per_joint(condition.motor_strength))
    if condition.latency_s:
        steps = round(condition.latency_s / env.dt)
        if abs(steps * env.dt - condition.latency_s) > 1e-9 or not 0 <= steps < DELAY_SLOTS:
            raise ValueError(
                f"latency {condition.latency_s:g} s: expected a whole number of {env.dt:g} s control "
                f"steps, at most {DELAY_SLOTS - 1}"
            )
        sim.set_action_delay(mask, torch.full((n,), steps, dtype=torch.long, device=env.device))


def push_schedule(force_N: float, dt: float) -> Callable[[Any, int], None]:
    """The ``perturb`` of :func:`legged_thermal.eval.scenario.run` for pushes of ``force_N`` [N] with the
    :data:`PUSH_START_S`, :data:`PUSH_PERIOD_S`, :data:`PUSH_DURATION_S` timing, control step ``dt`` [s]."""
    import torch

    from legged_thermal.sim.rotations import quat_rotate

    start, period = round(PUSH_START_S / dt), round(PUSH_PERIOD_S / dt)
    duration = round(PUSH_DURATION_S / dt)

    def perturb(env: Any, step: int) -> None:
        index, phase = divmod(step + 1 - start, period)  # the push state of the next control step
        if step + 1 < start or phase > duration:
            return
        force = torch.zeros(env.num_envs, 3, device=env.device)
        if phase < duration:
            left = torch.tensor([0.0, 1.0, 0.0], device=env.device).expand(env.num_envs, 3)
            lateral = quat_rotate(env.sim.base_quat, left) * torch.tensor([1.0, 1.0, 0.0], device=env.device)
            sign = 1.0 if index % 2 == 0 else -1.0
            force = sign * force_N * lateral / lateral.norm(dim=1, keepdim=True).clamp(min=1e-6)
        env.sim.set_external_force(env.all_envs, force)  # phase == duration: the push ends

    return perturb


def condition_env(
    condition: Condition, source: Path, spec: dict[str, Any], base: Scenario, device: str
) -> tuple[Any, Callable, Scenario]:
    """(env, policy, scenario) of ``condition``: the policy ``source`` (``policy.json`` spec ``spec``, which
    sets the controller) in ``base`` changed by the condition, its settings applied. A plain-MuJoCo
    condition runs on the CPU whatever ``device``."""
    from legged_thermal.eval.scenario import load_policy_for_eval
    from legged_thermal.scenario.config import controller_overrides

    scenario = dataclasses.replace(base, **condition.scenario)
    device = "cpu" if scenario.backend == "mujoco" else device
    extra = [*controller_overrides(spec), *condition.overrides]
    env, policy, _ = load_policy_for_eval(source, scenario, device, extra=extra)
    apply_condition(condition, env)
    return env, policy, scenario


def run_condition(
    condition: Condition,
    source: Path,
    spec: dict[str, Any],
    base: Scenario,
    device: str,
    *,
    progress: SimProgress | None = None,
) -> dict[str, Any]:
    """The table row of ``condition`` (arguments as :func:`condition_env`; ``progress`` gets the run's
    steps). An error while building or running the condition becomes the row's ``error``, with null
    statistics."""
    from legged_thermal.cli import one_line
    from legged_thermal.eval.scenario import run

    row: dict[str, Any] = {"condition": condition.name, "description": condition.description}
    settings = dataclasses.asdict(condition)
    row["settings"] = {k: v for k, v in settings.items() if k not in ("name", "description")}
    keys = ("falls", "tripped", "nonfinite_resets", "vx_error_mean", "yaw_rate_mean", "curve")
    keys += ("hottest_motor", "peak_temperature_C")
    stats = dict.fromkeys(keys)
    start = time.perf_counter()
    try:
        env, policy, scenario = condition_env(condition, source, spec, base, device)
        perturb = push_schedule(condition.push_N, env.dt) if condition.push_N else None
        t_protect = float(spec["t_max_C"])
        result = run(env, policy, scenario, t_protect=t_protect, progress=progress, perturb=perturb)
    except Exception as error:  # any failure of one condition is reported in its row, the others run
        wall = round(time.perf_counter() - start, 1)
        error_text = f"{type(error).__name__}: {one_line(error)}"
        return {**row, "num_envs": base.num_envs, **stats, "error": error_text, "wall_s": wall}
    peaks = result["max_temperature_C"]
    hottest = max(peaks, key=peaks.get)
    walked = result["samples"] > 0
    stats.update(
        falls=result["falls"], tripped=result["tripped"], nonfinite_resets=result["nonfinite_resets"]
    )
    if walked:
        stats.update(vx_error_mean=result["vx_error_mean"], hottest_motor=hottest)
        stats.update(yaw_rate_mean=result["yaw_rate_mean"], curve=result["curve"])
        stats.update(peak_temperature_C=peaks[hottest])
    wall = round(time.perf_counter() - start, 1)
    return {**row, "num_envs": result["num_envs"], **stats, "error": None, "wall_s": wall}


def _falls(row: dict[str, Any]) -> str:
    """``falls/robots`` of a row, ``-`` when it did not run."""
    return "-" if row["falls"] is None else f"{row['falls']}/{row['num_envs']}"


def format_table(rows: Iterable[dict[str, Any]]) -> str:
    """The rows as a text table: condition, falls, tracking error, mean yaw rate [rad/s], hottest motor and
    its peak."""
    header = f"{'condition':<14} {'falls':>6} {'vx error':>9} {'yaw rate':>8} {'hottest':<9} {'peak C':>6}"
    lines = [f"{header}  description"]
    for row in rows:
        falls = _falls(row)
        if row["error"] is not None:
            lines.append(f"{row['condition']:<14} {falls:>6}  error: {row['error']}")
            continue
        error = "null" if row["vx_error_mean"] is None else f"{row['vx_error_mean']:.3f}"
        yaw = "null" if row.get("yaw_rate_mean") is None else f"{row['yaw_rate_mean']:+.3f}"
        peak = "null" if row["peak_temperature_C"] is None else f"{row['peak_temperature_C']:.1f}"
        hottest = row["hottest_motor"] or "null"
        note = f"; {row['nonfinite_resets']} robots' simulation non-finite" if row["nonfinite_resets"] else ""
        note += "; walks a curve" if row.get("curve") else ""
        cells = f"{row['condition']:<14} {falls:>6} {error:>9} {yaw:>8} {hottest:<9} {peak:>6}"
        lines.append(f"{cells}  {row['description']}{note}")
    return "\n".join(lines)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    names = [c.name for c in CONDITIONS]
    return table_parser(__doc__, kind="condition", names=names, seconds=60.0).parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from legged_thermal.cli import policy_path
    from legged_thermal.device import default_device
    from legged_thermal.interrupts import interrupt_on_sigterm
    from legged_thermal.learning.export import read_policy_spec
    from legged_thermal.provenance import run_info
    from legged_thermal.sim import default_backend

    source, spec = read_policy_spec(policy_path(args.policy))
    interrupt_on_sigterm()
    device = args.device or default_device()
    base = Scenario(
        minutes=args.seconds / 60.0,
        num_envs=args.num_envs,
        seed=args.seed,
        backend=args.backend or default_backend(device),
    )
    conditions = [c for c in CONDITIONS if args.condition is None or c.name in args.condition]
    start = time.perf_counter()
    rows = run_rows(
        conditions,
        args.seconds,
        lambda condition, bar: run_condition(condition, source, spec, base, device, progress=bar),
        desc="robustness",
        quiet=args.quiet,
    )
    print(f"robustness: {source}, {args.seconds:g} s x {args.num_envs} robots per condition, on {device}")
    print(format_table(rows))
    if args.json:
        result = {
            "policy": str(source),
            "seconds": args.seconds,
            "num_envs": args.num_envs,
            "vx_command": base.vx,
            "payload_kg": base.payload,
            "backend": base.backend,
            "push": {"start_s": PUSH_START_S, "period_s": PUSH_PERIOD_S, "duration_s": PUSH_DURATION_S},
            "rows": rows,
            "wall_s": round(time.perf_counter() - start, 1),
            "run_info": run_info(device, args.seed),
        }
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    from legged_thermal.cli import run_main

    raise SystemExit(run_main(main))
