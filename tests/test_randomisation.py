"""The actuator and joint randomisation terms on both simulator backends, on the CPU, and the
thermal network's terms.

Joint friction, damping and armature are MuJoCo's per-DOF fields of each robot; the PD gain scales act in
the PD law. Their effects are checked against closed forms on free-floating robots in zero gravity, every
joint driven by a constant torque: the PD law saturated at a low torque limit.
"""

from __future__ import annotations

import functools
from types import SimpleNamespace

import mujoco
import numpy as np
import pytest
import torch

from legged_thermal.config import ConfigError, build
from legged_thermal.envs.config import TaskConfig
from legged_thermal.envs.randomisation import RANDOMISATION_TERMS
from legged_thermal.envs.tasks import TASKS
from legged_thermal.scenario.config import Scenario, scenario_overrides
from legged_thermal.sim import BACKENDS, MujocoA1Sim, SimConfig, make_sim
from legged_thermal.sim.backend import SimBackend

TERMS = {
    "joint_friction": ("interval", (0.0, 0.3)),
    "joint_damping": ("interval", (0.0, 0.5)),
    "joint_armature": ("interval", (0.005, 0.02)),
    "pd_gain_scale": ("reset", (0.8, 1.2)),
}
"""Each new term's mode and range in the training tasks."""
FIELDS = {
    "joint_friction": ("dof_frictionloss", set()),
    "joint_damping": ("dof_damping", set()),
    "joint_armature": ("dof_armature", {"dof_invweight0", "body_invweight0", "dof_M0"}),
}
"""The MuJoCo model field each joint term writes, and the constants derived from it that may change."""
MASK = torch.tensor([True, False, True])
"""Robots 0 and 2 take the samples, robot 1 keeps its values."""
FLOATING = SimConfig(gravity=0.0, torque_limit=0.2, base_init_height=1.0)
"""Free-floating robots, clear of the ground, whose PD torque saturates at 0.2 N m."""
TORQUE = FLOATING.torque_limit
"""The constant torque on every joint under targets far ahead of the joints [N m]."""
FRICTION = (0.0, 0.3, 0.0, 0.1)
"""Joint friction of the four floating robots [N m]: none, above the torque, none, below it."""
DAMPING = (0.0, 0.0, 0.5, 0.5)
"""Joint damping of the four floating robots [N m s/rad]."""
STEPS = 30
"""Control steps of the constant-torque run (0.6 s)."""


def apply_term(name: str, sim: SimBackend, mask: torch.Tensor) -> torch.Tensor:
    """Run term ``name`` at its default parameters on ``sim`` for the robots in ``mask``; its samples."""
    term_class = RANDOMISATION_TERMS.get(name)
    term = term_class(name, term_class.Params(enabled=True), sim.device, seed=0)
    return term(SimpleNamespace(num_envs=sim.num_envs, device=sim.device, sim=sim), mask)


def model_fields(sim: SimBackend) -> dict[str, np.ndarray]:
    """Every array of the solver's model, robots (worlds) first where it has one row per robot."""
    if isinstance(sim, MujocoA1Sim):
        names = [k for k in dir(sim.model) if isinstance(getattr(sim.model, k, None), np.ndarray)]
        return {k: np.stack([getattr(m, k).copy() for m in sim.models]) for k in names}
    import warp as wp

    model = sim.solver.mjw_model
    arrays = {k: getattr(model, k, None) for k in dir(model) if not k.startswith("_")}
    return {k: v.numpy().copy() for k, v in arrays.items() if isinstance(v, wp.array)}


def test_the_training_tasks_enable_the_terms_and_the_evaluation_does_not() -> None:
    defaults = TaskConfig().randomisation
    for task in TASKS.names():
        table = build(TaskConfig, TASKS.get(task).files(), []).randomisation
        for name, (mode, bounds) in TERMS.items():
            assert (table[name].enabled, table[name].mode, table[name].range) == (True, mode, bounds)
            assert not defaults[name].enabled, name  # beyond the paper's table 1: the tasks switch it on
    evaluation = build(TaskConfig, TASKS.get("a1_thermal").files(), scenario_overrides(Scenario()))
    assert not any(evaluation.randomisation[name].enabled for name in TERMS)


