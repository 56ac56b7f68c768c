"""One training run as a result file: its provenance, wall time, throughput, the bounds its robots kept and
its last iteration.

    python -m legged_thermal.eval.run_summary logs/a1_thermal/s1 --wall-s 1325 > a1_thermal-s1-train.json

The run folder is what ``train.py`` writes: ``run_info*.json`` (one per command; ``--resume`` adds one),
``train*.mcap`` (every iteration's scalars, :func:`legged_thermal.eval.curves.load_run`) and rsl-rl's
TensorBoard events, whose wall-clock stamps time each part: from its command's start (``run_info``'s date)
to its first and its last logged iteration. ``--wall-s`` is the whole run's wall time as the job runner
measured it (start-up to export, all parts); without it the total is null, and ``seconds_per_card`` sums
each card's parts from their starts to their last iterations. The bounds: a motor above 100 C, a trunk
above :data:`~legged_thermal.sim.config.FAST_TRUNK_MPS` (the iterations whose mean over their steps of the
fastest of all robots passes it, after the runaway bound of ``SimConfig`` has put back the robots beyond
that; and the robots per step past it, ``tracking/fast_trunks``, null in logs older than the count), and
how many robots per step were put back (non-finite or runaway states).
"""

from __future__ import annotations

import datetime
import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from legged_thermal.cli import ArgumentParser, run_main
from legged_thermal.errors import InputError
from legged_thermal.eval.curves import load_run
from legged_thermal.sim.config import FAST_TRUNK_MPS

HOT_C = 100.0
"""A motor above this in a logged iteration is a simulation blown up, not heat [C]."""
FINAL_KEYS = (
    "tracking/lin_vel_xy_error",
    "tracking/ang_vel_z_error",
    "tracking/yaw_rate_bias",
    "thermal/max_temperature_C",
    "Loss/hio_vel_error_mps",
)
"""The last iteration's scalars that the summary keeps."""


def event_wall_times(run_dir: Path) -> np.ndarray:
    """Wall-clock stamps [s since the epoch] of the logged iterations in the run's TensorBoard events
    (of ``Perf/total_fps``, which every iteration logs), sorted; empty without events."""
    files = sorted(run_dir.glob("events.out.tfevents.*"))
    if not files:
        return np.zeros(0)
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    stamps: list[float] = []
    for file in files:
        events = EventAccumulator(str(file), size_guidance={"scalars": 0})
        events.Reload()
        if "Perf/total_fps" in events.Tags()["scalars"]:
            stamps += [event.wall_time for event in events.Scalars("Perf/total_fps")]
    return np.sort(np.asarray(stamps))


def parts(run_dir: Path, stamps: np.ndarray) -> list[dict[str, Any]]:
    """Each command of the run (``run_info*.json`` by date): its start, card, and the seconds to its first
    and from its first to its last logged iteration (null when no iteration stamp falls in it)."""
    infos = [json.loads(file.read_text()) for file in run_dir.glob("run_info*.json")]
    infos.sort(key=lambda info: info["date"])
    starts = [datetime.datetime.fromisoformat(info["date"]).timestamp() for info in infos]
    rows = []
    for i, info in enumerate(infos):
        end = starts[i + 1] if i + 1 < len(starts) else np.inf
        own = stamps[(stamps >= starts[i]) & (stamps < end)]
        rows.append(
            {
                "date": info["date"],
                "command": info["command"],
                "card": info.get("device_name"),
                "git_commit": info.get("git_commit"),
                "iterations_logged": int(own.size),
                "seconds_to_first_iteration": round(float(own[0] - starts[i]), 1) if own.size else None,
                "seconds_first_to_last_iteration": round(float(own[-1] - own[0]), 1) if own.size else None,
            }
        )
    return rows


def seconds_per_card(rows: list[dict[str, Any]]) -> dict[str, float] | None:
    """Each card's seconds in the run's commands, from each start to its last logged iteration (the
    start-up of train.py included, a compile before it not), summed over its parts; null when no part
    logged an iteration."""
    timed = [row for row in rows if row["seconds_to_first_iteration"] is not None]
    if not timed:
        return None
    cards: dict[str, float] = {}
    for row in timed:
        card = str(row["card"])
        seconds = row["seconds_to_first_iteration"] + row["seconds_first_to_last_iteration"]
        cards[card] = round(cards.get(card, 0.0) + seconds, 1)
    return cards


