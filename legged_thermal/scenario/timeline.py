"""Forward speed, yaw rate and the hottest motor over an evaluation run: the time series behind the
mismatch figure (:mod:`legged_thermal.eval.thermal_mismatch`) and the mean speed of the run's first and
last minutes.

A :class:`Timeline` belongs to a :class:`~legged_thermal.scenario.tally.Tally`, which feeds it each control
step; it sums on the device (no host sync in the loop) and is read once, by :meth:`Timeline.summary`.
"""

from __future__ import annotations

import math
from typing import Any

import torch

SPEED_WINDOW_MIN = 5.0
"""Length of the first and of the last window of the run whose mean forward speed is reported [min]."""
TRACE_POINTS = 180
"""Most time bins of the trace (10 s each over 30 minutes); a bin is at least 1 s long."""


class Timeline:
    """Per time bin: the mean forward speed and yaw rate of the walking robots, the hottest motor of any
    walking robot at the bin's end and how many robots walk then; and the mean speed in the first and last
    windows.

    Args:
        num_steps: Control steps of the run.
        dt: Control step [s].
        device: Device of the sums.
    """

    def __init__(self, num_steps: int, dt: float, device: torch.device | str) -> None:
        self.num_steps, self.dt = num_steps, dt
        self.bin_steps = max(round(1.0 / dt), -(-num_steps // TRACE_POINTS))
        """Control steps per bin."""
        num_bins = -(-num_steps // self.bin_steps)
        self.window_steps = round(SPEED_WINDOW_MIN * 60.0 / dt)
        f64 = {"device": device, "dtype": torch.float64}
        self.vx_sum, self.samples = torch.zeros(num_bins, **f64), torch.zeros(num_bins, **f64)
        self.yaw_rate_sum = torch.zeros(num_bins, **f64)
        self.hottest = torch.full((num_bins,), -math.inf, **f64)
        """Hottest motor of the walking robots at the end of each bin [C]; -inf: none walked."""
        self.walking = torch.zeros(num_bins, dtype=torch.long, device=device)
        self.windows = torch.zeros(2, 2, **f64)
        """(first, last window) x (sum of v_x [m/s], robot-steps)."""

    def add_speed(self, step: int, counted: torch.Tensor, vx: torch.Tensor, yaw_rate: torch.Tensor) -> None:
        """Add the forward speed ``vx`` (N,) [m/s] and the yaw rate ``yaw_rate`` (N,) [rad/s] of the robots
        with weight 1 in ``counted`` (N,) float64 (the walking ones, past the warm-up) at control step
        ``step``."""
        total = torch.stack([(counted * vx).sum(), counted.sum()])
        b = step // self.bin_steps
        self.vx_sum[b] += total[0]
        self.samples[b] += total[1]
        self.yaw_rate_sum[b] += (counted * yaw_rate).sum()
        if step < self.window_steps:
            self.windows[0] += total
        if step >= self.num_steps - self.window_steps:
            self.windows[1] += total

    def record(self, step: int, walking: torch.Tensor, motor_temperature: torch.Tensor) -> None:
        """At the last step of a bin, keep the hottest motor of the ``walking`` (N,) bool robots and their
        number; ``motor_temperature`` (N, M) [C]."""
        if (step + 1) % self.bin_steps != 0 and step + 1 != self.num_steps:
            return
        b = step // self.bin_steps
        hottest = torch.where(walking.unsqueeze(1), motor_temperature, -math.inf).amax()
        self.hottest[b] = hottest.double()
        self.walking[b] = walking.sum()

    def summary(self) -> dict[str, Any]:
        """``vx_first_5min`` and ``vx_last_5min`` (mean over the walking robot-steps [m/s]; null when the
        run is shorter than the window or no robot walked in it) and ``trace``: ``bin_s``, ``t_min`` (each
        bin's end [min]), ``vx_mean`` [m/s] and ``yaw_rate_mean`` [rad/s] (null where no robot walked),
        ``hottest_C`` (null where none walked at the bin's end) and ``walking``, one entry per bin."""
        windows = self.windows.cpu().tolist()
        fits = self.num_steps >= self.window_steps

        def mean(total: float, count: float, digits: int) -> float | None:
            return round(total / count, digits) if count > 0 else None

        bins = len(self.walking)
        ends = [min((b + 1) * self.bin_steps, self.num_steps) * self.dt / 60.0 for b in range(bins)]
        hottest = self.hottest.cpu().tolist()
        return {
            f"vx_first_{SPEED_WINDOW_MIN:g}min": mean(*windows[0], 4) if fits else None,
            f"vx_last_{SPEED_WINDOW_MIN:g}min": mean(*windows[1], 4) if fits else None,
            "trace": {
                "bin_s": round(self.bin_steps * self.dt, 4),
                "t_min": [round(t, 4) for t in ends],
                "vx_mean": [
                    mean(t, c, 4) for t, c in zip(self.vx_sum.tolist(), self.samples.tolist(), strict=True)
                ],
                "yaw_rate_mean": [
                    mean(t, c, 4)
                    for t, c in zip(self.yaw_rate_sum.tolist(), self.samples.tolist(), strict=True)
                ],
                "hottest_C": [round(t, 2) if math.isfinite(t) else None for t in hottest],
                "walking": self.walking.cpu().tolist(),
            },
        }
