"""Velocity commands for the controller: fixed, from the keyboard (the terminal the controller runs in), or
from a gamepad (the ``inputs`` package, the ``deploy`` extra of setup.cfg). Each is read once per control
period with :meth:`read`, which never blocks.

Whatever the source, :class:`ClampedCommand` holds the command to the ranges the policy was trained on
(:class:`CommandRanges`: ``policy.json``'s ``command_ranges``, written at export; for an older file, its
task's ranges in the package): a command outside them is a fall at speed on a real robot. The first clamp
is said in one line, before the robot moves for a fixed command, and logged."""

from __future__ import annotations

import math
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from legged_thermal.errors import InputError

SOURCES = ("fixed", "keyboard", "gamepad")
MAX_COMMAND = np.array([1.0, 0.5, 1.0])
"""The gamepad's full deflection and the keyboard's bound: v_x, v_y [m/s], yaw rate [rad/s]."""
KEY_STEPS = {
    "w": (0, 0.1),
    "s": (0, -0.1),
    "a": (1, 0.1),
    "d": (1, -0.1),
    "q": (2, 0.2),
    "e": (2, -0.2),
}
"""Keyboard: key -> (command entry, step); space sets the command to zero."""
GAMEPAD_AXES = {"ABS_Y": (0, -1.0), "ABS_X": (1, -1.0), "ABS_RX": (2, -1.0)}
"""Gamepad: left stick forward/left = +v_x/+v_y, right stick left = +yaw rate (axis, sign)."""
GAMEPAD_FULL_SCALE = 32768.0


class FixedCommand:
    """The same command throughout."""

    def __init__(self, command: np.ndarray) -> None:
        self.command = np.asarray(command, dtype=float)

    def read(self) -> np.ndarray:
        return self.command

    def close(self) -> None:
        """Nothing to release."""


class KeyboardCommand:
    """w/s, a/d, q/e step v_x, v_y and the yaw rate; space stops. The terminal is in cbreak mode (keys
    without Enter) until :meth:`close`."""

    def __init__(self, start: np.ndarray) -> None:
        import termios
        import tty

        if not sys.stdin.isatty():
            raise InputError("--command-source keyboard needs a terminal on standard input")
        self.command = np.asarray(start, dtype=float).copy()
        self._fd = sys.stdin.fileno()
        self._saved = termios.tcgetattr(self._fd)
        tty.setcbreak(self._fd)

    def read(self) -> np.ndarray:
        import select

        while select.select([sys.stdin], [], [], 0.0)[0]:
            key = sys.stdin.read(1)
            if key == " ":
                self.command[:] = 0.0
            elif key in KEY_STEPS:
                entry, step = KEY_STEPS[key]
                self.command[entry] = np.clip(
                    self.command[entry] + step, -MAX_COMMAND[entry], MAX_COMMAND[entry]
                )
        return self.command

    def close(self) -> None:
        import termios

        termios.tcsetattr(self._fd, termios.TCSADRAIN, self._saved)


