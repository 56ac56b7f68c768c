"""The command evaluation: how well a policy tracks each of a list of velocity commands, as a table.

The paper trains omnidirectional walking over v_x -1 to 1.2 m/s, v_y +-0.6 m/s and yaw rate +-1 rad/s
(the :class:`~legged_thermal.envs.config.CommandConfig` defaults); the task files train a narrower range
(``[env.commands]`` of ``envs/tasks/a1_thermal.toml``). Each command of :data:`COMMANDS` is marked inside
or outside the policy's training range (``policy.json``'s ``command_ranges``, written at export; for an
older file, its task's TOML files) and the paper's, so the table shows what the narrower range costs.

Each command is the endurance scenario (:mod:`legged_thermal.eval.endurance`: 3 kg on the back, flat
ground, the motors from 35 C with overheat protection at the policy's T_max, a fall ends a robot's run)
with that constant command, for ``--seconds`` (20) after the 3 s warm-up over ``--num-envs`` (16)
robots; the controller is set from ``policy.json``
(:func:`legged_thermal.scenario.config.controller_overrides`).

Per command: falls, and per axis the tracking error (mean |command - the 1 s moving average| of v_x and
v_y in the trunk frame [m/s] and of the yaw rate [rad/s], over the time each robot walked after the
warm-up, as the endurance evaluation defines it for v_x: the swing within a stride is not error) and the
mean achieved v_x, v_y and yaw rate (:func:`tracking`). A command that cannot run has its error in its
row; a statistic without samples (no robot walked past the warm-up) is null.

    python -m legged_thermal.eval.commands --policy a1_thermal --json

Progress: a bar over the commands' simulated time on stderr when it is a terminal
(:class:`~legged_thermal.progress.SimProgress`; ``--quiet``: none). The table goes to stdout; with
``--json`` the last line is one JSON object (the rows, both command ranges and the run's provenance).
With ``--governor`` the thermal governor scales each command at run time
(:mod:`legged_thermal.eval.governed`): the errors stay those against the command as given, and each row
gains the governor's statistics.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from legged_thermal.eval.tables import run_rows, table_parser
from legged_thermal.scenario.config import Scenario
from legged_thermal.scenario.tally import WINDOW_STEPS

if TYPE_CHECKING:
    from legged_thermal.progress import SimProgress

AXES = ("vx", "vy", "yaw_rate")
"""The command's axes: v_x, v_y [m/s] in the trunk frame and the yaw rate [rad/s]."""
RANGE_FIELDS = ("lin_vel_x", "lin_vel_y", "ang_vel_yaw")
"""The :class:`~legged_thermal.envs.config.CommandConfig` ranges of the axes, in order."""


@dataclass(frozen=True)
class Command:
    """One row of the table: a constant velocity command."""

    name: str
    """Key of the command (``--command``)."""
    velocity: tuple[float, float, float]
    """v_x, v_y [m/s], yaw rate [rad/s] (positive: left, counter-clockwise seen from above)."""
    description: str


COMMANDS: tuple[Command, ...] = (
    Command("stand", (0.0, 0.0, 0.0), "stand still"),
    Command("forward_0.5", (0.5, 0.0, 0.0), "forward 0.5 m/s"),
    Command("forward_1.0", (1.0, 0.0, 0.0), "forward 1.0 m/s (the endurance command)"),
    Command("forward_1.2", (1.2, 0.0, 0.0), "forward 1.2 m/s"),
    Command("backward_0.5", (-0.5, 0.0, 0.0), "backward 0.5 m/s"),
    Command("left_0.3", (0.0, 0.3, 0.0), "sideways left 0.3 m/s"),
    Command("left_0.6", (0.0, 0.6, 0.0), "sideways left 0.6 m/s"),
    Command("right_0.6", (0.0, -0.6, 0.0), "sideways right 0.6 m/s"),
    Command("turn_left_0.6", (0.0, 0.0, 0.6), "turn left on the spot 0.6 rad/s"),
    Command("turn_left_1.0", (0.0, 0.0, 1.0), "turn left on the spot 1.0 rad/s"),
    Command("turn_right_1.0", (0.0, 0.0, -1.0), "turn right on the spot 1.0 rad/s"),
    # Sideways and turning while walking forward: apart from the commands on the spot above, whose v_x 0
    # lies at the training range's edge.
    Command("forward_left_0.3", (0.5, 0.3, 0.0), "forward 0.5, sideways left 0.3 m/s"),
    Command("forward_turn_left_0.6", (0.5, 0.0, 0.6), "forward 0.5 m/s, turning left 0.6 rad/s"),
    Command("combined", (0.8, 0.3, 0.5), "forward 0.8, left 0.3 m/s, turning left 0.5 rad/s"),
)
"""The commands of the table, in order; add one here to extend it."""

