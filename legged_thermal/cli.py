"""What every entry point shares (train.py, play.py, each ``python -m legged_thermal.*`` tool): argument
types with a bound, the shared flags (``--policy``, ``--governor``), a parser whose usage errors take one
line, and the answer to bad input. A utility of the lowest layer: each tool's ``main``, in whichever
package it lives, uses it.

Bad input gets one line on stderr, ``<prog>: error: <the value given and what was expected>``, and exit
status 2, never a traceback: a flag out of range (:class:`ArgumentParser` with the types below), a config
value (:class:`~legged_thermal.config.ConfigError`), a missing, corrupt or unfitting file
(:class:`~legged_thermal.errors.InputError`, ``FileNotFoundError``; :func:`run_main`). Light to import.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn

from legged_thermal.errors import InputError

EXIT_BAD_INPUT = 2
"""Exit status of an entry point given bad input (argparse's own)."""

BAD_INPUT_ERRORS: tuple[type[BaseException], ...] = (InputError, FileNotFoundError)
"""The exceptions :func:`run_main` answers with one line: errors in what the user gave."""


def prog_name() -> str:
    """How the running entry point was started, e.g. ``train.py`` or ``python -m legged_thermal.bench``."""
    spec = getattr(sys.modules.get("__main__"), "__spec__", None)
    if spec is not None and spec.name:
        return f"python -m {spec.name.removesuffix('.__main__')}"
    return Path(sys.argv[0]).name


class ArgumentParser(argparse.ArgumentParser):
    """argparse's parser named after :func:`prog_name`, whose usage errors are one line (exit status 2)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("prog", prog_name())
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        """Print ``<prog>: error: <message> (see --help)`` on stderr and exit with status 2."""
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see --help)\n")


def _number(text: str, kind: type, check: Callable[[float], bool], expected: str) -> Any:
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None
    if not (math.isfinite(value) and check(value)):
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
    return value


def int_at_least(minimum: int) -> Callable[[str], int]:
    """An argparse type: an integer >= ``minimum``."""

    def parse(text: str) -> int:
        return _number(text, int, lambda v: v >= minimum, f"an integer >= {minimum}")

    return parse


positive_int = int_at_least(1)
"""An argparse type: an integer >= 1 (env counts, iterations, steps)."""
non_negative_int = int_at_least(0)
"""An argparse type: an integer >= 0."""


def positive_float(text: str) -> float:
    """An argparse type: a finite number > 0 (durations, temperatures' time constants)."""
    return _number(text, float, lambda v: v > 0.0, "a number > 0")


def non_negative_float(text: str) -> float:
    """An argparse type: a finite number >= 0 (a payload, a start time)."""
    return _number(text, float, lambda v: v >= 0.0, "a number >= 0")


def finite_float(text: str) -> float:
    """An argparse type: a finite number (argparse's ``float`` takes ``nan`` and ``inf``)."""
    return _number(text, float, lambda v: True, "a finite number")


def device_name(text: str) -> str:
    """An argparse type: ``cpu``, ``cuda`` or ``cuda:N`` of a CUDA device this machine has (torch is
    imported only when the flag is given)."""
    kind, _, index = text.partition(":")
    if text != "cpu" and (kind != "cuda" or (index and not index.isdigit())):
        raise argparse.ArgumentTypeError(f"expected cpu, cuda or cuda:N, got {text!r}")
    if kind == "cuda":
        import torch

        count = torch.cuda.device_count()
        if count <= (int(index) if index else 0):
            raise argparse.ArgumentTypeError(f"{text!r}: this machine has {count} CUDA devices; expected cpu")
    return text


def one_line(error: BaseException) -> str:
    """An error's message on one line: its lines joined with ``; `` (a space after a colon)."""
    text = ""
    for line in (line.strip() for line in str(error).splitlines()):
        if line:
            text += (" " if text.endswith(":") else "; " if text else "") + line
    return text or type(error).__name__


def run_main(main: Callable[[], Any]) -> int:
    """Run an entry point's ``main()`` and return its exit status: its own (an int), else 0; for bad input
    (:data:`BAD_INPUT_ERRORS`) print one line on stderr and return 2. The checkout's commit is asked first,
    so that a run's provenance names the code that ran, not a commit made while it ran."""
    from legged_thermal.provenance import git_commit

    git_commit()
    try:
        code = main()
    except BAD_INPUT_ERRORS as error:
        print(f"{prog_name()}: error: {one_line(error)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return code if isinstance(code, int) else 0


def warn(message: str) -> None:
    """``<prog>: warning: <message>`` on stderr: something skipped that the user should know of."""
    print(f"{prog_name()}: warning: {message}", file=sys.stderr)


POLICY_HELP = (
    "exported policy.pt (with the policy.json beside it), or a shipped policy's name (a1_baseline, "
    "a1_thermal); default: a1_thermal when shipped, else a1_baseline"
)
"""The help of every tool's ``--policy`` (read with :func:`policy_path`)."""


def policy_path(arg: str | None) -> Path:
    """The ``policy.pt`` that a ``--policy`` argument names (see :data:`POLICY_HELP`).

    Raises:
        InputError: ``arg`` is a name (no ``/``, no ``.pt``) but no shipped policy's.
    """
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


def add_governor_arguments(parser: argparse.ArgumentParser) -> None:
    """``--governor [FILE]`` and ``--governor-set KEY=VALUE``: the run-time thermal governor between the
    command and the policy (:mod:`legged_thermal.thermal.governor`); read with
    :func:`~legged_thermal.thermal.governor.governor_config`."""
    parser.add_argument(
        "--governor",
        nargs="?",
        const="",
        metavar="FILE",
        help="scale the command at run time so that no motor reaches T_max (the thermal governor), with "
        "the parameters of FILE (default: resources/robots/a1/governor.toml)",
    )
    parser.add_argument(
        "--governor-set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override of a governor parameter, e.g. margin_C=1.5 or estimator.forgetting_s=600 (repeatable)",
    )
