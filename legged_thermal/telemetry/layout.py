"""The Foxglove layout shipped in ``resources/foxglove/a1_thermal_layout.json``, and how it is made.

The layout opens a 3D view following ``env0/base`` (the robot from ``/env0/scene`` on the ``/tf`` frames,
the ground from ``/terrain``) beside five plots: the twelve motor temperatures, the twelve joint
torques, the velocity tracking (commanded against measured v_x, v_y and yaw rate) and, of a run with the
thermal governor (``--governor``), its command (the operator's v_x, the governed one, the scale and the
estimated Joule scale) and its predicted minutes to T_max. Import it in the
Foxglove app with "Layouts" -> "Import from file", then open a play MCAP or the ``--live`` connection.

The file is in the format that the app exports and imports (``configById`` and a split tree); each
panel's configuration is built with foxglove-sdk's layout classes, which name the app's settings. The
topic names come from the telemetry modules, and a test checks that the shipped file is what
:func:`foxglove_layout` makes::

    python -m legged_thermal.telemetry.layout  # rewrites the shipped file
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from foxglove import layouts as fl

from legged_thermal.cli import ArgumentParser, non_negative_int, run_main
from legged_thermal.sim.robot import JOINT_NAMES
from legged_thermal.telemetry.scene import SCENE_CHANNEL, TERRAIN_TOPIC
from legged_thermal.telemetry.schemas import TF_TOPIC, env_topic


def _config(model: Any) -> dict[str, Any]:
    """A foxglove-sdk layout model as the panel configuration JSON it stands for (unset fields left out)."""
    return json.loads(model.to_json())


def _plot(series: Sequence[tuple[str, str]], y_label: str) -> dict[str, Any]:
    """A time plot of ``(message path, label)`` series."""
    return _config(
        fl.PlotConfig(
            paths=[fl.PlotSeries(value=path, label=label, enabled=True) for path, label in series],
            show_legend=True,
            legend_display="left",
            is_synced=True,
            x_axis_val="timestamp",
            y_axis_label=y_label,
        )
    )


def foxglove_layout(env_id: int = 0, joint_names: Sequence[str] = JOINT_NAMES) -> dict[str, Any]:
    """The layout for env ``env_id`` of a play MCAP or live view (see the module docstring)."""
    scene = fl.BaseRendererSceneUpdateTopicSettings(visible=True)
    three_dee = _config(
        fl.ThreeDeeConfig(
            follow_tf=f"env{env_id}/base",
            follow_mode="follow-position",
            camera_state=fl.ThreeDeeCameraState(
                distance=2.0,
                perspective=True,
                phi=60.0,
                theta_offset=45.0,
                target=(0.0, 0.0, 0.0),
                target_offset=(0.0, 0.0, 0.0),
                target_orientation=(0.0, 0.0, 0.0, 1.0),
                fovy=45.0,
                near=0.01,
                far=5000.0,  # the ground plane is 4 km wide
            ),
            scene=fl.BaseRendererSceneSettings(
                transforms=fl.BaseRendererTransforms(show_label=False, axis_size=0.05)
            ),
            topics={env_topic(env_id, SCENE_CHANNEL): scene, TERRAIN_TOPIC: scene},
            layers={
                "grid": fl.BaseRendererGridLayerSettings(
                    visible=True, instance_id="grid", frame_id="world", size=20.0, divisions=20.0
                )
            },
        )
    )
    temperature = env_topic(env_id, "motor_temperature")
    joints = env_topic(env_id, "joint_states")
    command, base = env_topic(env_id, "command"), env_topic(env_id, "base")
    governor = env_topic(env_id, "governor")
    panels = {
        "3D!robot": three_dee | {"foxglovePanelTitle": "Robot: motors blue at ambient to red at T_max"},
        "Plot!temperature": _plot(
            [(f"{temperature}.temperature_C[{j}]", name) for j, name in enumerate(joint_names)],
            "motor temperature [C]",
        )
        | {"foxglovePanelTitle": "Motor temperatures"},
        "Plot!torque": _plot(
            [(f"{joints}.torque[{j}]", name) for j, name in enumerate(joint_names)], "joint torque [N m]"
        )
        | {"foxglovePanelTitle": "Joint torques"},
        "Plot!tracking": _plot(
            [
                (f"{command}.vx", "v_x command"),
                (f"{base}.lin_vel_body[0]", "v_x"),
                (f"{command}.vy", "v_y command"),
                (f"{base}.lin_vel_body[1]", "v_y"),
                (f"{command}.yaw_rate", "yaw rate command"),
                (f"{base}.ang_vel_body[2]", "yaw rate"),
            ],
            "velocity [m/s], yaw rate [rad/s]",
        )
        | {"foxglovePanelTitle": "Velocity tracking"},
        "Plot!governor": _plot(
            [
                (f"{governor}.command.vx", "v_x operator"),
                (f"{command}.vx", "v_x governed"),
                (f"{governor}.scale", "scale"),
                (f"{governor}.joule_scale_pooled", "Joule scale estimate"),
            ],
            "v_x [m/s], factors [-]",
        )
        | {"foxglovePanelTitle": "Thermal governor (--governor)"},
        "Plot!governor_time": _plot(
            [(f"{governor}.minutes_to_t_max", "predicted minutes to T_max")], "time to T_max [min]"
        )
        | {"foxglovePanelTitle": "Predicted time to T_max (--governor)"},
    }
    plots = {
        "direction": "column",
        "first": "Plot!temperature",
        "second": {
            "direction": "column",
            "first": "Plot!torque",
            "second": {
                "direction": "column",
                "first": "Plot!tracking",
                "second": {
                    "direction": "row",
                    "first": "Plot!governor",
                    "second": "Plot!governor_time",
                    "splitPercentage": 60,
                },
                "splitPercentage": 50,
            },
            "splitPercentage": 33,
        },
        "splitPercentage": 25,
    }
    return {
        "configById": panels,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1},
        "layout": {"direction": "row", "first": "3D!robot", "second": plots, "splitPercentage": 55},
    }


def layout_topics(layout: dict[str, Any]) -> set[str]:
    """The topics a layout reads: those of the 3D panel and of every plot series."""
    topics = {TF_TOPIC}
    for panel in layout["configById"].values():
        topics.update(panel.get("topics", {}))
        topics.update(series["value"].split(".")[0] for series in panel.get("paths", []))
    return topics


def main(argv: list[str] | None = None) -> int:
    """Write the layout file; returns the exit code."""
    from legged_thermal.resources import resource_path

    parser = ArgumentParser(description="Write the Foxglove layout of legged_thermal's telemetry.")
    parser.add_argument(
        "--out",
        type=Path,
        default=resource_path("foxglove", "a1_thermal_layout.json"),
        help="file to write (default: the shipped one)",
    )
    parser.add_argument(
        "--env", type=non_negative_int, default=0, help="env id whose topics the layout shows"
    )
    args = parser.parse_args(argv)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(foxglove_layout(args.env), indent=2) + "\n")
    print(f"layout: {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_main(main))