Ranges = dict[str, tuple[float, float]]
"""Command ranges by :data:`RANGE_FIELDS` name, [low, high]."""


def paper_ranges() -> Ranges:
    """The paper's command ranges: the :class:`~legged_thermal.envs.config.CommandConfig` defaults."""
    from legged_thermal.envs.config import CommandConfig

    return {name: (low, high) for name, (low, high) in CommandConfig().ranges.items()}


def training_ranges(task: str, spec: dict[str, Any] | None = None) -> Ranges:
    """The command ranges a policy was trained on: ``policy.json``'s ``command_ranges`` (``spec``) where it
    has them, else those of ``task``'s TOML files (the evaluation's env pins them to its command).

    Raises:
        RegistryError: ``task`` is no registered task (and ``spec`` has no ranges).
    """
    from legged_thermal.envs.tasks import command_ranges

    ranges = (spec or {}).get("command_ranges") or command_ranges(task)
    return {name: (float(ranges[name][0]), float(ranges[name][1])) for name in RANGE_FIELDS}


def inside(velocity: Sequence[float], ranges: Ranges) -> bool:
    """Whether every axis of ``velocity`` (v_x, v_y, yaw rate) lies within its range, ends included."""
    return all(lo <= v <= hi for v, (lo, hi) in zip(velocity, (ranges[n] for n in RANGE_FIELDS), strict=True))


def tracking(
    trace: Any, walking: Any, velocity: Sequence[float], *, start_step: int, window: int = WINDOW_STEPS
) -> dict[str, Any]:
    """Tracking statistics of a velocity trace, per axis, as the endurance tally computes them for v_x.

    Counted: each step ``t >= max(start_step, window)`` (the warm-up over and the moving average, of the
    ``window`` steps up to ``t``, full) of each robot walking at ``t``.

    Args:
        trace: (T, N, 3) v_x, v_y [m/s] and yaw rate [rad/s] of N robots after each of T control steps.
        walking: (T, N) bool: the robot still walked after that step.
        velocity: The command (v_x, v_y, yaw rate).
        start_step: The first step after the warm-up.
        window: Steps of the moving average.

    Returns:
        ``<axis>_error_mean`` (mean |command - moving average|) and ``<axis>_mean`` (mean of the raw
        velocity) for each of :data:`AXES`, rounded to 4 decimals, null without samples; ``samples``.
    """
    import torch

    trace = torch.as_tensor(trace, dtype=torch.float64)
    walking = torch.as_tensor(walking, dtype=torch.bool, device=trace.device)
    first = max(start_step, window)
    error_sum = mean_sum = torch.zeros(3, dtype=torch.float64)
    samples = 0.0
    if trace.shape[0] > first:
        average = trace.unfold(0, window, 1).mean(dim=-1)[first - window + 1 :]  # row k: steps up to first+k
        mask = walking[first:].double().unsqueeze(-1)
        command = torch.tensor(velocity, dtype=torch.float64, device=trace.device)
        error_sum = (mask * (command - average).abs()).sum(dim=(0, 1)).cpu()
        mean_sum = (mask * trace[first:]).sum(dim=(0, 1)).cpu()
        samples = float(mask.sum())

    def mean(total: Any) -> float | None:
        return round(float(total) / samples, 4) if samples > 0 else None

    stats: dict[str, Any] = {}
    for k, axis in enumerate(AXES):
        stats[f"{axis}_error_mean"] = mean(error_sum[k])
    for k, axis in enumerate(AXES):
        stats[f"{axis}_mean"] = mean(mean_sum[k])
    return {**stats, "samples": int(samples)}


