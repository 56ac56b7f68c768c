"""Plain-MuJoCo (C library, CPU) backend with the same interface as :class:`A1Sim`, for N >= 1 robots.

For sim-to-sim checks, playback and CPU evaluation: it loads the same MJCF, adds the same ground (the
plane, or the same heightfield with the plane below it, the same trunk capsule on it and the same spawn
points as :class:`legged_thermal.sim.A1Sim`) and runs the same PD law, action delay and RMS-torque
computation in Python (numpy, vectorised over the robots) around ``mj_step``. Each robot has its own
``MjModel`` (payload, friction and the joints' friction, damping and armature are per robot) and
``MjData``; they are stepped one after the other on
one CPU thread. Attributes have the names, shapes (leading dimension N), frames and conventions of
:class:`legged_thermal.sim.A1Sim`, so environment and play code can drive either. Differences: CPU only;
on the plane every robot is at the origin of its own world (``env_origins`` is zero).

The state tensors are float32 CPU tensors that share memory with numpy arrays (``torch.from_numpy``);
they are updated in place, so views of them stay valid.

MuJoCo itself stores quaternions as (w, x, y, z) and the free joint's angular velocity in the body
frame; this class converts to the project's (x, y, z, w) quaternions and world-frame angular velocity.
"""

from __future__ import annotations

import copy

import mujoco
import numpy as np
import torch

from legged_thermal.sim.config import SimConfig
from legged_thermal.sim.contacts import ContactFlags
from legged_thermal.sim.mujoco_model import body_id, build_model, check_joints, contact_slots
from legged_thermal.sim.nonfinite import MujocoNonfiniteGuard
from legged_thermal.sim.robot import (
    CALF_NAMES,
    CONTACT_SLOTS,
    DELAY_SLOTS,
    FOOT_NAMES,
    FOOT_OFFSET,
    JOINT_NAMES,
    default_joint_pos,
)
from legged_thermal.sim.terrain import GroundQueries, HeightfieldTerrain, make_ground

OVERFLOW_WARNINGS = (mujoco.mjtWarning.mjWARN_CONTACTFULL, mujoco.mjtWarning.mjWARN_CNSTRFULL)
"""MuJoCo's warnings of a full contact or constraint buffer (contacts dropped)."""


def _ids(env_mask: torch.Tensor) -> np.ndarray:
    """Indices of the robots in ``env_mask`` (N,) bool (a CPU tensor: no device to wait for)."""
    return np.flatnonzero(env_mask.detach().cpu().numpy())


def _rows(x: torch.Tensor, ids: np.ndarray, width: int) -> np.ndarray:
    """Rows ``ids`` of ``x`` (N, width) as float64 numpy."""
    return x.detach().cpu().double().numpy().reshape(-1, width)[ids]


