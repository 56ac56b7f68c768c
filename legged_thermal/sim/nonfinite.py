"""Robots whose physics state became non-finite (a solver blow-up, NaN or inf) or ran away (a blow-up that
stayed finite: a speed beyond :attr:`SimConfig.runaway_lin_speed` or ``runaway_ang_speed``): found after
every step, put back in the standing pose and flagged, on both backends.

After :meth:`SimBackend.step` the backend's ``nonfinite`` (N,) bool marks the robots whose joint state
or RMS torque held a NaN or an inf, or whose speeds ran away, at the end of the step. Their state has
been replaced by the nominal one (trunk at ``base_init_height`` above the spawn point, upright, joints
at the default pose, at rest; action-delay history at the default pose; torques and contact forces
zero), so that every state tensor is finite; the other robots are untouched. The env starts a new
episode for the flagged robots in the same step (:class:`legged_thermal.envs.a1_thermal.A1ThermalEnv`),
which also resets the thermal network and the randomisation of those robots.

- :class:`NewtonNonfiniteGuard` (:class:`~legged_thermal.sim.newton.A1Sim`): one Warp kernel finds and
  replaces them, the solver's per-world buffers (warm start, applied forces) of those worlds are cleared
  and their body poses recomputed by forward kinematics, all inside the captured control step: no host
  sync, no launch outside the CUDA graph.
- :class:`MujocoNonfiniteGuard` (:class:`~legged_thermal.sim.mujoco.MujocoA1Sim`): plain MuJoCo resets a
  diverged ``MjData`` itself (to the model's ``qpos0``, with a warning); its bad-state warnings and the
  RMS torque flag the robot, which is then reset to the nominal state.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from legged_thermal.sim.robot import CONTACT_SLOTS, NUM_JOINTS

BAD_STATE_WARNINGS = ("mjWARN_BADQPOS", "mjWARN_BADQVEL", "mjWARN_BADQACC")
"""Plain MuJoCo's warnings (``mujoco.mjtWarning``) of a non-finite or huge position, velocity or
acceleration, after which it resets the ``MjData`` to ``qpos0``."""


class NewtonNonfiniteGuard:
    """The non-finite guard of :class:`~legged_thermal.sim.newton.A1Sim` (see the module docstring).

    ``_init_nonfinite_guard()`` once the model, the solver, the states and the buffers exist;
    ``_put_back_nonfinite_worlds()`` in the control step after the substeps, before the derived state;
    ``_clear_nonfinite_contact_forces()`` after the contact forces.
    """

    cfg: Any
    num_envs: int
    device: torch.device
    env_origins: torch.Tensor
    default_joint_pos: torch.Tensor
    model: Any
    solver: Any
    state_0: Any
    _wp: Any
    _wp_device: Any
    _kernels: Any
    _newton: Any
    _coords_per_world: int
    _dofs_per_world: int
    _history: Any
    _tau_sq_sum: Any
    _joint_torque: Any
    _torque_rms: Any
    _slot_force: Any

    def _init_nonfinite_guard(self) -> None:
        wp, n = self._wp, self.num_envs
        base = torch.tensor([0.0, 0.0, self.cfg.base_init_height], device=self.device)
        upright = torch.tensor([0.0, 0.0, 0.0, 1.0], device=self.device).expand(n, 4)
        nominal = torch.cat([self.env_origins + base, upright, self.default_joint_pos.expand(n, -1)], dim=1)
        self._nominal_q = wp.from_torch(nominal.float().contiguous())
        """(N, 19) joint coordinates of the nominal state of every world."""
        # One entry more than worlds: the solver's reset mask has one for the global world -1 (kept False).
        self._nonfinite = wp.zeros(n + 1, dtype=wp.bool, device=self._wp_device)
        self.nonfinite = wp.to_torch(self._nonfinite)[:n]
        """(N,) bool: the worlds put back in the nominal state by the last step (their state had become
        non-finite); see :mod:`legged_thermal.sim.nonfinite`."""

    def _put_back_nonfinite_worlds(self) -> None:
        """Flag the worlds with a non-finite joint state or RMS torque and give them the nominal state."""
        wp, n, state = self._wp, self.num_envs, self.state_0
        wp.launch(
            self._kernels.put_back_nonfinite_kernel,
            dim=n,
            inputs=[
                self._nominal_q,
                self._coords_per_world,
                self._dofs_per_world,
                self.cfg.runaway_lin_speed,
                self.cfg.runaway_ang_speed,
            ],
            outputs=[
                state.joint_q,
                state.joint_qd,
                self._history,
                self._tau_sq_sum,
                self._joint_torque,
                self._torque_rms,
                self._nonfinite,
            ],
            device=self._wp_device,
        )
        self.solver.reset(state, self._nonfinite, flags=0)  # their warm start and applied forces only
        self._newton.eval_fk(self.model, state.joint_q, state.joint_qd, state, mask=self._nonfinite[:n])

    def _clear_nonfinite_contact_forces(self) -> None:
        """Zero the contact forces that the solver's non-finite rows gave the flagged worlds."""
        self._wp.launch(
            self._kernels.clear_flagged_forces_kernel,
            dim=(self.num_envs, CONTACT_SLOTS),
            inputs=[self._nonfinite],
            outputs=[self._slot_force],
            device=self._wp_device,
        )


