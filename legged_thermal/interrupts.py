"""SIGTERM handled like Ctrl-C, so that a killed or preempted job still finishes its files."""

from __future__ import annotations

import signal


def _raise_keyboard_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def interrupt_on_sigterm() -> None:
    """Make SIGTERM raise ``KeyboardInterrupt`` in the main thread: ``with`` blocks close their MCAP files and
    training saves its last completed iteration, as on Ctrl-C."""
    signal.signal(signal.SIGTERM, _raise_keyboard_interrupt)
