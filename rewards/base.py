"""What every reward term sees and how it is registered.

A reward term is a small class registered under its config key (quantity first, kernel last:
``track_lin_vel_xy_exp``). It has a frozen ``Params`` dataclass (``weight`` plus its own parameters) and
``__call__(data) -> Tensor (num_envs,)``: a pure function of one :class:`StepData`. The weight and the
``* dt`` scaling belong to :class:`legged_thermal.rewards.manager.RewardManager`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from legged_thermal.registry import Registry
from legged_thermal.thermal.cbf import CBFConfig


@dataclass(frozen=True)
class StepData:
    """The state after one control step, as the reward terms and terminations read it. Shapes: N envs."""

    command: torch.Tensor
    """(N, 3) commanded v_x, v_y [m/s] and yaw rate [rad/s], base frame."""
    base_lin_vel_b: torch.Tensor
    """(N, 3) base linear velocity in the base frame [m/s]."""
    base_ang_vel_b: torch.Tensor
    """(N, 3) base angular velocity in the base frame [rad/s]."""
    projected_gravity_b: torch.Tensor
    """(N, 3) unit gravity direction in the base frame [-]."""
    base_height: torch.Tensor
    """(N,) base height above the ground below it [m]."""
    joint_pos: torch.Tensor
    """(N, 12) joint positions [rad]."""
    joint_vel: torch.Tensor
    """(N, 12) joint velocities [rad/s]."""
    joint_acc: torch.Tensor
    """(N, 12) joint accelerations over the control step [rad/s^2]."""
    joint_torque: torch.Tensor
    """(N, 12) applied joint torques [Nm]."""
    actions: torch.Tensor
    """(N, 12) this step's actions a_t [-]."""
    prev_actions: torch.Tensor
    """(N, 12) a_{t-1} [-]."""
    prev_prev_actions: torch.Tensor
    """(N, 12) a_{t-2} [-]."""
    foot_pos_b: torch.Tensor
    """(N, 4, 3) foot positions relative to the base, in the base frame [m]."""
    foot_vel_w: torch.Tensor
    """(N, 4, 3) foot velocities, world frame [m/s]."""
    foot_contact: torch.Tensor
    """(N, 4) bool: the foot touches the ground."""
    foot_air_time: torch.Tensor
    """(N, 4) duration of the swing that ended with a touchdown this step, else 0 [s]."""
    motor_temperature: torch.Tensor
    """(N, 12) true motor temperatures [C]."""
    motor_dTdt: torch.Tensor
    """(N, 12) motor temperature derivatives [K/s]."""
    terminated: torch.Tensor
    """(N,) bool: the episode ended by a failure this step (not a time-out)."""
    gamma_T: float
    """CBF rate of the thermal network [1/min], from eq. 8 with ``barrier``."""
    barrier: CBFConfig
    """T_max and the clip band of the barrier (the task's ``env.thermal.barrier``)."""


@dataclass(frozen=True)
class RewardParams:
    """Parameters every reward term has."""

    weight: float = 0.0
    """Scale of the term; 0 switches it off. The manager multiplies by weight * dt."""
    weight_ramp_steps: tuple[int, int] = (0, 0)
    """A curriculum of the weight, in the env's control steps (``common_step_counter``, which a run
    started with ``--init-from`` continues from the checkpoint's iteration): 0 before the first, growing
    linearly to ``weight`` at the second. ``(0, 0)``: the full weight from the start."""

    def __post_init__(self) -> None:
        start, end = self.weight_ramp_steps
        if not 0 <= start <= end:
            raise ValueError(
                f"weight_ramp_steps must be [start, end] with 0 <= start <= end control steps, got "
                f"{list(self.weight_ramp_steps)}"
            )


class RewardTerm:
    """Base of the registered reward terms."""

    Params: ClassVar[type[RewardParams]] = RewardParams
    after_clip: ClassVar[bool] = False
    """Added after the total is clipped at zero (``only_positive``), as legged_gym adds its termination."""

    def __init__(self, params: RewardParams) -> None:
        self.params = params

    def __call__(self, data: StepData) -> torch.Tensor:
        """The unweighted term per env, (N,)."""
        raise NotImplementedError

    def reset(self, env_mask: torch.Tensor) -> None:
        """Forget per-env state of the envs in ``env_mask`` (N,) bool, without a host sync (most terms
        have none)."""


REWARD_TERMS: Registry[type[RewardTerm]] = Registry("reward term")
