"""CPU tests of the A1 simulator (Newton SolverMuJoCo on MuJoCo-Warp); one shared simulator per module."""

from __future__ import annotations

import pytest
import torch

from legged_thermal.sim import A1Sim, SimConfig

NUM_ENVS = 4
CFG = SimConfig()


@pytest.fixture(scope="module")
def sim() -> A1Sim:
    return A1Sim(CFG, NUM_ENVS, "cpu", record_substeps=True)


def envs(*ids: int, n: int = NUM_ENVS) -> torch.Tensor:
    """The (n,) bool mask of the envs ``ids``."""
    mask = torch.zeros(n, dtype=torch.bool)
    mask[list(ids)] = True
    return mask


def fresh(sim: A1Sim, base_height: float | None = None) -> torch.Tensor:
    """Undo every randomisation and put all robots in the default pose; returns the all-envs mask."""
    n = sim.num_envs
    every = torch.ones(n, dtype=torch.bool)
    sim.set_payload(every, torch.zeros(n), torch.zeros(n, 3))
    sim.set_friction(every, torch.full((n,), 0.8))
    sim.set_external_force(every, torch.zeros(n, 3))
    sim.set_motor_strength(every, torch.ones(n, 12))
    sim.set_action_delay(every, torch.zeros(n, dtype=torch.int32))
    base_pos = None if base_height is None else torch.tensor([[0.0, 0.0, base_height]]).repeat(n, 1)
    sim.reset_envs(every, sim.default_joint_pos.expand(n, -1), torch.zeros(n, 12), base_pos=base_pos)
    return every


def hold(sim: A1Sim, steps: int, targets: torch.Tensor | None = None) -> None:
    targets = sim.default_joint_pos.expand(sim.num_envs, -1) if targets is None else targets
    for _ in range(steps):
        sim.step(targets)


def test_layout_and_conventions(sim: A1Sim) -> None:
    assert sim.joint_names == [
        *("FR_hip", "FR_thigh", "FR_calf", "FL_hip", "FL_thigh", "FL_calf"),
        *("RR_hip", "RR_thigh", "RR_calf", "RL_hip", "RL_thigh", "RL_calf"),
    ]
    assert sim.body_names[0] == "trunk" and len(sim.body_names) == 13
    assert sim.joint_pos.shape == (NUM_ENVS, 12) and sim.base_quat.shape == (NUM_ENVS, 4)
    assert sim.foot_pos_w.shape == (NUM_ENVS, 4, 3) and sim.body_pos_w.shape == (NUM_ENVS, 13, 3)
    assert torch.allclose(sim.total_mass, torch.full((NUM_ENVS,), 12.453), atol=1e-3)
    limits = torch.tensor([[-0.802851, 0.802851], [-1.0472, 4.18879], [-2.69653, -0.916298]]).repeat(4, 1)
    assert torch.allclose(sim.joint_limits, limits, atol=1e-5)
    fresh(sim)
    # Right after a reset: identity orientation in (x, y, z, w) order, gravity straight down in the base.
    assert torch.allclose(sim.base_quat, torch.tensor([0.0, 0.0, 0.0, 1.0]).expand(NUM_ENVS, 4))
    assert torch.allclose(sim.projected_gravity_b, torch.tensor([0.0, 0.0, -1.0]).expand(NUM_ENVS, 3))
    assert torch.allclose(sim.base_pos, sim.env_origins + torch.tensor([0.0, 0.0, CFG.base_init_height]))
    assert torch.allclose(sim.base_height, torch.full((NUM_ENVS,), CFG.base_init_height))
    # Spawn grid is centred and spaced by env_spacing.
    assert torch.allclose(sim.env_origins[:, :2].mean(0), torch.zeros(2), atol=1e-6)
    assert torch.isclose(sim.env_origins[1, 0] - sim.env_origins[0, 0], torch.tensor(CFG.env_spacing))
    # The feet hang 0.2 m below the knees: FR foot below the FR hip, behind it by the leg geometry.
    assert (sim.foot_pos_w[:, :, 2] < sim.base_pos[:, None, 2] - 0.2).all()


