"""Single-robot plain-MuJoCo (C library, CPU) backend with the same interface as :class:`A1Sim`.

For sim-to-sim checks and playback: it loads the same MJCF, adds a ground plane and runs the same PD law
and RMS-torque computation in Python around ``mj_step``. Attributes have the names, shapes (leading
dimension 1), frames and conventions of :class:`legged_thermal.sim.A1Sim`, so environment and play code
can drive either. Differences: one robot, CPU only, plane terrain only, no action delay.

MuJoCo itself stores quaternions as (w, x, y, z) and the free joint's angular velocity in the body
frame; this class converts to the project's (x, y, z, w) quaternions and world-frame angular velocity.
"""

from __future__ import annotations

import mujoco
import numpy as np
import torch

from legged_thermal.sim.a1_sim import (
    CONTACT_THRESHOLD,
    FOOT_NAMES,
    FOOT_OFFSET,
    JOINT_NAMES,
    THIGH_NAMES,
    a1_mjcf_path,
    default_joint_pos,
)
from legged_thermal.sim.config import SimConfig

CALF_NAMES = ["FR_calf", "FL_calf", "RR_calf", "RL_calf"]


class MujocoA1Sim:
    """One A1 on a plane in MuJoCo (C), stepped with the project's PD law.

    Args:
        cfg: The same settings as for :class:`A1Sim` (terrain must be ``"plane"``).
        num_envs: Must be 1.
        device: Must be ``"cpu"``; tensors live on the CPU.
        seed: Unused (kept for signature compatibility).
    """

    def __init__(self, cfg: SimConfig, num_envs: int = 1, device: str = "cpu", *, seed: int = 0) -> None:
        if num_envs != 1 or torch.device(device).type != "cpu" or cfg.terrain != "plane":
            raise ValueError("MujocoA1Sim simulates one robot on a plane on the CPU")
        del seed
        self.cfg = cfg
        self.num_envs = 1
        self.device = torch.device("cpu")
        self.joint_names = list(JOINT_NAMES)
        self.foot_names = list(FOOT_NAMES)
        self.default_joint_pos = default_joint_pos()
        self.env_origins = torch.zeros(1, 3)

        spec = mujoco.MjSpec.from_file(str(a1_mjcf_path()))
        spec.worldbody.add_geom(
            name="ground",
            type=mujoco.mjtGeom.mjGEOM_PLANE,
            size=[0.0, 0.0, 1.0],
            contype=0,
            conaffinity=1,  # robot colliders: contype 1, conaffinity 0
            friction=[cfg.ground_friction, 0.005, 0.0001],
        )
        spec.option.timestep = cfg.sim_dt
        spec.option.gravity = [0.0, 0.0, cfg.gravity]
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        spec.option.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
        spec.option.solver = mujoco.mjtSolver.mjSOL_NEWTON
        spec.option.iterations = cfg.solver_iterations
        spec.option.ls_iterations = cfg.ls_iterations
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model

        def body_id(name: str) -> int:
            return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)

        def geom_id(name: str) -> int:
            return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)

        self.body_names = [m.body(i).name for i in range(1, m.nbody)]
        self._trunk = body_id("trunk")
        self._calves = [body_id(name) for name in CALF_NAMES]
        self._geom_slot = np.full(m.ngeom, -1, dtype=np.int64)
        for slot, name in enumerate([*FOOT_NAMES, "trunk", *THIGH_NAMES]):
            self._geom_slot[geom_id(name)] = slot
        self._colliders = np.flatnonzero(self._geom_slot >= 0)
        self.joint_limits = torch.as_tensor(m.jnt_range[1:], dtype=torch.float32)
        """(12, 2) joint position limits [rad]: lower, upper."""
        self._nominal = (float(m.body_mass[self._trunk]), m.body_ipos[self._trunk].copy())
        self._nominal_inertia = m.body_inertia[self._trunk].copy()

        self._strength = np.ones(12)
        self._targets = np.zeros(12)
        self.base_pos = torch.zeros(1, 3)
        """(1, 3) trunk frame origin [m], world frame."""
        self.base_quat = torch.zeros(1, 4)
        """(1, 4) trunk orientation (x, y, z, w)."""
        self.base_lin_vel_w = torch.zeros(1, 3)
        self.base_ang_vel_w = torch.zeros(1, 3)
        self.base_lin_vel_b = torch.zeros(1, 3)
        self.base_ang_vel_b = torch.zeros(1, 3)
        self.projected_gravity_b = torch.zeros(1, 3)
        self.joint_pos = torch.zeros(1, 12)
        self.joint_vel = torch.zeros(1, 12)
        self.joint_torque = torch.zeros(1, 12)
        self.torque_rms = torch.zeros(1, 12)
        self.foot_pos_w = torch.zeros(1, 4, 3)
        self.foot_vel_w = torch.zeros(1, 4, 3)
        self._slot_force = torch.zeros(1, 9, 3)
        self.foot_contact_force = self._slot_force[:, 0:4]
        self.trunk_contact_force = self._slot_force[:, 4]
        self.thigh_contact_force = self._slot_force[:, 5:9]
        self.body_pos_w = torch.zeros(1, m.nbody - 1, 3)
        self.body_quat_w = torch.zeros(1, m.nbody - 1, 4)
        self.reset_envs(torch.zeros(1, dtype=torch.long), self.default_joint_pos[None], torch.zeros(1, 12))

    # ------------------------------------------------------------------------------------------

    def step(self, joint_targets: torch.Tensor) -> None:
        """One control step: ``decimation`` MuJoCo steps under the PD law (see :meth:`A1Sim.step`)."""
        cfg, m, d = self.cfg, self.model, self.data
        target = joint_targets.detach().cpu().double().numpy().reshape(12)
        tau_sq = np.zeros(12)
        tau = np.zeros(12)
        for _ in range(cfg.decimation):
            q, qd = d.qpos[7:], d.qvel[6:]
            tau = self._strength * (cfg.kp * (target - q) - cfg.kd * qd)
            tau = np.clip(tau, -cfg.torque_limit, cfg.torque_limit)
            d.qfrc_applied[6:] = tau
            tau_sq += tau * tau
            mujoco.mj_step(m, d)
        self.joint_torque.copy_(torch.from_numpy(tau)[None])
        self.torque_rms.copy_(torch.from_numpy(np.sqrt(tau_sq / cfg.decimation))[None])
        self._contact_forces()
        mujoco.mj_kinematics(m, d)  # poses at the new state (contacts stay those of the last substep)
        mujoco.mj_comPos(m, d)
        mujoco.mj_comVel(m, d)
        self._read_state()

    def _contact_forces(self) -> None:
        m, d = self.model, self.data
        forces = np.zeros((9, 3))
        wrench = np.zeros(6)
        for i in range(d.ncon):
            contact = d.contact[i]
            slots = self._geom_slot[contact.geom]
            if (slots < 0).all():
                continue
            mujoco.mj_contactForce(m, d, i, wrench)
            force_w = contact.frame.reshape(3, 3).T @ wrench[:3]  # acts on geom[1]
            if slots[1] >= 0:
                forces[slots[1]] += force_w
            if slots[0] >= 0:
                forces[slots[0]] -= force_w
        self._slot_force.copy_(torch.from_numpy(forces)[None])

    def _read_state(self) -> None:
        m, d = self.model, self.data
        quat_xyzw = np.roll(d.qpos[3:7], -1)
        rot = d.xmat[self._trunk].reshape(3, 3)  # body to world
        omega_b = d.qvel[3:6]
        lin_w = d.qvel[0:3]  # free joint: world-frame velocity of the body origin
        self.base_pos.copy_(torch.from_numpy(d.qpos[0:3].copy())[None])
        self.base_quat.copy_(torch.from_numpy(quat_xyzw)[None])
        self.base_lin_vel_w.copy_(torch.from_numpy(lin_w.copy())[None])
        self.base_ang_vel_w.copy_(torch.from_numpy(rot @ omega_b)[None])
        self.base_lin_vel_b.copy_(torch.from_numpy(rot.T @ lin_w)[None])
        self.base_ang_vel_b.copy_(torch.from_numpy(omega_b.copy())[None])
        self.projected_gravity_b.copy_(torch.from_numpy(rot.T @ np.array([0.0, 0.0, -1.0]))[None])
        self.joint_pos.copy_(torch.from_numpy(d.qpos[7:].copy())[None])
        self.joint_vel.copy_(torch.from_numpy(d.qvel[6:].copy())[None])
        velocity = np.zeros(6)
        for f, body in enumerate(self._calves):
            p = d.xpos[body] + d.xmat[body].reshape(3, 3) @ np.array(FOOT_OFFSET)
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_XBODY, body, velocity, 0)  # (rot, lin), world
            self.foot_pos_w[0, f] = torch.from_numpy(p)
            self.foot_vel_w[0, f] = torch.from_numpy(velocity[3:] + np.cross(velocity[:3], p - d.xpos[body]))
        self.body_pos_w.copy_(torch.from_numpy(d.xpos[1:].copy())[None])
        self.body_quat_w.copy_(torch.from_numpy(np.roll(d.xquat[1:], -1, axis=1))[None])

    # ------------------------------------------------------------------------------------------

    def reset_envs(
        self,
        env_ids: torch.Tensor,
        joint_pos: torch.Tensor,
        joint_vel: torch.Tensor,
        base_pos: torch.Tensor | None = None,
        base_quat: torch.Tensor | None = None,
        base_lin_vel: torch.Tensor | None = None,
        base_ang_vel: torch.Tensor | None = None,
    ) -> None:
        """Set the robot's state (same arguments and conventions as :meth:`A1Sim.reset_envs`)."""
        if env_ids.numel() == 0:
            return
        m, d = self.model, self.data

        def row(x: torch.Tensor | None, default: list[float]) -> np.ndarray:
            return np.array(default) if x is None else x.detach().cpu().double().numpy().reshape(-1)

        quat_xyzw = row(base_quat, [0.0, 0.0, 0.0, 1.0])
        quat_xyzw = quat_xyzw / np.linalg.norm(quat_xyzw)
        d.qpos[0:3] = row(base_pos, [0.0, 0.0, self.cfg.base_init_height])
        d.qpos[3:7] = np.roll(quat_xyzw, 1)
        d.qpos[7:] = row(joint_pos, [0.0] * 12)
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, d.qpos[3:7])
        d.qvel[0:3] = row(base_lin_vel, [0.0, 0.0, 0.0])
        d.qvel[3:6] = rot.reshape(3, 3).T @ row(base_ang_vel, [0.0, 0.0, 0.0])  # MuJoCo: body frame
        d.qvel[6:] = row(joint_vel, [0.0] * 12)
        d.qacc_warmstart[:] = 0.0
        d.time = 0.0
        mujoco.mj_forward(m, d)
        self.joint_torque.zero_()
        self.torque_rms.zero_()
        self._slot_force.zero_()
        self._read_state()

    def set_payload(self, env_ids: torch.Tensor, mass_kg: torch.Tensor, com_offset_m: torch.Tensor) -> None:
        """Trunk payload, with the semantics of :meth:`A1Sim.set_payload`."""
        if env_ids.numel() == 0:
            return
        m = self.model
        nominal_mass, nominal_com = self._nominal
        mass = nominal_mass + float(mass_kg.reshape(-1)[0])
        m.body_mass[self._trunk] = mass
        m.body_ipos[self._trunk] = nominal_com + com_offset_m.detach().cpu().double().numpy().reshape(3)
        m.body_inertia[self._trunk] = self._nominal_inertia * mass / nominal_mass
        d = self.data
        qpos, qvel, warmstart = d.qpos.copy(), d.qvel.copy(), d.qacc_warmstart.copy()
        mujoco.mj_setConst(m, d)  # derived constants (subtree masses, inverse weights); uses d as scratch
        d.qpos[:], d.qvel[:], d.qacc_warmstart[:] = qpos, qvel, warmstart
        mujoco.mj_forward(m, d)

    def set_friction(self, env_ids: torch.Tensor, mu: torch.Tensor) -> None:
        """Sliding friction of the robot colliders [-] (they have priority over the ground)."""
        if env_ids.numel() == 0:
            return
        self.model.geom_friction[self._colliders, 0] = float(mu.reshape(-1)[0])

    def set_external_force(self, env_ids: torch.Tensor, force_w: torch.Tensor) -> None:
        """Persistent force at the trunk CoM [N], world frame."""
        if env_ids.numel() == 0:
            return
        self.data.xfrc_applied[self._trunk, :3] = force_w.detach().cpu().double().numpy().reshape(3)

    def set_motor_strength(self, env_ids: torch.Tensor, scale: torch.Tensor) -> None:
        """PD torque multipliers (before the clip), (1, 12)."""
        if env_ids.numel() == 0:
            return
        self._strength = scale.detach().cpu().double().numpy().reshape(12)

    def set_action_delay(self, env_ids: torch.Tensor, steps: torch.Tensor) -> None:
        """Only zero delay is supported by this backend."""
        if env_ids.numel() and int(steps.abs().max()) != 0:
            raise NotImplementedError("MujocoA1Sim has no action delay")

    @property
    def base_height(self) -> torch.Tensor:
        """(1,) height of the trunk frame origin above the plane [m]."""
        return self.base_pos[:, 2]

    @property
    def external_force_w(self) -> torch.Tensor:
        """(1, 3) persistent external force on the trunk [N], world frame."""
        return torch.from_numpy(self.data.xfrc_applied[self._trunk, :3].copy()).float()[None]

    @property
    def total_mass(self) -> torch.Tensor:
        """(1,) robot mass including the payload [kg]."""
        return torch.tensor([float(self.model.body_mass.sum())])

    @property
    def foot_contact(self) -> torch.Tensor:
        """(1, 4) bool: foot ground-reaction force above ``CONTACT_THRESHOLD``."""
        return self.foot_contact_force.norm(dim=-1) > CONTACT_THRESHOLD

    @property
    def trunk_contact(self) -> torch.Tensor:
        """(1,) bool: the trunk touches the ground."""
        return self.trunk_contact_force.norm(dim=-1) > CONTACT_THRESHOLD

    @property
    def thigh_contact(self) -> torch.Tensor:
        """(1, 4) bool: each thigh touches the ground."""
        return self.thigh_contact_force.norm(dim=-1) > CONTACT_THRESHOLD

    def terrain_height(self, xy: torch.Tensor) -> torch.Tensor:
        """Ground height [m] under ``xy`` (..., 2): 0 (plane)."""
        return torch.zeros(xy.shape[:-1])
