"""The sim-to-sim check: the plain-MuJoCo backend loads MuJoCo Menagerie's A1 as its README says, drives
it with the controller of ``policy.json``, a shipped policy runs on it, and the CLI reports the endurance
result (CPU)."""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np
import pytest
import torch

from legged_thermal.cli import policy_path
from legged_thermal.eval.scenario import load_policy_for_eval, rollout
from legged_thermal.eval.sim2sim import ROBOT
from legged_thermal.eval.sim2sim import main as sim2sim_main
from legged_thermal.learning.export import read_policy_spec
from legged_thermal.resources import resource_path
from legged_thermal.scenario.config import Scenario, controller_overrides
from legged_thermal.sim import SimConfig, make_sim
from legged_thermal.sim.mujoco import MujocoA1Sim
from legged_thermal.sim.robot import FOOT_NAMES, THIGH_NAMES

MENAGERIE = resource_path("robots", "a1_menagerie", "a1.xml")
# Published in Menagerie's unitree_a1/a1.xml (commit 1b428b08bb26): link masses [kg], armature [kg m^2]
# and friction loss [N m] of every joint.
MENAGERIE_MASS = {"trunk": 4.713, "hip": 0.696, "thigh": 1.013, "calf": 0.226}
MENAGERIE_ARMATURE = 0.01
MENAGERIE_FRICTIONLOSS = 0.2
PAYLOAD = 3.0  # [kg], the endurance scenario's


def menagerie_env(num_envs: int = 1, vx: float = 1.0, policy: str = "a1_thermal") -> tuple[Any, Any, dict]:
    """(env, policy, spec) of a shipped policy on the independent model, as the sim2sim CLI builds it."""
    source, spec = read_policy_spec(policy_path(policy))
    scenario = Scenario(num_envs=num_envs, backend="mujoco", robot=ROBOT, command=(vx, 0.0, 0.0))
    env, module, _ = load_policy_for_eval(source, scenario, "cpu", extra=controller_overrides(spec))
    return env, module, spec


@pytest.fixture(scope="module")
def loaded() -> tuple[Any, Any, dict]:
    return menagerie_env()


def test_joints_in_the_policy_order(loaded: tuple[Any, Any, dict]) -> None:
    env, _, spec = loaded
    m = env.sim.model
    assert env.sim.joint_names == spec["joint_names"]
    model_joints = [m.joint(j).name for j in range(1, m.njnt)]
    assert model_joints == [f"{name}_joint" for name in spec["joint_names"]]  # Menagerie's names
    assert m.jnt_qposadr[1:].tolist() == list(range(7, 19))
    torch.testing.assert_close(env.sim.default_joint_pos, torch.tensor(spec["default_joint_pos"]))


def test_controller_from_the_policy_json(loaded: tuple[Any, Any, dict]) -> None:
    env, _, spec = loaded
    cfg = env.sim.cfg
    assert (cfg.kp, cfg.kd, cfg.torque_limit) == (spec["kp"], spec["kd"], spec["torque_limit_Nm"])
    assert env.sim.model.opt.timestep == spec["sim_dt_s"]
    assert cfg.decimation * cfg.sim_dt == pytest.approx(spec["control_period_s"])
    assert env.cfg.env.action_scale == spec["action_scale"]


def test_masses_limits_and_passive_joints_are_menagerie_s(loaded: tuple[Any, Any, dict]) -> None:
    env, _, _ = loaded
    m, source = env.sim.model, mujoco.MjModel.from_xml_path(str(MENAGERIE))
    for i in range(1, m.nbody):
        name = m.body(i).name
        expected = MENAGERIE_MASS[name.split("_")[-1]] + (PAYLOAD if name == "trunk" else 0.0)
        assert m.body_mass[i] == pytest.approx(expected, abs=1e-9), name
    torch.testing.assert_close(
        env.sim.joint_limits, torch.as_tensor(source.jnt_range[1:], dtype=torch.float32)
    )
    # The project's model has damping 0.01, no friction loss, 9 colliders and pyramidal cones. The file's
    # damping (1-2 N m s/rad) is its servos' derivative term, deleted with them.
    np.testing.assert_array_equal(m.dof_damping, 0.0)
    np.testing.assert_allclose(m.dof_armature[6:], MENAGERIE_ARMATURE)
    np.testing.assert_allclose(m.dof_frictionloss[6:], MENAGERIE_FRICTIONLOSS)
    assert m.ngeom == source.ngeom + 1  # the ground added
    assert m.nu == 0  # Menagerie's position servos deleted: the project's PD drives the joints
    assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC and m.opt.impratio == 100.0
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER


