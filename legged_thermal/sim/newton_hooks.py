"""The randomisation hooks of :class:`legged_thermal.sim.newton.A1Sim`: edits of the model and of the PD
law between steps (the ``set_*`` methods of :class:`legged_thermal.sim.backend.SimBackend`).

Model edits are batched: each hook records the ``newton.ModelFlags`` of what it changed in
``_model_changes``, and ``A1Sim.step`` hands them to the solver once before the next step.
"""

from __future__ import annotations

from typing import Any

import torch

from legged_thermal.masks import assign_rows
from legged_thermal.sim.robot import DELAY_SLOTS


class NewtonHooks:
    """The ``set_*`` hooks of :class:`~legged_thermal.sim.newton.A1Sim`, over the model and control views
    that it sets up (trunk inertial properties, collider friction, body forces, PD strength and delay,
    joint parameters)."""

    device: torch.device
    _newton: Any
    _model_changes: int

    def set_payload(self, env_mask: torch.Tensor, mass_kg: torch.Tensor, com_offset_m: torch.Tensor) -> None:
        """Add a payload to the trunk of the worlds in ``env_mask`` (replaces any earlier payload).

        Trunk mass = nominal + ``mass_kg``; trunk CoM = nominal + ``com_offset_m`` (trunk frame). The
        payload is taken to be spread like the trunk's own mass, so the trunk's inertia about its CoM is
        the nominal one scaled by (nominal + payload) / nominal (no parallel-axis term).

        The solver takes the new inertial properties at the next :meth:`step`, which recomputes MuJoCo's
        mass-dependent constants of all worlds once however many hooks changed them (a few dozen kernel
        launches: a cost per step for a term that runs at every reset).

        Args:
            env_mask: (N,) bool, the worlds to change.
            mass_kg: (N,) payload mass [kg], >= 0.
            com_offset_m: (N, 3) CoM displacement [m], trunk frame.
        """
        mask = env_mask.to(self.device)
        mass = self._nominal_trunk_mass + mass_kg.to(self.device, torch.float32)
        scale = (mass / self._nominal_trunk_mass).view(-1, 1, 1)
        assign_rows(self._body_mass[:, 0], mask, mass)
        assign_rows(self._body_inv_mass[:, 0], mask, 1.0 / mass)
        com = self._nominal_trunk_com + com_offset_m.to(self.device, torch.float32)
        assign_rows(self._body_com[:, 0], mask, com)
        assign_rows(self._body_inertia[:, 0], mask, self._nominal_trunk_inertia * scale)
        assign_rows(self._body_inv_inertia[:, 0], mask, self._nominal_trunk_inv_inertia / scale)
        self._model_changes |= int(self._newton.ModelFlags.BODY_INERTIAL_PROPERTIES)

    def set_friction(self, env_mask: torch.Tensor, mu: torch.Tensor) -> None:
        """Set the sliding friction coefficient of the robot's colliders (feet, trunk, thighs) [-].

        The ground is shared by all worlds; the colliders have MuJoCo priority 1 over the ground, so
        their coefficient is the one used in every ground contact of that world. The solver takes it at
        the next :meth:`step` (as :meth:`set_payload`).

        Args:
            env_mask: (N,) bool, the worlds to change.
            mu: (N,) friction coefficients.
        """
        selected = env_mask.to(self.device).view(-1, 1) & self._is_collider
        mu_rows = mu.to(self.device, torch.float32).view(-1, 1)
        self._shape_mu.copy_(torch.where(selected, mu_rows, self._shape_mu))
        self._model_changes |= int(self._newton.ModelFlags.SHAPE_PROPERTIES)

    def set_external_force(self, env_mask: torch.Tensor, force_w: torch.Tensor) -> None:
        """Apply a persistent force at the trunk CoM of the worlds in ``env_mask``, every substep until
        changed.

        Args:
            env_mask: (N,) bool, the worlds to change.
            force_w: (N, 3) force [N], world frame (zero to remove).
        """
        mask = env_mask.to(self.device)
        force = force_w.to(self.device, torch.float32)
        wrench = torch.cat([force, torch.zeros_like(force)], dim=1)
        for body_f in self._body_f:  # both states: the solver reads whichever is the input state
            assign_rows(body_f[:, 0], mask, wrench)

    def set_motor_strength(self, env_mask: torch.Tensor, scale: torch.Tensor) -> None:
        """Scale the PD torque of each joint (before the clip at ``torque_limit``, which stays as is).

        Args:
            env_mask: (N,) bool, the worlds to change.
            scale: (N, 12) multipliers [-].
        """
        assign_rows(self._strength_t, env_mask.to(self.device), scale.to(self.device, torch.float32))

    def set_action_delay(self, env_mask: torch.Tensor, steps: torch.Tensor) -> None:
        """Delay the joint targets of the worlds in ``env_mask`` by 0..3 control steps.

        Args:
            env_mask: (N,) bool, the worlds to change.
            steps: (N,) integer delays; the PD law uses the targets given ``steps`` calls of
                :meth:`step` ago (0: the current call's).
        """
        steps = steps.to(self.device).clamp(0, DELAY_SLOTS - 1).to(torch.int32)
        assign_rows(self._delay_t, env_mask.to(self.device), steps)

    def set_joint_friction(self, env_mask: torch.Tensor, friction: torch.Tensor) -> None:
        """Coulomb friction of each joint, MuJoCo's ``dof_frictionloss`` per world; the solver takes it at
        the next :meth:`step` (see :mod:`legged_thermal.sim.joint_params`).

        Args:
            env_mask: (N,) bool, the worlds to change.
            friction: (N, 12) friction torque [N m], >= 0 (nominal 0).
        """
        self._model_changes |= self._joint_params.set_friction(env_mask, friction)

    def set_joint_damping(self, env_mask: torch.Tensor, damping: torch.Tensor) -> None:
        """Viscous damping of each joint, MuJoCo's ``dof_damping`` per world (replacing the MJCF's); the
        solver takes it at the next :meth:`step`.

        Args:
            env_mask: (N,) bool, the worlds to change.
            damping: (N, 12) damping [N m s/rad], >= 0 (nominal: the MJCF's 0.01).
        """
        self._model_changes |= self._joint_params.set_damping(env_mask, damping)

    def set_joint_armature(self, env_mask: torch.Tensor, armature: torch.Tensor) -> None:
        """Armature of each joint, MuJoCo's ``dof_armature`` per world (replacing the MJCF's); the solver
        takes it, and recomputes its inertia-dependent constants, at the next :meth:`step`.

        Args:
            env_mask: (N,) bool, the worlds to change.
            armature: (N, 12) armature [kg m^2], > 0 (nominal: the MJCF's 0.01).
        """
        self._model_changes |= self._joint_params.set_armature(env_mask, armature)

    def set_pd_gain_scale(
        self, env_mask: torch.Tensor, kp_scale: torch.Tensor, kd_scale: torch.Tensor
    ) -> None:
        """Scale the PD law's kp and kd of each joint: tau = strength * (kp * kp_scale * (target - q) -
        kd * kd_scale * qd), clipped at ``torque_limit``.

        Args:
            env_mask: (N,) bool, the worlds to change.
            kp_scale: (N, 12) factors on ``cfg.kp`` [-] (nominal 1).
            kd_scale: (N, 12) factors on ``cfg.kd`` [-] (nominal 1).
        """
        self._joint_params.set_pd_gain_scale(env_mask, kp_scale, kd_scale)
