"""Spawn grid and the heightfield terrain (pure numpy; the simulator turns it into a Newton shape)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def spawn_grid(num_envs: int, spacing: float) -> np.ndarray:
    """Spawn points on a square grid centred on the world origin.

    Args:
        num_envs: Number of points.
        spacing: Distance between neighbouring points [m].

    Returns:
        (num_envs, 3) float32 points [m], z = 0, filled row by row.
    """
    cols = math.ceil(math.sqrt(num_envs))
    rows = math.ceil(num_envs / cols)
    idx = np.arange(num_envs)
    x = (idx % cols - (cols - 1) / 2.0) * spacing
    y = (idx // cols - (rows - 1) / 2.0) * spacing
    return np.stack([x, y, np.zeros(num_envs)], axis=1).astype(np.float32)


@dataclass(frozen=True)
class HeightfieldTerrain:
    """A regular height grid centred on the origin: ``heights[r, c]`` is at
    ``x = -half_x + c * cell``, ``y = -half_y + r * cell`` (rows along y, as in MuJoCo and Newton)."""

    heights: np.ndarray
    """(nrow, ncol) float32 heights [m]."""

    cell: float
    """Sample spacing [m]."""

    @property
    def half_x(self) -> float:
        """Half extent along x [m]."""
        return 0.5 * self.cell * (self.heights.shape[1] - 1)

    @property
    def half_y(self) -> float:
        """Half extent along y [m]."""
        return 0.5 * self.cell * (self.heights.shape[0] - 1)

    def height_at(self, xy: np.ndarray) -> np.ndarray:
        """Bilinearly interpolated height [m] at (n, 2) points [m]; points outside are clamped to the edge."""
        u = np.clip((xy[:, 0] + self.half_x) / self.cell, 0.0, self.heights.shape[1] - 1.000001)
        v = np.clip((xy[:, 1] + self.half_y) / self.cell, 0.0, self.heights.shape[0] - 1.000001)
        c0, r0 = np.floor(u).astype(int), np.floor(v).astype(int)
        fu, fv = u - c0, v - r0
        h = self.heights
        return (
            h[r0, c0] * (1 - fu) * (1 - fv)
            + h[r0, c0 + 1] * fu * (1 - fv)
            + h[r0 + 1, c0] * (1 - fu) * fv
            + h[r0 + 1, c0 + 1] * fu * fv
        ).astype(np.float32)


def make_heightfield(
    extent_x: float,
    extent_y: float,
    *,
    cell: float,
    height_noise: float,
    max_slope: float,
    seed: int,
    wavelength: float = 8.0,
    num_waves: int = 4,
) -> HeightfieldTerrain:
    """The paper's training terrain: flat ground with uniform height noise and gentle slopes.

    The surface is a smooth undulation (a sum of ``num_waves`` plane waves of ``wavelength`` in random
    directions, scaled so that its steepest gradient is exactly ``max_slope``) plus independent uniform
    noise in [-height_noise, height_noise] at every sample. The noise makes the local gradient between
    neighbouring samples larger than ``max_slope``; ``max_slope`` bounds the large-scale incline.

    Args:
        extent_x: Full size along x [m] (rounded up to whole cells).
        extent_y: Full size along y [m].
        cell: Sample spacing [m].
        height_noise: Half-range of the uniform noise [m].
        max_slope: Steepest gradient of the smooth part [-].
        seed: Seed of the random generator.
        wavelength: Wavelength of the undulation [m].
        num_waves: Number of superposed plane waves.
    """
    rng = np.random.default_rng(seed)
    ncol = math.ceil(extent_x / cell) + 1
    nrow = math.ceil(extent_y / cell) + 1
    x = (np.arange(ncol) - (ncol - 1) / 2.0) * cell
    y = (np.arange(nrow) - (nrow - 1) / 2.0) * cell
    xx, yy = np.meshgrid(x, y)  # (nrow, ncol)
    k = 2.0 * math.pi / wavelength
    smooth = np.zeros_like(xx)
    grad_x = np.zeros_like(xx)
    grad_y = np.zeros_like(xx)
    for _ in range(num_waves):
        angle, phase = rng.uniform(0.0, 2.0 * math.pi, size=2)
        kx, ky = k * math.cos(angle), k * math.sin(angle)
        arg = kx * xx + ky * yy + phase
        smooth += np.sin(arg)
        grad_x += kx * np.cos(arg)
        grad_y += ky * np.cos(arg)
    steepest = float(np.sqrt(grad_x**2 + grad_y**2).max())
    if steepest > 0.0:
        smooth *= max_slope / steepest
    noise = rng.uniform(-height_noise, height_noise, size=smooth.shape)
    return HeightfieldTerrain(heights=(smooth + noise).astype(np.float32), cell=cell)
