"""Batched Unitree A1 simulator: Newton ``SolverMuJoCo`` (MuJoCo-Warp) with a Warp PD torque loop.

One Newton world per environment (``ModelBuilder.replicate``), one ground shared by all worlds. Each
control step runs ``decimation`` physics substeps; per substep one Warp kernel computes the clipped PD
torques, writes them as generalized joint forces and accumulates tau^2 for the RMS torque. On CUDA
the whole control step is captured once as a CUDA graph and replayed.

Conventions:
    * World frame: x forward, y left, z up, gravity -z.
    * Quaternions are (x, y, z, w), Newton's and Warp's order (MuJoCo uses (w, x, y, z)).
    * Joint order everywhere: FR, FL, RR, RL x (hip, thigh, calf); feet FR, FL, RR, RL.
    * ``base_pos`` is the trunk frame origin; ``base_lin_vel_w`` is the velocity of that point.
    * Tensors are float32 on ``device``. Attributes documented as views alias simulator memory: they
      change after every :meth:`A1Sim.step` and :meth:`A1Sim.reset_envs`; ``.clone()`` to keep a value.

Streams: Warp launches (and the graph replay) use Warp's stream for the device, which is a blocking
stream, so it is ordered with PyTorch work on PyTorch's default (legacy) stream. Callers that run
PyTorch on other streams must synchronise themselves.
"""

from __future__ import annotations

import numpy as np
import torch

from legged_thermal.masks import assign_rows, rows
from legged_thermal.sim.config import SimConfig
from legged_thermal.sim.contacts import ContactFlags
from legged_thermal.sim.joint_params import NewtonJointParams
from legged_thermal.sim.newton_hooks import NewtonHooks
from legged_thermal.sim.newton_model import build_model, capacity_overflow_mask, contact_slots, make_solver
from legged_thermal.sim.nonfinite import NewtonNonfiniteGuard
from legged_thermal.sim.robot import (
    CONTACT_SLOTS,
    DELAY_SLOTS,
    FOOT_NAMES,
    FOOT_OFFSET,
    JOINT_NAMES,
    NUM_FEET,
    NUM_JOINTS,
    default_joint_pos,
)
from legged_thermal.sim.rotations import quat_rotate
from legged_thermal.sim.terrain import GroundQueries, HeightfieldTerrain, make_ground


