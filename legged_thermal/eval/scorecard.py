"""A thermal-aware export against the criteria the project judges its policies by, read from the result
files that ``scripts/evaluate_parallel.sh`` writes for one label:

    bash scripts/evaluate_parallel.sh --out logs/eval s1=logs/a1_thermal/s1/exported/policy.pt -- \\
        flat rough robustness sim2sim mismatch governor standing commands
    python -m legged_thermal.eval.scorecard logs/eval s1 [--json]
    python -m legged_thermal.eval.scorecard logs/eval s1 s2 s3 --markdown   # the seeds side by side

Every scenario is the project's: 16 robots, 3 kg, 1 m/s, motors from 35 C at 25 C ambient. The criteria
(docs/RESULTS.md, "Open", has the reasons): 30 minutes on the flat, on the rough ground and on
Menagerie's A1 without a trip or a fall, a forward tracking error of at most 0.10 m/s and a mean yaw rate
of at most 0.05 rad/s at the straight command (a circle of 20 m radius); the robustness table without a
fall and with errors of at most 0.15 m/s; no fall in the thermal mismatch table, and no trip in it with
the governor; standing 30 minutes without a trip or a fall; sideways 0.3 m/s, turning in place 0.6 rad/s
and backward 0.5 m/s tracked within a third of the command, and no fall on any command in the paper's
ranges. A criterion whose files are missing is ``null``, neither met nor failed.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from legged_thermal.cli import ArgumentParser, run_main
from legged_thermal.errors import InputError

MAX_ERROR_MPS = 0.10
"""Forward tracking error of the 30-minute runs [m/s]."""
MAX_YAW_RATE = 0.05
"""Mean yaw rate at the straight command, in magnitude [rad/s]."""
MAX_TABLE_ERROR_MPS = 0.15
"""Forward tracking error of every robustness condition [m/s]."""
TRACKED_FRACTION = 1.0 / 3.0
"""A command is tracked when its error is at most this fraction of it."""
TRACKED_COMMANDS = {
    "left_0.3": "vy_error_mean",
    "turn_left_0.6": "yaw_rate_error_mean",
    "backward_0.5": "vx_error_mean",
}
"""The command table's rows that must be tracked, with the error of each."""

Result = dict[str, Any]
Rows = list[dict[str, Any]]


def _load(path: Path) -> Result:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as error:
        raise InputError(
            f"{path}: expected an evaluation's JSON, got {type(error).__name__}: {error}"
        ) from None


def _rows(folder: Path, label: str, name: str) -> Rows | None:
    """The rows of ``LABEL-NAME.json`` and of every ``LABEL-NAME-K.json`` (a table split into jobs), or None
    when there is none."""
    whole = folder / f"{label}-{name}.json"
    files = ([whole] if whole.exists() else []) + sorted(folder.glob(f"{label}-{name}-[0-9]*.json"))
    if not files:
        return None
    return [row for path in files for row in _load(path)["rows"]]


def _trips_falls_hottest(result: Result) -> str:
    trips = f"{result['tripped']} trip" + (
        f" (median {result['minutes_to_protection']} min)" if result["tripped"] else ""
    )
    return f"{trips}, {result['falls']} fall, hottest {max(result['max_temperature_C'].values())} C"


def _walk(result: Result) -> tuple[bool, str]:
    yaw, error = result["yaw_rate_mean"], result["vx_error_mean"]
    met = (
        result["tripped"] == 0
        and result["falls"] == 0
        and error <= MAX_ERROR_MPS
        and abs(yaw) <= MAX_YAW_RATE
    )
    return met, f"{_trips_falls_hottest(result)}, error {error}, yaw rate {yaw}"


def _standing(result: Result) -> tuple[bool, str]:
    # The posture beside the verdict: a robot that sits (nose up, rear calves unloaded) neither trips nor
    # falls (docs/RESULTS.md, "Open").
    posture = f"trunk {result['base_height_mean_m']} m, pitch {result['pitch_mean_rad']} rad"
    return result["tripped"] == 0 and result["falls"] == 0, f"{_trips_falls_hottest(result)}, {posture}"


def _robustness(rows: Rows) -> tuple[bool, str]:
    falls = sum(row["falls"] for row in rows)
    errors = [row["vx_error_mean"] for row in rows]
    over = [row["condition"] for row in rows if row["vx_error_mean"] > MAX_TABLE_ERROR_MPS]
    met = falls == 0 and not over
    measured = f"{len(rows)} conditions, {falls} fall, error {min(errors)}-{max(errors)}"
    return met, measured + (f", over {MAX_TABLE_ERROR_MPS} in {', '.join(over)}" if over else "")


def _mismatch(rows: Rows, key: str) -> tuple[bool, str]:
    per_row = ", ".join(
        f"{row['condition']} {row['tripped']} trip {row['falls']} fall {row['vx_mean']} m/s" for row in rows
    )
    return all(row[key] == 0 for row in rows), per_row


