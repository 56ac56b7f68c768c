"""The plain-MuJoCo backend agrees with the Newton (MuJoCo-Warp) backend on an open-loop trajectory."""

from __future__ import annotations

import math

import pytest
import torch

from legged_thermal.mujoco_backend import MujocoA1Sim
from legged_thermal.sim import A1Sim, SimConfig

CFG = SimConfig()
JOINT_TOL = 1e-3  # [rad] (measured on CPU: 5e-7)
POS_TOL = 1e-3  # [m] (measured on CPU: 6e-8)


def open_loop_targets(default: torch.Tensor, step: int) -> torch.Tensor:
    """0.5 s holding the default pose, then 0.5 s of 1 Hz sinusoids (legs in phase, hips out of phase)."""
    t = step * CFG.control_dt
    target = default[None].clone()
    if t > 0.5:
        s = math.sin(2 * math.pi * (t - 0.5))
        target[:, [1, 4, 7, 10]] += 0.2 * s
        target[:, [2, 5, 8, 11]] -= 0.2 * s
        target[:, [0, 6]] += 0.1 * s
        target[:, [3, 9]] -= 0.05 * s
    return target


@pytest.fixture(scope="module")
def backends() -> tuple[A1Sim, MujocoA1Sim]:
    return A1Sim(CFG, 1, "cpu"), MujocoA1Sim(CFG)


def test_same_interface(backends: tuple[A1Sim, MujocoA1Sim]) -> None:
    newton_sim, mujoco_sim = backends
    names = [
        "base_pos", "base_quat", "base_lin_vel_w", "base_ang_vel_w", "base_lin_vel_b", "base_ang_vel_b",
        "projected_gravity_b", "joint_pos", "joint_vel", "joint_torque", "torque_rms", "foot_pos_w",
        "foot_vel_w", "foot_contact_force", "trunk_contact_force", "thigh_contact_force", "body_pos_w",
        "body_quat_w", "env_origins", "default_joint_pos", "total_mass", "joint_limits", "base_height",
    ]  # fmt: skip
    for name in names:
        assert getattr(newton_sim, name).shape == getattr(mujoco_sim, name).shape, name
    assert newton_sim.joint_names == mujoco_sim.joint_names
    assert newton_sim.body_names == mujoco_sim.body_names
    assert torch.allclose(newton_sim.total_mass, mujoco_sim.total_mass)
    assert torch.allclose(newton_sim.joint_limits, mujoco_sim.joint_limits)


def test_open_loop_trajectories_agree(backends: tuple[A1Sim, MujocoA1Sim]) -> None:
    newton_sim, mujoco_sim = backends
    ids = torch.zeros(1, dtype=torch.long)
    for sim in backends:
        sim.reset_envs(ids, sim.default_joint_pos[None], torch.zeros(1, 12), torch.tensor([[0.0, 0.0, 0.32]]))
    origin = newton_sim.env_origins
    for step in range(50):  # 1 s
        target = open_loop_targets(newton_sim.default_joint_pos, step)
        newton_sim.step(target)
        mujoco_sim.step(target)
        assert (newton_sim.joint_pos - mujoco_sim.joint_pos).abs().max() < JOINT_TOL, step
        assert (newton_sim.base_pos - origin - mujoco_sim.base_pos).abs().max() < POS_TOL, step
        assert (newton_sim.base_quat - mujoco_sim.base_quat).abs().max() < 0.01, step
        assert (newton_sim.foot_pos_w - origin[:, None] - mujoco_sim.foot_pos_w).abs().max() < POS_TOL, step
        assert (newton_sim.torque_rms - mujoco_sim.torque_rms).abs().max() < 0.5, step
    # Same contact forces at the end (both standing on four feet), within 5 % of the weight.
    weight = float(newton_sim.total_mass[0]) * 9.81
    assert (newton_sim.foot_contact_force - mujoco_sim.foot_contact_force).abs().max() < 0.05 * weight
    assert (newton_sim.base_lin_vel_b - mujoco_sim.base_lin_vel_b).abs().max() < 0.02
    assert (newton_sim.base_ang_vel_b - mujoco_sim.base_ang_vel_b).abs().max() < 0.05
    assert (newton_sim.foot_vel_w - mujoco_sim.foot_vel_w).abs().max() < 0.02


def test_payload_friction_force_hooks(backends: tuple[A1Sim, MujocoA1Sim]) -> None:
    _, sim = backends
    ids = torch.zeros(1, dtype=torch.long)
    sim.reset_envs(ids, sim.default_joint_pos[None], torch.zeros(1, 12))
    sim.set_payload(ids, torch.tensor([3.0]), torch.zeros(1, 3))
    assert torch.allclose(sim.total_mass, torch.tensor([15.453]), atol=1e-4)
    sim.set_friction(ids, torch.tensor([0.4]))
    sim.set_external_force(ids, torch.tensor([[0.0, 0.0, -10.0]]))
    for _ in range(60):
        sim.step(sim.default_joint_pos[None])
    support = sim.foot_contact_force.sum(dim=1)[0, 2]
    assert abs(float(support) - (15.453 * 9.81 + 10.0)) < 0.05 * 150.0
    contact_mu = [float(sim.data.contact[i].friction[0]) for i in range(sim.data.ncon)]
    assert len(contact_mu) >= 4 and contact_mu == pytest.approx([0.4] * len(contact_mu))
    sim.set_payload(ids, torch.zeros(1), torch.zeros(1, 3))
    sim.set_friction(ids, torch.tensor([0.8]))
    sim.set_external_force(ids, torch.zeros(1, 3))