def test_nominal_values_are_the_mjcf_model() -> None:
    model = MujocoA1Sim(SimConfig(), 1).model
    nominal = {name: RANDOMISATION_TERMS.get(name).Params().nominal for name in FIELDS}
    assert nominal["joint_friction"] == 0.0 and np.all(model.dof_frictionloss[6:] == 0.0)
    assert np.allclose(model.dof_damping[6:], nominal["joint_damping"])
    assert np.allclose(model.dof_armature[6:], nominal["joint_armature"])


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", sorted(FIELDS))
def test_a_joint_term_writes_only_its_field_of_the_selected_robots(backend: str, name: str) -> None:
    sim = make_sim(backend, SimConfig(), 3, "cpu", seed=0)
    hold = sim.default_joint_pos.expand(3, -1)
    sim.step(hold)
    before = model_fields(sim)
    samples = apply_term(name, sim, MASK)
    sim.step(hold)  # Newton's solver takes the edits at the next step
    after = model_fields(sim)
    lo, hi = TERMS[name][1]
    assert samples.shape == (3, 12) and lo <= samples.min() and samples.max() <= hi
    assert samples.std() > 0.1 * (hi - lo)  # drawn per robot and joint
    field, derived = FIELDS[name]
    assert np.allclose(after[field][MASK.numpy(), 6:], samples[MASK].numpy(), rtol=0.0, atol=1e-7)
    changed = {k for k in before if not np.array_equal(before[k], after[k])}
    assert field in changed and changed <= {field, *derived}, changed
    for k in changed:  # every changed field has one row per robot; robot 1's stays
        assert after[k].shape[0] == 3 and np.array_equal(after[k][1], before[k][1]), k


@pytest.mark.parametrize("backend", BACKENDS)
def test_pd_gain_scale_scales_kp_and_kd_of_the_selected_robots(backend: str) -> None:
    cfg = SimConfig(decimation=1)  # the torque of the one substep comes from the state before the step
    sim = make_sim(backend, cfg, 3, "cpu", seed=0)
    scale = apply_term("pd_gain_scale", sim, MASK)
    assert scale.shape == (3, 2, 12) and scale.min() >= 0.8 and scale.max() <= 1.2
    scale = torch.where(MASK.view(-1, 1, 1), scale, 1.0)
    gen = torch.Generator().manual_seed(0)
    every = torch.ones(3, dtype=torch.bool)
    sim.reset_envs(every, sim.default_joint_pos.expand(3, -1), 2.0 * torch.randn(3, 12, generator=gen))
    q, qd = sim.joint_pos.clone(), sim.joint_vel.clone()
    targets = sim.default_joint_pos + 0.2 * torch.randn(3, 12, generator=gen)
    sim.step(targets)
    tau = cfg.kp * scale[:, 0] * (targets - q) - cfg.kd * scale[:, 1] * qd
    expected = tau.clamp(-cfg.torque_limit, cfg.torque_limit)
    assert torch.allclose(sim.joint_torque, expected, rtol=1e-5, atol=1e-5)


@functools.cache
def constant_torque_run(backend: str) -> tuple[np.ndarray, np.ndarray]:
    """Joint angles and speeds (STEPS, 4, 12) [rad, rad/s] of the four floating robots of ``FRICTION``
    and ``DAMPING`` under ``TORQUE`` on every joint, relative to the start for the angles."""
    n = len(FRICTION)
    sim = make_sim(backend, FLOATING, n, "cpu", seed=0)
    every = torch.ones(n, dtype=torch.bool)
    sim.set_joint_friction(every, torch.tensor(FRICTION).view(-1, 1).expand(n, 12))
    sim.set_joint_damping(every, torch.tensor(DAMPING).view(-1, 1).expand(n, 12))
    start = sim.joint_pos.clone()
    far_ahead = (sim.default_joint_pos + 5.0).expand(n, -1)  # kp * 5 rad >> TORQUE: the clip holds
    angles, speeds = [], []
    for _ in range(STEPS):
        sim.step(far_ahead)
        assert torch.all(sim.joint_torque == TORQUE)
        angles.append((sim.joint_pos - start).numpy().copy())
        speeds.append(sim.joint_vel.numpy().copy())
    return np.stack(angles), np.stack(speeds)


@pytest.mark.parametrize("backend", BACKENDS)
def test_friction_above_the_torque_holds_the_joints(backend: str) -> None:
    angles, _ = constant_torque_run(backend)
    at_0_2_s = np.abs(angles[9])
    assert at_0_2_s[0].min() > 0.05  # frictionless: every joint swings
    assert at_0_2_s[1].max() < 0.05 * at_0_2_s[0].min()  # 0.3 N m > 0.2 N m: held (MuJoCo's soft creep)


@pytest.mark.parametrize("backend", BACKENDS)
def test_damping_and_friction_set_the_terminal_speed(backend: str) -> None:
    """I qdd = tau - f - d qd: the joints settle at qd = (tau - f) / d, whatever their inertia."""
    _, speeds = constant_torque_run(backend)
    for robot in (2, 3):
        terminal = (TORQUE - FRICTION[robot]) / DAMPING[robot]  # 0.4 and 0.2 rad/s
        assert np.allclose(speeds[-1, robot], terminal, rtol=0.03), (robot, speeds[-1, robot])


def test_the_backends_agree_on_friction_and_damping() -> None:
    (newton_angles, newton_speeds), (mujoco_angles, mujoco_speeds) = map(constant_torque_run, BACKENDS)
    assert np.allclose(newton_angles[:10], mujoco_angles[:10], atol=1e-3)  # robot 0 reaches limits later
    assert np.allclose(newton_angles[:, 1:], mujoco_angles[:, 1:], atol=1e-3)
    assert np.allclose(newton_speeds[:, 2:], mujoco_speeds[:, 2:], atol=5e-3)


