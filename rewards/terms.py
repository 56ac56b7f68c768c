"""The reward terms of the paper's tables 2 and 3, plus a few common extras that are off by default.

Each term is registered under its config key and returns the unweighted value per env; the signs of the
weights (table 2) make penalties negative.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import torch

from legged_thermal.config import check_fields
from legged_thermal.rewards.base import REWARD_TERMS, RewardParams, RewardTerm, StepData
from legged_thermal.thermal import cbf_barrier


@dataclass(frozen=True)
class TrackingParams(RewardParams):
    sigma: float = 0.25
    """Width of the exponential kernel [(m/s)^2 or (rad/s)^2]."""


@REWARD_TERMS.register("track_lin_vel_xy_exp")
class TrackLinVelXYExp(RewardTerm):
    """exp(-||v_xy^cmd - v_xy||^2 / sigma), base frame."""

    Params = TrackingParams
    params: TrackingParams

    def __call__(self, data: StepData) -> torch.Tensor:
        error = torch.sum(torch.square(data.command[:, :2] - data.base_lin_vel_b[:, :2]), dim=1)
        return torch.exp(-error / self.params.sigma)


@REWARD_TERMS.register("track_ang_vel_z_exp")
class TrackAngVelZExp(RewardTerm):
    """exp(-(w_yaw^cmd - w_yaw)^2 / sigma)."""

    Params = TrackingParams
    params: TrackingParams

    def __call__(self, data: StepData) -> torch.Tensor:
        error = torch.square(data.command[:, 2] - data.base_ang_vel_b[:, 2])
        return torch.exp(-error / self.params.sigma)


@REWARD_TERMS.register("lin_vel_z_l2")
class LinVelZL2(RewardTerm):
    """v_z^2 in the base frame."""

    def __call__(self, data: StepData) -> torch.Tensor:
        return torch.square(data.base_lin_vel_b[:, 2])


@REWARD_TERMS.register("ang_vel_xy_l2")
class AngVelXYL2(RewardTerm):
    """||w_xy||^2 (roll and pitch rates)."""

    def __call__(self, data: StepData) -> torch.Tensor:
        return torch.sum(torch.square(data.base_ang_vel_b[:, :2]), dim=1)


@REWARD_TERMS.register("flat_orientation_l2")
class FlatOrientationL2(RewardTerm):
    """||g_xy||^2 of the projected gravity: zero when the base is level (the z part is always ~1)."""

    def __call__(self, data: StepData) -> torch.Tensor:
        return torch.sum(torch.square(data.projected_gravity_b[:, :2]), dim=1)


@REWARD_TERMS.register("joint_acc_l2")
class JointAccL2(RewardTerm):
    """||qdd||^2 [rad^2/s^4]."""

    def __call__(self, data: StepData) -> torch.Tensor:
        return torch.sum(torch.square(data.joint_acc), dim=1)


@REWARD_TERMS.register("termination")
class Termination(RewardTerm):
    """1 on the step an episode ends by a failure, not by a time-out."""

    after_clip = True

    def __call__(self, data: StepData) -> torch.Tensor:
        return data.terminated.float()


@dataclass(frozen=True)
class BaseHeightParams(RewardParams):
    target: float = 0.30
    """Target base height [m]."""


@REWARD_TERMS.register("base_height_l2")
class BaseHeightL2(RewardTerm):
    """(h_target - h)^2."""

    Params = BaseHeightParams
    params: BaseHeightParams

    def __call__(self, data: StepData) -> torch.Tensor:
        return torch.square(self.params.target - data.base_height)


@dataclass(frozen=True)
class FootClearanceParams(RewardParams):
    target: float = -0.2
    """Target foot height relative to the base, base frame [m]."""


@REWARD_TERMS.register("foot_clearance")
class FootClearance(RewardTerm):
    """sum over feet of (p_z^target - p_z)^2 * ||v_xy||: swing feet should reach the target height."""

    Params = FootClearanceParams
    params: FootClearanceParams

    def __call__(self, data: StepData) -> torch.Tensor:
        height_error = torch.square(self.params.target - data.foot_pos_b[:, :, 2])
        foot_speed = torch.linalg.vector_norm(data.foot_vel_w[:, :, :2], dim=2)
        return torch.sum(height_error * foot_speed, dim=1)


@REWARD_TERMS.register("action_rate_l2")
class ActionRateL2(RewardTerm):
    """||a_t - a_{t-1}||^2."""

    def __call__(self, data: StepData) -> torch.Tensor:
        return torch.sum(torch.square(data.actions - data.prev_actions), dim=1)


@REWARD_TERMS.register("action_smoothness_l2")
class ActionSmoothnessL2(RewardTerm):
    """||a_t - 2 a_{t-1} + a_{t-2}||^2."""

    def __call__(self, data: StepData) -> torch.Tensor:
        return torch.sum(torch.square(data.actions - 2.0 * data.prev_actions + data.prev_prev_actions), dim=1)


@REWARD_TERMS.register("motor_temperature_cbf")
class MotorTemperatureCBF(RewardTerm):
    """-||min(-dT/dt + gamma_T (T_max - T_clip), 0)||_1 over the motors, time in minutes (paper eq. 7).

    Zero while every motor satisfies the barrier; negative, in K/min, by how much they violate it. T_max
    and the clip band are the task's ``env.thermal.barrier`` (``data.barrier``, which gave ``gamma_T``).
    """

    def __call__(self, data: StepData) -> torch.Tensor:
        barrier = cbf_barrier(data.motor_temperature, data.motor_dTdt, data.gamma_T, data.barrier)
        return torch.sum(torch.clamp(barrier, max=0.0), dim=1)


@dataclass(frozen=True)
class TorquesParams(RewardParams):
    joints: tuple[int, ...] = ()
    """Indices of the joints summed, in the sim's joint order (FR, FL, RR, RL x hip, thigh, calf; the
    calves are 2, 5, 8, 11); empty: all."""
    max_command: float | None = None
    """Only while the planar command's norm is at most this [m/s] and the yaw-rate command's at most this
    [rad/s] (e.g. 0.1: standing, where the shipped policies stand on a lopsided, hot stance;
    docs/RESULTS.md, "Open"); None: always."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_fields(self, non_negative=("max_command",))


