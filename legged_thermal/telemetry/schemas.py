"""The JSON schemas of the robot telemetry channels (see :mod:`legged_thermal.telemetry.robot`).

The ``legged_thermal.*`` message types have no Foxglove equivalent; ``foxglove.FrameTransforms`` is
Foxglove's own JSON schema, kept here as JSON so that :func:`~legged_thermal.telemetry.read_mcap` reads
``/tf`` back (foxglove-sdk encodes its message classes as protobuf only).
"""

from __future__ import annotations

from typing import Any

from legged_thermal.telemetry.mcap_log import SCALARS_SCHEMA, SCALARS_SCHEMA_NAME


def _numbers(description: str) -> dict[str, Any]:
    return {"type": "array", "items": {"type": ["number", "null"]}, "description": description}


def _number(description: str) -> dict[str, Any]:
    return {"type": ["number", "null"], "description": description}


def _object(title: str, properties: dict[str, Any], description: str) -> dict[str, Any]:
    return {
        "title": title,
        "description": description,
        "type": "object",
        "properties": properties,
        "required": list(properties),
    }


_NAMES = {"type": "array", "items": {"type": "string"}, "description": "Joint names"}

JOINT_STATES_SCHEMA = _object(
    "legged_thermal.JointStates",
    {
        "name": _NAMES,
        "position": _numbers("Joint positions [rad]"),
        "velocity": _numbers("Joint velocities [rad/s]"),
        "torque": _numbers("Joint torques [N*m]"),
        "target": _numbers("PD position targets [rad]"),
    },
    "Joint state of one robot",
)
MOTOR_TEMPERATURE_SCHEMA = _object(
    "legged_thermal.MotorTemperature",
    {
        "name": _NAMES,
        "temperature_C": _numbers("Motor (winding) temperatures [degC]"),
        "dTdt_K_per_min": _numbers("Rates of temperature change [K/min]"),
        "overheat": {"type": "array", "items": {"type": "boolean"}, "description": "Motor over its limit"},
    },
    "Motor temperatures of one robot",
)
_VECTOR3 = _numbers("x, y, z")
BASE_SCHEMA = _object(
    "legged_thermal.BaseState",
    {
        "position": _numbers("Base position in the world frame [m]"),
        "orientation": _object(
            "foxglove.Quaternion",
            {axis: _number(f"{axis} value") for axis in "xyzw"},
            "Base orientation, body to world",
        ),
        "lin_vel_body": _numbers("Base linear velocity in the body frame [m/s]"),
        "ang_vel_body": _numbers("Base angular velocity in the body frame [rad/s]"),
        "roll": _number("ZYX Euler roll [rad]"),
        "pitch": _number("ZYX Euler pitch [rad]"),
        "yaw": _number("ZYX Euler yaw [rad]"),
        "height": _number("Base height: world z of the base [m]"),
    },
    "Floating-base state of one robot",
)
COMMAND_SCHEMA = _object(
    "legged_thermal.Command",
    {
        "vx": _number("Forward velocity command [m/s]"),
        "vy": _number("Lateral velocity command [m/s]"),
        "yaw_rate": _number("Yaw rate command [rad/s]"),
    },
    "Velocity command of one robot",
)
FOOT_CONTACT_SCHEMA = _object(
    "legged_thermal.FootContact",
    {
        "name": {"type": "array", "items": {"type": "string"}, "description": "Foot names"},
        "force": {"type": "array", "items": _VECTOR3, "description": "Contact forces, world frame [N]"},
    },
    "Foot contact forces of one robot",
)
OVERHEAT_SCHEMA = _object(
    "legged_thermal.Overheat",
    {
        "tripped": {"type": "boolean", "description": "Any motor over its temperature limit"},
        "hottest_motor": {"type": "string", "description": "Name of the hottest motor's joint"},
        "max_temperature_C": _number("Temperature of the hottest motor [degC]"),
    },
    "Overheat protection state of one robot",
)
GOVERNOR_SCHEMA = _object(
    "legged_thermal.Governor",
    {
        "mode": {"type": "string", "description": "walk, stand or lie"},
        "scale": _number("Factor on the operator's command [-]"),
        "command": _object(
            "legged_thermal.Command",
            {
                "vx": _number("Operator's forward velocity command [m/s]"),
                "vy": _number("Operator's lateral velocity command [m/s]"),
                "yaw_rate": _number("Operator's yaw rate command [rad/s]"),
            },
            "The operator's command, before the governor",
        ),
        "violation_C": _number("Barrier violation of the prediction; > 0: slowing down [K]"),
        "predicted_peak_C": _number("Hottest predicted motor over the horizon [degC]"),
        "minutes_to_t_max": _number(
            "Predicted time to T_max with the recent heat; null: beyond the grid [min]"
        ),
        "name": _NAMES,
        "joule_scale": _numbers("Estimated factor on each motor's Joule coefficient [-]"),
        "joule_scale_pooled": _number("One estimated Joule factor for all motors [-]"),
        "ambient_C": _number("Estimated ambient temperature [degC]"),
    },
    "The run-time thermal governor of one robot",
)
_TIME = _object(
    "time",
    {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
    },
    "Timestamp of transform",
)
FRAME_TRANSFORMS_SCHEMA: dict[str, Any] = {
    "title": "foxglove.FrameTransforms",
    "description": "An array of FrameTransform messages",
    "type": "object",
    "properties": {
        "transforms": {
            "type": "array",
            "items": _object(
                "foxglove.FrameTransform",
                {
                    "timestamp": _TIME,
                    "parent_frame_id": {"type": "string", "description": "Name of the parent frame"},
                    "child_frame_id": {"type": "string", "description": "Name of the child frame"},
                    "translation": _object(
                        "foxglove.Vector3",
                        {axis: {"type": "number"} for axis in "xyz"},
                        "Translation component of the transform",
                    ),
                    "rotation": _object(
                        "foxglove.Quaternion",
                        {axis: {"type": "number"} for axis in "xyzw"},
                        "Rotation component of the transform",
                    ),
                },
                "A transform between two reference frames in 3D space",
            ),
            "description": "Array of transforms",
        }
    },
    "required": ["transforms"],
}
"""Foxglove's ``foxglove.FrameTransforms`` JSON schema, with ``required`` lists added."""

TF_TOPIC = "/tf"
ROBOT_TOPICS: dict[str, tuple[str, dict[str, Any]]] = {
    "joint_states": ("legged_thermal.JointStates", JOINT_STATES_SCHEMA),
    "motor_temperature": ("legged_thermal.MotorTemperature", MOTOR_TEMPERATURE_SCHEMA),
    "base": ("legged_thermal.BaseState", BASE_SCHEMA),
    "command": ("legged_thermal.Command", COMMAND_SCHEMA),
    "foot_contact": ("legged_thermal.FootContact", FOOT_CONTACT_SCHEMA),
    "reward_terms": (SCALARS_SCHEMA_NAME, SCALARS_SCHEMA),
    "overheat": ("legged_thermal.Overheat", OVERHEAT_SCHEMA),
}
"""Per-env channels: name (topic ``/env{i}/<name>``) -> (schema name, JSON schema)."""
GOVERNOR_TOPICS: dict[str, tuple[str, dict[str, Any]]] = {
    "governor": ("legged_thermal.Governor", GOVERNOR_SCHEMA)
}
"""The governor's per-env channel, written when a run has one (``RobotTelemetry(governor=True)``)."""


def env_topic(env_id: int, name: str) -> str:
    """Topic of a per-env channel, e.g. ``env_topic(0, "joint_states") == "/env0/joint_states"``."""
    return f"/env{env_id}/{name}"
