"""The plain-MuJoCo backend agrees with the Newton (MuJoCo-Warp) backend on an open-loop trajectory."""

from __future__ import annotations

import math

import pytest
import torch

from legged_thermal.sim import A1Sim, MujocoA1Sim, SimConfig
from legged_thermal.sim.robot import JOINT_RANGES

CFG = SimConfig()
JOINT_TOL = 1e-3  # [rad] (measured on CPU: 5e-7)
POS_TOL = 1e-3  # [m] (measured on CPU: 6e-8)


def envs(*ids: int, n: int) -> torch.Tensor:
    """The (n,) bool mask of the envs ``ids``."""
    mask = torch.zeros(n, dtype=torch.bool)
    mask[list(ids)] = True
    return mask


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
    # the models' ranges are the A1's facts that the safety layer limits targets to
    assert torch.equal(mujoco_sim.joint_limits, torch.tensor(JOINT_RANGES))


def test_open_loop_trajectories_agree(backends: tuple[A1Sim, MujocoA1Sim]) -> None:
    newton_sim, mujoco_sim = backends
    ids = torch.ones(1, dtype=torch.bool)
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
    ids = torch.ones(1, dtype=torch.bool)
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


# --- several envs ---------------------------------------------------------------------------------

STATE = [
    "base_pos", "base_quat", "base_lin_vel_b", "base_ang_vel_w", "joint_pos", "joint_vel", "joint_torque",
    "torque_rms", "foot_pos_w", "foot_vel_w", "foot_contact_force", "body_pos_w",
]  # fmt: skip


