"""SIGTERM handled like Ctrl-C, so that a killed or preempted job still finishes its files, and Ctrl-C held
back while a file's record is being written."""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from typing import Any


def _raise_keyboard_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def interrupt_on_sigterm() -> None:
    """Make SIGTERM raise ``KeyboardInterrupt`` in the main thread: ``with`` blocks close their MCAP files and
    training saves its last completed iteration, as on Ctrl-C."""
    signal.signal(signal.SIGTERM, _raise_keyboard_interrupt)


_deferring_sigint = False
"""Whether the main thread is inside a :func:`sigint_deferred` block that holds back Ctrl-C."""


@contextlib.contextmanager
def sigint_deferred() -> Iterator[None]:
    """Hold back a Ctrl-C until the block is done, so that an MCAP record is never written in half.

    Only acts in the main thread while Python's default SIGINT handler is installed; a custom handler
    is left alone. A block inside another costs nothing (the outer one holds the Ctrl-C back), so that a
    caller writing many MCAP messages at once (:class:`~legged_thermal.telemetry.RobotTelemetry`) swaps
    the handler once for all of them.
    """
    global _deferring_sigint
    if (
        _deferring_sigint
        or threading.current_thread() is not threading.main_thread()
        or signal.getsignal(signal.SIGINT) is not signal.default_int_handler
    ):
        yield
        return
    received = False

    def _remember(signum: int, frame: Any) -> None:
        nonlocal received
        received = True

    signal.signal(signal.SIGINT, _remember)
    _deferring_sigint = True
    try:
        yield
    finally:
        _deferring_sigint = False
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if received:
        raise KeyboardInterrupt
