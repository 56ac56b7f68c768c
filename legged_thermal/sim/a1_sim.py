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

from pathlib import Path

import numpy as np
import torch

from legged_thermal.masks import assign_rows, rows
from legged_thermal.resources import resource_path
from legged_thermal.sim.config import SimConfig
from legged_thermal.sim.contacts import ContactFlags
from legged_thermal.sim.terrain import HeightfieldTerrain, make_heightfield, spawn_grid

JOINT_NAMES = [f"{leg}_{part}" for leg in ("FR", "FL", "RR", "RL") for part in ("hip", "thigh", "calf")]
FOOT_NAMES = ["FR_foot", "FL_foot", "RR_foot", "RL_foot"]
THIGH_NAMES = ["FR_thigh", "FL_thigh", "RR_thigh", "RL_thigh"]
FOOT_OFFSET = (0.0, 0.0, -0.2)
"""Foot sphere centre in the calf frame [m]."""


def a1_mjcf_path() -> Path:
    """Path of the packaged A1 MJCF."""
    return resource_path("robots", "a1", "a1.xml")


def default_joint_pos() -> torch.Tensor:
    """Default standing pose [rad], (12,) on the CPU.

    Hip -0.1 right / +0.1 left, thigh 0.8 front / 1.0 rear, calf -1.5.
    """
    pose = []
    for leg in ("FR", "FL", "RR", "RL"):
        pose += [0.1 if leg[1] == "L" else -0.1, 0.8 if leg[0] == "F" else 1.0, -1.5]
    return torch.tensor(pose, dtype=torch.float32)


