"""Telemetry: MCAP logs of robot state, stamped with simulation time, for Foxglove and for the plots.

:mod:`~legged_thermal.telemetry.mcap_log` is a generic JSON-over-MCAP writer and reader;
:mod:`~legged_thermal.telemetry.robot` defines the robot channels on top of it (their JSON schemas in
:mod:`~legged_thermal.telemetry.schemas`); :mod:`~legged_thermal.telemetry.scene` adds the robot's 3D
scene (foxglove-sdk's ``SceneUpdate``), :mod:`~legged_thermal.telemetry.live` serves the channels to the
Foxglove app while a policy walks, and :mod:`~legged_thermal.telemetry.layout` makes the Foxglove layout
in ``resources/foxglove/``. Those three import foxglove-sdk, so they are not imported here.
"""

from legged_thermal.telemetry.mcap_log import (
    McapReadError,
    McapWriter,
    NotMcapFileError,
    TopicNotFoundError,
    load_arrays,
    read_mcap,
    read_metadata,
    stack_messages,
)
from legged_thermal.telemetry.robot import RobotTelemetry, env_topic, load_robot_log

__all__ = [
    "McapReadError",
    "McapWriter",
    "NotMcapFileError",
    "RobotTelemetry",
    "TopicNotFoundError",
    "env_topic",
    "load_arrays",
    "load_robot_log",
    "read_mcap",
    "read_metadata",
    "stack_messages",
]
