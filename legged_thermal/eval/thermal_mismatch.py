"""Policies under motors that are not the model: the endurance scenario with a scaled thermal network.

Each named policy walks the endurance scenario (:mod:`legged_thermal.eval.endurance`: 1 m/s forward, 3 kg
on the back, overheat protection at the policy's T_max) under each condition, a set of
:class:`~legged_thermal.scenario.config.Scenario` fields: by default the nominal model, the Joule coefficient
x 0.7, 1.3 and 1.5, and 35 C ambient (docs/THERMAL.md, "Randomised parameters"). Per run: minutes to
protection, falls, the forward speed in the first and the last 5 minutes, the hottest motor and its peak;
and a figure of the forward speed and the hottest motor's temperature over the run, one column per
condition, one line per policy.

    python -m legged_thermal.eval.thermal_mismatch --policy a1_baseline --policy a1_thermal \\
        --out docs/figures/thermal_mismatch.png --json

With ``--governor`` every run has the run-time thermal governor between the command and the policy
(:mod:`legged_thermal.thermal.governor`); the rows then hold its statistics, and the figure adds the governed
command (dashed, under the speed) and a row of the Joule scale it estimated (the true one dotted).

A condition is ``nominal`` or ``KEY=VALUE[,KEY=VALUE...]`` over :data:`CONDITION_FIELDS`, e.g.
``--condition joule_scale=1.3,ambient=30``. With ``--json`` the last line is one JSON object (the rows, each
with its run's trace); ``--replot FILE`` draws the figure from such a line saved to FILE, without running;
repeated, from the rows of every file in turn (runs made one policy or one condition at a time); a file
may also hold an endurance result (``python -m legged_thermal.eval.endurance ... --json``), one row.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

DEFAULT_CONDITIONS = ("nominal", "joule_scale=0.7", "joule_scale=1.3", "joule_scale=1.5", "ambient=35")
"""The table's conditions: the nominal model, motors heating 30 % less to 50 % more, a 35 C day."""
CONDITION_FIELDS = {
    "joule_scale": "factor on every motor's Joule coefficient",
    "capacitance_scale": "factor on every motor's heat capacity",
    "ambient_resistance_scale": "factor on every motor's resistance to the ambient",
    "ambient": "ambient temperature [C]",
    "init_temp": "initial motor temperature [C]",
    "payload": "payload [kg]",
}
"""The :class:`~legged_thermal.scenario.config.Scenario` fields a condition may set, and what they are."""
POSITIVE_FIELDS = ("joule_scale", "capacitance_scale", "ambient_resistance_scale")
"""Condition fields that must be > 0 (the rest: finite, the payload >= 0)."""
ROW_KEYS = (
    "minutes_to_protection",
    "tripped",
    "falls",
    "num_envs",
    "vx_mean",
    "yaw_rate_mean",
    "yaw_rate_error_mean",
    "vx_first_5min",
    "vx_last_5min",
    "hottest_motor",
    "t_protect_C",
    "vx_command",
    "trace",
    "lay_down",
    "governor",
)
"""The keys of an endurance result that a row keeps."""


def parse_condition(text: str) -> dict[str, float]:
    """An argparse type: ``nominal`` (no change) or ``KEY=VALUE[,KEY=VALUE...]`` as Scenario fields."""
    from legged_thermal.cli import finite_float, non_negative_float, positive_float

    if text == "nominal":
        return {}
    fields: dict[str, float] = {}
    for item in text.split(","):
        key, sep, value = (part.strip() for part in item.partition("="))
        if not sep or key not in CONDITION_FIELDS:
            raise argparse.ArgumentTypeError(
                f"{item!r}: expected nominal or KEY=VALUE with KEY one of {', '.join(CONDITION_FIELDS)}"
            )
        kind = positive_float if key in POSITIVE_FIELDS else finite_float
        kind = non_negative_float if key == "payload" else kind
        try:
            fields[key] = kind(value)
        except argparse.ArgumentTypeError as error:
            raise argparse.ArgumentTypeError(f"{key}: {error}") from None
    return fields


