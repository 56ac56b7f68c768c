"""Joint friction, damping, armature and PD gain scales of the Newton backend, per world and joint.

Coulomb friction, viscous damping and armature are the solver's own per-DOF fields, not extra terms in the
PD kernel: Newton's ``Model.joint_friction``, ``joint_damping`` and ``joint_armature`` hold one value per
DOF of every world, and ``SolverMuJoCo.notify_model_changed`` scatters them into MuJoCo-Warp's per-world
``dof_frictionloss``, ``dof_damping`` and ``dof_armature`` (batched over the worlds). MuJoCo-Warp then
applies them as plain MuJoCo does in :class:`legged_thermal.sim.mujoco.MujocoA1Sim`, which sets the same
fields of each robot's ``MjModel``:

- friction loss is a constraint row per joint whose force is bounded by the friction torque: static
  friction (a joint under a smaller torque stays put, but for the slow creep of a soft constraint), with
  no smoothing velocity to choose;
- damping enters the implicitfast integrator implicitly, stable at any value;
- armature adds to the joint's diagonal of the mass matrix (the rotor inertia reflected through the gear).

So both backends run the same model, and evaluation can set any of them directly. The flags: friction and
damping are ``JOINT_DOF_FORCE_PROPERTIES``; armature is ``JOINT_DOF_INERTIAL_PROPERTIES``, which also
recomputes the inertia-dependent constants of every world (``set_const_0``). Either refreshes every world,
and the force flag also reads the joint-limit settings back to the host for a check (a device sync), so
these suit startup and interval randomisation rather than every reset.

The PD gain scales are per-world, per-joint factors on kp and kd that the PD kernel reads each substep.
"""

from __future__ import annotations

from typing import Any

import torch

from legged_thermal.masks import assign_rows
from legged_thermal.sim.robot import NUM_JOINTS


class NewtonJointParams:
    """The joint parameters of ``num_envs`` Newton worlds as (N, 12) tensors, with setters.

    Args:
        model: The finalized ``newton.Model``, one A1 per world (free joint first, then the 12 joints).
        num_envs: Number of worlds N.
    """

    def __init__(self, model: Any, num_envs: int) -> None:
        import newton
        import warp as wp

        dofs = model.joint_dof_count // num_envs

        def joint_columns(array: Any) -> torch.Tensor:
            return wp.to_torch(array).view(num_envs, dofs)[:, dofs - NUM_JOINTS :]

        self.friction = joint_columns(model.joint_friction)
        """(N, 12) view of ``model.joint_friction``: Coulomb friction torque of each joint [N m]."""
        self.damping = joint_columns(model.joint_damping)
        """(N, 12) view of ``model.joint_damping``: viscous damping of each joint [N m s/rad]."""
        self.armature = joint_columns(model.joint_armature)
        """(N, 12) view of ``model.joint_armature``: added inertia of each joint [kg m^2]."""
        self.kp_scale_wp = wp.ones((num_envs, NUM_JOINTS), dtype=wp.float32, device=model.device)
        """(N, 12) factors on the PD kernel's kp [-] (Warp array, a kernel input)."""
        self.kd_scale_wp = wp.ones((num_envs, NUM_JOINTS), dtype=wp.float32, device=model.device)
        """(N, 12) factors on the PD kernel's kd [-] (Warp array, a kernel input)."""
        self.kp_scale = wp.to_torch(self.kp_scale_wp)
        self.kd_scale = wp.to_torch(self.kd_scale_wp)
        self._force_flag = int(newton.ModelFlags.JOINT_DOF_FORCE_PROPERTIES)
        self._inertia_flag = int(newton.ModelFlags.JOINT_DOF_INERTIAL_PROPERTIES)

    def set_friction(self, env_mask: torch.Tensor, friction: torch.Tensor) -> int:
        """Write the rows ``env_mask`` (N,) bool of ``friction`` (N, 12) [N m]; returns the solver flag."""
        _assign(self.friction, env_mask, friction)
        return self._force_flag

    def set_damping(self, env_mask: torch.Tensor, damping: torch.Tensor) -> int:
        """Write the rows ``env_mask`` of ``damping`` (N, 12) [N m s/rad]; returns the solver flag."""
        _assign(self.damping, env_mask, damping)
        return self._force_flag

    def set_armature(self, env_mask: torch.Tensor, armature: torch.Tensor) -> int:
        """Write the rows ``env_mask`` of ``armature`` (N, 12) [kg m^2]; returns the solver flag."""
        _assign(self.armature, env_mask, armature)
        return self._inertia_flag

    def set_pd_gain_scale(
        self, env_mask: torch.Tensor, kp_scale: torch.Tensor, kd_scale: torch.Tensor
    ) -> None:
        """Write the rows ``env_mask`` of the kp and kd factors (N, 12) [-], which the kernel reads."""
        _assign(self.kp_scale, env_mask, kp_scale)
        _assign(self.kd_scale, env_mask, kd_scale)


def _assign(dst: torch.Tensor, env_mask: torch.Tensor, values: torch.Tensor) -> None:
    """``dst[i] = values[i]`` for the rows in ``env_mask``, converting mask and values to ``dst``'s device."""
    assign_rows(dst, env_mask.to(dst.device), values.to(dst))