def track(
    env: Any, policy: Any, scenario: Scenario, t_protect: float, progress: SimProgress | None
) -> tuple[Any, Any, Any]:
    """Run ``policy`` in ``env`` for ``scenario`` with the endurance tally (a fall or protection at
    ``t_protect`` [C] stops a robot; ``progress`` gets the steps): (the
    :class:`~legged_thermal.scenario.tally.Tally`, the trace and walking of :func:`tracking` over the steps
    run)."""
    import torch

    from legged_thermal.eval.scenario import make_tally, rollout

    tally = make_tally(env, scenario, t_protect)
    trace = torch.zeros(tally.num_steps, env.num_envs, 3, dtype=torch.float64, device=env.device)
    walking = torch.zeros(tally.num_steps, env.num_envs, dtype=torch.bool, device=env.device)
    done = 0

    def on_step(step: int, obs: Any, dones: Any, extras: dict[str, Any]) -> bool:
        nonlocal done
        was_walking = tally.update(step, dones, extras["time_outs"], extras.get("nonfinite"))
        trace[step, :, :2] = env.sim.base_lin_vel_b[:, :2]
        trace[step, :, 2] = env.sim.base_ang_vel_b[:, 2]
        walking[step] = ~tally.stopped
        done = step + 1
        if progress is not None:
            progress.update(done * env.dt, env, was_walking)
        return scenario.stop_when_all_stopped and step % 50 == 0 and bool(tally.stopped.all())

    rollout(env, tally.policy(policy), tally.num_steps, on_step)
    if progress is not None:
        progress.finish(done * env.dt, env, ~tally.stopped)
    return tally, trace[:done], walking[:done]


def run_command(
    command: Command,
    source: Path,
    spec: dict[str, Any],
    base: Scenario,
    device: str,
    ranges: dict[str, Ranges],
    *,
    progress: SimProgress | None = None,
) -> dict[str, Any]:
    """The table row of ``command``: the policy ``source`` (``policy.json`` spec ``spec``, which sets the
    controller) in ``base`` with that command on ``device``; ``ranges``: ``training`` and ``paper`` command
    ranges. An error while building or running it becomes the row's ``error``, with null statistics."""
    from legged_thermal.cli import one_line
    from legged_thermal.eval.scenario import load_policy_for_eval
    from legged_thermal.scenario.config import controller_overrides
    from legged_thermal.scenario.tally import curve

    row: dict[str, Any] = {"command": command.name, "description": command.description}
    row["velocity"] = list(command.velocity)
    row["in_training_range"] = inside(command.velocity, ranges["training"])
    row["in_paper_range"] = inside(command.velocity, ranges["paper"])
    stats: dict[str, Any] = dict.fromkeys(("falls", "tripped", "nonfinite_resets", "curve"))
    stats.update(tracking([], [], command.velocity, start_step=0))
    start = time.perf_counter()
    try:
        scenario = dataclasses.replace(base, command=command.velocity)
        env, policy, _ = load_policy_for_eval(source, scenario, device, extra=controller_overrides(spec))
        tally, trace, walking = track(env, policy, scenario, float(spec["t_max_C"]), progress)
    except Exception as error:  # any failure of one command is reported in its row, the others run
        wall = round(time.perf_counter() - start, 1)
        error_text = f"{type(error).__name__}: {one_line(error)}"
        return {**row, "num_envs": base.num_envs, **stats, "error": error_text, "wall_s": wall}
    stats.update(falls=int(tally.fell.sum()), tripped=int(tally.tripped.sum()))
    stats.update(nonfinite_resets=int(tally.blown_up.sum()))
    stats.update(tracking(trace, walking, command.velocity, start_step=tally.warmup_steps))
    stats["curve"] = curve(command.velocity, stats["yaw_rate_error_mean"])
    if tally.governed is not None:
        stats["governor"] = tally.governed.summary(~tally.stopped, command.velocity[0])
    wall = round(time.perf_counter() - start, 1)
    return {**row, "num_envs": env.num_envs, **stats, "error": None, "wall_s": wall}


