"""The independently authored A1 (MuJoCo Menagerie's, ``resources/robots/a1_menagerie/``) loads in plain
MuJoCo, has Menagerie's masses, maps one-to-one onto the shipped policy's joints and stands under the
project's PD law with the loader steps its README lists."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest

from legged_thermal.resources import resource_path

MENAGERIE = resource_path("robots", "a1_menagerie", "a1.xml")
PROJECT = resource_path("robots", "a1", "a1.xml")
POLICY = json.loads(resource_path("policies", "a1_baseline", "policy.json").read_text())
LEGS = ("FR", "FL", "RR", "RL")

# Link masses [kg] as published in Menagerie's unitree_a1/a1.xml (commit 1b428b08bb26), <inertial mass=...>.
MENAGERIE_MASS = {"trunk": 4.713, "hip": 0.696, "thigh": 1.013, "calf": 0.226}
MENAGERIE_TOTAL_MASS = 4.713 + 4 * (0.696 + 1.013 + 0.226)  # 12.453 kg
MENAGERIE_KP = 100.0  # [N m/rad] of its <position> servos
MENAGERIE_DAMPING = [1.0, 2.0, 2.0] * 4  # [N m s/rad]: hip abduction, thigh, calf
MASS_REL_TOL = 0.01  # vs the project's model (measured: 0, the same URDF values)
LIMIT_TOL = 1e-6  # [rad] vs the project's joint ranges (measured: 0, both carry Menagerie's 6 digits)
STAND_HEIGHT_TOL = 0.005  # [m] trunk height after 1 s standing, vs the project's model (measured: 2 mm)


def body(m: mujoco.MjModel, name: str) -> int:
    """Id of body ``name``; fails the test if it is missing."""
    index = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
    assert index >= 0, f"no body {name}"
    return index


@pytest.fixture(scope="module")
def menagerie() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(MENAGERIE))


@pytest.fixture(scope="module")
def project() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(PROJECT))


def test_loads_without_meshes(menagerie: mujoco.MjModel) -> None:
    m = menagerie
    assert (m.nmesh, m.ntex, m.nmat) == (0, 0, 0)
    assert (m.nbody, m.njnt, m.nu, m.ngeom) == (14, 13, 12, 37)
    assert (m.geom_contype == 1).all() and (m.geom_conaffinity == 1).all()  # every geom collides
    assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC and m.opt.impratio == 100.0


def test_masses(menagerie: mujoco.MjModel, project: mujoco.MjModel) -> None:
    for name in ("trunk", *(f"{leg}_{link}" for leg in LEGS for link in ("hip", "thigh", "calf"))):
        expected = MENAGERIE_MASS[name.split("_")[-1]]
        assert menagerie.body_mass[body(menagerie, name)] == pytest.approx(expected, abs=1e-9), name
        assert menagerie.body_mass[body(menagerie, name)] == pytest.approx(
            project.body_mass[body(project, name)], rel=MASS_REL_TOL
        ), name
    assert menagerie.body_mass.sum() == pytest.approx(MENAGERIE_TOTAL_MASS, abs=1e-9)
    assert menagerie.body_mass.sum() == pytest.approx(project.body_mass.sum(), rel=MASS_REL_TOL)


def test_inertias_match_the_project(menagerie: mujoco.MjModel, project: mujoco.MjModel) -> None:
    """The project's model claims its inertias and offsets from Menagerie: the two files agree."""
    assert [menagerie.body(i).name for i in range(menagerie.nbody)] == [
        project.body(i).name for i in range(project.nbody)
    ]
    np.testing.assert_allclose(menagerie.body_ipos, project.body_ipos, atol=1e-9)
    np.testing.assert_allclose(menagerie.body_iquat, project.body_iquat, atol=1e-9)
    np.testing.assert_allclose(menagerie.body_inertia, project.body_inertia, atol=1e-12)
    # Body offsets; the trunk's start height differs (0.43 m vs 0.35 m) and is set at reset anyway.
    np.testing.assert_allclose(menagerie.body_pos[2:], project.body_pos[2:], atol=1e-9)
    np.testing.assert_array_equal(menagerie.jnt_axis, project.jnt_axis)


def test_joints_map_to_the_policy(menagerie: mujoco.MjModel) -> None:
    m = menagerie
    assert m.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    names = [m.joint(i).name.removesuffix("_joint") for i in range(1, m.njnt)]
    assert names == POLICY["joint_names"]
    assert m.jnt_qposadr[1:].tolist() == list(range(7, 19))
    assert m.jnt_dofadr[1:].tolist() == list(range(6, 18))
    # Menagerie's position actuators carry the project's joint names and drive the joints in that order.
    assert [m.actuator(i).name for i in range(m.nu)] == POLICY["joint_names"]
    assert m.actuator_trnid[:, 0].tolist() == list(range(1, 13))


