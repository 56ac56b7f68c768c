"""What the environment needs of a simulator: the interface both backends implement.

:class:`legged_thermal.sim.newton.A1Sim` (Newton worlds on Warp, CPU or CUDA) and
:class:`legged_thermal.sim.mujoco.MujocoA1Sim` (one plain MuJoCo model per robot, CPU) satisfy it, and
:func:`legged_thermal.sim.make_sim` builds either; ``tests/test_sim_backend.py`` checks both against it.

Conventions:
    * N robots. Every per-robot value is a float32 torch tensor on ``device`` (bool for the contact
      flags) with N rows, which the backend updates in place after :meth:`SimBackend.step` and
      :meth:`SimBackend.reset_envs`; ``.clone()`` it to keep a value.
    * World frame: x forward, y left, z up, gravity -z. ``_w`` marks world-frame values, ``_b`` values in
      the trunk (base) frame.
    * Quaternions are (x, y, z, w), body to world.
    * Joint order: FR, FL, RR, RL legs x (hip, thigh, calf); feet and thighs FR, FL, RR, RL
      (:mod:`legged_thermal.sim.robot`).
    * The ``set_*`` hooks and :meth:`SimBackend.reset_envs` take an (N,) bool mask of the robots to change
      and values for all N robots, of which only the selected rows are read. A hook's value holds until
      it is set again (resets keep it).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    import torch

    from legged_thermal.sim.config import SimConfig
    from legged_thermal.sim.terrain import HeightfieldTerrain


class SimBackend(Protocol):
    """The simulator interface of :class:`legged_thermal.envs.a1_thermal.A1ThermalEnv`."""

    cfg: SimConfig
    """Physics, control and terrain settings the backend was built with."""
    device: torch.device
    """Where the tensors live (with an index for CUDA)."""
    num_envs: int
    """N, the number of robots."""
    joint_names: list[str]
    """The 12 joints in the project's order (FR, FL, RR, RL legs; hip, thigh, calf)."""
    foot_names: list[str]
    """The 4 foot colliders FR_foot, FL_foot, RR_foot, RL_foot: the rows of the foot tensors."""
    body_names: list[str]
    """The 13 bodies: trunk, then FR, FL, RR, RL x (hip, thigh, calf): the rows of the body tensors."""
    default_joint_pos: torch.Tensor
    """(12,) standing joint angles [rad]."""
    joint_limits: torch.Tensor
    """(12, 2) lower and upper joint angle [rad] (the MJCF ranges)."""
    env_origins: torch.Tensor
    """(N, 3) where each robot's world is placed [m], world frame; z is the terrain height there."""
    terrain: HeightfieldTerrain | None
    """The heightfield (the same on both backends for the same seed), or None for the plane z = 0."""

    # state after the last step or reset
    joint_pos: torch.Tensor
    """(N, 12) joint angles [rad]."""
    joint_vel: torch.Tensor
    """(N, 12) joint speeds [rad/s]."""
    joint_torque: torch.Tensor
    """(N, 12) PD torque applied during the last substep [N m]."""
    torque_rms: torch.Tensor
    """(N, 12) RMS of the PD torque over the last control step's substeps [N m] (paper eq. 6)."""
    base_pos: torch.Tensor
    """(N, 3) trunk frame origin [m], world frame."""
    base_quat: torch.Tensor
    """(N, 4) trunk orientation (x, y, z, w)."""
    base_lin_vel_w: torch.Tensor
    """(N, 3) velocity of the trunk frame origin [m/s], world frame."""
    base_ang_vel_w: torch.Tensor
    """(N, 3) trunk angular velocity [rad/s], world frame."""
    base_lin_vel_b: torch.Tensor
    """(N, 3) ``base_lin_vel_w`` in the trunk frame [m/s]."""
    base_ang_vel_b: torch.Tensor
    """(N, 3) trunk angular velocity in the trunk frame [rad/s]."""
    projected_gravity_b: torch.Tensor
    """(N, 3) unit gravity direction (0, 0, -1) in the trunk frame [-]."""
    foot_pos_w: torch.Tensor
    """(N, 4, 3) foot sphere centres [m], world frame."""
    foot_vel_w: torch.Tensor
    """(N, 4, 3) foot sphere centre velocities [m/s], world frame."""
    body_pos_w: torch.Tensor
    """(N, 13, 3) body frame origins [m], world frame, in ``body_names`` order."""
    body_quat_w: torch.Tensor
    """(N, 13, 4) body orientations (x, y, z, w), in ``body_names`` order."""
    foot_contact_force: torch.Tensor
    """(N, 4, 3) ground-reaction force on each foot [N], world frame (last substep)."""
    trunk_contact_force: torch.Tensor
    """(N, 3) ground-contact force on the trunk [N], world frame (last substep)."""
    thigh_contact_force: torch.Tensor
    """(N, 4, 3) ground-contact force on each thigh [N], world frame (last substep)."""
    contact_overflow: torch.Tensor
    """(N,) int32, nonzero where the last control step dropped contacts or constraint rows for want of
    capacity (MuJoCo-Warp's overflow bits; plain MuJoCo's full-buffer warnings); read it when logging."""
    nonfinite: torch.Tensor
    """(N,) bool: the robots whose state became non-finite (NaN or inf: a solver blow-up) in the last step.
    The step has put them back in the nominal standing pose, so every state tensor is finite; the caller
    starts new episodes for them (:mod:`legged_thermal.sim.nonfinite`)."""

    @property
    def base_height(self) -> torch.Tensor:
        """(N,) height of the trunk frame origin above the terrain directly below it [m]."""
        ...

    @property
    def foot_contact(self) -> torch.Tensor:
        """(N, 4) bool: the foot's ground-reaction force exceeds ``contacts.CONTACT_THRESHOLD``."""
        ...

    @property
    def trunk_contact(self) -> torch.Tensor:
        """(N,) bool: the trunk touches the ground (a termination)."""
        ...

    @property
    def thigh_contact(self) -> torch.Tensor:
        """(N, 4) bool: each thigh touches the ground."""
        ...

    @property
    def total_mass(self) -> torch.Tensor:
        """(N,) robot mass including the payload [kg]."""
        ...

    @property
    def external_force_w(self) -> torch.Tensor:
        """(N, 3) the persistent force on each trunk that :meth:`set_external_force` set [N], world frame."""
        ...

    def terrain_height(self, xy: torch.Tensor) -> torch.Tensor:
        """Ground height [m] under world points ``xy`` (..., 2) [m]; shape (...)."""
        ...

    def step(self, joint_targets: torch.Tensor) -> None:
        """One control step: ``cfg.decimation`` PD substeps towards the targets, after the action delay.

        Args:
            joint_targets: (N, 12) joint position targets [rad]; copied, so the caller may reuse it.
        """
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
        """Set the state of the robots in ``env_mask``; the others are untouched.

        The state tensors show the new state on return; the torques and contact forces of these robots
        read zero until their next step.

        Args:
            env_mask: (N,) bool, the robots to reset.
            joint_pos: (N, 12) joint angles [rad]; also fills the action-delay history of these robots.
            joint_vel: (N, 12) joint speeds [rad/s].
            base_pos: (N, 3) trunk position relative to the robot's ``env_origins`` row [m]; default
                (0, 0, ``cfg.base_init_height``).
            base_quat: (N, 4) trunk orientation (x, y, z, w); default identity. Normalised here.
            base_lin_vel: (N, 3) velocity of the trunk frame origin [m/s], world frame; default zero.
            base_ang_vel: (N, 3) trunk angular velocity [rad/s], world frame; default zero.
        """
        ...

    def set_payload(self, env_mask: torch.Tensor, mass_kg: torch.Tensor, com_offset_m: torch.Tensor) -> None:
        """Put a payload on the trunk (it replaces any earlier payload); in effect from the next step.

        The trunk's inertia about its CoM scales with (nominal + payload) / nominal mass.

        Args:
            env_mask: (N,) bool, the robots to change.
            mass_kg: (N,) payload mass [kg], >= 0.
            com_offset_m: (N, 3) trunk CoM displacement [m], trunk frame.
        """
        ...

    def set_friction(self, env_mask: torch.Tensor, mu: torch.Tensor) -> None:
        """Set the sliding friction of the robot's colliders (feet, trunk, thighs), which overrides the
        ground's in their contacts; in effect from the next step.

        Args:
            env_mask: (N,) bool, the robots to change.
            mu: (N,) friction coefficients [-].
        """
        ...

    def set_external_force(self, env_mask: torch.Tensor, force_w: torch.Tensor) -> None:
        """Apply a persistent force at the trunk CoM, every substep until changed.

        Args:
            env_mask: (N,) bool, the robots to change.
            force_w: (N, 3) force [N], world frame (zero to remove).
        """
        ...

    def set_motor_strength(self, env_mask: torch.Tensor, scale: torch.Tensor) -> None:
        """Scale the PD torque of each joint, before the clip at ``cfg.torque_limit``.

        Args:
            env_mask: (N,) bool, the robots to change.
            scale: (N, 12) multipliers [-].
        """
        ...

    def set_action_delay(self, env_mask: torch.Tensor, steps: torch.Tensor) -> None:
        """Delay the joint targets: the PD law uses those given ``steps`` calls of :meth:`step` ago.

        Args:
            env_mask: (N,) bool, the robots to change.
            steps: (N,) integer delays [control steps], clamped to 0..``robot.DELAY_SLOTS`` - 1.
        """
        ...

    def set_joint_friction(self, env_mask: torch.Tensor, friction: torch.Tensor) -> None:
        """Set the Coulomb (dry) friction of each joint, the gearbox's: MuJoCo's ``dof_frictionloss``.

        The simulator's own friction loss, a constraint whose torque is bounded by ``friction``, rather
        than a smoothed term in the PD law: a joint under a smaller torque stays put but for the slow
        creep of MuJoCo's soft constraints (0.016 rad/s at two thirds of the friction torque,
        ``tests/test_randomisation.py``), and both backends solve the same model
        (:mod:`legged_thermal.sim.joint_params`). Each joint with friction adds one constraint row per
        robot. In effect from the next step; nominal 0 (the MJCF has none).

        Args:
            env_mask: (N,) bool, the robots to change.
            friction: (N, 12) largest friction torque [N m], >= 0.
        """
        ...

    def set_joint_damping(self, env_mask: torch.Tensor, damping: torch.Tensor) -> None:
        """Set the viscous damping of each joint, tau = -damping * qd: MuJoCo's ``dof_damping``, which the
        implicitfast integrator applies implicitly (stable at any value). It replaces the MJCF's passive
        damping (the nominal value, 0.01 N m s/rad) and adds to the PD law's kd. In effect from the next
        step.

        Args:
            env_mask: (N,) bool, the robots to change.
            damping: (N, 12) damping [N m s/rad], >= 0.
        """
        ...

    def set_joint_armature(self, env_mask: torch.Tensor, armature: torch.Tensor) -> None:
        """Set the armature of each joint (the rotor inertia reflected through the gear, added to the
        joint's diagonal of the mass matrix): MuJoCo's ``dof_armature``, with the model constants that
        depend on it recomputed. It replaces the MJCF's (the nominal value, 0.01 kg m^2: docs/A1.md). In
        effect from the next step.

        Args:
            env_mask: (N,) bool, the robots to change.
            armature: (N, 12) armature [kg m^2], > 0.
        """
        ...

    def set_pd_gain_scale(
        self, env_mask: torch.Tensor, kp_scale: torch.Tensor, kd_scale: torch.Tensor
    ) -> None:
        """Scale the PD law's gains of each joint: tau = clip(strength * (kp * kp_scale * (target - q) -
        kd * kd_scale * qd), +-``cfg.torque_limit``), with ``kp``, ``kd`` from ``cfg``.

        Args:
            env_mask: (N,) bool, the robots to change.
            kp_scale: (N, 12) factors on ``cfg.kp`` [-], nominal 1.
            kd_scale: (N, 12) factors on ``cfg.kd`` [-], nominal 1.
        """
        ...
