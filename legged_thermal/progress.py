"""The progress bar of the long commands (play, endurance, sim-to-sim, robustness, calibration).

One tqdm bar on stderr over simulated time, with the speed as a multiple of real time, the hottest motor
and the robots still walking::

    endurance:  40%|████  | 720/1800 s simulated [03:02<04:33, 4.0x real time, hottest FR_calf 51.2 C,
    walking 16/16]

It is drawn only when stderr is a terminal and the command was not given ``--quiet``
(:func:`add_quiet_argument`), so logs and pipes get none. :meth:`SimProgress.update` is called after every
control step; it reads the robots' state (a device-to-host copy on a GPU) only when the bar is redrawn,
twice a second.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any, TextIO

REDRAW_S = 0.5
"""Wall time between two redraws of the bar [s]."""


def add_quiet_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--quiet`` (no progress bar) to a command's parser."""
    parser.add_argument(
        "--quiet", action="store_true", help="no progress bar (there is none when stderr is not a terminal)"
    )


def hottest_motor(env: Any, walking: Any = None) -> tuple[str, float]:
    """(joint name, temperature [C]) of the hottest motor of the robots in ``walking`` (N,) bool of ``env``
    (of all robots when None or when none walks)."""
    temperature = env.thermal.motor_temperature
    if walking is not None and bool(walking.any()):
        temperature = temperature[walking]
    per_joint = temperature.max(dim=0).values
    joint = int(per_joint.argmax())
    return str(env.sim.joint_names[joint]), float(per_joint[joint])


def mean_yaw_rate(env: Any, walking: Any = None) -> float:
    """Mean yaw rate [rad/s] of the trunks of the robots in ``walking`` (N,) bool of ``env`` (of all robots
    when None or when none walks): the heading of the run, 0 when they walk straight."""
    yaw_rate = env.sim.base_ang_vel_b[:, 2]
    if walking is not None and bool(walking.any()):
        yaw_rate = yaw_rate[walking]
    return float(yaw_rate.mean())


class SimProgress:
    """A bar over ``total_s`` simulated seconds; see the module docstring.

    The bar appears at its first redraw, so that what a command prints before its first step comes
    before it; leave it (:meth:`close`, or the ``with`` block) before printing anything after the run.

    Args:
        total_s: Simulated time of the whole command [s] (of all its runs, for one made of several).
        desc: The bar's label, e.g. the command's name.
        enabled: Draw the bar; None: when ``file`` is a terminal. Commands pass ``False`` for ``--quiet``.
        file: Where to draw it (default stderr).
    """

    def __init__(
        self, total_s: float, *, desc: str, enabled: bool | None = None, file: TextIO | None = None
    ) -> None:
        self.total_s, self.desc = total_s, desc
        self.file = sys.stderr if file is None else file
        self.enabled = self.file.isatty() if enabled is None else enabled
        """Whether the bar is drawn."""
        self.label = ""
        self._bar: Any = None
        self._offset_s = 0.0
        self._start: tuple[float, float] | None = None
        """(simulated [s], wall clock [s]) at the current run's first update, from which the speed counts."""
        self._next_draw = 0.0

    def begin(self, label: str = "", offset_s: float = 0.0) -> None:
        """Start one run of a command made of several: its updates count from ``offset_s`` [s] of the
        total, ``label`` (e.g. a condition's name) leads the bar's status."""
        self.label, self._offset_s, self._start = label, offset_s, None

    def update(self, sim_s: float, env: Any = None, walking: Any = None) -> None:
        """Report ``sim_s`` [s] simulated in the current run of ``env`` (None: no motor to show);
        ``walking`` (N,) bool: the robots still walking (None: not counted). Redraws at most every
        :data:`REDRAW_S`."""
        if not self.enabled:
            return
        now = time.monotonic()
        if self._start is None:  # the speed counts from the first step, not from the start-up before it
            self._start = (sim_s, now)
        if now < self._next_draw:
            return
        self._next_draw = now + REDRAW_S
        self._draw(sim_s, now, env, walking)

    def finish(self, sim_s: float, env: Any = None, walking: Any = None) -> None:
        """Draw the end of the current run: ``sim_s`` [s] simulated (a run may stop early)."""
        if self.enabled:
            self._draw(sim_s, time.monotonic(), env, walking)

    def close(self) -> None:
        """End the bar's line on the terminal, the bar left as it was; later updates do nothing."""
        self.enabled = False
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> SimProgress:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def _draw(self, sim_s: float, now: float, env: Any, walking: Any) -> None:
        if self._bar is None:
            from tqdm import tqdm

            self._bar = tqdm(
                total=self.total_s,
                desc=self.desc,
                file=self.file,
                bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.0f}/{total:.0f} s simulated "
                "[{elapsed}<{remaining}{postfix}]",
                smoothing=0.0,  # the time left from the mean speed of the whole command
                dynamic_ncols=True,
            )
        start_s, start_wall = self._start or (sim_s, now)
        status = [self.label] if self.label else []
        if now > start_wall:
            status.append(f"{(sim_s - start_s) / (now - start_wall):.1f}x real time")
        if env is not None:
            joint, temperature = hottest_motor(env, walking)
            status.append(f"hottest {joint} {temperature:.1f} C")
            status.append(f"yaw {mean_yaw_rate(env, walking):+.2f} rad/s")
        if walking is not None:
            status.append(f"walking {int(walking.sum())}/{len(walking)}")
        self._bar.n = self._offset_s + sim_s
        self._bar.set_postfix_str(", ".join(status))  # and redraw