def condition_label(fields: dict[str, float]) -> str:
    """``nominal``, or the condition's fields as ``key=value`` joined by commas."""
    return ",".join(f"{key}={value:g}" for key, value in fields.items()) or "nominal"


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    from legged_thermal.cli import (
        ArgumentParser,
        add_governor_arguments,
        device_name,
        positive_float,
        positive_int,
    )
    from legged_thermal.sim import BACKENDS

    p = ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument(
        "--policy",
        action="append",
        help="a shipped policy's name (a1_baseline, a1_thermal, ...) or an exported policy.pt; repeat for "
        "several (default: every shipped policy, a1_baseline first)",
    )
    p.add_argument(
        "--condition",
        action="append",
        type=parse_condition,
        help="nominal or KEY=VALUE[,...] with KEY: "
        + ", ".join(f"{key} ({what})" for key, what in CONDITION_FIELDS.items())
        + f"; repeat for several (default: {' '.join(DEFAULT_CONDITIONS)})",
    )
    p.add_argument("--minutes", type=positive_float, default=30.0, help="simulated minutes (default 30)")
    p.add_argument("--num-envs", type=positive_int, default=16, help="robots per run (default 16)")
    p.add_argument("--device", type=device_name, help="cuda or cpu (default: cuda when present)")
    p.add_argument(
        "--backend", choices=BACKENDS, help="simulator (default mujoco on the CPU, newton otherwise)"
    )
    p.add_argument("--seed", type=int, default=0)
    add_governor_arguments(p)
    p.add_argument("--out", help="write the figure to this PNG file")
    p.add_argument("--json", action="store_true", help="print the result as one JSON line, last")
    p.add_argument(
        "--replot",
        metavar="FILE",
        action="append",
        help="draw --out from a saved --json line instead of running; repeat to join several files' rows",
    )
    args = p.parse_args(argv)
    if args.replot and not args.out:
        p.error("--replot needs --out")
    return args


def run_conditions(
    policies: Sequence[str], conditions: Sequence[dict[str, float]], base: Any, device: str
) -> list[dict[str, Any]]:
    """One endurance run per policy and condition: the rows of :data:`ROW_KEYS`, with ``policy``,
    ``condition``, the condition's ``fields``, the Joule coefficient and the hottest motor's peak [C]."""
    import dataclasses

    from legged_thermal.cli import policy_path
    from legged_thermal.eval.endurance import evaluate

    sources = {name: policy_path(name) for name in policies}  # every name checked before the first run
    rows = []
    for name, source in sources.items():
        for fields in conditions:
            row = endurance_row(name, fields, evaluate(source, dataclasses.replace(base, **fields), device))
            rows.append(row)
            print(table_line(row), flush=True)
    return rows


def endurance_row(name: str, fields: dict[str, float], result: dict[str, Any]) -> dict[str, Any]:
    """The row of policy ``name`` under condition ``fields`` from its endurance ``result``."""
    row: dict[str, Any] = {"policy": name, "condition": condition_label(fields), "fields": fields}
    row.update({key: result.get(key) for key in ROW_KEYS})
    row["hottest_peak_C"] = result["max_temperature_C"][result["hottest_motor"]]
    row["joule_coeff"] = result["scenario"]["joule_coeff"]
    return row


def saved_rows(text: str) -> list[dict[str, Any]]:
    """The rows of a saved ``--json`` line of this tool, or the one row of an endurance result's.

    Raises:
        ValueError, KeyError, IndexError, TypeError: ``text`` is neither.
    """
    from legged_thermal.scenario.config import Scenario

    saved = json.loads(text.strip().splitlines()[-1])
    if "rows" in saved:
        return saved["rows"]
    scenario, default = saved["scenario"], Scenario()
    given = {
        "payload": scenario["payload_kg"],
        "ambient": scenario["ambient_C"],
        "init_temp": scenario["init_temp_C"],
        **{key: scenario[key] for key in POSITIVE_FIELDS},
    }
    fields = {key: value for key, value in given.items() if value != getattr(default, key)}
    return [endurance_row(Path(saved["policy"]).parent.name, fields, saved)]


def table_line(row: dict[str, Any]) -> str:
    """One row as a line: policy, condition, protection, falls, speeds, hottest motor."""

    def number(value: float | None) -> str:
        return "n/a" if value is None else f"{value:.3f}"

    mtp = row["minutes_to_protection"]
    protection = "none" if mtp is None else f"{mtp:.1f} min"
    line = (
        f"{row['policy']:<22} {row['condition']:<26} protection {protection:>9}  "
        f"tripped {row['tripped']}/{row['num_envs']}  falls {row['falls']}  "
        f"v_x first/last 5 min {number(row['vx_first_5min'])}/{number(row['vx_last_5min'])} m/s  "
        f"hottest {row['hottest_motor']} {row['hottest_peak_C']:.1f} C"
    )
    if row.get("governor") is not None:
        from legged_thermal.eval.governed import summary_text

        line += f"  v_x mean {number(row['vx_mean'])} m/s, {summary_text(row['governor'])}"
    return line


