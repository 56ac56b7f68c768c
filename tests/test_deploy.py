"""The deployment's parts without a robot: the observation from policy.json against the env's own, joint
order, the spec's checks, the limits and the safety monitor's triggers, the policy runtimes."""

from __future__ import annotations

import copy
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from legged_thermal.deploy import safety
from legged_thermal.deploy.observation import (
    ROBOT_JOINTS,
    DeploySpec,
    ObservationBuilder,
    PolicySpecError,
    RobotState,
    projected_gravity,
)
from legged_thermal.learning.checkpoint import to_json_value
from legged_thermal.resources import shipped_policy

POLICY = shipped_policy("a1_thermal")
SPEC = json.loads(POLICY.with_name("policy.json").read_text())


def state_of(env: object, temperature: np.ndarray) -> RobotState:
    """The robot's state as the SDK would report it, from env 0's simulator (its joint order is the SDK's)."""
    sim = env.sim
    x, y, z, w = sim.base_quat[0].tolist()
    return RobotState(
        quaternion_wxyz=np.array([w, x, y, z]),
        gyroscope=sim.base_ang_vel_b[0].double().numpy(),
        joint_pos=sim.joint_pos[0].double().numpy(),
        joint_vel=sim.joint_vel[0].double().numpy(),
        joint_torque=sim.joint_torque[0].double().numpy(),
        motor_temperature=temperature,
        tick=1,
    )


def test_observation_equals_the_envs_through_policy_json() -> None:
    from legged_thermal.eval.scenario import Scenario, make_env

    scenario = Scenario(num_envs=1, backend="mujoco", command=(0.7, -0.2, 0.4))
    env = make_env("a1_thermal", scenario, "cpu", extra=["env.observations.noise=false"])
    assert list(env.sim.joint_names) == list(ROBOT_JOINTS)
    document = json.loads(json.dumps(to_json_value(env.policy_spec())))  # what policy.json holds
    builder = ObservationBuilder(DeploySpec.from_json(document))
    generator = torch.Generator().manual_seed(0)

    def reported() -> np.ndarray:  # the motors report whole degrees
        return torch.round(env.reported_temperature[0]).double().numpy()

    obs = builder.update(state_of(env, reported()), env.commands[0].numpy(), env.actions[0].numpy())
    np.testing.assert_allclose(obs, env.get_observations()["policy"][0].numpy(), atol=1e-6)
    for _ in range(12):
        # temperatures that differ per motor, so that their order is checked too
        env.reported_temperature[:] = 30.0 + 30.0 * torch.rand(1, 12, generator=generator)
        env.step(0.5 * torch.randn(1, 12, generator=generator))
        obs = builder.update(state_of(env, reported()), env.commands[0].numpy(), env.actions[0].numpy())
        np.testing.assert_allclose(obs, env.get_observations()["policy"][0].numpy(), atol=1e-5)


def permuted_spec(order: list[int]) -> dict:
    """SPEC with its joints in ``order`` (indices into the SDK's order) and every per-joint entry moved."""
    spec = copy.deepcopy(SPEC)
    spec["joint_names"] = [SPEC["joint_names"][k] for k in order]
    spec["default_joint_pos"] = [SPEC["default_joint_pos"][k] for k in order]
    for key in ("obs_offset", "obs_scale", "obs_names"):
        head, joints = SPEC[key][:9], SPEC[key][9:]
        spec[key] = head + [joints[12 * g + k] for g in range(4) for k in order]
    return spec


def test_joint_order_maps_to_the_robots() -> None:
    state = RobotState(
        quaternion_wxyz=np.array([1.0, 0.0, 0.0, 0.0]),
        gyroscope=np.zeros(3),
        joint_pos=np.arange(12) * 0.1,
        joint_vel=np.arange(12) * 1.0,
        joint_torque=np.zeros(12),
        motor_temperature=40.0 + np.arange(12),
        tick=1,
    )
    order = [3, 4, 5, 0, 1, 2, 9, 10, 11, 6, 7, 8]  # left and right legs swapped
    plain, swapped = DeploySpec.from_json(SPEC), DeploySpec.from_json(permuted_spec(order))
    assert swapped.joint_names[0] == "FL_hip" and list(swapped.robot_index) == order
    command, action = np.array([0.5, 0.0, 0.1]), np.linspace(-1.0, 1.0, 12)
    frame = ObservationBuilder(plain).frame(state, command, action)
    frame_swapped = ObservationBuilder(swapped).frame(state, command, action[order])
    for g in range(3):  # joint pos, vel, temperature: the same robot joint at the permuted place
        block = slice(9 + 12 * g, 21 + 12 * g)
        np.testing.assert_allclose(frame_swapped[block], frame[block][order])
    # FL_hip's value of joint_pos: (0.3 - 0.1) * 1 in both orders
    assert frame_swapped[9] == pytest.approx(0.3 - 0.1) == frame[12]
    # an action in the policy's order lands on the robot's motor of the same name
    targets = swapped.joint_targets(action[order])
    np.testing.assert_allclose(targets, plain.joint_targets(action))
    assert targets[3] == pytest.approx(0.1 + 0.25 * action[3])  # FL_hip: default +0.1


