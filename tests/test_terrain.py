"""The paper's terrain: the generator's statistics and periodicity, and the heightfield on both backends
(spawn heights, heights from the local ground, the wrap at the tile's edge, agreement)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
import torch

from legged_thermal.sim import A1Sim, MujocoA1Sim, SimConfig
from legged_thermal.sim.terrain import WRAP_MARGIN, make_heightfield

NOISE, SLOPE, CELL = 0.02, 0.02, 0.1
EXTENT = (26.0, 24.0)
N = 2
CFG = SimConfig(terrain="heightfield", hfield_border=1.0, terrain_wrap=True)


def terrain(seed: int, *, noise: float = NOISE, slope: float = SLOPE):
    return make_heightfield(*EXTENT, cell=CELL, height_noise=noise, max_slope=slope, seed=seed)


def tile(heights: np.ndarray) -> np.ndarray:
    """One period of a grid (the samples from the tile's -x, -y corner on)."""
    pad = round(WRAP_MARGIN / CELL)
    return heights[pad:-pad - 1, pad:-pad - 1]  # fmt: skip


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_noise_is_uniform_within_its_amplitude(seed: int) -> None:
    noise = tile(terrain(seed).heights - terrain(seed, noise=0.0).heights).astype(np.float64)
    assert np.abs(noise).max() <= NOISE + 1e-6
    assert np.abs(noise).max() > 0.999 * NOISE  # 62,400 samples reach the bounds
    assert noise.std() == pytest.approx(NOISE / math.sqrt(3.0), rel=0.01)  # uniform in [-a, a]
    assert abs(noise.mean()) < 4.0 * NOISE / math.sqrt(3.0 * noise.size)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_smooth_part_slopes_up_to_max_slope(seed: int) -> None:
    smooth = terrain(seed, noise=0.0).heights.astype(np.float64)
    grad_x = (smooth[1:-1, 2:] - smooth[1:-1, :-2]) / (2.0 * CELL)  # central differences
    grad_y = (smooth[2:, 1:-1] - smooth[:-2, 1:-1]) / (2.0 * CELL)
    steepest = np.hypot(grad_x, grad_y).max()
    assert 0.9 * SLOPE < steepest <= SLOPE
    double = terrain(seed, noise=0.0, slope=2.0 * SLOPE).heights  # the slope scales the undulation
    assert np.allclose(double, 2.0 * smooth, atol=1e-6)
    noise_only = terrain(seed, slope=0.0).heights  # the same noise whatever the slope
    assert np.allclose(noise_only, terrain(seed).heights - smooth, atol=1e-6)


def test_terrain_is_periodic() -> None:
    field = terrain(0)
    assert field.period == pytest.approx(EXTENT)
    cols, rows = round(EXTENT[0] / CELL), round(EXTENT[1] / CELL)
    h = field.heights
    assert h.shape == (rows + 2 * round(WRAP_MARGIN / CELL) + 1, cols + 2 * round(WRAP_MARGIN / CELL) + 1)
    assert np.array_equal(h[:, cols:], h[:, : h.shape[1] - cols])  # a whole-period shift maps it onto itself
    assert np.array_equal(h[rows:], h[: h.shape[0] - rows])
    # Between samples too: points in the margin beyond -x, -y against the same points one period on.
    g = torch.Generator().manual_seed(0)
    xy = torch.rand(200, 2, generator=g) * WRAP_MARGIN - torch.tensor(EXTENT) / 2 - WRAP_MARGIN
    shifted = field.height_at(xy + torch.tensor(EXTENT))
    assert torch.allclose(field.height_at(xy), shifted, atol=1e-6)


def test_beyond_the_grid_is_the_plane_below_it() -> None:
    field = terrain(0)
    far = torch.tensor([[field.half_x + 0.5, 0.0], [0.0, -field.half_y - 3.0]])
    assert torch.allclose(field.height_at(far), torch.tensor(field.plane_height, dtype=torch.float32))
    assert field.plane_height == pytest.approx(float(field.heights.min()) - 0.005)


@pytest.fixture(scope="module")
def backends() -> tuple[A1Sim, MujocoA1Sim]:
    return A1Sim(CFG, N, "cpu", seed=3), MujocoA1Sim(CFG, N, "cpu", seed=3)


def reset(sim, base_pos_w: torch.Tensor, base_lin_vel: torch.Tensor | None = None) -> None:
    """Every robot in the default pose with its trunk at the world points ``base_pos_w`` (N, 3)."""
    every = torch.ones(N, dtype=torch.bool)
    joints = sim.default_joint_pos.expand(N, -1)
    sim.reset_envs(every, joints, torch.zeros(N, 12), base_pos_w - sim.env_origins, base_lin_vel=base_lin_vel)


def test_backends_build_the_same_ground_and_agree_on_its_height(backends) -> None:
    newton_sim, mujoco_sim = backends
    assert np.array_equal(newton_sim.terrain.heights, mujoco_sim.terrain.heights)
    assert torch.equal(newton_sim.env_origins, mujoco_sim.env_origins)
    g = torch.Generator().manual_seed(1)
    half = torch.tensor([newton_sim.terrain.half_x, newton_sim.terrain.half_y])
    xy = (2.0 * torch.rand(100, 2, generator=g) - 1.0) * (half + 0.5)  # some beyond the grid
    assert torch.equal(newton_sim.terrain_height(xy), mujoco_sim.terrain_height(xy))
    # terrain_height is the surface MuJoCo collides with: rays on the ground geoms (group 0) only.
    m, d = mujoco_sim.model, mujoco_sim.data
    geom = np.zeros(1, dtype=np.int32)
    ground_only = np.array([1, 0, 0, 0, 0, 0], dtype=np.uint8)
    hit = [
        2.0 - mujoco.mj_ray(m, d, np.array([x, y, 2.0]), np.array([0.0, 0.0, -1.0]), ground_only, 1, -1, geom)
        for x, y in xy.double().numpy()
    ]
    assert np.allclose(hit, mujoco_sim.terrain_height(xy).numpy(), atol=1e-5)


def test_spawn_points_lie_on_the_terrain(backends) -> None:
    for sim in backends:
        assert not torch.equal(sim.env_origins[:, 2], torch.zeros(N))
        assert torch.allclose(sim.env_origins[:, 2], sim.terrain_height(sim.env_origins[:, :2]), atol=1e-6)
        every = torch.ones(N, dtype=torch.bool)
        sim.reset_envs(every, sim.default_joint_pos.expand(N, -1), torch.zeros(N, 12))
        expected = sim.env_origins + torch.tensor([0.0, 0.0, CFG.base_init_height])
        assert torch.allclose(sim.base_pos, expected, atol=1e-6)
        assert torch.allclose(sim.base_height, torch.full((N,), CFG.base_init_height), atol=1e-6)


def test_base_height_is_measured_from_the_ground_below(backends) -> None:
    field = backends[0].terrain
    # Two grid vertices, where the ground height is the sample itself: the highest and the lowest of a
    # square metre in the middle.
    r0, c0 = field.heights.shape[0] // 2 - 5, field.heights.shape[1] // 2 - 5
    middle = field.heights[r0 : r0 + 10, c0 : c0 + 10]
    spots = [np.unravel_index(f(middle), middle.shape) for f in (np.argmax, np.argmin)]
    ground = torch.tensor([float(middle[r, c]) for r, c in spots])
    xy = torch.tensor([[-field.half_x + (c0 + c) * CELL, -field.half_y + (r0 + r) * CELL] for r, c in spots])
    xy = xy.float()
    assert torch.allclose(field.height_at(xy), ground)
    standing = []
    for sim in backends:
        reset(sim, torch.cat([xy, (ground + 0.3).unsqueeze(1)], dim=1))
        assert torch.allclose(sim.base_height, torch.full((N,), 0.3), atol=1e-5)
        for _ in range(50):
            sim.step(sim.default_joint_pos.expand(N, -1))
        assert sim.foot_contact.all() and not sim.trunk_contact.any()
        below = sim.terrain_height(sim.base_pos[:, :2])
        assert torch.allclose(sim.base_height, sim.base_pos[:, 2] - below)
        assert ((sim.base_height > 0.22) & (sim.base_height < 0.32)).all()
        standing.append(sim.base_height.clone())
    assert torch.allclose(*standing, atol=0.005)  # the backends stand alike (measured: 1 mm)


def test_a_robot_past_the_tile_edge_returns_by_one_period_as_it_was(backends) -> None:
    """Robot 0 crosses the +x edge during the step, robot 1 the same ground point one period back; both
    fly (no contact), so that they must end the step in the same state."""
    for sim in backends:
        period = sim.terrain.period
        start = torch.tensor([[period[0] / 2 - 0.005, 0.3, 2.0], [-period[0] / 2 - 0.005, 0.3, 2.0]])
        velocity = torch.tensor([[1.0, 0.2, 0.0]]).repeat(N, 1)
        reset(sim, start, velocity)
        sim.step(sim.default_joint_pos.expand(N, -1))
        assert sim.base_pos[0, 0] == pytest.approx(-period[0] / 2 + 0.015, abs=1e-4)
        for name in ("base_pos", "base_lin_vel_w", "base_ang_vel_w", "joint_pos", "joint_vel", "body_pos_w"):
            value = getattr(sim, name)
            assert torch.allclose(value[0], value[1], atol=1e-4), name
        feet = sim.foot_pos_w - sim.base_pos.unsqueeze(1)  # moved with the trunk
        assert torch.allclose(feet[0], feet[1], atol=1e-5)
        assert sim.base_lin_vel_w[0, 0] == pytest.approx(1.0, abs=1e-3)  # only gravity acted


def test_the_wrap_is_ignored_on_the_plane() -> None:
    """A task that trains on the wrapped heightfield evaluates on the plane without changing the flag."""
    assert SimConfig(terrain="heightfield", terrain_wrap=True).wraps
    assert not SimConfig(terrain="plane", terrain_wrap=True).wraps
    sim = MujocoA1Sim(SimConfig(terrain="plane", terrain_wrap=True), num_envs=1)
    sim.reset_envs(torch.ones(1, dtype=torch.bool), sim.default_joint_pos.expand(1, -1), torch.zeros(1, 12))
    sim.step(sim.default_joint_pos.expand(1, -1))
    assert torch.isfinite(sim.base_pos).all()


def test_contact_overflow_is_reported() -> None:
    """Too small a contact capacity for four feet on the plane: the flag is up after the step."""
    sim = A1Sim(SimConfig(nconmax=2, njmax=16), 1, "cpu")
    for _ in range(20):
        sim.step(sim.default_joint_pos.expand(1, -1))
    assert int(sim.contact_overflow[0]) != 0
