"""The ``MjModel`` of one robot of :class:`legged_thermal.sim.mujoco.MujocoA1Sim`: the A1 MJCF on the ground,
with the solver options of the Newton backend.

The ground is that of :func:`legged_thermal.sim.newton_model.build_model`: the plane z = 0, or the same
heightfield (the same samples, extent and placement) with the plane just below it, and on the heightfield
the same capsule in place of the trunk box, so that both backends collide alike.

``SimConfig.robot = "a1_menagerie"`` loads MuJoCo Menagerie's A1 instead, for the sim-to-sim check, as
``resources/robots/a1_menagerie/README.md`` says a loader must: its 12 position servos deleted (the
project's PD law drives the joints) and with them its joint damping (their derivative term: the servos
have no kv), its joints' armature and friction loss and its ``<option>`` (elliptic cone, impratio 100,
Euler, MuJoCo's solver iterations) kept but for the time step and gravity, and its colliders as they are
on the heightfield too (the trunk capsule is there for MuJoCo-Warp, which this model never meets).
:func:`check_joints` and :func:`contact_slots` read either model's structure: its joints in the project's
order, its colliders' contact slots by body.
"""

from __future__ import annotations

import mujoco
import numpy as np

from legged_thermal.sim.config import SimConfig
from legged_thermal.sim.robot import CALF_NAMES, JOINT_NAMES, THIGH_NAMES, TRUNK_CAPSULE, robot_mjcf_path
from legged_thermal.sim.terrain import HeightfieldTerrain


def build_model(cfg: SimConfig, terrain: HeightfieldTerrain | None) -> mujoco.MjModel:
    """The compiled model of one A1 (``cfg.robot``) on the ground of ``terrain`` (None: the plane)."""
    spec = mujoco.MjSpec.from_file(str(robot_mjcf_path(cfg.robot)))
    _add_ground(spec, cfg, terrain)
    spec.option.timestep = cfg.sim_dt
    spec.option.gravity = [0.0, 0.0, cfg.gravity]
    if cfg.robot != "a1":
        for actuator in list(spec.actuators):  # servos towards ctrl = 0, on top of the project's torques
            spec.delete(actuator)
        for joint in spec.joints:  # the servos' derivative term (they have no kv), not the gearbox's
            joint.damping = np.zeros_like(joint.damping)
        return spec.compile()
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
    spec.option.solver = mujoco.mjtSolver.mjSOL_NEWTON
    spec.option.iterations = cfg.solver_iterations
    spec.option.ls_iterations = cfg.ls_iterations
    return spec.compile()


def _add_ground(spec: mujoco.MjSpec, cfg: SimConfig, terrain: HeightfieldTerrain | None) -> None:
    ground = {
        "contype": 0,
        "conaffinity": 1,  # robot colliders: contype 1, conaffinity 0
        "friction": [cfg.ground_friction, 0.005, 0.0001],
    }
    plane = mujoco.mjtGeom.mjGEOM_PLANE
    if terrain is None:
        spec.worldbody.add_geom(name="ground", type=plane, size=[0.0, 0.0, 1.0], **ground)
        return
    data, low, high = terrain.normalised()
    size = [terrain.half_x, terrain.half_y, max(high - low, 1e-4), 1e-4]  # Newton's: 1e-4 base
    spec.add_hfield(name="terrain", nrow=data.shape[0], ncol=data.shape[1], size=size, userdata=data.ravel())
    hfield = mujoco.mjtGeom.mjGEOM_HFIELD
    spec.worldbody.add_geom(name="terrain", type=hfield, hfieldname="terrain", pos=[0.0, 0.0, low], **ground)
    below = [0.0, 0.0, terrain.plane_height]
    spec.worldbody.add_geom(name="ground", type=plane, size=[0.0, 0.0, 1.0], pos=below, **ground)
    if cfg.robot != "a1":
        return
    trunk = spec.geom("trunk")
    trunk.type = mujoco.mjtGeom.mjGEOM_CAPSULE
    trunk.size = [*TRUNK_CAPSULE, 0.0]
    trunk.quat = [np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0]  # capsule axis z -> trunk x


def body_id(m: mujoco.MjModel, name: str) -> int:
    """Id of body ``name`` in ``m``; raises if it has none (``mj_name2id`` would return -1)."""
    index = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
    if index < 0:
        raise ValueError(f"the robot model has no body {name!r}")
    return index


def check_joints(m: mujoco.MjModel, robot: str) -> None:
    """Raise unless the free joint comes first and then :data:`JOINT_NAMES` in order (qpos 7..18, qvel
    6..17), names compared without a ``_joint`` suffix (Menagerie's ``FR_hip_joint`` is ``FR_hip``)."""
    names = [m.joint(j).name.removesuffix("_joint") for j in range(1, m.njnt)]
    qpos, qvel = m.jnt_qposadr[1:].tolist(), m.jnt_dofadr[1:].tolist()
    in_order = qpos == list(range(7, 19)) and qvel == list(range(6, 18))
    if m.jnt_type[0] != mujoco.mjtJoint.mjJNT_FREE or names != JOINT_NAMES or not in_order:
        raise ValueError(f"robot model {robot!r}: joints {names} are not the free joint, then {JOINT_NAMES}")


def contact_slots(m: mujoco.MjModel) -> np.ndarray:
    """(ngeom,) contact slot of each geom: 0-3 the feet, 4 the trunk, 5-8 the thighs, -1 none.

    By body, not by geom name: every collider of a calf counts for its foot, of the trunk for the trunk, of
    a thigh for that thigh. On the project's model these are exactly the geoms named ``FR_foot``, ...,
    ``trunk``, ``FR_thigh``, ...; Menagerie's trunk has 8 unnamed colliders and each thigh 3, and its calf
    capsules end at the foot centre and carry most of a standing leg's load.
    """
    slot_of_body = {body_id(m, name): slot for slot, name in enumerate([*CALF_NAMES, "trunk", *THIGH_NAMES])}
    collides = (m.geom_contype | m.geom_conaffinity) != 0
    return np.array(
        [slot_of_body.get(int(b), -1) if c else -1 for b, c in zip(m.geom_bodyid, collides, strict=True)],
        dtype=np.int64,
    )