def test_history_is_newest_first_and_filled_at_start() -> None:
    spec = DeploySpec.from_json(SPEC)
    builder = ObservationBuilder(spec)
    state = RobotState(
        np.array([1.0, 0, 0, 0]), np.zeros(3), np.zeros(12), np.zeros(12), np.zeros(12), np.zeros(12), 1
    )
    first = builder.update(state, np.array([1.0, 0.0, 0.0]), np.zeros(12))
    assert first.shape == (342,) and all(first[57 * k] == 2.0 for k in range(6))  # v_x 1 x scale 2
    second = builder.update(state, np.array([0.5, 0.0, 0.0]), np.zeros(12))
    assert second[0] == 1.0 and second[57] == 2.0 and second[57 * 5] == 2.0


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        (lambda s: s.pop("kp"), "lacks kp"),
        (lambda s: s.update(obs_scale=s["obs_scale"][:-1]), "obs_scale has 56 entries; expected 57"),
        (lambda s: s["obs_layout"].append({"name": "height_scan", "size": 187}), "'height_scan' is unknown"),
        (lambda s: s["obs_layout"][1].update(size=4), "'base_ang_vel' has size 4; expected 3"),
        (lambda s: s["joint_names"].__setitem__(0, "FR_abad"), "FR_abad"),
        (lambda s: s.update(history_order="random"), "history_order = 'random'"),
        (lambda s: s.update(kd=float("nan")), "kd = nan: expected a finite number"),
        (lambda s: s.update(obs_dim=57), "obs_dim 57"),
    ],
)
def test_spec_errors_name_the_key(edit, needle: str) -> None:
    spec = copy.deepcopy(SPEC)
    edit(spec)
    with pytest.raises(PolicySpecError, match=None) as error:
        DeploySpec.from_json(spec, "p/policy.json")
    assert needle in str(error.value) and str(error.value).startswith("p/policy.json: ")


def test_projected_gravity_of_a_roll() -> None:
    angle = 0.3  # about x: gravity in the body frame tilts towards +y
    quat = np.array([math.cos(angle / 2), math.sin(angle / 2), 0.0, 0.0])
    np.testing.assert_allclose(projected_gravity(quat), [0.0, -math.sin(angle), -math.cos(angle)], atol=1e-12)


def state_with(**values: np.ndarray) -> RobotState:
    base = {
        "quaternion_wxyz": np.array([1.0, 0.0, 0.0, 0.0]),
        "gyroscope": np.zeros(3),
        "joint_pos": np.zeros(12),
        "joint_vel": np.zeros(12),
        "joint_torque": np.zeros(12),
        "motor_temperature": np.full(12, 40.0),
        "tick": 1,
    }
    return RobotState(**{**base, **values})


def test_limit_targets_closed_form() -> None:
    dq = np.zeros(12)
    dq[1] = 2.0
    state = state_with(joint_vel=dq)
    targets = np.zeros(12)
    targets[0], targets[1], targets[2] = 5.0, 5.0, -5.0
    out = safety.limit_targets(targets, state, kp=20.0, kd=0.5, torque_limit=40.0, margin=0.4)
    # hip: the torque band (33.5 / 20 = 1.675 rad) and the range 0.802851 + 0.4: the range wins
    assert out[0] == pytest.approx(0.802851 + 0.4)
    # thigh at dq = 2: the band is shifted by kd dq / kp = 0.05 rad
    assert out[1] == pytest.approx(1.675 + 0.05)
    # calf below its range's low end -2.69653 by more than the margin: the band (-1.675) wins first
    assert out[2] == pytest.approx(-1.675)
    assert out[5] == pytest.approx(-0.916298 + 0.4)  # FL calf: a target of 0 is above the range
    torque = 20.0 * (out - state.joint_pos) - 0.5 * state.joint_vel
    assert np.abs(torque).max() <= safety.MOTOR_TORQUE_LIMIT + 1e-9