def test_standing_holds_height_and_torque_limit(sim: A1Sim) -> None:
    fresh(sim)
    heights = []
    for _ in range(100):  # 2 s
        sim.step(sim.default_joint_pos.expand(NUM_ENVS, -1))
        assert (sim.joint_torque.abs() <= CFG.torque_limit + 1e-4).all()
        assert (sim.substep_torque.abs() <= CFG.torque_limit + 1e-4).all()
        heights.append(sim.base_pos[:, 2].clone())
    heights = torch.stack(heights)
    assert ((heights[25:] > 0.25) & (heights[25:] < 0.40)).all(), heights[-1]
    assert sim.foot_contact.all() and not sim.trunk_contact.any() and not sim.thigh_contact.any()
    assert sim.base_lin_vel_w.norm(dim=-1).max() < 0.05  # at rest


def test_free_fall_lands_on_feet_and_carries_weight(sim: A1Sim) -> None:
    fresh(sim, base_height=0.5)
    start = sim.base_pos[:, 2].clone()
    sim.step(sim.default_joint_pos.expand(NUM_ENVS, -1))
    assert (sim.base_pos[:, 2] < start).all() and (sim.base_lin_vel_w[:, 2] < -0.1).all()  # falling
    hold(sim, 90)
    weight = sim.total_mass * 9.81
    support = sim.foot_contact_force.sum(dim=1)
    assert sim.foot_contact.all(), sim.foot_contact_force
    assert not sim.trunk_contact.any() and not sim.thigh_contact.any()
    assert torch.allclose(support[:, 2], weight, rtol=0.15), (support, weight)
    assert (support[:, :2].norm(dim=-1) < 0.1 * weight).all()
    # On the feet: upright trunk, above the feet.
    assert (sim.projected_gravity_b[:, 2] < -0.95).all()
    assert (sim.base_pos[:, 2] > 0.2).all()


def test_fallen_robot_reports_trunk_contact(sim: A1Sim) -> None:
    fresh(sim)
    upside_down = torch.tensor([[1.0, 0.0, 0.0, 0.0]]).repeat(NUM_ENVS, 1)  # 180 deg about x, (x, y, z, w)
    sim.reset_envs(
        envs(0, 1),
        sim.default_joint_pos.expand(NUM_ENVS, -1),
        torch.zeros(NUM_ENVS, 12),
        base_pos=torch.tensor([[0.0, 0.0, 0.15]]).repeat(NUM_ENVS, 1),
        base_quat=upside_down,
    )
    assert torch.allclose(sim.projected_gravity_b[:2], torch.tensor([0.0, 0.0, 1.0]), atol=1e-6)
    hold(sim, 50)
    assert sim.trunk_contact.tolist() == [True, True, False, False]
    assert (sim.trunk_contact_force[:2, 2] > 0.5 * 12.453 * 9.81).all()  # the trunk carries the robot
    assert not sim.foot_contact[:2].any()


def test_torque_rms_matches_hand_computation(sim: A1Sim) -> None:
    fresh(sim)
    gen = torch.Generator().manual_seed(1)
    for _ in range(5):
        targets = sim.default_joint_pos + 0.4 * (torch.rand(NUM_ENVS, 12, generator=gen) - 0.5)
        before = sim.joint_pos.clone()
        sim.step(targets)
        q, qd = sim.substep_joint_pos, sim.substep_joint_vel  # (decimation, N, 12)
        assert torch.allclose(q[0], before, atol=1e-6)  # substep 0 saw the state before the step
        assert (q[1:] - q[:-1]).abs().max() > 1e-5  # the physics advanced between substeps
        tau = (CFG.kp * (targets - q) - CFG.kd * qd).clamp(-CFG.torque_limit, CFG.torque_limit)
        assert torch.allclose(tau, sim.substep_torque, atol=1e-4)
        rms = tau.pow(2).mean(dim=0).sqrt()
        assert torch.allclose(sim.torque_rms, rms, atol=1e-4)
        assert torch.allclose(sim.joint_torque, tau[-1], atol=1e-4)