def _number(value: float | None, digits: int) -> str:
    """A statistic of the table, ``null`` without samples."""
    return "null" if value is None else f"{value:.{digits}f}"


def format_table(rows: Iterable[dict[str, Any]]) -> str:
    """The rows as a text table: the command, whether it lies in the training and the paper's ranges,
    falls, the tracking error per axis [m/s, m/s, rad/s] and the velocity achieved (``got``)."""
    lines = [
        f"{'command':<21} {'v_x':>5} {'v_y':>5} {'yaw':>5} {'train':>5} {'paper':>5} {'falls':>6} "
        f"{'err v_x':>7} {'err v_y':>7} {'err yaw':>7} {'got v_x':>7} {'got v_y':>7} {'got yaw':>7}"
    ]
    for row in rows:
        vx, vy, yaw = row["velocity"]
        flags = " ".join(f"{'yes' if row[k] else 'no':>5}" for k in ("in_training_range", "in_paper_range"))
        falls = "-" if row["falls"] is None else f"{row['falls']}/{row['num_envs']}"
        line = f"{row['command']:<21} {vx:>5.2f} {vy:>5.2f} {yaw:>5.2f} {flags} {falls:>6}"
        if row["error"] is not None:
            lines.append(f"{line}  error: {row['error']}")
            continue
        errors = " ".join(f"{_number(row[f'{a}_error_mean'], 3):>7}" for a in AXES)
        means = " ".join(f"{_number(row[f'{a}_mean'], 3):>7}" for a in AXES)
        note = f"  {row['nonfinite_resets']} robots' simulation non-finite" if row["nonfinite_resets"] else ""
        note += f"  {row['tripped']} tripped protection" if row["tripped"] else ""
        note += "  walks a curve" if row.get("curve") else ""
        lines.append(f"{line} {errors} {means}{note}")
    return "\n".join(lines)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    names = [c.name for c in COMMANDS]
    parser = table_parser(__doc__, kind="command", names=names, seconds=20.0, governor=True)
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    from legged_thermal.cli import policy_path
    from legged_thermal.device import default_device
    from legged_thermal.interrupts import interrupt_on_sigterm
    from legged_thermal.learning.export import read_policy_spec
    from legged_thermal.provenance import run_info
    from legged_thermal.sim import default_backend
    from legged_thermal.thermal.governor import governor_config

    governor = governor_config(args)
    source, spec = read_policy_spec(policy_path(args.policy))
    task = spec.get("task", "a1_thermal")
    ranges = {"training": training_ranges(task, spec), "paper": paper_ranges()}
    interrupt_on_sigterm()
    device = args.device or default_device()
    warmup_s = Scenario.warmup_s
    base = Scenario(
        minutes=(args.seconds + warmup_s) / 60.0,
        num_envs=args.num_envs,
        seed=args.seed,
        backend=args.backend or default_backend(device),
        governor=governor,
    )
    commands = [c for c in COMMANDS if args.command is None or c.name in args.command]
    start = time.perf_counter()
    rows = run_rows(
        commands,
        args.seconds + warmup_s,
        lambda command, bar: run_command(command, source, spec, base, device, ranges, progress=bar),
        desc="commands",
        quiet=args.quiet,
    )
    print(
        f"commands: {source} (task {task}), {args.seconds:g} s after a {warmup_s:g} s warm-up x "
        f"{args.num_envs} robots per command, {base.payload:g} kg, on {device} ({base.backend})"
    )
    print(format_table(rows))
    if args.json:
        result = {
            "policy": str(source),
            "task": task,
            "seconds": args.seconds,
            "warmup_s": warmup_s,
            "num_envs": args.num_envs,
            "payload_kg": base.payload,
            "backend": base.backend,
            "window_s": WINDOW_STEPS * float(spec["control_period_s"]),
            "training_range": ranges["training"],
            "paper_range": ranges["paper"],
            "rows": rows,
            "wall_s": round(time.perf_counter() - start, 1),
            "run_info": run_info(device, args.seed),
        }
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    from legged_thermal.cli import run_main

    raise SystemExit(run_main(main))