def _commands(result: Result) -> tuple[bool, str]:
    rows = {row["command"]: row for row in result["rows"]}
    missing = sorted(set(TRACKED_COMMANDS) - set(rows))
    if missing:
        raise InputError(f"the command table has no rows {missing}: expected the full table of eval.commands")
    tracked = []
    for name, key in TRACKED_COMMANDS.items():
        size = max(abs(v) for v in rows[name]["velocity"])
        limit = round(TRACKED_FRACTION * size, 4)  # to the files' 4 decimals: 0.2 is within a third of 0.6
        ok = rows[name]["falls"] == 0 and rows[name][key] <= limit
        tracked.append((name, rows[name][key], ok))
    falling = [row["command"] for row in result["rows"] if row["in_paper_range"] and row["falls"]]
    met = all(ok for *_, ok in tracked) and not falling
    measured = ", ".join(f"{name} error {error}" for name, error, _ in tracked)
    return met, measured + f"; falls on {', '.join(falling) if falling else 'no command'}"


WALK_TARGET = f"no trip or fall, error <= {MAX_ERROR_MPS} m/s, yaw rate <= {MAX_YAW_RATE} rad/s"
CRITERIA: tuple[tuple[str, str, bool, Callable[[Any], tuple[bool, str]], str], ...] = (
    ("30 min, flat", "endurance", False, _walk, WALK_TARGET),
    ("30 min, rough ground", "endurance-rough", False, _walk, WALK_TARGET),
    ("robustness table", "robustness", True, _robustness, f"no fall, error <= {MAX_TABLE_ERROR_MPS} m/s"),
    ("30 min, Menagerie's A1", "sim2sim", False, _walk, WALK_TARGET),
    ("thermal mismatch: no fall", "mismatch", True, lambda rows: _mismatch(rows, "falls"), "no fall"),
    (
        "thermal mismatch with the governor: no trip",
        "governor",
        True,
        lambda rows: _mismatch(rows, "tripped"),
        "no trip",
    ),
    ("standing 30 min", "vx0-endurance", False, _standing, "no trip or fall"),
    (
        "command table",
        "commands",
        False,
        _commands,
        f"{', '.join(TRACKED_COMMANDS)} tracked within a third; no fall in the paper's ranges",
    ),
)
"""Per criterion: its name, the NAME of its ``LABEL-NAME.json``, whether it is a table (rows, possibly split
into ``LABEL-NAME-K.json``), its judge, which gives ``(met, measured)``, and its target in words."""
MARKS = {True: "met", False: "NOT MET", None: "not run"}
"""How a verdict prints."""


def scorecard(folder: str | Path, label: str) -> list[dict[str, Any]]:
    """One row per criterion: ``criterion``, ``target``, ``met`` (True, False, or None without its files)
    and ``measured`` (the figures it was judged on), from ``folder``'s ``LABEL-*.json``."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(
            f"no folder {str(folder)!r}: expected the --out folder of scripts/evaluate_parallel.sh"
        )
    rows = []
    for criterion, name, table, judge, target in CRITERIA:
        path = folder / f"{label}-{name}.json"
        result = _rows(folder, label, name) if table else (_load(path) if path.exists() else None)
        try:
            met, measured = (None, "not run") if result is None else judge(result)
        except (KeyError, TypeError, ValueError) as error:
            raise InputError(
                f"{label}-{name}*.json in {str(folder)!r}: expected the result of evaluate_parallel.sh's "
                f"{name} job, got {type(error).__name__}: {error}"
            ) from None
        rows.append({"criterion": criterion, "target": target, "met": met, "measured": measured})
    if all(row["met"] is None for row in rows):
        raise InputError(
            f"no result files '{label}-*.json' in {str(folder)!r}: expected evaluate_parallel.sh's"
        )
    return rows


def markdown(cards: dict[str, list[dict[str, Any]]]) -> str:
    """The scorecards of several labels (e.g. the seeds of a task) as one Markdown table: a row per
    criterion, a column per label."""
    labels = list(cards)
    lines = [
        "| evaluation | target | " + " | ".join(labels) + " |",
        "|---" * (2 + len(labels)) + "|",
    ]
    for verdicts in zip(*cards.values(), strict=True):  # one criterion, every label's verdict
        cells = [MARKS[v["met"]] + ("" if v["met"] is None else f": {v['measured']}") for v in verdicts]
        lines.append(f"| {verdicts[0]['criterion']} | {verdicts[0]['target']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> dict[str, list[dict[str, Any]]]:
    """Command line: ``python -m legged_thermal.eval.scorecard FOLDER LABEL... [--json | --markdown]``."""
    parser = ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("folder", help="the --out folder of scripts/evaluate_parallel.sh")
    parser.add_argument(
        "labels", nargs="+", metavar="label", help="the LABEL of its LABEL=POLICY (several: seeds)"
    )
    output = parser.add_mutually_exclusive_group()
    output.add_argument("--json", action="store_true", help="print each label's rows as one JSON line")
    output.add_argument("--markdown", action="store_true", help="print one table, a column per label")
    args = parser.parse_args(argv)
    if len(set(args.labels)) < len(args.labels):
        parser.error(f"labels repeat: {args.labels}; expected each once")
    cards = {label: scorecard(args.folder, label) for label in args.labels}
    if args.markdown:
        print(markdown(cards))
        return cards
    for label, rows in cards.items():
        if args.json:
            print(json.dumps({"label": label, "rows": rows}))
            continue
        if len(cards) > 1:
            print(f"== {label}")
        for row in rows:
            print(f"{MARKS[row['met']]:8} {row['criterion']}: {row['measured']}")
    return cards


if __name__ == "__main__":
    raise SystemExit(run_main(main))
