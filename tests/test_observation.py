"""The observation table: every block read on both sides, the shipped policies' layout, the sensor's lag
and quantum, and a new block added as one entry that the env, the export and the controller agree on."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from learning_fakes import small_cfg
from test_deploy import state_of

from legged_thermal.deploy.observation import (
    ROBOT_READERS,
    DeploySpec,
    ObservationBuilder,
    load_deploy_spec,
)
from legged_thermal.envs.observations import SIM_READERS, FrameBuilder
from legged_thermal.learning.export import export_policy
from legged_thermal.learning.runner import make_runner
from legged_thermal.resources import resource_path
from legged_thermal.sim.observation import (
    JOINTS,
    OBSERVATION_TABLE,
    FirstOrderLag,
    ObservationBlock,
    quantise,
)


def test_every_block_has_a_reader_on_both_sides() -> None:
    names = set(OBSERVATION_TABLE.names())
    assert set(SIM_READERS) == names, "simulator readers (envs/observations.py) differ from the table"
    assert set(ROBOT_READERS) == names, "robot readers (deploy/observation.py) differ from the table"


def test_a_missing_reader_is_an_error(monkeypatch: pytest.MonkeyPatch) -> None:
    from legged_thermal.envs.config import ObservationConfig

    monkeypatch.delitem(SIM_READERS, "joint_vel")
    with pytest.raises(KeyError, match="joint_vel"):
        FrameBuilder(ObservationConfig(), torch.zeros(12), "cpu")
    spec = json.loads((resource_path() / "policies" / "a1_thermal" / "policy.json").read_text())
    monkeypatch.delitem(ROBOT_READERS, "last_action")
    with pytest.raises(KeyError, match="last_action"):
        ObservationBuilder(DeploySpec.from_json(spec))


@pytest.mark.parametrize("task", ["a1_baseline", "a1_thermal", "a1_thermal_adaptive"])
def test_shipped_layouts_are_the_tables(task: str) -> None:
    spec = json.loads((resource_path() / "policies" / task / "policy.json").read_text())
    assert spec["obs_layout"] == OBSERVATION_TABLE.layout()
    assert spec["obs_names"] == OBSERVATION_TABLE.entry_names()
    assert spec["obs_frame_dim"] == OBSERVATION_TABLE.frame_dim == 57


def test_lag_and_quantum_on_torch_and_numpy() -> None:
    lag = FirstOrderLag(time_constant_s=1.0, dt=0.02)
    assert lag.alpha == pytest.approx(1.0 - math.exp(-0.02))
    assert FirstOrderLag(time_constant_s=0.0, dt=0.02).alpha == 1.0
    reading_t, reading_n = torch.full((2,), 30.0, dtype=torch.float64), np.full(2, 30.0)
    for _ in range(50):
        lag.update(reading_t, torch.tensor([40.0, 50.0], dtype=torch.float64))
        lag.update(reading_n, np.array([40.0, 50.0]))
    np.testing.assert_array_equal(reading_t.numpy(), reading_n)
    np.testing.assert_allclose(reading_n, 30.0 + np.array([10.0, 20.0]) * (1.0 - math.exp(-1.0)))
    values = np.array([40.4, 40.5, 41.5, -0.6])
    np.testing.assert_array_equal(quantise(values, 1.0), [40.0, 40.0, 42.0, -1.0])  # half to even
    assert torch.equal(quantise(torch.from_numpy(values), 1.0), torch.from_numpy(quantise(values, 1.0)))
    assert quantise(values, 0.0) is values


TORQUE = ObservationBlock(
    "joint_torque",
    JOINTS,
    scale=0.1,
    offset=1.0,
    clip=0.8,
    quantum="temperature_quantum",
    quantum_key="torque_quantum_Nm",
)
"""A block for the test: the motors' torque [N m] in whole N m, offset, scaled and clipped."""


def test_a_new_block_is_one_entry(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    from legged_thermal.eval.scenario import Scenario, make_env

    monkeypatch.setattr(OBSERVATION_TABLE, "blocks", (*OBSERVATION_TABLE.blocks, TORQUE))
    monkeypatch.setitem(SIM_READERS, "joint_torque", lambda env: env.sim.joint_torque)
    monkeypatch.setitem(ROBOT_READERS, "joint_torque", lambda r: r.joints(r.state.joint_torque))

    scenario = Scenario(num_envs=1, backend="mujoco", command=(0.6, 0.0, 0.2))
    env = make_env("a1_thermal", scenario, "cpu", extra=["env.observations.noise=false"])
    assert env.frame_dim == 69 and env.get_observations()["policy"].shape == (1, 6 * 69)
    # The export: policy.json carries the new block, its names, offset, scale and quantum.
    actor = make_runner(env, small_cfg(), None).alg.get_policy()
    _, spec = load_deploy_spec(export_policy(actor, env.policy_spec(), tmp_path))
    document = json.loads((tmp_path / "policy.json").read_text())
    assert document["obs_layout"][-1] == {"name": "joint_torque", "size": 12}
    assert document["obs_names"][57] == "joint_torque/FR_hip" and document["torque_quantum_Nm"] == 1.0
    assert spec.blocks[-1] == ("joint_torque", 12) and spec.quanta["joint_torque"] == 1.0
    np.testing.assert_allclose(spec.offset[57:], 1.0)
    np.testing.assert_allclose(spec.scale[57:], 0.1)

    # The controller's frames are the env's, the new block read from the robot's torque.
    builder = ObservationBuilder(spec)
    generator = torch.Generator().manual_seed(0)
    clipped = False
    for step in range(8):
        if step:
            env.step(0.5 * torch.randn(1, 12, generator=generator))
        reported = torch.round(env.reported_temperature[0]).double().numpy()
        obs = builder.update(state_of(env, reported), env.commands[0].numpy(), env.actions[0].numpy())
        np.testing.assert_allclose(obs, env.get_observations()["policy"][0].numpy(), atol=1e-5)
        torque = env.get_observations()["policy"][0, 57:69]
        expected = torch.clamp((torch.round(env.sim.joint_torque[0]) - 1.0) * 0.1, -0.8, 0.8)
        torch.testing.assert_close(torque, expected)
        clipped |= bool((torque.abs() == 0.8).any())
    assert clipped, "no torque reached the clip: the test does not check it"