class MujocoA1Sim(MujocoNonfiniteGuard, GroundQueries, ContactFlags):
    """N A1 robots in MuJoCo (C), stepped with the project's PD law; a
    :class:`legged_thermal.sim.backend.SimBackend`.

    Args:
        cfg: The same settings as for :class:`A1Sim`.
        num_envs: Number of robots (each in its own MuJoCo model and data).
        device: Must be ``"cpu"``; tensors live on the CPU.
        seed: Seed of the terrain generator (the same terrain as :class:`A1Sim`'s for the same seed).
    """

    def __init__(self, cfg: SimConfig, num_envs: int = 1, device: str = "cpu", *, seed: int = 0) -> None:
        if num_envs < 1:
            raise ValueError(f"MujocoA1Sim needs num_envs >= 1, got {num_envs}")
        if torch.device(device).type != "cpu":
            raise ValueError(f"MujocoA1Sim runs on the CPU only, got device '{device}'")
        n = num_envs
        self.cfg = cfg
        self.num_envs = n
        self.device = torch.device("cpu")
        self.joint_names = list(JOINT_NAMES)
        self.foot_names = list(FOOT_NAMES)
        self.default_joint_pos = default_joint_pos()
        origins, self.terrain = make_ground(cfg, n, seed)
        self.terrain: HeightfieldTerrain | None
        """The heightfield (:mod:`legged_thermal.sim.terrain`), or None for the plane z = 0."""
        self.env_origins = torch.zeros(n, 3) if self.terrain is None else torch.as_tensor(origins)
        """(N, 3) spawn points [m], world frame, z the ground height there; zero on the plane (each robot
        at the origin of its own MuJoCo world)."""
        self._origins = self.env_origins.double().numpy()

        template = build_model(cfg, self.terrain)
        self.models = [template] + [copy.deepcopy(template) for _ in range(n - 1)]
        """One ``MjModel`` per robot."""
        self.datas = [mujoco.MjData(m) for m in self.models]
        """One ``MjData`` per robot."""
        m = template

        check_joints(m, cfg.robot)
        self.body_names = [m.body(i).name for i in range(1, m.nbody)]
        self._trunk = body_id(m, "trunk")
        self._calves = np.array([body_id(m, name) for name in CALF_NAMES])
        assert (m.body_rootid[self._calves] == self._trunk).all()
        self._geom_slot = contact_slots(m)
        self._colliders = np.flatnonzero(self._geom_slot >= 0)
        self._ground = m.geom_bodyid == 0
        """(ngeom,) bool: the ground's geoms (those of the world body)."""
        self.joint_limits = torch.as_tensor(m.jnt_range[1:], dtype=torch.float32)
        """(12, 2) joint position limits [rad]: lower, upper."""
        self._nominal = (float(m.body_mass[self._trunk]), m.body_ipos[self._trunk].copy())
        self._nominal_inertia = m.body_inertia[self._trunk].copy()
        self._foot_offset = np.array(FOOT_OFFSET)
        self._pyramid_rows = np.arange(4)
        robot_geoms = m.geom_bodyid > 0
        # Fast path: every contact has 4 pyramid rows and is with the ground (no robot geom accepts another).
        self._pyramid3 = bool((m.geom_condim == 3).all() and (m.geom_conaffinity[robot_geoms] == 0).all())

        # Views into each MjData (they alias MuJoCo's buffers for the data's lifetime).
        self._q_views = [d.qpos[7:] for d in self.datas]
        self._qd_views = [d.qvel[6:] for d in self.datas]
        self._qfrc_views = [d.qfrc_applied[6:] for d in self.datas]
        self._pairs = list(zip(self.models, self.datas, strict=True))

        # Control state (float64).
        self._strength = np.ones((n, 12))
        self._kp_scale = np.ones((n, 12))
        self._kd_scale = np.ones((n, 12))
        self._history = np.zeros((DELAY_SLOTS, n, 12))
        self._delay = np.zeros(n, dtype=np.int64)
        self._env_index = np.arange(n)
        self._q = np.zeros((n, 12))
        self._qd = np.zeros((n, 12))
        self._tau = np.zeros((n, 12))
        self._tau_sq = np.zeros((n, 12))
        self._total_mass = np.full(n, float(m.body_mass.sum()))

        # Gathered MuJoCo state (float64).
        nb = m.nbody
        self._qpos = np.zeros((n, m.nq))
        self._qvel = np.zeros((n, m.nv))
        self._xpos = np.zeros((n, nb, 3))
        self._xquat = np.zeros((n, nb, 4))
        self._xmat = np.zeros((n, nb, 9))
        self._cvel = np.zeros((n, nb, 6))
        self._root_com = np.zeros((n, 3))

        # Public state: float32 numpy arrays shared with torch tensors.
        def buffer(*shape: int) -> tuple[np.ndarray, torch.Tensor]:
            array = np.zeros((n, *shape), dtype=np.float32)
            return array, torch.from_numpy(array)

        self._base_pos, self.base_pos = buffer(3)
        """(N, 3) trunk frame origin [m], world frame."""
        self._base_quat, self.base_quat = buffer(4)
        """(N, 4) trunk orientation (x, y, z, w)."""
        self._base_lin_vel_w, self.base_lin_vel_w = buffer(3)
        self._base_ang_vel_w, self.base_ang_vel_w = buffer(3)
        self._base_lin_vel_b, self.base_lin_vel_b = buffer(3)
        self._base_ang_vel_b, self.base_ang_vel_b = buffer(3)
        self._projected_gravity_b, self.projected_gravity_b = buffer(3)
        self._joint_pos, self.joint_pos = buffer(12)
        self._joint_vel, self.joint_vel = buffer(12)
        self._joint_torque, self.joint_torque = buffer(12)
        """(N, 12) PD torque applied during the last substep [Nm]."""
        self._torque_rms, self.torque_rms = buffer(12)
        """(N, 12) RMS of the PD torque over the last control step's substeps [Nm]."""
        self._foot_pos_w, self.foot_pos_w = buffer(4, 3)
        self._foot_vel_w, self.foot_vel_w = buffer(4, 3)
        self._slot_force, slot_force = buffer(CONTACT_SLOTS, 3)
        self.foot_contact_force = slot_force[:, 0:4]
        """(N, 4, 3) ground force on each foot [N], world frame (last substep)."""
        self.trunk_contact_force = slot_force[:, 4]
        self.thigh_contact_force = slot_force[:, 5:9]
        self._body_pos_w, self.body_pos_w = buffer(nb - 1, 3)
        self._body_quat_w, self.body_quat_w = buffer(nb - 1, 4)
        self._external_force, self._external_force_t = buffer(3)
        self._overflow = np.zeros(n, dtype=np.int32)
        self.contact_overflow = torch.from_numpy(self._overflow)
        """(N,) int32: 1 where MuJoCo warned of a full contact or constraint buffer during the last step."""
        self._warning_count = np.zeros(n, dtype=np.int64)
        self._init_nonfinite_guard()

        self.reset_envs(
            torch.ones(n, dtype=torch.bool), self.default_joint_pos.expand(n, -1), torch.zeros(n, 12)
        )

    @property
    def model(self) -> mujoco.MjModel:
        """Robot 0's model."""
        return self.models[0]

    @property
    def data(self) -> mujoco.MjData:
        """Robot 0's data."""
        return self.datas[0]

    # ------------------------------------------------------------------------------------------

    def step(self, joint_targets: torch.Tensor, *, feedforward: np.ndarray | None = None) -> None:
        """One control step: ``decimation`` MuJoCo steps under the PD law (see :meth:`A1Sim.step`).

        Args:
            joint_targets: (N, 12) joint position targets [rad]; copied.
            feedforward: (N, 12) torque added to the PD law's before the strength and the clip [N m]
                (a motor command's ``tau``, :mod:`legged_thermal.deploy.emulated_robot`); None: none.
        """
        cfg = self.cfg
        history = self._history
        history[1:] = history[:-1]
        history[0] = joint_targets.detach().cpu().numpy().reshape(self.num_envs, 12)
        target = history[self._delay, self._env_index]
        kp, kd = cfg.kp * self._kp_scale, cfg.kd * self._kd_scale
        kp_target = kp * target
        strength, lim = self._strength, cfg.torque_limit
        q, qd, tau, tau_sq = self._q, self._qd, self._tau, self._tau_sq
        q_views, qd_views, qfrc_views, pairs = self._q_views, self._qd_views, self._qfrc_views, self._pairs
        for i in range(self.num_envs):
            q[i] = q_views[i]
            qd[i] = qd_views[i]
        tau_sq.fill(0.0)
        mj_step = mujoco.mj_step
        for _ in range(cfg.decimation):
            np.subtract(kp_target - kp * q, kd * qd, out=tau)
            if feedforward is not None:
                tau += feedforward
            tau *= strength
            np.clip(tau, -lim, lim, out=tau)
            tau_sq += tau * tau
            for i, (m, d) in enumerate(pairs):
                qfrc_views[i][:] = tau[i]
                mj_step(m, d)
                q[i] = q_views[i]
                qd[i] = qd_views[i]
        self._joint_torque[:] = tau
        np.sqrt(tau_sq / cfg.decimation, out=self._torque_rms, casting="unsafe")
        self._contact_forces()
        self._check_overflow()
        if cfg.wraps:
            period = np.array(self.terrain.period)
            for d in self.datas:  # positions only: velocities, joints and contacts stay
                d.qpos[0:2] -= period * np.round(d.qpos[0:2] / period)
        for m, d in pairs:
            mujoco.mj_kinematics(m, d)  # poses at the new state (contacts stay those of the last substep)
            mujoco.mj_comPos(m, d)
            mujoco.mj_comVel(m, d)
        self._read_state(slice(None))
        self._put_back_nonfinite_robots(tau_sq)

    def _check_overflow(self) -> None:
        """Flag the robots whose MuJoCo warned of a full contact or constraint buffer since the last step."""
        for i, d in enumerate(self.datas):
            count = sum(d.warning[warning].number for warning in OVERFLOW_WARNINGS)
            self._overflow[i] = count > self._warning_count[i]
            self._warning_count[i] = count

    def _contact_forces(self) -> None:
        """Ground-contact force rows of every robot from the last substep's constraint forces."""
        forces = np.zeros((self.num_envs, CONTACT_SLOTS, 3))
        env, geom, frame, mu, pyramid, addr = [], [], [], [], [], []
        rows = self._pyramid_rows
        for i, (m, d) in enumerate(self._pairs):
            if d.ncon == 0:
                continue
            if not self._pyramid3:
                self._contact_forces_general(i, m, d, forces[i])
                continue
            contact = d.contact
            address = contact.efc_address
            env.append(np.full(d.ncon, i))
            geom.append(contact.geom)
            frame.append(contact.frame)
            mu.append(contact.friction[:, :2])
            addr.append(address)
            pyramid.append(d.efc_force[address[:, None] + rows])  # pyramidal cone, condim 3: 4 rows
        if env:
            e, g = np.concatenate(env), np.concatenate(geom)
            p, f = np.concatenate(pyramid), np.concatenate(mu)
            local = np.stack(
                [p.sum(axis=1), (p[:, 0] - p[:, 1]) * f[:, 0], (p[:, 2] - p[:, 3]) * f[:, 1]], axis=1
            )  # mju_decodePyramid: normal, tangent 1, tangent 2 (contact frame)
            local[np.concatenate(addr) < 0] = 0.0  # not in the constraint set: no force (mj_contactForce)
            force_w = np.einsum("kji,kj->ki", np.concatenate(frame).reshape(-1, 3, 3), local)  # on geom[1]
            slots = self._geom_slot[g]
            for side, sign in ((1, 1.0), (0, -1.0)):
                hit = slots[:, side] >= 0
                np.add.at(forces, (e[hit], slots[hit, side]), sign * force_w[hit])
        self._slot_force[:] = forces

    def _contact_forces_general(self, i: int, m: mujoco.MjModel, d: mujoco.MjData, out: np.ndarray) -> None:
        wrench = np.zeros(6)
        for c in range(d.ncon):
            contact = d.contact[c]
            slots = self._geom_slot[contact.geom]
            if (slots < 0).all() or not self._ground[contact.geom].any():  # none of ours, or link on link
                continue
            mujoco.mj_contactForce(m, d, c, wrench)
            force_w = contact.frame.reshape(3, 3).T @ wrench[:3]  # acts on geom[1]
            if slots[1] >= 0:
                out[slots[1]] += force_w
            if slots[0] >= 0:
                out[slots[0]] -= force_w

    def _read_state(self, ids: np.ndarray | slice) -> None:
        """Gather the MuJoCo state of robots ``ids`` (kinematics and velocities computed) into the tensors."""
        trunk = self._trunk
        for i in self._env_index[ids]:
            d = self.datas[i]
            self._qpos[i] = d.qpos
            self._qvel[i] = d.qvel
            self._xpos[i] = d.xpos
            self._xquat[i] = d.xquat
            self._xmat[i] = d.xmat
            self._cvel[i] = d.cvel
            self._root_com[i] = d.subtree_com[trunk]
        qpos, qvel = self._qpos[ids], self._qvel[ids]
        rot = self._xmat[ids, trunk].reshape(-1, 3, 3)  # body to world
        omega_b, lin_w = qvel[:, 3:6], qvel[:, 0:3]  # free joint: world-frame velocity of the body origin
        self._base_pos[ids] = qpos[:, 0:3]
        self._base_quat[ids] = qpos[:, [4, 5, 6, 3]]
        self._base_lin_vel_w[ids] = lin_w
        self._base_ang_vel_w[ids] = np.einsum("nij,nj->ni", rot, omega_b)
        self._base_lin_vel_b[ids] = np.einsum("nji,nj->ni", rot, lin_w)
        self._base_ang_vel_b[ids] = omega_b
        self._projected_gravity_b[ids] = -rot[:, 2, :]  # rot^T (0, 0, -1)
        self._joint_pos[ids] = qpos[:, 7:]
        self._joint_vel[ids] = qvel[:, 6:]
        calves = self._calves
        calf_rot = self._xmat[ids][:, calves].reshape(-1, 4, 3, 3)
        foot = self._xpos[ids][:, calves] + calf_rot @ self._foot_offset
        cvel = self._cvel[ids][:, calves]  # (rot, lin) about the subtree CoM of the root (the trunk)
        self._foot_pos_w[ids] = foot
        self._foot_vel_w[ids] = cvel[..., 3:] + np.cross(cvel[..., :3], foot - self._root_com[ids, None])
        self._body_pos_w[ids] = self._xpos[ids, 1:]
        self._body_quat_w[ids] = self._xquat[ids, 1:][..., [1, 2, 3, 0]]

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
        """Set the state of the robots in ``env_mask`` (N,) bool; the others are untouched (arguments as
        :meth:`A1Sim.reset_envs`: N rows each, of which those of the reset robots are read).

        ``joint_pos`` also fills the action-delay history of these robots.
        """
        ids = _ids(env_mask)
        count = ids.shape[0]
        if count == 0:
            return

        def rows(x: torch.Tensor | None, width: int, default: list[float]) -> np.ndarray:
            return np.tile(np.array(default), (count, 1)) if x is None else _rows(x, ids, width)

        quat_xyzw = rows(base_quat, 4, [0.0, 0.0, 0.0, 1.0])
        quat_xyzw = quat_xyzw / np.linalg.norm(quat_xyzw, axis=1, keepdims=True)
        pos = rows(base_pos, 3, [0.0, 0.0, self.cfg.base_init_height])
        jp, jv = _rows(joint_pos, ids, 12), _rows(joint_vel, ids, 12)
        lin = rows(base_lin_vel, 3, [0.0, 0.0, 0.0])
        ang = rows(base_ang_vel, 3, [0.0, 0.0, 0.0])
        rot = np.zeros(9)
        for k, i in enumerate(ids):
            m, d = self._pairs[i]
            d.qpos[0:3] = self._origins[i] + pos[k]
            d.qpos[3:7] = quat_xyzw[k, [3, 0, 1, 2]]
            d.qpos[7:] = jp[k]
            mujoco.mju_quat2Mat(rot, d.qpos[3:7])
            d.qvel[0:3] = lin[k]
            d.qvel[3:6] = rot.reshape(3, 3).T @ ang[k]  # MuJoCo: body frame
            d.qvel[6:] = jv[k]
            d.qacc_warmstart[:] = 0.0
            d.time = 0.0
            mujoco.mj_forward(m, d)
        self._history[:, ids] = jp
        self._joint_torque[ids] = 0.0
        self._torque_rms[ids] = 0.0
        self._slot_force[ids] = 0.0
        self._read_state(ids)

    def set_payload(self, env_mask: torch.Tensor, mass_kg: torch.Tensor, com_offset_m: torch.Tensor) -> None:
        """Trunk payload of the robots in ``env_mask``, with the semantics of :meth:`A1Sim.set_payload`.

        Args:
            env_mask: (N,) bool, the robots to change.
            mass_kg: (N,) payload mass [kg], >= 0.
            com_offset_m: (N, 3) CoM displacement [m], trunk frame.
        """
        ids = _ids(env_mask)
        if ids.shape[0] == 0:
            return
        nominal_mass, nominal_com = self._nominal
        masses = nominal_mass + _rows(mass_kg, ids, 1)[:, 0]
        offsets = _rows(com_offset_m, ids, 3)
        for k, i in enumerate(ids):
            m = self.models[i]
            m.body_mass[self._trunk] = masses[k]
            m.body_ipos[self._trunk] = nominal_com + offsets[k]
            m.body_inertia[self._trunk] = self._nominal_inertia * masses[k] / nominal_mass
            self._set_const(i)
            self._total_mass[i] = float(m.body_mass.sum())
        self._read_state(ids)

    def _set_const(self, i: int) -> None:
        """Recompute robot ``i``'s derived model constants after an inertia edit, keeping its state."""
        m, d = self._pairs[i]
        qpos, qvel, warmstart = d.qpos.copy(), d.qvel.copy(), d.qacc_warmstart.copy()
        mujoco.mj_setConst(m, d)  # subtree masses, inverse weights (as set_const_0 on Newton); d as scratch
        d.qpos[:], d.qvel[:], d.qacc_warmstart[:] = qpos, qvel, warmstart
        mujoco.mj_forward(m, d)

    def set_friction(self, env_mask: torch.Tensor, mu: torch.Tensor) -> None:
        """Sliding friction of the robot colliders [-] (they have priority over the ground), (N,)."""
        ids = _ids(env_mask)
        values = _rows(mu, ids, 1)[:, 0]
        for k, i in enumerate(ids):
            self.models[i].geom_friction[self._colliders, 0] = values[k]

    def set_external_force(self, env_mask: torch.Tensor, force_w: torch.Tensor) -> None:
        """Persistent force at the trunk CoM [N], world frame, (N, 3)."""
        ids = _ids(env_mask)
        forces = _rows(force_w, ids, 3)
        for k, i in enumerate(ids):
            self.datas[i].xfrc_applied[self._trunk, :3] = forces[k]
            self.datas[i].xfrc_applied[self._trunk, 3:] = 0.0
        self._external_force[ids] = forces

    def set_motor_strength(self, env_mask: torch.Tensor, scale: torch.Tensor) -> None:
        """PD torque multipliers (before the clip), (N, 12)."""
        ids = _ids(env_mask)
        self._strength[ids] = _rows(scale, ids, 12)

    def set_action_delay(self, env_mask: torch.Tensor, steps: torch.Tensor) -> None:
        """Delay the joint targets of the robots in ``env_mask`` by 0..3 control steps, as
        :meth:`A1Sim.set_action_delay`, (N,)."""
        ids = _ids(env_mask)
        steps_np = steps.detach().cpu().numpy().astype(np.int64).reshape(-1)[ids]
        self._delay[ids] = np.clip(steps_np, 0, DELAY_SLOTS - 1)

    def _set_joint_field(self, name: str, env_mask: torch.Tensor, values: torch.Tensor) -> np.ndarray:
        """Write the 12 joint DOFs of the ``MjModel`` field ``name`` of the robots in ``env_mask`` from
        ``values`` (N, 12); returns their indices."""
        ids = _ids(env_mask)
        rows = _rows(values, ids, 12)
        for k, i in enumerate(ids):
            getattr(self.models[i], name)[6:] = rows[k]  # after the free joint's 6 DOFs
        return ids

    def set_joint_friction(self, env_mask: torch.Tensor, friction: torch.Tensor) -> None:
        """Coulomb friction of each joint [N m] (``dof_frictionloss``), (N, 12); as
        :meth:`A1Sim.set_joint_friction`."""
        self._set_joint_field("dof_frictionloss", env_mask, friction)

    def set_joint_damping(self, env_mask: torch.Tensor, damping: torch.Tensor) -> None:
        """Viscous damping of each joint [N m s/rad] (``dof_damping``), (N, 12); as
        :meth:`A1Sim.set_joint_damping`."""
        self._set_joint_field("dof_damping", env_mask, damping)

    def set_joint_armature(self, env_mask: torch.Tensor, armature: torch.Tensor) -> None:
        """Armature of each joint [kg m^2] (``dof_armature``), (N, 12), with the model constants that
        depend on it recomputed; as :meth:`A1Sim.set_joint_armature`."""
        for i in self._set_joint_field("dof_armature", env_mask, armature):
            self._set_const(i)

    def set_pd_gain_scale(
        self, env_mask: torch.Tensor, kp_scale: torch.Tensor, kd_scale: torch.Tensor
    ) -> None:
        """Factors on the PD law's kp and kd of each joint [-], (N, 12) each; as
        :meth:`A1Sim.set_pd_gain_scale`."""
        ids = _ids(env_mask)
        self._kp_scale[ids] = _rows(kp_scale, ids, 12)
        self._kd_scale[ids] = _rows(kd_scale, ids, 12)

    @property
    def external_force_w(self) -> torch.Tensor:
        """(N, 3) view: the persistent external force on each trunk [N], world frame."""
        return self._external_force_t

    @property
    def total_mass(self) -> torch.Tensor:
        """(N,) robot mass including the payload [kg]."""
        return torch.tensor(self._total_mass, dtype=torch.float32)
