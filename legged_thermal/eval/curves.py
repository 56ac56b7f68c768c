"""Training curves of one or more runs from their ``train.mcap`` (the scalars of every iteration).

Usage::

    python -m legged_thermal.eval.curves logs/a1_baseline/fast/train.mcap logs/a1_thermal/fast \
        --labels baseline,thermal --out docs/figures/training_curves.png

A run is named by its ``train.mcap`` or by its folder: a folder stands for every ``train*.mcap`` in it, the
segments that ``train.py --resume`` adds (``train_<date>.mcap``) joined in the order of their iterations.

One panel per quantity of :data:`CURVES` over the iteration, one line per run; a quantity a run did not
log (the thermal reward of the baseline) is left out of that run's panel. The legend gives each run's
iterations and its wall-clock time of collection and learning (``Perf/*_time``), the card's share of a
run that shared it included.
"""

from __future__ import annotations

import itertools
import os
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from legged_thermal.cli import ArgumentParser, run_main
from legged_thermal.errors import InputError
from legged_thermal.eval.plots import file_labels, save_figure
from legged_thermal.telemetry.mcap_log import McapReadError, NotMcapFileError, TopicNotFoundError, load_arrays

TOPIC = "/train/scalars"
"""The channel ``train.py`` writes every iteration's scalars to."""
CURVES = (
    ("Train/mean_reward", "mean episode return"),
    ("Train/mean_episode_length", "mean episode length [steps]"),
    ("tracking/lin_vel_xy_error", "planar tracking error [m/s]"),
    ("Loss/hio_vel_error_mps", "HIO velocity error [m/s]"),
    ("thermal/max_temperature_C", "max motor temperature [C]"),
    ("reward/motor_temperature_cbf", "CBF term per step"),
    ("Loss/learning_rate", "PPO learning rate"),
    ("Policy/mean_std", "action noise std"),
    ("Loss/symmetry", "mirror loss (action MSE)"),
)
"""(scalar, panel title) of each panel."""


def wall_minutes(scalars: dict[str, np.ndarray]) -> float:
    """Collection plus learning time of all logged iterations [min]."""
    return float(np.nansum(scalars["Perf/collection_time"] + scalars["Perf/learning_time"]) / 60.0)


def load_run(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """The scalars of one run: a ``train.mcap``, or a run folder's segments joined by iteration.

    A segment's iterations from the next segment's first on are left out: that command resumed from an
    older checkpoint, so the later segment's are the ones the policy kept. A quantity that one segment of a
    folder did not log (a setting changed on resume) is NaN there. A truncated segment of a folder (the
    log of a command that was killed) gives the iterations logged before the damage, and one without any
    iteration is left out, each with a warning naming it; a truncated file given alone is an error.

    Raises:
        FileNotFoundError: If a folder holds no ``train*.mcap``.
        InputError: If none of a folder's segments holds an iteration.
        McapReadError: If the file is truncated or not MCAP (a folder's segment: if not MCAP).
    """
    path = Path(path)
    if not path.is_dir():
        return load_arrays(path, TOPIC)
    files = sorted(path.glob("train*.mcap"))
    if not files:
        raise FileNotFoundError(f"{path} is a folder without train*.mcap files (expected a run folder)")
    segments = [segment for segment in map(_segment, files) if segment is not None]
    if not segments:
        raise InputError(f"no iteration is logged in the train*.mcap files of {path}")
    segments.sort(key=lambda segment: segment["t"][0])  # by iteration, whatever the file names say
    # A resume from a checkpoint older than the last logged iteration repeats the iterations after it
    # (iterations are whole numbers, their stamps within rounding of them).
    segments = [
        {key: values[segment["t"] < later["t"][0] - 0.5] for key, values in segment.items()}
        for segment, later in itertools.pairwise(segments)
    ] + segments[-1:]
    keys = {key for segment in segments for key in segment}
    return {
        key: np.concatenate([segment.get(key, np.full(len(segment["t"]), np.nan)) for segment in segments])
        for key in sorted(keys)
    }


def _segment(path: Path) -> dict[str, np.ndarray] | None:
    """The scalars of one ``train*.mcap`` of a run folder, as much of it as is readable; None (with a
    warning) when it holds no iteration (its command ended or was killed before the first)."""
    try:
        try:
            return load_arrays(path, TOPIC)
        except NotMcapFileError:
            raise
        except McapReadError as error:
            warnings.warn(f"{error}; the curves show the iterations before the damage", stacklevel=3)
            return load_arrays(path, TOPIC, allow_truncated=True)
    except TopicNotFoundError:
        warnings.warn(f"{path} holds no iteration; left out", stacklevel=3)
        return None


def plot_curves(
    paths: Sequence[str | os.PathLike[str]], out: str | os.PathLike[str], labels: Sequence[str] | None = None
) -> Path:
    """Write the training curves of the runs ``paths`` (``train.mcap`` files or run folders, see
    :func:`load_run`) to the PNG ``out``.

    Raises:
        TopicNotFoundError: If a file has no ``/train/scalars`` channel (not a ``train.mcap``).
        FileNotFoundError: If a folder holds no ``train*.mcap``.
        ValueError: If no file logged any quantity of :data:`CURVES`, or the labels do not match.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    default = [Path(p).name if Path(p).is_dir() else Path(p).parent.name for p in paths]
    labels = file_labels(paths, labels if labels is not None else default)
    runs = [load_run(path) for path in paths]
    if not any(key in run for run in runs for key, _ in CURVES):
        raise InputError(f"none of {[key for key, _ in CURVES]} is in {list(map(str, paths))}")
    columns = 4
    rows = -(-len(CURVES) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(4.0 * columns, 3.0 * rows), squeeze=False)
    for ax, (key, title) in zip(axes.flat, CURVES, strict=False):
        for i, run in enumerate(runs):
            if key in run:
                ax.plot(run["t"], run[key], color=f"C{i}", linewidth=1.2)
        if not any(key in run for run in runs):
            ax.text(0.5, 0.5, "not logged by these runs", ha="center", va="center", transform=ax.transAxes)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("iteration")
        ax.grid(alpha=0.3)
        if key == "Loss/learning_rate":
            ax.set_yscale("log")
    for ax in list(axes.flat)[len(CURVES) :]:
        ax.set_visible(False)
    legend = [
        f"{label}: {len(run['t'])} it, {wall_minutes(run):.1f} min"
        if "Perf/collection_time" in run
        else label
        for run, label in zip(runs, labels, strict=True)
    ]
    handles = [Line2D([], [], color=f"C{i}") for i in range(len(runs))]
    fig.legend(handles, legend, loc="upper center", ncol=min(len(runs), 2), frameon=False)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.93))
    return save_figure(fig, out)


def main(argv: Sequence[str] | None = None) -> Path:
    """Command line: ``python -m legged_thermal.eval.curves RUN/train.mcap|RUN [...] --out FILE.png``."""
    parser = ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("paths", nargs="+", help="train.mcap files or run folders of the runs")
    parser.add_argument("--out", required=True, help="PNG file to write")
    parser.add_argument("--labels", help="comma-separated labels (default: the run folders' names)")
    args = parser.parse_args(argv)
    labels = args.labels.split(",") if args.labels else None
    if labels is not None and len(labels) != len(args.paths):
        parser.error(f"--labels has {len(labels)} labels for {len(args.paths)} runs")
    path = plot_curves(args.paths, args.out, labels)
    print(path)
    return path


if __name__ == "__main__":
    raise SystemExit(run_main(main))
