"""What the environment needs of a simulator: the interface both backends implement.

:class:`legged_thermal.sim.a1_sim.A1Sim` (Newton worlds on Warp, CPU or CUDA) and
:class:`legged_thermal.mujoco_backend.MujocoA1Sim` (one plain MuJoCo model per robot, CPU) satisfy it;
``A1Sim``'s docstrings give the semantics. Shapes: N robots; every per-robot value is a torch tensor on
``device`` that the backend keeps up to date after :meth:`step` and :meth:`reset_envs`. The ``set_*``
hooks and :meth:`reset_envs` take an (N,) bool mask of the robots to change and values for all N robots,
of which only the selected rows are read.
"""

from __future__ import annotations

from typing import Protocol

import torch


class SimBackend(Protocol):
    """The simulator interface of :class:`legged_thermal.envs.a1_thermal.A1ThermalEnv`."""

    device: torch.device
    num_envs: int
    joint_names: list[str]
    """The 12 joints in the project's order (FR, FL, RR, RL legs; hip, thigh, calf)."""
    body_names: list[str]
    default_joint_pos: torch.Tensor
    """(12,) standing joint angles [rad]."""
    joint_limits: torch.Tensor
    """(12, 2) lower and upper joint angle [rad]."""
    env_origins: torch.Tensor
    """(N, 3) where each robot's world is placed [m]."""

    # state after the last step or reset
    joint_pos: torch.Tensor
    joint_vel: torch.Tensor
    joint_torque: torch.Tensor
    """(N, 12) applied torque of the last PD substep [N m]."""
    torque_rms: torch.Tensor
    """(N, 12) RMS torque over the last control step's substeps [N m] (paper eq. 6)."""
    base_pos: torch.Tensor
    base_quat: torch.Tensor
    """(N, 4) trunk orientation (x, y, z, w)."""
    base_lin_vel_b: torch.Tensor
    base_ang_vel_b: torch.Tensor
    projected_gravity_b: torch.Tensor
    foot_pos_w: torch.Tensor
    foot_vel_w: torch.Tensor
    body_pos_w: torch.Tensor
    body_quat_w: torch.Tensor
    foot_contact_force: torch.Tensor
    """(N, 4, 3) ground-reaction force on each foot [N], world frame."""

    @property
    def base_height(self) -> torch.Tensor:
        """(N,) trunk height above the terrain below it [m]."""
        ...

    @property
    def foot_contact(self) -> torch.Tensor:
        """(N, 4) bool."""
        ...

    @property
    def trunk_contact(self) -> torch.Tensor:
        """(N,) bool."""
        ...

    @property
    def thigh_contact(self) -> torch.Tensor:
        """(N, 4) bool."""
        ...

    def step(self, joint_targets: torch.Tensor) -> None:
        """One control step towards the (N, 12) joint targets [rad] (PD substeps, action delay)."""
        ...

    def reset_envs(
        self,
        env_mask: torch.Tensor,
        joint_pos: torch.Tensor,
        joint_vel: torch.Tensor,
        base_pos: torch.Tensor | None = None,
        base_quat: torch.Tensor | None = None,
        base_lin_vel: torch.Tensor | None = None,
        base_ang_vel: torch.Tensor | None = None,
    ) -> None:
        """Set the state of the robots in ``env_mask``; the others are untouched."""
        ...

    def set_payload(self, env_mask: torch.Tensor, mass_kg: torch.Tensor, com_offset_m: torch.Tensor) -> None:
        """Trunk payload mass (N,) [kg] and CoM displacement (N, 3) [m], trunk frame."""
        ...

    def set_friction(self, env_mask: torch.Tensor, mu: torch.Tensor) -> None:
        """Sliding friction of the robot's colliders (N,) [-]."""
        ...

    def set_external_force(self, env_mask: torch.Tensor, force_w: torch.Tensor) -> None:
        """Persistent force at the trunk CoM (N, 3) [N], world frame."""
        ...

    def set_motor_strength(self, env_mask: torch.Tensor, scale: torch.Tensor) -> None:
        """PD torque multipliers (N, 12) [-]."""
        ...

    def set_action_delay(self, env_mask: torch.Tensor, steps: torch.Tensor) -> None:
        """Delay of the joint targets (N,) in control steps."""
        ...
