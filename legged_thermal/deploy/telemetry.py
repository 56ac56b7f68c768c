"""MCAP log of a controller run: play.py's robot channels (:class:`~legged_thermal.telemetry.RobotTelemetry`,
env 0) with what the robot measures, and the controller's own:

- ``/env0/...``: the joints (angle, speed, the motors' torque estimate, the target sent), the motors'
  reported temperatures (``dTdt_K_per_min`` over the last second, ``overheat`` at the safety layer's
  limit), the trunk's orientation (IMU) and angular velocity, the command; what the robot cannot measure
  (its position, linear velocity, link poses, the feet's contact force in newtons) is null.
- ``/deploy/status`` (Scalars), every control period: loop period and inference time [ms], age of the
  state [ms], the governor's command scale, and the feet's force sensors as the SDK reports them
  (``LowState.footForce``: raw int16 counts of each foot's sensor, uncalibrated, not newtons:
  ``foot_force_raw_FR`` ... ``_RL``).
- ``/deploy/event`` (legged_thermal.DeployEvent): each phase as it begins, the reason with ``damping``.

Stamped with the controller's clock from the start of the run; flushed every second and on exit
(Ctrl-C included).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

EVENT_TOPIC = "/deploy/event"
STATUS_TOPIC = "/deploy/status"
EVENT_SCHEMA = {
    "type": "object",
    "properties": {"phase": {"type": "string"}, "reason": {"type": "string"}},
}
FEET = ("FR", "FL", "RR", "RL")
"""The SDK's order of ``footForce``."""
WINDOW_S = 1.0
"""Span of the temperature rate [s]."""


class DeployTelemetry:
    """The log of one run; a context manager that closes the file.

    Args:
        path: The ``.mcap`` file (its folder is created).
        spec: The policy's :class:`~legged_thermal.deploy.observation.DeploySpec` (joint names and order).
        run_info: Provenance written as the file's metadata.
    """

    def __init__(self, path: str | Path, spec: Any, run_info: dict[str, Any]) -> None:
        from legged_thermal.telemetry import McapWriter, RobotTelemetry

        Path(path).parent.mkdir(parents=True, exist_ok=True)
        self.path = Path(path)
        self.writer = McapWriter(path, metadata={"run_info": json.dumps(run_info)}, flush_every_s=WINDOW_S)
        self.writer.add_channel(EVENT_TOPIC, "legged_thermal.DeployEvent", EVENT_SCHEMA)
        self.robot = RobotTelemetry(self.writer, list(spec.joint_names), [], [0])
        self.spec = spec
        self._t0: float | None = None
        self._last: float | None = None
        self._temperatures: list[tuple[float, np.ndarray]] = []

    def __enter__(self) -> DeployTelemetry:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.writer.close()

    def _time(self, clock_s: float) -> float:
        if self._t0 is None:
            self._t0 = clock_s
        return clock_s - self._t0

    def log_event(self, clock_s: float, phase: str, reason: str) -> None:
        self.writer.log(EVENT_TOPIC, self._time(clock_s), {"phase": phase, "reason": reason})

    def log_period(self, clock_s: float, controller: Any, command: np.ndarray, targets: np.ndarray) -> None:
        """One control period of the policy phase: the state it read, the command and the targets sent."""
        t = self._time(clock_s)
        state, robot = controller.state, self.spec.robot_index
        temperature = state.motor_temperature[robot]
        self._temperatures.append((t, temperature))
        while self._temperatures[0][0] < t - WINDOW_S:
            self._temperatures.pop(0)
        t_old, old = self._temperatures[0]
        rate = (temperature - old) / (t - t_old) * 60.0 if t > t_old else np.full(12, np.nan)
        w, x, y, z = state.quaternion_wxyz
        unknown3 = np.full((1, 3), np.nan)
        foot = np.full((1, 4, 3), np.nan)  # the A1 measures no contact force in newtons
        raw = getattr(controller.link.state, "footForce", None)
        foot_raw = [float(v) for v in raw[:4]] if raw is not None else [float("nan")] * 4
        limit = controller.monitor.temperature_limit_C
        snapshot = {
            "joint_pos": state.joint_pos[robot][None],
            "joint_vel": state.joint_vel[robot][None],
            "joint_torque": state.joint_torque[robot][None],
            "joint_target": targets[robot][None],
            "motor_temperature": temperature[None],
            "motor_dTdt_K_per_min": rate[None],
            "overheat": (temperature >= limit)[None],
            "base_pos": unknown3,
            "base_quat_xyzw": np.array([[x, y, z, w]]),
            "base_lin_vel_b": unknown3,
            "base_ang_vel_b": state.gyroscope[None],
            "command": command[None],
            "foot_contact_force": foot,
            "body_pos_w": np.zeros((1, 0, 3)),
            "body_quat_xyzw": np.zeros((1, 0, 4)),
            "reward_terms": {},
        }
        self.robot.log_step(t, snapshot)
        period = (t - self._last) * 1e3 if self._last is not None else float("nan")
        self._last = t
        self.writer.log_scalars(
            STATUS_TOPIC,
            t,
            {
                "period_ms": period,
                "inference_ms": controller.report.inference_s[-1] * 1e3,
                "state_age_ms": (clock_s - controller.state_time) * 1e3,
                "command_scale": controller.command_scale,
                **{f"foot_force_raw_{leg}": v for leg, v in zip(FEET, foot_raw, strict=True)},
            },
        )