def test_payload_increases_standing_torques(sim: A1Sim) -> None:
    fresh(sim)
    nan = float("nan")  # the rows of the envs left out are not read
    com = torch.tensor([[0.0, 0.0, 0.0], [0.05, 0.0, 0.02], [nan, nan, nan], [nan, nan, nan]])
    sim.set_payload(envs(0, 1), torch.tensor([3.0, 3.0, nan, nan]), com)
    assert torch.allclose(sim.total_mass, torch.tensor([15.453, 15.453, 12.453, 12.453]), atol=1e-3)
    hold(sim, 1)
    mj_mass = sim.solver.mjw_model.body_mass.numpy()  # in effect in the solver from the next step on
    assert abs(mj_mass[0].sum() - 15.453) < 1e-3 and abs(mj_mass[2].sum() - 12.453) < 1e-3
    hold(sim, 74)
    thigh_calf = [1, 2, 4, 5, 7, 8, 10, 11]
    loaded = sim.torque_rms[:2, thigh_calf].sum(dim=1)
    nominal = sim.torque_rms[2:, thigh_calf].sum(dim=1)
    assert loaded.min() > 1.1 * nominal.max(), (loaded, nominal)
    support = sim.foot_contact_force.sum(dim=1)[:, 2]
    assert torch.allclose(support, sim.total_mass * 9.81, rtol=0.15)
    # A forward CoM offset loads the front legs more.
    front, rear = sim.foot_contact_force[1, :2, 2].sum(), sim.foot_contact_force[1, 2:, 2].sum()
    front0, rear0 = sim.foot_contact_force[0, :2, 2].sum(), sim.foot_contact_force[0, 2:, 2].sum()
    assert front / rear > front0 / rear0


def test_reset_subset_leaves_others_untouched(sim: A1Sim) -> None:
    fresh(sim)
    gen = torch.Generator().manual_seed(2)
    for _ in range(10):
        sim.step(sim.default_joint_pos + 0.3 * (torch.rand(NUM_ENVS, 12, generator=gen) - 0.5))
    keep = torch.tensor([0, 2, 3])
    snapshot = {
        name: getattr(sim, name)[keep].clone()
        for name in (
            "base_pos",
            "base_quat",
            "joint_pos",
            "joint_vel",
            "base_lin_vel_w",
            "foot_pos_w",
            "torque_rms",
        )
    }
    new_pose = sim.default_joint_pos + 0.05
    nan = torch.full((NUM_ENVS, 1), float("nan"))  # the rows of the envs kept are not read
    sim.reset_envs(
        envs(1),
        torch.where(envs(1)[:, None], new_pose, nan),
        torch.where(envs(1)[:, None], 0.0, nan).expand(-1, 12),
        base_pos=torch.where(envs(1)[:, None], torch.tensor([0.1, -0.2, 0.4]), nan),
        base_lin_vel=torch.where(envs(1)[:, None], torch.tensor([0.5, 0.0, 0.0]), nan),
    )
    for name, value in snapshot.items():
        assert torch.equal(getattr(sim, name)[keep], value), name
    assert torch.allclose(sim.base_pos[1], sim.env_origins[1] + torch.tensor([0.1, -0.2, 0.4]))
    assert torch.allclose(sim.joint_pos[1], new_pose)
    assert torch.allclose(sim.base_lin_vel_w[1], torch.tensor([0.5, 0.0, 0.0]), atol=1e-6)
    assert torch.all(sim.torque_rms[1] == 0)
    # Forward kinematics refreshed at reset: the feet follow the new base position.
    assert torch.allclose(sim.foot_pos_w[1, :, 2].max(), sim.base_pos[1, 2] - 0.2, atol=0.1)


def test_action_delay_shifts_the_target_by_k_steps(sim: A1Sim) -> None:
    every = fresh(sim)
    sim.set_action_delay(every, torch.tensor([0, 1, 2, 3]))
    hold(sim, 10)
    joint = 2  # FR calf
    step_target = sim.default_joint_pos.expand(NUM_ENVS, -1).clone()
    step_target[:, joint] += 0.3
    first_response = torch.full((NUM_ENVS,), -1)
    for k in range(6):
        before = sim.joint_torque[:, joint].clone()
        sim.step(step_target)
        jumped = (sim.substep_torque[0, :, joint] - before) > 0.5 * CFG.kp * 0.3
        first_response[(first_response < 0) & jumped] = k
    assert first_response.tolist() == [0, 1, 2, 3]


def test_external_force_pushes_base_in_its_direction(sim: A1Sim) -> None:
    every = fresh(sim)
    hold(sim, 25)
    start = sim.base_pos.clone()
    forces = torch.tensor([[0.0, 0.0, 0.0], [40.0, 0.0, 0.0], [0.0, -40.0, 0.0], [0.0, 0.0, 0.0]])
    sim.set_external_force(every, forces)
    assert torch.allclose(sim.external_force_w, forces)
    hold(sim, 15)
    moved = sim.base_pos - start
    assert moved[1, 0] > 0.02 and abs(moved[1, 1]) < 0.5 * moved[1, 0]
    assert moved[2, 1] < -0.02 and abs(moved[2, 0]) < 0.5 * abs(moved[2, 1])
    assert moved[0, :2].norm() < 0.01
    sim.set_external_force(every, torch.zeros(NUM_ENVS, 3))


