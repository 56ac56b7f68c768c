"""The Unitree A1's facts shared by both simulator backends, the environment, telemetry, evaluation and
deployment: joint names and order, ranges, the default and lying poses, bodies and the MJCF.

Joint order everywhere: FR, FL, RR, RL legs x (hip, thigh, calf); feet, thighs and calves FR, FL, RR, RL.
Light to import: no Warp, Newton or MuJoCo, and torch only when :func:`default_joint_pos` is called.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from legged_thermal.resources import resource_path

if TYPE_CHECKING:
    import torch

LEGS = ("FR", "FL", "RR", "RL")
"""Leg prefixes in the project's order: front right, front left, rear right, rear left."""
JOINT_NAMES = [f"{leg}_{part}" for leg in LEGS for part in ("hip", "thigh", "calf")]
"""The 12 joint names in the project's order (the columns of every (N, 12) tensor)."""
FOOT_NAMES = [f"{leg}_foot" for leg in LEGS]
"""Foot collider (geom) names, the rows of the (N, 4, ...) foot tensors."""
THIGH_NAMES = [f"{leg}_thigh" for leg in LEGS]
"""Thigh body and collider names."""
CALF_NAMES = [f"{leg}_calf" for leg in LEGS]
"""Calf body names (the feet are spheres fixed to the calves)."""
NUM_JOINTS = len(JOINT_NAMES)
LEG_JOINT_RANGES = ((-0.802851, 0.802851), (-1.0472, 4.18879), (-2.69653, -0.916298))
"""Hip, thigh and calf range of each leg [rad] (the MJCF's, ``docs/A1.md``; the SDK's ``a1_const.h`` to the
third decimal)."""
JOINT_RANGES = LEG_JOINT_RANGES * len(LEGS)
"""(low, high) of the 12 joints [rad], in :data:`JOINT_NAMES`' order."""
LEG_LYING_POSE = (0.0, 1.2, -2.7)
"""Hip, thigh and calf angle of each leg of a robot lying on its belly, legs folded [rad] (the calf at its
range's end)."""
LYING_POSE = LEG_LYING_POSE * len(LEGS)
"""The 12 joints' angles lying down [rad], in :data:`JOINT_NAMES`' order."""
STAND_UP_KP = 40.0
"""PD stiffness with which the robot stands up from lying or from where it is [N m/rad]: twice the shipped
policies' 20, at which the robot with a 3 kg payload stands up short of the pose (docs/RESULTS.md,
Deployment)."""
STAND_UP_KD = 1.0
"""PD damping while standing up [N m s/rad]."""
NUM_FEET = len(FOOT_NAMES)
FOOT_OFFSET = (0.0, 0.0, -0.2)
"""Foot sphere centre in the calf frame [m]."""
DELAY_SLOTS = 4
"""Ring of the last 4 joint-target vectors: action delays of 0..3 control steps."""
CONTACT_SLOTS = 9
"""Ground-contact force rows per robot: 4 feet, trunk, 4 thighs."""
TRUNK_CAPSULE = (0.05, 0.075)
"""Radius and half-length [m] of the capsule along x that replaces the trunk box on heightfields (see
:func:`legged_thermal.sim.newton_model.build_model`): it spans the box's 0.25 m length and approximates
its 0.08 x 0.114 m cross-section."""


ROBOT_MODELS = ("a1", "a1_menagerie")
"""The A1 descriptions of ``SimConfig.robot``, each ``resources/robots/<name>/a1.xml``: ``a1``, the project's
(both backends; training), and ``a1_menagerie``, MuJoCo Menagerie's, authored outside the project (plain
MuJoCo only: the sim-to-sim check; its README lists how it is loaded)."""


def robot_mjcf_path(robot: str) -> Path:
    """Path of the MJCF of ``robot``, one of :data:`ROBOT_MODELS`."""
    if robot not in ROBOT_MODELS:
        raise ValueError(f"unknown robot model {robot!r}; expected one of {', '.join(ROBOT_MODELS)}")
    return resource_path("robots", robot, "a1.xml")


def a1_mjcf_path() -> Path:
    """Path of the packaged A1 MJCF (the project's)."""
    return robot_mjcf_path("a1")


def default_joint_pos() -> torch.Tensor:
    """Default standing pose [rad], (12,) on the CPU.

    Hip -0.1 right / +0.1 left, thigh 0.8 front / 1.0 rear, calf -1.5.
    """
    import torch  # here, so that the names above import without torch

    pose = []
    for leg in LEGS:
        pose += [0.1 if leg[1] == "L" else -0.1, 0.8 if leg[0] == "F" else 1.0, -1.5]
    return torch.tensor(pose, dtype=torch.float32)
