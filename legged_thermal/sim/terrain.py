"""Spawn grid and the paper's heightfield terrain (numpy; torch for the height queries), for both backends.

The heightfield is periodic: one tile of ``period`` repeats, and the grid the simulators collide with
extends :data:`WRAP_MARGIN` beyond each edge of the tile, so that a robot that has walked to an edge
stands on ground that continues the tile until it is moved back by one period (``SimConfig.terrain_wrap``).
Beyond the grid lies a flat plane :data:`PLANE_DROP` below its lowest sample.

The surface between samples is that of MuJoCo's heightfield (checked with ``mj_ray``): each cell is split
into two triangles along the diagonal from its (row, col) corner to its (row + 1, col + 1) corner.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import torch

    from legged_thermal.sim.config import SimConfig

WRAP_MARGIN = 1.0
"""Ground beyond each edge of the periodic tile [m]: more than the reach of a foot ahead of the trunk."""
PLANE_DROP = 0.005
"""Depth of the flat plane beyond the heightfield below the field's lowest sample [m]."""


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

    period: tuple[float, float] | None = None
    """(x, y) size of the repeating tile [m], which spans [-period / 2, period / 2] about the origin:
    the ground at (x + i * period_x, y + j * period_y) is the ground at (x, y) within the grid; None: not
    periodic."""

    _device_heights: dict = field(default_factory=dict, init=False, repr=False, compare=False)
    """``heights`` as a torch tensor on each device :meth:`height_at` was asked about (a cache)."""

    @property
    def half_x(self) -> float:
        """Half extent along x [m]."""
        return 0.5 * self.cell * (self.heights.shape[1] - 1)

    @property
    def half_y(self) -> float:
        """Half extent along y [m]."""
        return 0.5 * self.cell * (self.heights.shape[0] - 1)

    @property
    def plane_height(self) -> float:
        """Height of the flat plane beyond the grid [m]."""
        return float(self.heights.min()) - PLANE_DROP

    def normalised(self) -> tuple[np.ndarray, float, float]:
        """(heights scaled to [0, 1] (float32), lowest height [m], highest height [m]): MuJoCo's storage.

        Both backends hand their simulator these values (which MuJoCo's and Newton's own normalisation
        leaves as they are), so that the two grounds are the same to the float.
        """
        low, high = float(self.heights.min()), float(self.heights.max())
        span = max(high - low, 1e-9)
        return ((self.heights - low) / span).astype(np.float32), low, high

    def height_at(self, xy: torch.Tensor) -> torch.Tensor:
        """Ground height [m] under world points ``xy`` (..., 2) [m]: the triangulated heightfield, the plane
        beyond it; shape (...), on ``xy``'s device."""
        import torch

        h = self._device_heights.get(xy.device)
        if h is None:
            h = self._device_heights[xy.device] = torch.as_tensor(self.heights, device=xy.device)
        nrow, ncol = h.shape
        u = (xy[..., 0] + self.half_x) / self.cell
        v = (xy[..., 1] + self.half_y) / self.cell
        inside = (u >= 0.0) & (u <= ncol - 1) & (v >= 0.0) & (v <= nrow - 1)
        c0 = u.floor().long().clamp(0, ncol - 2)  # the last cell holds the far edge
        r0 = v.floor().long().clamp(0, nrow - 2)
        fu, fv = (u - c0).clamp(0.0, 1.0), (v - r0).clamp(0.0, 1.0)
        h00, h11 = h[r0, c0], h[r0 + 1, c0 + 1]
        lower = h00 + fu * (h[r0, c0 + 1] - h00) + fv * (h11 - h[r0, c0 + 1])  # fu >= fv
        upper = h00 + fv * (h[r0 + 1, c0] - h00) + fu * (h11 - h[r0 + 1, c0])
        surface = torch.where(fu >= fv, lower, upper)
        return torch.where(inside, surface, torch.full_like(surface, self.plane_height))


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
    """The paper's training terrain: uniform height noise on gentle slopes, periodic.

    The tile (``extent`` rounded up to whole cells) carries a smooth undulation, a sum of ``num_waves``
    plane waves of about ``wavelength`` in random directions (wave vectors on the tile's reciprocal lattice,
    so that it repeats with the tile) scaled so that its steepest gradient is at most ``max_slope``, plus
    independent uniform noise in [-height_noise, height_noise] at every sample. The noise makes the
    gradient between neighbouring samples larger than ``max_slope``; ``max_slope`` bounds the large-scale
    incline. The grid is the tile repeated :data:`WRAP_MARGIN` beyond each edge.

    The slope bound: the undulation's gradient is evaluated every ``cell / 2``; between those points it
    can grow by at most the bound sum_i |k_i|^2 of its Hessian over half a diagonal, which the scale
    allows for (a few per cent of ``max_slope``).

    Args:
        extent_x: Least size of the tile along x [m].
        extent_y: Least size of the tile along y [m].
        cell: Sample spacing [m].
        height_noise: Half-range of the uniform noise [m].
        max_slope: Steepest gradient of the smooth part [-].
        seed: Seed of the random generator (the waves are drawn first, then the noise).
        wavelength: Wavelength of the undulation [m].
        num_waves: Number of superposed plane waves.
    """
    rng = np.random.default_rng(seed)
    ncol, nrow = max(math.ceil(extent_x / cell - 1e-9), 1), max(math.ceil(extent_y / cell - 1e-9), 1)
    period = (ncol * cell, nrow * cell)
    waves = []
    for _ in range(num_waves):
        angle, phase = rng.uniform(0.0, 2.0 * math.pi, size=2)
        m = round(period[0] * math.cos(angle) / wavelength)
        n = round(period[1] * math.sin(angle) / wavelength)
        if m == 0 and n == 0:  # a tile shorter than the wavelength: its longest wave
            m = 1
        waves.append((2.0 * math.pi * m / period[0], 2.0 * math.pi * n / period[1], phase))

    def tile_grid(step: float) -> tuple[np.ndarray, np.ndarray]:
        """x (columns) and y (rows) of one tile's points every ``step`` [m]."""
        x = -0.5 * period[0] + step * np.arange(round(period[0] / step))
        y = -0.5 * period[1] + step * np.arange(round(period[1] / step))
        return x, y

    x, y = tile_grid(cell)
    smooth = sum(np.sin(np.add.outer(ky * y + phase, kx * x)) for kx, ky, phase in waves)
    x, y = tile_grid(0.5 * cell)
    steepest = 0.0
    for rows in np.array_split(y, math.ceil(y.size / 256)):  # in blocks of rows: bounded memory
        args = [np.add.outer(ky * rows + phase, kx * x) for kx, ky, phase in waves]
        grad_x = sum(kx * np.cos(a) for (kx, _, _), a in zip(waves, args, strict=True))
        grad_y = sum(ky * np.cos(a) for (_, ky, _), a in zip(waves, args, strict=True))
        steepest = max(steepest, float(np.hypot(grad_x, grad_y).max()))
    hessian_bound = sum(kx * kx + ky * ky for kx, ky, _ in waves)
    smooth *= max_slope / (steepest + hessian_bound * 0.5 * cell / math.sqrt(2.0))
    tile = smooth + rng.uniform(-height_noise, height_noise, size=smooth.shape)
    pad = math.ceil(WRAP_MARGIN / cell - 1e-9)
    heights = np.pad(tile, ((pad, pad + 1), (pad, pad + 1)), mode="wrap")
    return HeightfieldTerrain(heights=heights.astype(np.float32), cell=cell, period=period)