def random_targets(sim: MujocoA1Sim, steps: int, n: int, seed: int) -> list[torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return [sim.default_joint_pos[None] + 0.2 * torch.randn(n, 12, generator=g) for _ in range(steps)]


def test_batch_matches_single_env_runs() -> None:
    n = 3
    batch = MujocoA1Sim(CFG, n)
    ids = torch.arange(n)
    payload, com = (
        torch.tensor([0.0, 2.0, 4.0]),
        torch.tensor([[0.0, 0.0, 0.0], [0.02, 0.0, 0.03], [0.0, -0.01, 0.0]]),
    )
    mu, force = (
        torch.tensor([0.8, 0.5, 1.0]),
        torch.tensor([[0.0, 0.0, 0.0], [5.0, 0.0, 0.0], [0.0, -3.0, -10.0]]),
    )
    strength = 1.0 - 0.1 * torch.rand(n, 12, generator=torch.Generator().manual_seed(1))
    delay = torch.tensor([0, 2, 1])
    base_vel = torch.tensor([[0.0, 0.0, 0.0], [0.3, 0.0, 0.0], [0.0, 0.2, -0.1]])

    def configure(sim: MujocoA1Sim, k: torch.Tensor) -> None:
        e = torch.ones(len(k), dtype=torch.bool)
        sim.set_payload(e, payload[k], com[k])
        sim.set_friction(e, mu[k])
        sim.set_external_force(e, force[k])
        sim.set_motor_strength(e, strength[k])
        sim.set_action_delay(e, delay[k])
        sim.reset_envs(
            e, sim.default_joint_pos.expand(len(k), -1), torch.zeros(len(k), 12), base_lin_vel=base_vel[k]
        )

    configure(batch, ids)
    singles = [MujocoA1Sim(CFG, 1) for _ in range(n)]
    for k, single in enumerate(singles):
        configure(single, torch.tensor([k]))
    targets = random_targets(batch, 40, n, seed=2)
    for target in targets:
        batch.step(target)
        for k, single in enumerate(singles):
            single.step(target[k : k + 1])
    for k, single in enumerate(singles):
        for name in STATE:
            assert torch.equal(getattr(batch, name)[k], getattr(single, name)[0]), (k, name)
        assert torch.equal(batch.total_mass[k : k + 1], single.total_mass)
        assert torch.equal(batch.external_force_w[k], single.external_force_w[0])
    assert float(batch.foot_contact_force[..., 2].sum()) > 0.0  # contacts were exercised


def test_partial_reset_leaves_other_envs_untouched() -> None:
    n = 3
    sim = MujocoA1Sim(CFG, n)
    for target in random_targets(sim, 10, n, seed=3):
        sim.step(target)
    before = {name: getattr(sim, name).clone() for name in STATE}
    datas = [(d.qpos.copy(), d.qvel.copy()) for d in sim.datas]
    joint_pos = sim.default_joint_pos.expand(n, -1) + 0.1
    nan = torch.full((n, 3), float("nan"))  # the rows of the envs kept are not read
    base_pos = torch.where(envs(1, n=n)[:, None], torch.tensor([0.0, 0.0, 0.4]), nan)
    sim.reset_envs(envs(1, n=n), joint_pos, torch.zeros(n, 12), base_pos)
    for name in STATE:
        now = getattr(sim, name)
        assert torch.equal(now[[0, 2]], before[name][[0, 2]]), name
    assert torch.allclose(sim.joint_pos[1], joint_pos[1])
    assert float(sim.base_pos[1, 2]) == pytest.approx(0.4)
    assert float(sim.torque_rms[1].abs().max()) == 0.0
    for k in (0, 2):
        assert (sim.datas[k].qpos == datas[k][0]).all() and (sim.datas[k].qvel == datas[k][1]).all()


def test_payload_of_one_env_changes_only_its_torques() -> None:
    n = 3
    sims = MujocoA1Sim(CFG, n), MujocoA1Sim(CFG, n)
    sims[1].set_payload(
        envs(1, n=n), torch.tensor([0.0, 4.0, 0.0]), torch.tensor([0.0, 0.0, 0.03]).expand(n, 3)
    )
    assert torch.allclose(sims[1].total_mass - sims[0].total_mass, torch.tensor([0.0, 4.0, 0.0]))
    support = torch.zeros(2, n)
    for step in range(60):
        for sim in sims:
            sim.step(sim.default_joint_pos.expand(n, -1))
        if step >= 40:  # settled: mean vertical ground force over the last 20 steps
            support += torch.stack([sim.foot_contact_force[..., 2].sum(dim=1) for sim in sims]) / 20
    plain, loaded = sims[0].torque_rms, sims[1].torque_rms
    assert torch.equal(plain[[0, 2]], loaded[[0, 2]])
    assert torch.equal(support[0, [0, 2]], support[1, [0, 2]])
    assert float((loaded[1] - plain[1]).abs().max()) > 0.5  # the legs carry 4 kg more
    assert float(support[1, 1] - support[0, 1]) == pytest.approx(4.0 * 9.81, rel=0.15)


def test_action_delay_delays_targets() -> None:
    n = 2
    sims = MujocoA1Sim(CFG, n), MujocoA1Sim(CFG, 1)  # env 1 delayed by 2 steps; reference undelayed
    sims[0].set_action_delay(envs(1, n=n), torch.tensor([0, 2]))
    targets = random_targets(sims[1], 12, 1, seed=4)
    default = sims[1].default_joint_pos[None]
    history = [default, default, *targets]  # reset fills the delay history with the reset pose
    for step, target in enumerate(targets):
        sims[0].step(torch.cat([target, target]))
        sims[1].step(history[step])  # what a 2-step delay feeds the PD law
        assert torch.equal(sims[0].joint_pos[1], sims[1].joint_pos[0]), step
        assert torch.equal(sims[0].torque_rms[1], sims[1].torque_rms[0]), step
    assert not torch.equal(sims[0].joint_pos[0], sims[0].joint_pos[1])  # env 0 is not delayed
    sims[0].set_action_delay(envs(0, 1, n=n), torch.tensor([9, -1]))
    assert sims[0]._delay.tolist() == [3, 0]  # clamped to 0..3 like A1Sim