def test_safety_monitor_triggers() -> None:
    monitor = safety.SafetyMonitor(safety.SafetyConfig(), control_period_s=0.02, t_max_C=60.0)

    def standing(**values: np.ndarray) -> RobotState:
        return state_with(**{"joint_pos": np.array([0.0, 0.8, -1.5] * 4), **values})

    ok = standing()
    assert monitor.check_state(ok, age_s=0.04) is None  # two periods: still fine
    assert monitor.check_state(ok, age_s=0.0401) == safety.STALE_STATE
    for degrees, expected in ((59.0, None), (61.0, safety.FALL)):
        angle = math.radians(degrees)
        quat = np.array([math.cos(angle / 2), 0.0, math.sin(angle / 2), 0.0])
        assert monitor.check_state(standing(quaternion_wxyz=quat), 0.0) == expected
    fast = np.zeros(12)
    fast[7] = 24.5
    assert monitor.check_state(standing(joint_vel=fast), 0.0) == safety.JOINT_SPEED
    hot = np.full(12, 40.0)
    hot[11] = 57.0
    assert monitor.check_state(standing(motor_temperature=hot), 0.0) is None
    hot[11] = 58.0  # T_max 60 less the 2 C margin
    assert monitor.check_state(standing(motor_temperature=hot), 0.0) == safety.OVERHEAT
    assert monitor.check_policy(0.03) is None and monitor.check_policy(0.05) == safety.POLICY_STALLED


def test_damping_command_has_no_position_loop() -> None:
    command = safety.damping_command(3.0)
    assert command.damping and (command.q == safety.POS_STOP).all() and (command.kd == 3.0).all()


def test_torch_and_onnx_runtimes_agree(tmp_path: Path) -> None:
    pytest.importorskip("onnxruntime")
    from legged_thermal.deploy.inference import load_policy_function

    for name in ("policy.pt", "policy.json"):
        shutil.copy(POLICY.with_name(name), tmp_path / name)
    module = torch.jit.load(str(POLICY))
    torch.onnx.export(
        module,
        (torch.zeros(1, 342),),
        str(tmp_path / "policy.onnx"),
        input_names=["obs_history"],
        output_names=["actions"],
        opset_version=18,
        dynamo=False,
    )
    torch_policy = load_policy_function(tmp_path / "policy.pt", "torch", 342)
    onnx_policy = load_policy_function(tmp_path / "policy.pt", "onnx", 342)
    obs = np.random.default_rng(0).normal(size=342).astype(np.float32)
    np.testing.assert_allclose(onnx_policy(obs), torch_policy(obs), atol=1e-4)
    with pytest.raises(Exception, match="does not take the 57 inputs"):
        load_policy_function(tmp_path / "policy.pt", "torch", 57)


def test_robot_governor_keeps_under_the_overheat_threshold_and_lies_down_at_it() -> None:
    """The robot's governor: T_max is the controller's overheat threshold; cool motors keep the command,
    a reading past it (a motor surely within the emergency margin) lies the robot down at the next
    decision."""
    from legged_thermal.deploy.governing import robot_governor
    from legged_thermal.thermal.governor import GovernorConfig

    config = GovernorConfig()
    governor = robot_governor(POLICY, safety.SafetyConfig(temperature_margin_C=2.0), config)
    assert governor.governor.t_max == SPEC["t_max_C"] - 2.0 and governor.rest == config.rest
    tau, speed = np.full(12, 3.0), np.full(12, 5.0)
    scales = [governor.update(np.full(12, 35.0), tau, speed) for _ in range(25)]
    assert scales == [1.0] * 25 and not governor.lying
    hot = np.full(12, SPEC["t_max_C"] - 1.0)  # whole degrees, as the A1 reads them: at least 58.5 C
    scales = [governor.update(hot, tau, speed) for _ in range(5)]  # one decision: 0.1 s, 5 periods
    assert governor.lying and scales[-1] == 0.0