def percentiles(values: np.ndarray) -> dict[str, float] | None:
    """Median, 10th and 90th percentile of the finite values, rounded; null without any."""
    values = values[np.isfinite(values)]
    if not values.size:
        return None
    p10, median, p90 = np.percentile(values, [10, 50, 90])
    return {"median": round(float(median)), "p10": round(float(p10)), "p90": round(float(p90))}


def mean_or_null(values: np.ndarray | None) -> float | None:
    """The mean of the finite values, rounded; null without any (or without the scalar)."""
    values = np.zeros(0) if values is None else values[np.isfinite(values)]
    return round(float(values.mean()), 3) if values.size else None


def finite_max(values: np.ndarray) -> float | None:
    """The largest finite value, rounded; null without any."""
    values = values[np.isfinite(values)]
    return round(float(values.max()), 3) if values.size else None


def summarise(run_dir: str | os.PathLike[str], wall_s: float | None = None) -> dict[str, Any]:
    """The summary of the run folder ``run_dir`` (see the module docstring).

    Raises:
        InputError: If the folder is not a run folder (no ``run_info*.json`` or no ``train*.mcap``).
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir() or not list(run_dir.glob("run_info*.json")):
        raise InputError(f"{run_dir} is not a run folder (expected the run_info.json that train.py writes)")
    try:
        scalars = load_run(run_dir)
    except FileNotFoundError as error:
        raise InputError(str(error)) from None
    first_info = run_dir / "run_info.json"  # the first command's; a resumed one writes run_info_<date>.json
    first = json.loads(first_info.read_text()) if first_info.exists() else {}
    steps = json.loads((run_dir / "train_config.json").read_text())["runner"]["num_steps_per_env"]
    iterations = len(scalars["t"])
    temperature = scalars.get("thermal/max_temperature_C", np.full(iterations, np.nan))
    speed = scalars.get("tracking/max_base_speed_mps", np.full(iterations, np.nan))
    resets = scalars.get("sim/nonfinite_resets", np.full(iterations, np.nan))
    commands = parts(run_dir, event_wall_times(run_dir))
    return {
        "task": first.get("task"),
        "seed": first.get("seed"),
        "num_envs": first.get("num_envs"),
        "versions": first.get("versions"),
        "parts": commands,
        "seconds_per_card": seconds_per_card(commands),
        "iterations": iterations,
        "last_iteration": int(scalars["t"][-1]) if iterations else None,
        "env_steps": iterations * steps * first["num_envs"] if "num_envs" in first else None,
        "wall_s_total": wall_s,
        "env_steps_per_s": percentiles(scalars.get("Perf/total_fps", np.zeros(0))),
        "max_temperature_C": finite_max(temperature),
        "iterations_with_a_motor_over_100C": int(np.sum(temperature > HOT_C)),
        "max_base_speed_mps": finite_max(speed),
        "iterations_with_a_trunk_over_3mps": int(np.sum(speed > FAST_TRUNK_MPS)),
        "trunks_over_3mps_per_step": mean_or_null(scalars.get("tracking/fast_trunks")),
        "put_back_robots_per_step": {
            "mean": mean_or_null(resets),
            "max_iteration_mean": finite_max(resets),
        },
        "final_iteration": {
            key: round(float(scalars[key][-1]), 4) for key in FINAL_KEYS if key in scalars and iterations
        },
    }


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Command line: ``python -m legged_thermal.eval.run_summary RUN_DIR [--wall-s S]``; prints the JSON."""
    parser = ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("run_dir", help="the run folder train.py wrote (e.g. logs/a1_thermal/s1)")
    parser.add_argument("--wall-s", type=float, help="the whole run's wall time from its job runner [s]")
    args = parser.parse_args(argv)
    if args.wall_s is not None and not args.wall_s > 0:
        parser.error(f"--wall-s must be a positive number of seconds, got {args.wall_s}")
    summary = summarise(args.run_dir, args.wall_s)
    print(json.dumps(summary, indent=1))
    return summary


if __name__ == "__main__":
    raise SystemExit(run_main(main))