def test_contact_slots_by_body(loaded: tuple[Any, Any, dict]) -> None:
    env, _, _ = loaded
    m, slots = env.sim.model, env.sim._geom_slot
    counts = np.bincount(slots[slots >= 0], minlength=9).tolist()
    assert counts == [3] * 4 + [8] + [3] * 4  # calf capsules + foot; trunk's 8; thighs' 3 each
    for slot, name in enumerate(FOOT_NAMES):
        foot = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)
        assert slots[foot] == slot


def test_the_project_model_keeps_its_slots_and_fast_path() -> None:
    sim = MujocoA1Sim(SimConfig(), 1)
    m = sim.model
    named = {
        mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n): s
        for s, n in enumerate([*FOOT_NAMES, "trunk", *THIGH_NAMES])
    }
    assert {g: int(sim._geom_slot[g]) for g in np.flatnonzero(sim._geom_slot >= 0)} == named
    assert sim._pyramid3


@pytest.mark.parametrize("vx", [0.0, 1.0])
def test_a_shipped_policy_stands_and_walks_for_2_s(vx: float) -> None:
    """No robot falls and the state stays finite, standing and at 1 m/s (with Menagerie's servo damping of
    1-2 N m s/rad left on the joints, the shipped policies fell within 1.5 s at 1 m/s)."""
    env, policy, _ = menagerie_env(num_envs=2, vx=vx)
    falls = []

    def on_step(step: int, obs: Any, dones: torch.Tensor, extras: dict) -> bool:
        assert torch.isfinite(obs["policy"]).all() and torch.isfinite(env.sim.base_pos).all()
        falls.append(bool((dones & ~extras["time_outs"]).any()))
        return False

    rollout(env, policy, round(2.0 / env.dt), on_step)
    assert len(falls) == 100
    assert not any(falls)
    assert (env.sim.base_height > env.cfg.env.terminations.min_base_height).all()


def test_newton_refuses_another_model() -> None:
    with pytest.raises(ValueError, match=re.escape("sim.robot='a1_menagerie'")):
        make_sim("newton", SimConfig(robot=ROBOT), 1, "cpu", seed=0)
    with pytest.raises(ValueError, match=re.escape("SimConfig.robot")):
        SimConfig(robot="go1")


def test_cli_reports_the_endurance_keys_and_the_model(capsys: pytest.CaptureFixture[str]) -> None:
    args = ["--policy", "a1_thermal", "--minutes", "0.05", "--num-envs", "1", "--json"]
    assert sim2sim_main([*args, "--condition", "joule_scale=1.5,ambient=30"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["scenario"]["joule_scale"] == 1.5 and result["scenario"]["ambient_C"] == 30.0
    for key in ("minutes_to_protection", "falls", "hottest_motor", "max_temperature_C", "vx_error_mean"):
        assert key in result, key
    assert result["backend"] == "mujoco" and result["scenario"]["robot"] == ROBOT
    assert result["model"] == {"robot": ROBOT, "mjcf": "robots/a1_menagerie/a1.xml"}


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--policy", "no_such_policy"], "--policy 'no_such_policy'"),
        (["--minutes", "0"], "--minutes: expected a number > 0, got '0'"),
        (["--num-envs", "-1"], "--num-envs: expected an integer >= 1, got '-1'"),
        (["--condition", "joule_scale=0"], "--condition: joule_scale: expected a number > 0, got '0'"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(
    args: list[str], message: str, exit_status: Callable, capsys: pytest.CaptureFixture[str]
) -> None:
    assert exit_status(sim2sim_main, args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err