class MujocoNonfiniteGuard:
    """The non-finite guard of :class:`~legged_thermal.sim.mujoco.MujocoA1Sim` (see the module docstring).

    ``_init_nonfinite_guard()`` once the datas exist; ``_put_back_nonfinite_robots(tau_sq)`` at the end of
    each step, with the step's sum of squared PD torques (N, 12).
    """

    cfg: Any
    num_envs: int
    datas: list[Any]
    default_joint_pos: torch.Tensor
    base_pos: torch.Tensor
    base_quat: torch.Tensor
    base_lin_vel_w: torch.Tensor
    base_ang_vel_w: torch.Tensor
    joint_pos: torch.Tensor
    joint_vel: torch.Tensor
    reset_envs: Any

    def _init_nonfinite_guard(self) -> None:
        import mujoco

        self._bad_state_warnings = [getattr(mujoco.mjtWarning, name) for name in BAD_STATE_WARNINGS]
        self._nonfinite_np = np.zeros(self.num_envs, dtype=bool)
        self.nonfinite = torch.from_numpy(self._nonfinite_np)
        """(N,) bool: the robots put back in the nominal state by the last step (their state had become
        non-finite); see :mod:`legged_thermal.sim.nonfinite`."""

    def _put_back_nonfinite_robots(self, tau_sq: np.ndarray) -> None:
        """Flag the robots that MuJoCo reset for a bad state, or whose state or torques are not finite,
        and reset them to the nominal state."""
        state = (self.base_pos, self.base_quat, self.base_lin_vel_w, self.base_ang_vel_w)
        finite = torch.isfinite(torch.cat([*state, self.joint_pos, self.joint_vel], dim=1)).all(dim=1)
        spin = torch.cat([self.base_ang_vel_w, self.joint_vel], dim=1).abs().amax(dim=1)
        runaway = (torch.linalg.vector_norm(self.base_lin_vel_w, dim=1) > self.cfg.runaway_lin_speed) | (
            spin > self.cfg.runaway_ang_speed
        )
        flags = self._nonfinite_np
        flags[:] = ~finite.numpy() | runaway.numpy() | ~np.isfinite(tau_sq).all(axis=1)
        for i, d in enumerate(self.datas):
            for warning in self._bad_state_warnings:
                if d.warning[warning].number:
                    flags[i] = True
                    d.warning[warning].number = 0  # noted: the next blow-up raises it again
        if flags.any():
            n = self.num_envs
            self.reset_envs(self.nonfinite, self.default_joint_pos.expand(n, -1), torch.zeros(n, NUM_JOINTS))