def make_ground(cfg: SimConfig, num_envs: int, seed: int) -> tuple[np.ndarray, HeightfieldTerrain | None]:
    """The spawn points and the terrain of ``cfg``, the same on both backends.

    Returns:
        (num_envs, 3) float32 spawn points [m] on the centred :func:`spawn_grid`, z the ground height
        there; and the heightfield, whose tile spans the grid and ``cfg.hfield_border`` beyond it, or
        None for the plane z = 0.
    """
    import torch

    origins = spawn_grid(num_envs, cfg.env_spacing)
    if cfg.terrain != "heightfield":
        return origins, None
    span = origins[:, :2].max(axis=0) - origins[:, :2].min(axis=0) + 2.0 * cfg.hfield_border
    terrain = make_heightfield(
        float(span[0]),
        float(span[1]),
        cell=cfg.hfield_cell_size,
        height_noise=cfg.height_noise,
        max_slope=cfg.max_slope,
        seed=seed,
    )
    origins[:, 2] = terrain.height_at(torch.as_tensor(origins[:, :2])).numpy()
    return origins, terrain


class GroundQueries:
    """``base_height`` and ``terrain_height`` of a backend from its ``terrain`` and ``base_pos``."""

    terrain: HeightfieldTerrain | None
    base_pos: torch.Tensor

    @property
    def base_height(self) -> torch.Tensor:
        """(N,) height of the trunk frame origin above the ground directly below it [m]."""
        if self.terrain is None:
            return self.base_pos[:, 2]
        return self.base_pos[:, 2] - self.terrain.height_at(self.base_pos[:, :2])

    def terrain_height(self, xy: torch.Tensor) -> torch.Tensor:
        """Ground height [m] under world points ``xy`` (..., 2) [m]; shape (...): the heightfield's
        surface (:meth:`HeightfieldTerrain.height_at`), or 0 on the plane."""
        import torch

        if self.terrain is None:
            return torch.zeros(xy.shape[:-1], device=xy.device)
        return self.terrain.height_at(xy)