@cache
def _joint_index(joints: tuple[int, ...], device: torch.device) -> torch.Tensor:
    """``joints`` as an index tensor on ``device``, made once: indexing with the tuple itself copies it to
    the device on every step, and that copy makes the host wait for the GPU."""
    return torch.as_tensor(joints, device=device)


@REWARD_TERMS.register("torques_l2")
class TorquesL2(RewardTerm):
    """||tau||^2 over ``joints`` [Nm^2]: a generic effort penalty, off by default (not in the paper)."""

    Params = TorquesParams
    params: TorquesParams

    def __call__(self, data: StepData) -> torch.Tensor:
        torque = data.joint_torque
        if self.params.joints:
            torque = torque.index_select(1, _joint_index(self.params.joints, torque.device))
        effort = torch.sum(torch.square(torque), dim=1)
        if self.params.max_command is None:
            return effort
        limit = self.params.max_command
        planar = torch.linalg.vector_norm(data.command[:, :2], dim=1)
        return effort * ((planar <= limit) & (data.command[:, 2].abs() <= limit))


@dataclass(frozen=True)
class FeetAirTimeParams(RewardParams):
    target: float = 0.5
    """Swing duration that earns nothing; longer swings earn, shorter ones cost [s]."""
    min_command: float = 0.1
    """Below this planar command the term is zero (no stepping asked for standing) [m/s]."""


@REWARD_TERMS.register("feet_air_time")
class FeetAirTime(RewardTerm):
    """sum over touchdowns of (swing time - target), while a planar command is given (legged_gym).

    Not in the paper; it makes a stepping gait appear early in short training runs. Off by default.
    """

    Params = FeetAirTimeParams
    params: FeetAirTimeParams

    def __call__(self, data: StepData) -> torch.Tensor:
        touchdown = data.foot_air_time > 0.0
        reward = torch.sum((data.foot_air_time - self.params.target) * touchdown, dim=1)
        moving = torch.linalg.vector_norm(data.command[:, :2], dim=1) > self.params.min_command
        return reward * moving