def test_randomised_friction_is_in_effect(sim: A1Sim) -> None:
    every = fresh(sim)
    mu = torch.tensor([0.05, 0.3, 0.8, 1.25])
    sim.set_friction(every, mu)
    hold(sim, 10)
    # The friction of every active contact in the solver is the world's own value (not the ground's).
    d = sim.solver.mjw_data
    nacon = int(d.nacon.numpy()[0])
    worlds = d.contact.worldid.numpy()[:nacon]
    friction = d.contact.friction.numpy()[:nacon, 0]
    assert nacon >= 4 * NUM_ENVS
    for w in range(NUM_ENVS):
        assert abs(friction[worlds == w] - mu[w].item()).max() < 1e-6, (w, friction[worlds == w])
    # And it acts: a sideways push of 0.15 x weight makes the mu = 0.05 feet slide, not the others.
    start = sim.foot_pos_w[:, :, 1].mean(dim=1)
    sim.set_external_force(every, torch.tensor([[0.0, 0.15 * 12.453 * 9.81, 0.0]]).repeat(NUM_ENVS, 1))
    hold(sim, 25)
    sim.set_external_force(every, torch.zeros(NUM_ENVS, 3))
    slide = sim.foot_pos_w[:, :, 1].mean(dim=1) - start
    assert slide[0] > 0.08 and slide[0] > 5 * slide[1:].abs().max(), slide


def test_no_nans_under_random_targets(sim: A1Sim) -> None:
    every = fresh(sim)
    gen = torch.Generator().manual_seed(3)
    sim.set_motor_strength(every, 0.8 + 0.4 * torch.rand(NUM_ENVS, 12, generator=gen))
    sim.set_action_delay(every, torch.tensor([0, 1, 2, 3]))
    for i in range(300):
        targets = sim.default_joint_pos + 1.0 * (torch.rand(NUM_ENVS, 12, generator=gen) - 0.5)
        sim.step(targets)
        if i % 100 == 99:  # occasional resets, as an environment would do
            sim.reset_envs(envs(0), sim.default_joint_pos.expand(NUM_ENVS, -1), torch.zeros(NUM_ENVS, 12))
    for name in (
        "base_pos", "base_quat", "joint_pos", "joint_vel", "base_lin_vel_b", "base_ang_vel_b",
        "projected_gravity_b", "joint_torque", "torque_rms", "foot_pos_w", "foot_vel_w",
        "foot_contact_force", "body_pos_w", "body_quat_w",
    ):  # fmt: skip
        assert torch.isfinite(getattr(sim, name)).all(), name
    assert (sim.torque_rms <= CFG.torque_limit + 1e-4).all()


def test_heightfield_terrain_stands() -> None:
    cfg = SimConfig(terrain="heightfield", hfield_border=1.0, nconmax=48, njmax=224)
    sim = A1Sim(cfg, 2, "cpu")
    heights = torch.as_tensor(sim.terrain.heights)
    assert heights.max() - heights.min() > cfg.height_noise  # noise (+ slope) present
    assert heights.max() - heights.min() < 2 * cfg.height_noise + 0.2
    assert torch.allclose(sim.env_origins[:, 2], sim.terrain_height(sim.env_origins[:, :2]), atol=1e-5)
    hold(sim, 60)
    ground = sim.terrain_height(sim.base_pos[:, :2])
    assert torch.allclose(sim.base_height, sim.base_pos[:, 2] - ground)
    assert ((sim.base_height > 0.22) & (sim.base_height < 0.40)).all()
    assert sim.foot_contact.all() and not sim.trunk_contact.any()
    support = sim.foot_contact_force.sum(dim=1)[:, 2]
    assert torch.allclose(support, sim.total_mass * 9.81, rtol=0.15)
    # A fallen robot rests on its trunk collider (a capsule on heightfields), without being launched.
    upside_down = torch.tensor([[1.0, 0.0, 0.0, 0.0]]).repeat(2, 1)
    base_pos = torch.tensor([[0.0, 0.0, 0.15]]).repeat(2, 1)
    sim.reset_envs(
        envs(0, 1, n=2), sim.default_joint_pos.expand(2, -1), torch.zeros(2, 12), base_pos, upside_down
    )
    hold(sim, 50)
    assert sim.trunk_contact.all()
    assert ((sim.base_pos - sim.env_origins)[:, :2].norm(dim=-1) < 0.3).all()
    assert (sim.base_lin_vel_w.norm(dim=-1) < 0.5).all()