def plot_mismatch(rows: Sequence[dict[str, Any]], out: str | Path) -> Path:
    """Forward speed (top), yaw rate (the heading: 0 walks straight) and hottest motor over time, a column
    per condition, a line per policy; the command and the protection temperature dashed (a file without the
    yaw-rate trace leaves its row empty). Writes the PNG ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from legged_thermal.eval.plots import save_figure

    def label(row: dict[str, Any]) -> str:
        return row["policy"] + (" + governor" if row.get("governor") else "")

    conditions = list(dict.fromkeys(row["condition"] for row in rows))
    policies = list(dict.fromkeys(label(row) for row in rows))
    governed = any(row.get("governor") for row in rows)
    num_rows = 4 if governed else 3
    fig, axes = plt.subplots(
        num_rows,
        len(conditions),
        figsize=(3.6 * len(conditions), 2.8 * num_rows),
        sharex=True,
        sharey="row",
        squeeze=False,
    )
    handles = {}

    def values(series: list[float | None]) -> list[float]:
        return [math.nan if v is None else v for v in series]

    for row in rows:
        speed_ax, yaw_ax, temperature_ax = axes[:3, conditions.index(row["condition"])]
        colour = f"C{policies.index(label(row))}"
        trace = row["trace"]
        (handles[label(row)],) = speed_ax.plot(trace["t_min"], values(trace["vx_mean"]), color=colour)
        if "yaw_rate_mean" in trace:
            yaw_ax.plot(trace["t_min"], values(trace["yaw_rate_mean"]), color=colour)
        yaw_ax.axhline(0.0, color="0.5", linestyle=":", linewidth=0.8)
        temperature_ax.plot(trace["t_min"], values(trace["hottest_C"]), color=colour)
        speed_ax.axhline(row["vx_command"], color="0.5", linestyle=":", linewidth=0.8)
        temperature_ax.axhline(row["t_protect_C"], color="k", linestyle="--", linewidth=0.8)
        governor = row.get("governor")
        if governor is not None:
            estimate_ax = axes[3, conditions.index(row["condition"])]
            governed_trace = governor["trace"]
            speed_ax.plot(trace["t_min"], values(governed_trace["vx_command"]), color=colour, linestyle="--")
            estimate_ax.plot(trace["t_min"], values(governed_trace["joule_scale_pooled"]), color=colour)
            true_scale = row["fields"].get("joule_scale", 1.0)
            estimate_ax.axhline(true_scale, color="0.5", linestyle=":", linewidth=0.8)
    for column, condition in enumerate(conditions):
        axes[0, column].set_title(condition, fontsize=10)
        axes[-1, column].set_xlabel("time [min]")
        for ax in axes[:, column]:
            ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("forward speed [m/s]")
    axes[1, 0].set_ylabel("yaw rate [rad/s]")
    axes[2, 0].set_ylabel("hottest motor [C]")
    if governed:
        axes[0, 0].set_ylabel("forward speed, governed command -- [m/s]")
        axes[3, 0].set_ylabel("estimated Joule scale [-]")
    fig.legend(list(handles.values()), list(handles), loc="upper center", ncol=len(policies), frameon=False)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.93))
    return save_figure(fig, out)


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    if args.replot:
        from legged_thermal.errors import InputError

        rows = []
        for file in args.replot:
            try:
                rows += saved_rows(Path(file).read_text())
            except (OSError, ValueError, KeyError, IndexError, TypeError):  # unreadable, not JSON, not rows
                raise InputError(
                    f"--replot {file}: expected a saved --json line of this tool or of an endurance run"
                ) from None
        print(plot_mismatch(rows, args.out))
        return 0
    from legged_thermal.device import default_device
    from legged_thermal.interrupts import interrupt_on_sigterm
    from legged_thermal.provenance import run_info
    from legged_thermal.resources import shipped_policy_names
    from legged_thermal.scenario.config import Scenario
    from legged_thermal.sim import default_backend
    from legged_thermal.thermal.governor import governor_config

    governor = governor_config(args)
    interrupt_on_sigterm()
    device = args.device or default_device()
    base = Scenario(
        minutes=args.minutes,
        num_envs=args.num_envs,
        seed=args.seed,
        backend=args.backend or default_backend(device),
        governor=governor,
    )
    conditions = args.condition or [parse_condition(text) for text in DEFAULT_CONDITIONS]
    policies = args.policy or sorted(shipped_policy_names(), key=lambda name: name != "a1_baseline")
    rows = run_conditions(policies, conditions, base, device)
    if args.out:
        print(plot_mismatch(rows, args.out))
    if args.json:
        print(json.dumps({"rows": rows, "minutes": args.minutes, "run_info": run_info(device, args.seed)}))
    return 0


if __name__ == "__main__":
    from legged_thermal.cli import run_main

    raise SystemExit(run_main(main))