def quat_rotate(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rotate vectors ``v`` (..., 3) by unit quaternions ``q`` (..., 4) in (x, y, z, w) order."""
    xyz, w = q[..., :3], q[..., 3:4]
    t = 2.0 * torch.cross(xyz, v, dim=-1)
    return v + w * t + torch.cross(xyz, t, dim=-1)


def quat_rotate_inverse(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rotate vectors ``v`` (..., 3) by the inverse of unit quaternions ``q`` (..., 4), (x, y, z, w)."""
    return quat_rotate(torch.cat([-q[..., :3], q[..., 3:4]], dim=-1), v)


class A1Sim(ContactFlags):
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

        # --- spawn points and terrain ----------------------------------------------------------
        origins = spawn_grid(n, cfg.env_spacing)
        self.terrain: HeightfieldTerrain | None = None
        if cfg.terrain == "heightfield":
            span = origins[:, :2].max(axis=0) - origins[:, :2].min(axis=0) + 2.0 * cfg.hfield_border
            self.terrain = make_heightfield(
                float(span[0]),
                float(span[1]),
                cell=cfg.hfield_cell_size,
                height_noise=cfg.height_noise,
                max_slope=cfg.max_slope,
                seed=seed,
            )
            origins[:, 2] = self.terrain.height_at(origins[:, :2])
        self.env_origins = torch.as_tensor(origins, device=self.device)
        """(N, 3) spawn points [m], world frame; z is the terrain height there."""

        # --- model -----------------------------------------------------------------------------
        self.model = self._build_model(origins)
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

        self.solver = newton.solvers.SolverMuJoCo(
            model,
            solver="newton",
            integrator="implicitfast",
            cone="pyramidal",
            iterations=cfg.solver_iterations,
            ls_iterations=cfg.ls_iterations,
            nconmax=cfg.nconmax,
            njmax=cfg.njmax,
            use_mujoco_contacts=True,
            kinematic_switchable_roots=False,  # no unused per-world weld constraints
        )
        # Convergence notices ("solver iterations limit reached") are expected at a small iteration cap;
        # keep the genuine capacity-overflow warnings.
        overflow = self.solver._mujoco_warp.OverflowType
        opt = self.solver.mjw_model.opt
        opt.warn_overflow = int(opt.warn_overflow) & ~int(overflow.ITERATIONS | overflow.LS_ITERATIONS)

        self.state_0 = model.state()
        self.state_1 = model.state()
        self.control = model.control()
        self._init_buffers(record_substeps)
        self._init_views()
        self._init_contact_slots()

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

    def _build_model(self, origins: np.ndarray):
        newton, cfg = self._newton, self.cfg
        template = newton.ModelBuilder()
        newton.solvers.SolverMuJoCo.register_custom_attributes(template)
        # MuJoCo-style contacts: no detection envelope beyond touching (fewer, cheaper contacts).
        template.default_shape_cfg.gap = 0.0
        template.default_shape_cfg.margin = 0.0
        template.add_mjcf(str(a1_mjcf_path()), enable_self_collisions=False)
        if self.terrain is not None:
            self._trunk_box_to_capsule(template)

        builder = newton.ModelBuilder(gravity=(0.0, 0.0, cfg.gravity))
        newton.solvers.SolverMuJoCo.register_custom_attributes(builder)
        builder.replicate(template, self.num_envs)
        ground_cfg = newton.ModelBuilder.ShapeConfig(mu=cfg.ground_friction, gap=0.0, margin=0.0)
        if self.terrain is None:
            builder.add_ground_plane(cfg=ground_cfg)
        else:
            heights = self.terrain.heights
            field = newton.Heightfield(
                data=heights,
                nrow=heights.shape[0],
                ncol=heights.shape[1],
                hx=self.terrain.half_x,
                hy=self.terrain.half_y,
                min_z=float(heights.min()),
                max_z=float(heights.max()),
            )
            builder.add_shape_heightfield(heightfield=field, cfg=ground_cfg, label="terrain")
            # Flat ground just below the heightfield for robots that walk off its edge.
            builder.add_ground_plane(height=float(heights.min()) - 0.005, cfg=ground_cfg)
        model = builder.finalize(device=self._wp_device)
        # Start every world at its spawn point (the solver's reference configuration uses model.joint_q).
        joint_q = model.joint_q.numpy().reshape(self.num_envs, -1)
        joint_q[:, 0:3] = origins + np.array([0.0, 0.0, cfg.base_init_height], dtype=np.float32)
        joint_q[:, 7:19] = default_joint_pos().numpy()
        model.joint_q.assign(joint_q.reshape(-1))
        return model

    def _trunk_box_to_capsule(self, template) -> None:
        """Replace the trunk box collider by a capsule along x (heightfield terrain only).

        MuJoCo-Warp 3.17's box-heightfield collision returns spurious deep contacts with downward
        normals (checked against MuJoCo C on the same scene), which launch a fallen robot; capsule-
        and sphere-heightfield contacts are sound. The capsule (radius 0.05 m, total length 0.25 m)
        spans the box's length and approximates its 0.08 x 0.114 m cross-section.
        """
        wp = self._wp
        index = next(i for i, lbl in enumerate(template.shape_label) if lbl.split("/")[-1] == "trunk")
        radius, half_length = 0.05, 0.125 - 0.05
        template.shape_type[index] = self._newton.GeoType.CAPSULE
        template.shape_scale[index] = wp.vec3(radius, half_length, 0.0)
        position = wp.transform_get_translation(template.shape_transform[index])
        z_to_x = wp.quat_from_axis_angle(wp.vec3(0.0, 1.0, 0.0), 0.5 * np.pi)
        template.shape_transform[index] = wp.transform(position, z_to_x)
        template.shape_collision_radius[index] = radius + half_length

    def _init_buffers(self, record_substeps: bool) -> None:
        wp, n, dec = self._wp, self.num_envs, self.cfg.decimation
        dev = self._wp_device
        k = self._kernels
        # Reset defaults on the device once: a host-to-device copy per reset would stall the GPU queue.
        self._default_base_pos = torch.tensor([0.0, 0.0, self.cfg.base_init_height], device=self.device)
        self._identity_quat = torch.tensor([0.0, 0.0, 0.0, 1.0], device=self.device)
        self._targets_in = wp.zeros((n, k.NUM_JOINTS), dtype=wp.float32, device=dev)
        self._history = wp.zeros((k.DELAY_SLOTS, n, k.NUM_JOINTS), dtype=wp.float32, device=dev)
        self._delay = wp.zeros(n, dtype=wp.int32, device=dev)
        self._strength = wp.ones((n, k.NUM_JOINTS), dtype=wp.float32, device=dev)
        self._tau_sq_sum = wp.zeros((n, k.NUM_JOINTS), dtype=wp.float32, device=dev)
        self._joint_torque = wp.zeros((n, k.NUM_JOINTS), dtype=wp.float32, device=dev)
        self._torque_rms = wp.zeros((n, k.NUM_JOINTS), dtype=wp.float32, device=dev)
        self._base_lin_vel_w = wp.zeros(n, dtype=wp.vec3, device=dev)
        self._base_lin_vel_b = wp.zeros(n, dtype=wp.vec3, device=dev)
        self._base_ang_vel_b = wp.zeros(n, dtype=wp.vec3, device=dev)
        self._projected_gravity_b = wp.zeros(n, dtype=wp.vec3, device=dev)
        self._foot_pos_w = wp.zeros((n, k.NUM_FEET), dtype=wp.vec3, device=dev)
        self._foot_vel_w = wp.zeros((n, k.NUM_FEET), dtype=wp.vec3, device=dev)
        self._slot_force = wp.zeros((n, k.CONTACT_SLOTS), dtype=wp.vec3, device=dev)
        self._world_mask = wp.zeros(n + 1, dtype=wp.bool, device=dev)
        self._log = None
        if record_substeps:
            self._log = [wp.zeros((dec, n, k.NUM_JOINTS), dtype=wp.float32, device=dev) for _ in range(3)]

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
        labels = [lbl.split("/")[-1] for lbl in self.model.shape_label[: self._shapes_per_world]]
        slot_of_name = {name: i for i, name in enumerate(FOOT_NAMES)} | {"trunk": 4}
        slot_of_name |= {name: 5 + i for i, name in enumerate(THIGH_NAMES)}
        missing = set(slot_of_name) - set(labels)
        assert not missing, f"colliders missing from the A1 model: {missing}"
        geom_to_shape = self.solver.mjc_geom_to_newton_shape.numpy()[0]
        geom_slot = np.full(len(geom_to_shape), -1, dtype=np.int32)
        for geom, shape in enumerate(geom_to_shape):
            if 0 <= shape < self._shapes_per_world:
                geom_slot[geom] = slot_of_name.get(labels[shape], -1)
        self._geom_slot = self._wp.array(geom_slot, dtype=self._wp.int32, device=self._wp_device)
        self._is_collider = torch.zeros(self._shapes_per_world, dtype=torch.bool, device=self.device)
        self._is_collider[[labels.index(name) for name in slot_of_name]] = True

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
            k.push_targets_kernel, dim=(n, k.NUM_JOINTS), inputs=[self._targets_in, self._history], device=dev
        )
        log = self._log if self._log is not None else [None, None, None]
        for substep in range(cfg.decimation):
            wp.launch(
                k.pd_torque_kernel,
                dim=(n, k.NUM_JOINTS),
                inputs=[
                    self.state_0.joint_q,
                    self.state_0.joint_qd,
                    self._history,
                    self._delay,
                    self._strength,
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
            if cfg.decimation % 2 == 1 and substep == cfg.decimation - 1:
                self.state_0.assign(self.state_1)  # keep state_0 the same object (views, graph)
            else:
                self.state_0, self.state_1 = self.state_1, self.state_0
        self._update_derived(contacts=True)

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
        steps = steps.to(self.device).clamp(0, self._kernels.DELAY_SLOTS - 1).to(torch.int32)
        assign_rows(self._delay_t, env_mask.to(self.device), steps)

    # ------------------------------------------------------------------------------------------
    # derived read-outs
    # ------------------------------------------------------------------------------------------

    @property
    def base_height(self) -> torch.Tensor:
        """(N,) height of the trunk frame origin above the ground directly below it [m]."""
        if self.terrain is None:
            return self.base_pos[:, 2]
        return self.base_pos[:, 2] - self.terrain_height(self.base_pos[:, :2])

    @property
    def external_force_w(self) -> torch.Tensor:
        """(N, 3) view: the persistent external force on each trunk [N], world frame."""
        return self._body_f[0][:, 0, 0:3]

    @property
    def total_mass(self) -> torch.Tensor:
        """(N,) robot mass including the payload [kg]."""
        return self._body_mass.sum(dim=1)

    def terrain_height(self, xy: torch.Tensor) -> torch.Tensor:
        """Ground height [m] under world points ``xy`` (..., 2) [m]: bilinear on the heightfield, 0 on plane.

        Points beyond the heightfield take the height of its nearest edge sample.
        """
        if self.terrain is None:
            return torch.zeros(xy.shape[:-1], device=xy.device)
        if not hasattr(self, "_terrain_heights"):
            self._terrain_heights = torch.as_tensor(self.terrain.heights, device=self.device)
        h = self._terrain_heights
        cell = self.terrain.cell
        u = ((xy[..., 0] + self.terrain.half_x) / cell).clamp(0.0, h.shape[1] - 1.000001)
        v = ((xy[..., 1] + self.terrain.half_y) / cell).clamp(0.0, h.shape[0] - 1.000001)
        c0, r0 = u.floor().long(), v.floor().long()
        fu, fv = u - c0, v - r0
        return (
            h[r0, c0] * (1 - fu) * (1 - fv)
            + h[r0, c0 + 1] * fu * (1 - fv)
            + h[r0 + 1, c0] * (1 - fu) * fv
            + h[r0 + 1, c0 + 1] * fu * fv
        )