def test_the_servos_derivative_term_is_the_joint_damping(menagerie: mujoco.MjModel) -> None:
    """Menagerie's servos are kp (q_ctrl - q) with no kv term (bias -kp q - kv qd), their damping is the
    joints' 1-2 N m s/rad: why the README's loader removes that damping with the servos."""
    m = menagerie
    np.testing.assert_array_equal(m.actuator_gainprm[:, 0], MENAGERIE_KP)
    np.testing.assert_array_equal(m.actuator_biasprm[:, :3], [[0.0, -MENAGERIE_KP, 0.0]] * m.nu)
    np.testing.assert_array_equal(m.dof_damping[6:], MENAGERIE_DAMPING)


def test_joint_limits(menagerie: mujoco.MjModel, project: mujoco.MjModel) -> None:
    lower, upper = menagerie.jnt_range[1:].T
    pose = np.array(POLICY["default_joint_pos"])
    assert ((lower < pose) & (pose < upper)).all()
    np.testing.assert_allclose(menagerie.jnt_range[1:], project.jnt_range[1:], atol=LIMIT_TOL)


def test_feet(menagerie: mujoco.MjModel, project: mujoco.MjModel) -> None:
    assert menagerie.body_parentid[body(menagerie, "trunk")] == 0
    for leg in LEGS:
        foot = mujoco.mj_name2id(menagerie, mujoco.mjtObj.mjOBJ_GEOM, f"{leg}_foot")
        ours = mujoco.mj_name2id(project, mujoco.mjtObj.mjOBJ_GEOM, f"{leg}_foot")
        assert foot >= 0, f"no geom {leg}_foot"
        assert menagerie.geom_bodyid[foot] == body(menagerie, f"{leg}_calf")
        assert menagerie.geom_type[foot] == mujoco.mjtGeom.mjGEOM_SPHERE
        assert menagerie.geom_size[foot, 0] == pytest.approx(0.02)
        np.testing.assert_allclose(menagerie.geom_pos[foot], project.geom_pos[ours], atol=1e-12)
        np.testing.assert_allclose(menagerie.geom_pos[foot], [0.0, 0.0, -0.2], atol=1e-12)


def standing_model(path: str) -> mujoco.MjModel:
    """The model at ``path`` as the README's loader steps build it: actuators and joint damping deleted, a
    ground plane with Menagerie's scene friction added, the file's own ``<option>`` kept."""
    spec = mujoco.MjSpec.from_file(path)
    for actuator in list(spec.actuators):
        spec.delete(actuator)
    for joint in spec.joints:
        joint.damping = np.zeros_like(joint.damping)
    spec.worldbody.add_geom(
        name="ground",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[0.0, 0.0, 1.0],
        contype=0,
        conaffinity=1,
        friction=[1.0, 0.005, 0.0001],
    )
    return spec.compile()


def stand(m: mujoco.MjModel, seconds: float = 1.0) -> tuple[float, dict[int, float]]:
    """Hold ``policy.json``'s default pose with its clipped PD law from a drop at 0.35 m.

    Returns:
        The trunk height at the end [m] and the ground's normal force on each robot geom it touches [N],
        by geom id.
    """
    d = mujoco.MjData(m)
    pose = np.array(POLICY["default_joint_pos"])
    d.qpos[:7] = [0.0, 0.0, 0.35, 1.0, 0.0, 0.0, 0.0]
    d.qpos[7:] = pose
    for _ in range(round(seconds / m.opt.timestep)):
        tau = POLICY["kp"] * (pose - d.qpos[7:]) - POLICY["kd"] * d.qvel[6:]
        d.qfrc_applied[6:] = np.clip(tau, -POLICY["torque_limit_Nm"], POLICY["torque_limit_Nm"])
        mujoco.mj_step(m, d)
    ground = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "ground")
    normal: dict[int, float] = {}
    wrench = np.zeros(6)
    for i, contact in enumerate(d.contact[: d.ncon]):
        if ground not in contact.geom:
            continue
        robot_geom = int(contact.geom[1] if contact.geom[0] == ground else contact.geom[0])
        mujoco.mj_contactForce(m, d, i, wrench)
        normal[robot_geom] = normal.get(robot_geom, 0.0) + float(wrench[0])
    return float(d.qpos[2]), normal


def test_stands_under_the_project_pd() -> None:
    m = standing_model(str(MENAGERIE))
    height, normal = stand(m)
    project_height, _ = stand(standing_model(str(PROJECT)))
    assert height == pytest.approx(project_height, abs=STAND_HEIGHT_TOL)
    assert {m.body(m.geom_bodyid[g]).name for g in normal} == {f"{leg}_calf" for leg in LEGS}
    weight = MENAGERIE_TOTAL_MASS * 9.81
    assert sum(normal.values()) == pytest.approx(weight, rel=0.05)
    # The soft feet sink until the calf capsules' tips (at the foot centre) touch and take most of the
    # load: why the README's loader counts every calf-body contact as a foot contact.
    on_feet = sum(force for g, force in normal.items() if m.geom(g).name.endswith("_foot"))
    assert on_feet < 0.5 * weight