class A1Sim(NewtonHooks, NewtonNonfiniteGuard, GroundQueries, ContactFlags):
    """``num_envs`` A1 robots, each in its own Newton world, stepped together; a
    :class:`legged_thermal.sim.backend.SimBackend`.

    Args:
        cfg: Physics, control and terrain settings.
        num_envs: Number of worlds (robots).
        device: ``"cpu"``, ``"cuda"`` or ``"cuda:N"``.
        seed: Seed of the terrain generator.
        record_substeps: Also keep ``substep_joint_pos``, ``substep_joint_vel`` and ``substep_torque``
            (decimation, N, 12): the state each substep's PD law saw and the torque it applied
            (a debugging and test aid; off for speed).
    """

    def __init__(
        self,
        cfg: SimConfig,
        num_envs: int,
        device: str,
        *,
        seed: int = 0,
        record_substeps: bool = False,
    ) -> None:
        import newton  # heavy imports stay out of module import time
        import warp as wp

        from legged_thermal.sim import kernels

        self._wp, self._newton, self._kernels = wp, newton, kernels
        wp.init()
        self.cfg = cfg
        self.num_envs = num_envs
        self.device = torch.device(device)
        if self.device.type == "cuda" and self.device.index is None:
            self.device = torch.device("cuda", torch.cuda.current_device())
        self._wp_device = wp.device_from_torch(self.device)
        self.joint_names = list(JOINT_NAMES)
        """The 12 joint names: FR, FL, RR, RL x (hip, thigh, calf)."""
        self.foot_names = list(FOOT_NAMES)
        """Foot geom names FR_foot, FL_foot, RR_foot, RL_foot (order of the foot tensors)."""
        self.default_joint_pos = default_joint_pos().to(self.device)
        """(12,) default standing pose [rad]."""
        n = num_envs

        # --- spawn points, terrain, model ------------------------------------------------------
        origins, self.terrain = make_ground(cfg, n, seed)
        self.terrain: HeightfieldTerrain | None
        """The heightfield (periodic; :mod:`legged_thermal.sim.terrain`), or None for the plane z = 0."""
        self.env_origins = torch.as_tensor(origins, device=self.device)
        """(N, 3) spawn points [m], world frame; z is the terrain height there."""
        self.model = build_model(cfg, n, origins, self.terrain, self._wp_device)
        model = self.model
        self._bodies_per_world = model.body_count // n
        self._coords_per_world = model.joint_coord_count // n
        self._dofs_per_world = model.joint_dof_count // n
        self._shapes_per_world = sum(1 for w in model.shape_world.numpy() if w == 0)
        labels = [lbl.split("/")[-1] for lbl in model.body_label[: self._bodies_per_world]]
        self.body_names = labels
        """Names of the 13 bodies of a world: trunk, then FR/FL/RR/RL x (hip, thigh, calf)."""
        assert self._coords_per_world == 19 and self._dofs_per_world == 18, "unexpected A1 model layout"
        assert labels[0] == "trunk" and labels[3] == "FR_calf" and labels[12] == "RL_calf", labels
        limits = [
            getattr(model, f"joint_limit_{side}").numpy()[6 : self._dofs_per_world]
            for side in ("lower", "upper")
        ]
        self.joint_limits = torch.as_tensor(np.stack(limits, axis=1), device=self.device)
        """(12, 2) joint position limits [rad]: lower, upper (from the MJCF ranges)."""

        self.solver = make_solver(model, cfg)
        self._capacity_mask = capacity_overflow_mask(self.solver)
        self._joint_params = NewtonJointParams(model, n)

        self.state_0 = model.state()
        self.state_1 = model.state()
        self.control = model.control()
        self._init_buffers(record_substeps)
        self._init_views()
        self._init_contact_slots()
        self._init_nonfinite_guard()

        # --- initial state, warm-up (kernel compilation, lazy solver buffers), graph capture ----
        all_envs = torch.ones(n, dtype=torch.bool, device=self.device)
        self.reset_envs(
            all_envs, self.default_joint_pos.expand(n, -1), torch.zeros(n, 12, device=self.device)
        )
        self._control_step()
        self.reset_envs(
            all_envs, self.default_joint_pos.expand(n, -1), torch.zeros(n, 12, device=self.device)
        )
        self._graph = None
        if cfg.use_cuda_graph and self._wp_device.is_cuda:
            with wp.ScopedCapture(device=self._wp_device) as capture:
                self._control_step()
            self._graph = capture.graph

    # ------------------------------------------------------------------------------------------
    # construction
    # ------------------------------------------------------------------------------------------

    def _init_buffers(self, record_substeps: bool) -> None:
        wp, n, dec = self._wp, self.num_envs, self.cfg.decimation
        dev = self._wp_device
        # Reset defaults on the device once: a host-to-device copy per reset would stall the GPU queue.
        self._default_base_pos = torch.tensor([0.0, 0.0, self.cfg.base_init_height], device=self.device)
        self._identity_quat = torch.tensor([0.0, 0.0, 0.0, 1.0], device=self.device)
        self._targets_in = wp.zeros((n, NUM_JOINTS), dtype=wp.float32, device=dev)
        self._history = wp.zeros((DELAY_SLOTS, n, NUM_JOINTS), dtype=wp.float32, device=dev)
        self._delay = wp.zeros(n, dtype=wp.int32, device=dev)
        self._strength = wp.ones((n, NUM_JOINTS), dtype=wp.float32, device=dev)
        self._tau_sq_sum = wp.zeros((n, NUM_JOINTS), dtype=wp.float32, device=dev)
        self._joint_torque = wp.zeros((n, NUM_JOINTS), dtype=wp.float32, device=dev)
        self._torque_rms = wp.zeros((n, NUM_JOINTS), dtype=wp.float32, device=dev)
        self._base_lin_vel_w = wp.zeros(n, dtype=wp.vec3, device=dev)
        self._base_lin_vel_b = wp.zeros(n, dtype=wp.vec3, device=dev)
        self._base_ang_vel_b = wp.zeros(n, dtype=wp.vec3, device=dev)
        self._projected_gravity_b = wp.zeros(n, dtype=wp.vec3, device=dev)
        self._foot_pos_w = wp.zeros((n, NUM_FEET), dtype=wp.vec3, device=dev)
        self._foot_vel_w = wp.zeros((n, NUM_FEET), dtype=wp.vec3, device=dev)
        self._slot_force = wp.zeros((n, CONTACT_SLOTS), dtype=wp.vec3, device=dev)
        self._world_mask = wp.zeros(n + 1, dtype=wp.bool, device=dev)
        self._capacity_overflow = wp.zeros(n, dtype=wp.int32, device=dev)
        self._log = None
        if record_substeps:
            self._log = [wp.zeros((dec, n, NUM_JOINTS), dtype=wp.float32, device=dev) for _ in range(3)]

    def _init_views(self) -> None:
        wp, n = self._wp, self.num_envs
        t = wp.to_torch
        jq = t(self.state_0.joint_q).view(n, self._coords_per_world)
        jqd = t(self.state_0.joint_qd).view(n, self._dofs_per_world)
        bq = t(self.state_0.body_q).view(n, self._bodies_per_world, 7)
        bqd = t(self.state_0.body_qd).view(n, self._bodies_per_world, 6)
        self._jq, self._jqd = jq, jqd
        self.base_pos = jq[:, 0:3]
        """(N, 3) view: trunk frame origin [m], world frame."""
        self.base_quat = jq[:, 3:7]
        """(N, 4) view: trunk orientation, quaternion (x, y, z, w), body to world."""
        self.joint_pos = jq[:, 7:]
        """(N, 12) view: joint angles [rad]."""
        self.base_ang_vel_w = jqd[:, 3:6]
        """(N, 3) view: trunk angular velocity [rad/s], world frame."""
        self.joint_vel = jqd[:, 6:]
        """(N, 12) view: joint speeds [rad/s]."""
        self.body_pos_w = bq[..., 0:3]
        """(N, 13, 3) view: body frame origins [m], world frame, in ``body_names`` order."""
        self.body_quat_w = bq[..., 3:7]
        """(N, 13, 4) view: body orientations (x, y, z, w)."""
        self.body_lin_vel_w = bqd[..., 0:3]
        """(N, 13, 3) view: body centre-of-mass velocities [m/s], world frame."""
        self.body_ang_vel_w = bqd[..., 3:6]
        """(N, 13, 3) view: body angular velocities [rad/s], world frame."""
        self.base_lin_vel_w = t(self._base_lin_vel_w)
        """(N, 3): velocity of the trunk frame origin [m/s], world frame."""
        self.base_lin_vel_b = t(self._base_lin_vel_b)
        """(N, 3): ``base_lin_vel_w`` in the base frame [m/s]."""
        self.base_ang_vel_b = t(self._base_ang_vel_b)
        """(N, 3): trunk angular velocity in the base frame [rad/s]."""
        self.projected_gravity_b = t(self._projected_gravity_b)
        """(N, 3): unit gravity direction (0, 0, -1) expressed in the base frame [-]."""
        self.joint_torque = t(self._joint_torque)
        """(N, 12): PD torque applied during the last substep [Nm]."""
        self.torque_rms = t(self._torque_rms)
        """(N, 12): RMS of the PD torques over the substeps of the last control step [Nm] (paper eq. 6)."""
        self.foot_pos_w = t(self._foot_pos_w)
        """(N, 4, 3): foot sphere centres [m], world frame."""
        self.foot_vel_w = t(self._foot_vel_w)
        """(N, 4, 3): foot sphere centre velocities [m/s], world frame."""
        slot_force = t(self._slot_force)
        self.foot_contact_force = slot_force[:, 0:4]
        """(N, 4, 3): ground reaction force on each foot [N], world frame (last substep)."""
        self.trunk_contact_force = slot_force[:, 4]
        """(N, 3): ground contact force on the trunk box [N], world frame (last substep)."""
        self.thigh_contact_force = slot_force[:, 5:9]
        """(N, 4, 3): ground contact force on each thigh capsule [N], world frame (last substep)."""
        self._slot_force_t = slot_force
        self._targets_in_t = t(self._targets_in)
        self._history_t = t(self._history)
        self._delay_t = t(self._delay)
        self._strength_t = t(self._strength)
        self._world_mask_t = t(self._world_mask)
        self.contact_overflow = t(self._capacity_overflow)
        """(N,) int32: MuJoCo-Warp capacity-overflow bits (``newton_model.CAPACITY_OVERFLOWS``) raised in
        any substep of the last control step; nonzero means contacts or constraint rows were dropped."""
        self._tau_sq_sum_t = t(self._tau_sq_sum)
        if self._log is not None:
            self.substep_joint_pos, self.substep_joint_vel, self.substep_torque = (t(a) for a in self._log)
        # Model properties edited by the randomisation hooks.
        self._body_mass = t(self.model.body_mass).view(n, self._bodies_per_world)
        self._body_inv_mass = t(self.model.body_inv_mass).view(n, self._bodies_per_world)
        self._body_com = t(self.model.body_com).view(n, self._bodies_per_world, 3)
        self._body_inertia = t(self.model.body_inertia).view(n, self._bodies_per_world, 3, 3)
        self._body_inv_inertia = t(self.model.body_inv_inertia).view(n, self._bodies_per_world, 3, 3)
        self._nominal_trunk_mass = float(self._body_mass[0, 0])
        self._nominal_trunk_com = self._body_com[0, 0].clone()
        self._nominal_trunk_inertia = self._body_inertia[0, 0].clone()
        self._nominal_trunk_inv_inertia = torch.linalg.inv(self._nominal_trunk_inertia)
        self._model_changes = 0
        """``ModelFlags`` of the edits the solver has yet to take (see :meth:`_notify_model_changes`)."""
        self._shape_mu = t(self.model.shape_material_mu)[: n * self._shapes_per_world].view(n, -1)
        self._body_f = [t(s.body_f).view(n, self._bodies_per_world, 6) for s in (self.state_0, self.state_1)]

    def _init_contact_slots(self) -> None:
        """Map MuJoCo geoms to force rows (0-3 feet, 4 trunk, 5-8 thighs) and find the robot colliders."""
        geom_slot, colliders = contact_slots(self.model, self.solver, self._shapes_per_world)
        self._geom_slot = self._wp.array(geom_slot, dtype=self._wp.int32, device=self._wp_device)
        self._is_collider = torch.zeros(self._shapes_per_world, dtype=torch.bool, device=self.device)
        self._is_collider[colliders] = True

    # ------------------------------------------------------------------------------------------
    # stepping
    # ------------------------------------------------------------------------------------------

    def step(self, joint_targets: torch.Tensor) -> None:
        """Advance one control step (``decimation`` physics substeps) towards joint position targets.

        Args:
            joint_targets: (N, 12) joint position targets [rad]; copied, so the caller may reuse it.
        """
        self._notify_model_changes()
        self._targets_in_t.copy_(joint_targets)
        if self._graph is not None:
            self._wp.capture_launch(self._graph)
        else:
            self._control_step()

    def _notify_model_changes(self) -> None:
        """Hand the solver the model edits of the randomisation hooks, once for all of them.

        MuJoCo-Warp keeps its own copy of the model; ``notify_model_changed`` refreshes it and, for
        inertial properties, recomputes the mass-dependent constants (``set_const``) of every world.
        Batching the hooks' edits up to the next step runs that once, not once per hook.
        """
        if self._model_changes:
            self.solver.notify_model_changed(self._model_changes)
            self._model_changes = 0

    def _control_step(self) -> None:
        wp, k, cfg, n = self._wp, self._kernels, self.cfg, self.num_envs
        dev = self._wp_device
        wp.launch(
            k.push_targets_kernel, dim=(n, NUM_JOINTS), inputs=[self._targets_in, self._history], device=dev
        )
        log = self._log if self._log is not None else [None, None, None]
        self._capacity_overflow.zero_()
        for substep in range(cfg.decimation):
            wp.launch(
                k.pd_torque_kernel,
                dim=(n, NUM_JOINTS),
                inputs=[
                    self.state_0.joint_q,
                    self.state_0.joint_qd,
                    self._history,
                    self._delay,
                    self._strength,
                    self._joint_params.kp_scale_wp,
                    self._joint_params.kd_scale_wp,
                    cfg.kp,
                    cfg.kd,
                    cfg.torque_limit,
                    substep,
                    cfg.decimation,
                    self._coords_per_world,
                    self._dofs_per_world,
                ],
                outputs=[self.control.joint_f, self._tau_sq_sum, self._joint_torque, self._torque_rms, *log],
                device=dev,
            )
            self.solver.step(self.state_0, self.state_1, self.control, None, cfg.sim_dt)
            wp.launch(
                k.collect_overflow_kernel,
                dim=n,
                inputs=[self.solver.mjw_data.overflow, self._capacity_mask],
                outputs=[self._capacity_overflow],
                device=dev,
            )
            if cfg.decimation % 2 == 1 and substep == cfg.decimation - 1:
                self.state_0.assign(self.state_1)  # keep state_0 the same object (views, graph)
            else:
                self.state_0, self.state_1 = self.state_1, self.state_0
        if cfg.wraps:
            wp.launch(
                k.wrap_positions_kernel,
                dim=n,
                inputs=[wp.vec2(*self.terrain.period), self._coords_per_world, self._bodies_per_world],
                outputs=[self.state_0.joint_q, self.state_0.body_q],
                device=dev,
            )
        self._put_back_nonfinite_worlds()
        self._update_derived(contacts=True)
        self._clear_nonfinite_contact_forces()

    def _update_derived(self, *, contacts: bool) -> None:
        wp, k, n, dev = self._wp, self._kernels, self.num_envs, self._wp_device
        wp.launch(
            k.derived_state_kernel,
            dim=n,
            inputs=[
                self.state_0.body_q,
                self.state_0.body_qd,
                self.model.body_com,
                self._bodies_per_world,
                wp.vec3(*FOOT_OFFSET),
            ],
            outputs=[
                self._base_lin_vel_w,
                self._base_lin_vel_b,
                self._base_ang_vel_b,
                self._projected_gravity_b,
                self._foot_pos_w,
                self._foot_vel_w,
            ],
            device=dev,
        )
        if not contacts:
            return
        d = self.solver.mjw_data
        self._slot_force.zero_()
        wp.launch(
            k.ground_contact_force_kernel,
            dim=d.naconmax,
            inputs=[
                int(self.solver.mjw_model.opt.cone),
                d.contact.frame,
                d.contact.friction,
                d.contact.dim,
                d.contact.efc_address,
                d.contact.adhesion,
                d.contact.geom,
                d.contact.worldid,
                d.efc.force,
                d.njmax,
                d.nacon,
                self._geom_slot,
            ],
            outputs=[self._slot_force],
            device=dev,
        )

    # ------------------------------------------------------------------------------------------
    # resets and randomisation hooks (not captured; call between steps)
    # ------------------------------------------------------------------------------------------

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
        """Set the state of the worlds in ``env_mask``; the others are untouched.

        Runs the same kernels whatever the mask holds (none selected is a no-op), with no host sync. Of
        the values (N rows each), only the rows of the selected worlds are read.

        Args:
            env_mask: (N,) bool, the worlds to reset.
            joint_pos: (N, 12) joint angles [rad]; also fills the action-delay history of these worlds.
            joint_vel: (N, 12) joint speeds [rad/s].
            base_pos: (N, 3) trunk position relative to the world's ``env_origins`` row [m]; default
                (0, 0, ``base_init_height``) (the origin's z is the terrain height there).
            base_quat: (N, 4) trunk orientation (x, y, z, w); default identity. Normalised here.
            base_lin_vel: (N, 3) velocity of the trunk frame origin [m/s], world frame; default zero.
            base_ang_vel: (N, 3) trunk angular velocity [rad/s], world frame; default zero.
        """
        n, dev, f32 = self.num_envs, self.device, torch.float32
        mask = env_mask.to(dev)
        jp = joint_pos.to(dev, f32)
        base_pos = self._default_base_pos if base_pos is None else base_pos.to(dev, f32)
        if base_quat is None:
            base_quat = self._identity_quat.expand(n, 4)
        else:
            base_quat = torch.nn.functional.normalize(base_quat.to(dev, f32), dim=-1)
        assign_rows(self._jq, mask, torch.cat([self.env_origins + base_pos, base_quat, jp], dim=1))
        zeros = torch.zeros(n, 3, device=dev)
        lin = zeros if base_lin_vel is None else base_lin_vel.to(dev, f32)
        ang = zeros if base_ang_vel is None else base_ang_vel.to(dev, f32)
        if base_ang_vel is not None:  # Newton stores the CoM velocity
            lin = lin + torch.cross(ang, quat_rotate(base_quat, self._body_com[:, 0]), dim=-1)
        assign_rows(self._jqd, mask, torch.cat([lin, ang, joint_vel.to(dev, f32)], dim=1))
        assign_rows(self._history_t.transpose(0, 1), mask, jp.unsqueeze(1))
        for buffer in (self._tau_sq_sum_t, self.joint_torque, self.torque_rms, self._slot_force_t):
            buffer.masked_fill_(rows(mask, buffer), 0.0)
        # Clear MuJoCo's warm start of these worlds, and refresh body poses and derived quantities now so
        # that observations computed right after a reset see the new state.
        self._world_mask_t[:n] = mask
        self.solver.reset(self.state_0, self._world_mask, flags=0)
        self._newton.eval_fk(
            self.model,
            self.state_0.joint_q,
            self.state_0.joint_qd,
            self.state_0,
            mask=self._world_mask[:n],
        )
        self._update_derived(contacts=False)

    # ------------------------------------------------------------------------------------------
    # derived read-outs
    # ------------------------------------------------------------------------------------------

    @property
    def external_force_w(self) -> torch.Tensor:
        """(N, 3) view: the persistent external force on each trunk [N], world frame."""
        return self._body_f[0][:, 0, 0:3]

    @property
    def total_mass(self) -> torch.Tensor:
        """(N,) robot mass including the payload [kg]."""
        return self._body_mass.sum(dim=1)
