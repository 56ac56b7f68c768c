"""Velocity commands for the controller: fixed, from the keyboard (the terminal the controller runs in), or
from a gamepad (the ``inputs`` package, the ``deploy`` extra of setup.cfg). Each is read once per control
period with :meth:`read`, which never blocks."""

from __future__ import annotations

import sys
import threading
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


def make_command_source(source: str, command: np.ndarray) -> Any:
    """The command source named ``source`` (:data:`SOURCES`); ``command``: the fixed one or the start."""
    if source == "keyboard":
        return KeyboardCommand(command)
    if source == "gamepad":
        return GamepadCommand()
    return FixedCommand(command)
