"""Every reward term against hand-computed values on crafted tensors, and the manager's bookkeeping."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

from legged_thermal.rewards import REWARD_TERMS, RewardManager, StepData
from legged_thermal.thermal.cbf import CBFConfig

PAPER_TERMS = [
    "track_lin_vel_xy_exp",
    "track_ang_vel_z_exp",
    "lin_vel_z_l2",
    "ang_vel_xy_l2",
    "flat_orientation_l2",
    "joint_acc_l2",
    "termination",
    "base_height_l2",
    "foot_clearance",
    "action_rate_l2",
    "action_smoothness_l2",
    "motor_temperature_cbf",
]


def make_data(n: int = 2, **changes: object) -> StepData:
    zeros = lambda *s: torch.zeros(n, *s)  # noqa: E731
    data = StepData(
        command=zeros(3),
        base_lin_vel_b=zeros(3),
        base_ang_vel_b=zeros(3),
        projected_gravity_b=torch.tensor([[0.0, 0.0, -1.0]]).repeat(n, 1),
        base_height=torch.full((n,), 0.30),
        joint_pos=zeros(12),
        joint_vel=zeros(12),
        joint_acc=zeros(12),
        joint_torque=zeros(12),
        actions=zeros(12),
        prev_actions=zeros(12),
        prev_prev_actions=zeros(12),
        foot_pos_b=torch.full((n, 4, 3), -0.2),
        foot_vel_w=zeros(4, 3),
        foot_contact=torch.ones(n, 4, dtype=torch.bool),
        foot_air_time=zeros(4),
        motor_temperature=torch.full((n, 12), 40.0),
        motor_dTdt=zeros(12),
        terminated=torch.zeros(n, dtype=torch.bool),
        gamma_T=0.35,
        barrier=CBFConfig(),
    )
    return dataclasses.replace(data, **changes)


def term(name: str, **params: float):
    cls = REWARD_TERMS.get(name)
    return cls(cls.Params(weight=1.0, **params))


def test_paper_terms_are_registered() -> None:
    assert set(PAPER_TERMS) <= set(REWARD_TERMS.names())


def test_tracking_kernels() -> None:
    data = make_data(command=torch.tensor([[1.0, 0.0, 0.5], [0.0, 0.0, 0.0]]))
    data = dataclasses.replace(data, base_lin_vel_b=torch.tensor([[0.5, 0.5, 9.0], [0.0, 0.0, 0.0]]))
    lin = term("track_lin_vel_xy_exp", sigma=0.25)(data)
    assert lin[0].item() == pytest.approx(math.exp(-(0.25 + 0.25) / 0.25))
    assert lin[1].item() == pytest.approx(1.0)
    ang = term("track_ang_vel_z_exp", sigma=0.25)(data)
    assert ang[0].item() == pytest.approx(math.exp(-0.25 / 0.25))


def test_penalties() -> None:
    data = make_data(
        base_lin_vel_b=torch.tensor([[0.0, 0.0, 0.3], [0.0, 0.0, 0.0]]),
        base_ang_vel_b=torch.tensor([[0.1, -0.2, 5.0], [0.0, 0.0, 0.0]]),
        projected_gravity_b=torch.tensor([[0.6, 0.0, -0.8], [0.0, 0.0, -1.0]]),
        base_height=torch.tensor([0.25, 0.30]),
        joint_acc=torch.full((2, 12), 10.0),
        terminated=torch.tensor([True, False]),
    )
    assert term("lin_vel_z_l2")(data).tolist() == pytest.approx([0.09, 0.0])
    assert term("ang_vel_xy_l2")(data).tolist() == pytest.approx([0.05, 0.0])
    assert term("flat_orientation_l2")(data).tolist() == pytest.approx([0.36, 0.0])
    assert term("joint_acc_l2")(data).tolist() == pytest.approx([1200.0, 1200.0])
    assert term("termination")(data).tolist() == [1.0, 0.0]
    assert term("base_height_l2", target=0.30)(data).tolist() == pytest.approx([0.0025, 0.0])


def test_torques_l2_sums_the_selected_joints() -> None:
    torque = torch.arange(24.0).reshape(2, 12)
    data = make_data(joint_torque=torque)
    assert term("torques_l2")(data).tolist() == pytest.approx(torque.square().sum(1).tolist())
    calves = [2.0**2 + 5.0**2 + 8.0**2 + 11.0**2, 14.0**2 + 17.0**2 + 20.0**2 + 23.0**2]
    assert term("torques_l2", joints=(2, 5, 8, 11))(data).tolist() == pytest.approx(calves)
    # Standing only: robot 0 is asked to stand (0.05 m/s, 0.1 rad/s: within 0.1), robot 1 to turn.
    standing = make_data(joint_torque=torque, command=torch.tensor([[0.03, 0.04, 0.1], [0.0, 0.0, 0.2]]))
    effort = term("torques_l2", max_command=0.1)(standing).tolist()
    assert effort == pytest.approx([torque[0].square().sum().item(), 0.0])
    with pytest.raises(ValueError, match=r"max_command = -0.1: expected >= 0"):
        term("torques_l2", max_command=-0.1)


def test_foot_clearance_weights_height_error_by_foot_speed() -> None:
    foot_pos = torch.full((2, 4, 3), -0.2)
    foot_pos[0, 0, 2] = -0.3  # FR foot 10 cm below the target, moving at 0.5 m/s
    foot_pos[0, 1, 2] = -0.25  # FL 5 cm below, standing still: no penalty
    foot_vel = torch.zeros(2, 4, 3)
    foot_vel[0, 0] = torch.tensor([0.3, 0.4, 2.0])  # vertical speed does not count
    data = make_data(foot_pos_b=foot_pos, foot_vel_w=foot_vel)
    assert term("foot_clearance", target=-0.2)(data).tolist() == pytest.approx([0.01 * 0.5, 0.0])


def test_action_rate_and_smoothness() -> None:
    a, a1, a2 = torch.full((1, 12), 1.0), torch.full((1, 12), 0.5), torch.full((1, 12), 0.5)
    data = make_data(n=1, actions=a, prev_actions=a1, prev_prev_actions=a2)
    assert term("action_rate_l2")(data).item() == pytest.approx(12 * 0.25)
    assert term("action_smoothness_l2")(data).item() == pytest.approx(12 * 0.25)  # 1 - 1 + 0.5 = 0.5


@pytest.mark.parametrize(
    ("temperature", "dTdt_K_per_min", "expected_per_motor"),
    [
        (40.0, 1.0, 0.0),  # below the band: T_clip = 55, barrier = -1 + 0.35 * 5 = 0.75 >= 0
        (40.0, 3.0, -1.25),  # below the band but heating fast: -3 + 1.75
        (58.0, 1.0, -0.3),  # inside: -1 + 0.35 * 2 = -0.3
        (58.0, -2.0, 0.0),  # inside, cooling: satisfied
        (70.0, -1.0, -0.75),  # above: T_clip = 65, 1 + 0.35 * (-5) = -0.75
        (70.0, -2.0, 0.0),  # above, cooling fast enough: 2 - 1.75 = 0.25
    ],
)
def test_motor_temperature_cbf(temperature: float, dTdt_K_per_min: float, expected_per_motor: float) -> None:
    data = make_data(
        n=1,
        motor_temperature=torch.full((1, 12), temperature),
        motor_dTdt=torch.full((1, 12), dTdt_K_per_min / 60.0),
    )
    assert (data.barrier.t_max, data.barrier.t_clip_min, data.barrier.t_clip_max) == (60.0, 55.0, 65.0)
    value = term("motor_temperature_cbf")(data)
    assert value.item() == pytest.approx(12 * expected_per_motor, abs=1e-5)


def test_motor_temperature_cbf_reads_the_band_of_the_step_data() -> None:
    # a1_thermal_adaptive's lower clip 35 C: at 40 C heating by 3 K/min, -3 + 0.35 * (60 - 40) = 4 >= 0
    data = make_data(n=1, motor_dTdt=torch.full((1, 12), 3.0 / 60.0), barrier=CBFConfig(t_clip_min=35.0))
    assert term("motor_temperature_cbf")(data).item() == pytest.approx(0.0)
    # T_max 50 C, band [45, 55]: at 40 C (clipped to 45) heating by 3 K/min, -3 + 0.35 * 5 = -1.25
    data = dataclasses.replace(data, barrier=CBFConfig(t_max=50.0, t_clip_min=45.0, t_clip_max=55.0))
    assert term("motor_temperature_cbf")(data).item() == pytest.approx(12 * -1.25, abs=1e-5)


def test_manager_scales_skips_zero_weights_and_sums_episodes() -> None:
    table = {
        "termination": REWARD_TERMS.get("termination").Params(weight=-200.0),
        "lin_vel_z_l2": REWARD_TERMS.get("lin_vel_z_l2").Params(weight=0.0),
        "base_height_l2": REWARD_TERMS.get("base_height_l2").Params(weight=-1.0, target=0.3),
    }
    manager = RewardManager(table, num_envs=2, dt=0.02, device=torch.device("cpu"))
    assert list(manager.terms) == ["termination", "base_height_l2"]
    data = make_data(terminated=torch.tensor([True, False]), base_height=torch.tensor([0.3, 0.2]))
    total = manager.compute(data)
    assert total.tolist() == pytest.approx([-200.0 * 0.02, -1.0 * 0.01 * 0.02])
    manager.compute(data)
    log = manager.reset(torch.tensor([False, True]), episode_length_s=1.0)
    assert log["episode_reward/base_height_l2"].item() == pytest.approx(2 * -0.0002)
    assert manager.episode_sums["base_height_l2"].tolist() == pytest.approx([0.0, 0.0])
    assert manager.episode_sums["termination"].tolist() == pytest.approx([-8.0, 0.0])
    # A step without resets repeats the last means (no NaN of an empty mean), and leaves the sums.
    none = manager.reset(torch.tensor([False, False]), episode_length_s=1.0)
    assert {k: v.item() for k, v in none.items()} == {k: v.item() for k, v in log.items()}
    assert manager.episode_sums["termination"].tolist() == pytest.approx([-8.0, 0.0])
    # The mean is over the reset envs only, per second of episode.
    manager.compute(data)
    both = manager.reset(torch.tensor([True, True]), episode_length_s=2.0)
    assert both["episode_reward/termination"].item() == pytest.approx((-12.0 + 0.0) / 2 / 2.0)
    assert both["episode_reward/base_height_l2"].item() == pytest.approx((0.0 - 0.0002) / 2 / 2.0)
    assert log["episode_reward/base_height_l2"].item() == pytest.approx(2 * -0.0002)  # not overwritten
    assert "termination" in manager.table()


def test_only_positive_clips_the_total_before_the_termination_penalty() -> None:
    table = {
        "termination": REWARD_TERMS.get("termination").Params(weight=-200.0),
        "track_lin_vel_xy_exp": REWARD_TERMS.get("track_lin_vel_xy_exp").Params(weight=1.0, sigma=0.25),
        "base_height_l2": REWARD_TERMS.get("base_height_l2").Params(weight=-100.0, target=0.3),
    }
    # env 0: perfect tracking (exp(0) = 1), 0.1 m too low, failed; env 1: the same, 0.05 m low, alive
    data = make_data(
        terminated=torch.tensor([True, False]),
        base_height=torch.tensor([0.2, 0.25]),
        command=torch.zeros(2, 3),
        base_lin_vel_b=torch.zeros(2, 3),
    )
    dt = 0.02
    plain = RewardManager(table, num_envs=2, dt=dt, device=torch.device("cpu")).compute(data)
    clipped = RewardManager(table, num_envs=2, dt=dt, device=torch.device("cpu"), only_positive=True)
    total = clipped.compute(data)
    # tracking 1 * dt, height -100 * 0.01 * dt and -100 * 0.0025 * dt, termination -200 * dt
    assert plain.tolist() == pytest.approx([(1.0 - 1.0 - 200.0) * dt, (1.0 - 0.25) * dt])
    assert total.tolist() == pytest.approx([max(1.0 - 1.0, 0.0) * dt - 200.0 * dt, 0.75 * dt])
    worse = make_data(
        terminated=torch.tensor([False, True]),
        base_height=torch.tensor([0.0, 0.0]),
        command=torch.zeros(2, 3),
        base_lin_vel_b=torch.zeros(2, 3),
    )
    assert clipped.compute(worse).tolist() == pytest.approx([0.0, -200.0 * dt])  # -8 dt clipped to 0
    assert clipped.episode_sums["base_height_l2"].tolist() == pytest.approx([-10.0 * dt, -9.25 * dt])


def test_feet_air_time_rewards_long_swings_only_when_commanded() -> None:
    swing = torch.tensor([[0.7, 0.0, 0.3, 0.0], [0.7, 0.0, 0.0, 0.0]])
    command = torch.tensor([[0.5, 0.0, 0.0], [0.05, 0.0, 0.0]])  # the second env is asked to stand
    data = make_data(foot_air_time=swing, command=command)
    value = term("feet_air_time", target=0.5, min_command=0.1)(data)
    assert value.tolist() == pytest.approx([(0.7 - 0.5) + (0.3 - 0.5), 0.0])


def test_weight_ramp_grows_the_weight_between_its_steps_and_follows_the_step_counter() -> None:
    table = {
        "termination": REWARD_TERMS.get("termination").Params(weight=-200.0),
        "base_height_l2": REWARD_TERMS.get("base_height_l2").Params(
            weight=-1.0, target=0.3, weight_ramp_steps=(10, 30)
        ),
    }
    manager = RewardManager(table, num_envs=2, dt=0.02, device=torch.device("cpu"))
    data = make_data(terminated=torch.tensor([True, False]), base_height=torch.tensor([0.3, 0.2]))
    full_height = -1.0 * 0.01 * 0.02  # (0.2 - 0.3)^2 * weight * dt
    expected = {0: 0.0, 10: 0.0, 15: 0.25, 20: 0.5, 30: 1.0, 100: 1.0, 25: 0.75}  # 25: counter set back
    for step, factor in expected.items():
        manager.set_step(step)
        total = manager.compute(data)
        assert total.tolist() == pytest.approx([-200.0 * 0.02, factor * full_height]), step
        assert manager.last_values["termination"][0].item() == pytest.approx(-4.0)  # no ramp: full
    assert "from 0 at step 10 to full at step 30" in manager.table()


def test_weight_ramp_must_be_ordered() -> None:
    with pytest.raises(ValueError, match=r"weight_ramp_steps.*\[30, 10\]"):
        REWARD_TERMS.get("base_height_l2").Params(weight=-1.0, weight_ramp_steps=(30, 10))
