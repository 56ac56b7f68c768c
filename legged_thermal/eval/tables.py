"""The parser and the loop of a table over named rows of short rollouts: the robustness conditions
(:mod:`legged_thermal.eval.robustness`) and the commands (:mod:`legged_thermal.eval.commands`)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from legged_thermal.cli import POLICY_HELP


def table_parser(
    doc: str | None, *, kind: str, names: list[str], seconds: float, governor: bool = False
) -> Any:
    """The parser of a table over named rows of short rollouts (robustness conditions, commands):
    ``--policy``, ``--seconds`` (default ``seconds``) and ``--num-envs`` per row, ``--KIND NAME``
    (repeatable, one of ``names``), ``--device``, ``--backend``, ``--seed``, ``--json``, ``--quiet``;
    with ``governor`` the thermal governor's flags too
    (:func:`~legged_thermal.cli.add_governor_arguments`)."""
    import argparse

    from legged_thermal.cli import (
        ArgumentParser,
        add_governor_arguments,
        device_name,
        positive_float,
        positive_int,
    )
    from legged_thermal.progress import add_quiet_argument
    from legged_thermal.sim import BACKENDS

    p = ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", help=POLICY_HELP)
    p.add_argument(
        "--seconds",
        type=positive_float,
        default=seconds,
        help=f"simulated seconds per {kind} (default {seconds:g})",
    )
    p.add_argument("--num-envs", type=positive_int, default=16, help=f"robots per {kind} (default 16)")
    p.add_argument(
        f"--{kind}",
        action="append",
        choices=names,
        metavar="NAME",
        help=f"run only this {kind} (repeatable): " + ", ".join(names),
    )
    p.add_argument("--device", type=device_name, help="cuda or cpu (default: cuda when present)")
    p.add_argument(
        "--backend", choices=BACKENDS, help="simulator (default mujoco on the CPU, newton otherwise)"
    )
    p.add_argument("--seed", type=int, default=0)
    if governor:
        add_governor_arguments(p)
    p.add_argument("--json", action="store_true", help="print the result as one JSON line, last")
    add_quiet_argument(p)
    return p


def run_rows(
    items: list[Any], run_s: float, run_one: Callable[[Any, Any], dict], *, desc: str, quiet: bool
) -> list[dict]:
    """``run_one(item, bar)`` for each named ``item`` of a table (robustness conditions, commands) under
    one progress bar of ``run_s`` simulated seconds per item; the rows in order."""
    from legged_thermal.progress import SimProgress

    rows = []
    with SimProgress(run_s * len(items), desc=desc, enabled=False if quiet else None) as bar:
        for k, item in enumerate(items):
            bar.begin(item.name, offset_s=k * run_s)
            rows.append(run_one(item, bar))
    return rows