def test_armature_adds_to_the_joint_inertia_on_both_backends() -> None:
    """Speeds after one control step T from rest are T M^-1 tau to first order, with M of the armature."""
    armature = torch.tensor([0.005, 0.02]).view(-1, 1).expand(2, 12)
    every = torch.ones(2, dtype=torch.bool)
    speeds = []
    for backend in BACKENDS:
        sim = make_sim(backend, FLOATING, 2, "cpu", seed=0)
        sim.set_joint_armature(every, armature)
        sim.step((sim.default_joint_pos + 5.0).expand(2, -1))
        speeds.append(sim.joint_vel.numpy().copy())
    sim = MujocoA1Sim(FLOATING, 2)
    sim.set_joint_armature(every, armature)
    mass_matrices = []
    for m, d in zip(sim.models, sim.datas, strict=True):  # at rest in the start pose
        mass_matrices.append(np.zeros((m.nv, m.nv)))
        mujoco.mj_fullM(m, d, mass_matrices[-1])
    diagonal_change = np.diag(mass_matrices[1] - mass_matrices[0])
    assert np.allclose(diagonal_change, [0.0] * 6 + [0.015] * 12) and np.allclose(
        mass_matrices[1] - np.diag(diagonal_change), mass_matrices[0]
    )
    tau = np.array([0.0] * 6 + [TORQUE] * 12)
    predicted = np.stack([FLOATING.control_dt * np.linalg.solve(M, tau)[6:] for M in mass_matrices])
    for measured in speeds:
        assert np.allclose(measured, predicted, rtol=0.03), (measured, predicted)
        assert np.all(measured[1] < measured[0])  # 4x the armature: slower, the light calves most
        assert np.all(measured[1, 2::3] < 0.5 * measured[0, 2::3])
    assert np.allclose(speeds[0], speeds[1], rtol=1e-3, atol=1e-4)


THERMAL_TERMS = {
    "thermal_joule_scale": ("joule_scale", (0.6, 1.6)),
    "thermal_capacitance_scale": ("capacitance_scale", (0.75, 1.25)),
    "thermal_ambient_resistance_scale": ("ambient_resistance_scale", (0.75, 1.25)),
    "thermal_driver_power_scale": ("driver_power_scale", (0.5, 2.0)),
}
"""Each thermal term, the network factor it sets and its range in the thermal tasks."""


def test_the_tasks_enable_the_thermal_terms_and_the_evaluation_scales_only_what_it_names() -> None:
    defaults = TaskConfig().randomisation
    for task in TASKS.names():
        table = build(TaskConfig, TASKS.get(task).files(), []).randomisation
        for name, (_, bounds) in THERMAL_TERMS.items():
            assert (table[name].enabled, table[name].mode, table[name].range) == (True, "startup", bounds)
            assert not defaults[name].enabled, name
        assert table["ambient_temperature"].range == (0.0, 40.0)
    nominal = build(TaskConfig, TASKS.get("a1_thermal").files(), scenario_overrides(Scenario()))
    assert not any(nominal.randomisation[name].enabled for name in THERMAL_TERMS)
    scaled = Scenario(joule_scale=1.3, capacitance_scale=0.8)
    table = build(TaskConfig, TASKS.get("a1_thermal").files(), scenario_overrides(scaled)).randomisation
    enabled = {name: table[name].range for name in THERMAL_TERMS if table[name].enabled}
    assert enabled == {"thermal_joule_scale": (1.3, 1.3), "thermal_capacitance_scale": (0.8, 0.8)}
    assert table["thermal_joule_scale"].mode == "startup"


@pytest.mark.parametrize("name", sorted(THERMAL_TERMS))
def test_a_thermal_term_sets_only_its_factor_of_the_selected_robots(name: str) -> None:
    from legged_thermal.thermal import ThermalNetwork, load_thermal_params

    network = ThermalNetwork(load_thermal_params(), 3, "cpu")
    term_class = RANDOMISATION_TERMS.get(name)
    term = term_class(name, term_class.Params(enabled=True), torch.device("cpu"), seed=0)
    samples = term(SimpleNamespace(num_envs=3, device=torch.device("cpu"), thermal=network), MASK)
    parameter, (lo, hi) = THERMAL_TERMS[name]
    assert samples.shape == (3, 12) and lo <= samples.min() and samples.max() <= hi
    assert len(samples.unique()) == 36  # per robot and motor
    for factor, values in network.env_parameters.items():
        if factor == parameter:  # robots 0 and 2 took their samples, robot 1 keeps the model's motors
            assert torch.equal(values[MASK], samples[MASK].double()) and torch.all(values[1] == 1.0)
        else:
            assert torch.all(values == 1.0), factor


def test_thermal_factors_must_be_positive() -> None:
    override = "randomisation.thermal_joule_scale.range=[0.0, 1.0]"
    expected = r"thermal_joule_scale\.range: expected factors > 0, got \[0\.0, 1\.0\]"
    with pytest.raises(ConfigError, match=expected):
        build(TaskConfig, TASKS.get("a1_thermal").files(), [override])