class GamepadCommand:
    """The first gamepad's sticks (:data:`GAMEPAD_AXES`), read by a thread."""

    def __init__(self) -> None:
        try:
            import inputs
        except ImportError:
            raise InputError(
                "--command-source gamepad needs the inputs package: pip install -e '.[deploy]'"
            ) from None
        if not inputs.devices.gamepads:
            raise InputError("--command-source gamepad: no gamepad found")
        self._pad: Any = inputs.devices.gamepads[0]
        self.command = np.zeros(3)
        self._running = True
        self._thread = threading.Thread(target=self._loop, name="gamepad", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while self._running:
            for event in self._pad.read():
                if event.code in GAMEPAD_AXES:
                    entry, sign = GAMEPAD_AXES[event.code]
                    self.command[entry] = sign * MAX_COMMAND[entry] * event.state / GAMEPAD_FULL_SCALE

    def read(self) -> np.ndarray:
        return self.command.copy()

    def close(self) -> None:
        self._running = False


COMMAND_RANGE_KEYS = ("lin_vel_x", "lin_vel_y", "ang_vel_yaw")
"""``command_ranges``' keys, in the command's order (v_x, v_y [m/s], yaw rate [rad/s])."""


@dataclass(frozen=True)
class CommandRanges:
    """The command ranges a policy was trained on."""

    low: np.ndarray
    """(3,) v_x, v_y [m/s], yaw rate [rad/s]."""
    high: np.ndarray
    """(3,) likewise."""
    origin: str
    """Where they come from: ``policy.json`` or the task's files in the package."""

    @classmethod
    def from_policy(
        cls, spec: dict[str, Any], source: str = "policy.json"
    ) -> tuple[CommandRanges, str | None]:
        """The ranges of ``spec`` (``policy.json``), and a note when they come from the package instead.

        Raises:
            InputError: ``command_ranges`` is not three ordered ``[low, high]`` pairs, or the file names no
                task of the package and has none.
        """
        ranges = spec.get("command_ranges")
        note = None
        if ranges is None:
            from legged_thermal.envs.tasks import TASKS, command_ranges

            task = spec.get("task")
            if task not in TASKS:
                raise InputError(
                    f"{source}: no command_ranges and task {task!r} is not one of the package's "
                    f"({', '.join(TASKS.names())}): re-export the policy with legged_thermal.learning.export"
                )
            ranges, origin = command_ranges(task), f"task {task}'s files in the package"
            note = f"{source} has no command_ranges: the command is held to {origin}"
        else:
            origin = str(source)
        try:
            pairs = [[float(v) for v in ranges[key]] for key in COMMAND_RANGE_KEYS]
        except (KeyError, TypeError, ValueError):
            pairs = []
        if len(pairs) != 3 or any(
            len(p) != 2 or not all(map(math.isfinite, p)) or p[0] > p[1] for p in pairs
        ):
            raise InputError(
                f"{source}: command_ranges = {ranges!r}: expected {{{', '.join(COMMAND_RANGE_KEYS)}}} each "
                "[low, high], low <= high"
            )
        limits = cls(np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs]), origin)
        return limits, None if note is None else f"{note} ({limits.describe()})"

    def clamp(self, command: np.ndarray) -> np.ndarray:
        """``command`` (3,) clipped into the ranges."""
        return np.clip(np.asarray(command, dtype=float), self.low, self.high)

    def describe(self) -> str:
        units = ("m/s", "m/s", "rad/s")
        return ", ".join(
            f"{name} {lo:g}..{hi:g} {unit}"
            for name, lo, hi, unit in zip(("v_x", "v_y", "yaw rate"), self.low, self.high, units, strict=True)
        )


class ClampedCommand:
    """A command source whose commands are held to ``ranges``; the first clamp is said once.

    Args:
        source: The command source (:func:`make_command_source`).
        ranges: The policy's trained ranges.
        start: The command at the start (the fixed one): checked now, before the robot moves.
        say: Prints the line (``legged_thermal.cli.warn``).
    """

    def __init__(
        self, source: Any, ranges: CommandRanges, start: np.ndarray, *, say: Callable[[str], None]
    ) -> None:
        self.source, self.ranges, self.say = source, ranges, say
        self.message: str | None = None
        """The clamp's line, once there was one."""
        self._log: Callable[[str], None] | None = None
        self._check(np.asarray(start, dtype=float))

    def attach_log(self, log: Callable[[str], None]) -> None:
        """Log the clamp's line with ``log`` (now, if it was said already)."""
        self._log = log
        if self.message is not None:
            log(self.message)

    def _check(self, command: np.ndarray) -> np.ndarray:
        clamped = self.ranges.clamp(command)
        if self.message is None and not np.array_equal(clamped, command):
            self.message = (
                f"command ({', '.join(f'{v:g}' for v in command)}) is outside the policy's trained ranges "
                f"({self.ranges.describe()}; {self.ranges.origin}): clamped to "
                f"({', '.join(f'{v:g}' for v in clamped)})"
            )
            self.say(self.message)
            if self._log is not None:
                self._log(self.message)
        return clamped

    def read(self) -> np.ndarray:
        return self._check(np.asarray(self.source.read(), dtype=float))

    def close(self) -> None:
        self.source.close()


def make_command_source(source: str, command: np.ndarray) -> Any:
    """The command source named ``source`` (:data:`SOURCES`); ``command``: the fixed one or the start."""
    if source == "keyboard":
        return KeyboardCommand(command)
    if source == "gamepad":
        return GamepadCommand()
    return FixedCommand(command)
