"""The policy's observation, built from the robot's low-level state and ``policy.json`` alone.

:class:`DeploySpec` reads and checks what a controller needs from ``policy.json`` (the frame's blocks in
order, their offsets and scales, the history length and order, the joint names and default pose, the
action scale and clip, the PD gains, the control period, the torque limit and T_max); anything missing,
of the wrong size or unknown is an :class:`~legged_thermal.errors.InputError` naming the key.
:class:`ObservationBuilder` turns a :class:`RobotState` (in the robot's joint order) into the policy's input
``obs_history`` (in the policy's joint order): o_t of the observation table
(:data:`~legged_thermal.sim.observation.OBSERVATION_TABLE`, each block read by its :data:`ROBOT_READERS`
entry), the newest frame first (or last, as ``history_order`` says), a new run's history filled with its
first frame, as in training.

The robot's joint order is the SDK's (``FR_0..RL_2``: FR hip, thigh, calf, then FL, RR, RL); a policy's
joints are matched to it by name (``FR_hip`` is ``FR_0``), so a policy with its joints in another order
runs unchanged. Light to import: numpy only.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from legged_thermal.errors import InputError
from legged_thermal.sim.observation import OBSERVATION_TABLE, quantise
from legged_thermal.sim.robot import JOINT_NAMES

ROBOT_JOINTS = tuple(JOINT_NAMES)
"""The robot's 12 joints in its own (the SDK's) order: index k is the SDK's ``motorCmd[k]``."""
SDK_JOINT_NAMES = tuple(f"{leg}_{k}" for leg in ("FR", "FL", "RR", "RL") for k in range(3))
"""The SDK's names of the same joints (``FR_0`` = FR hip, ``FR_1`` thigh, ``FR_2`` calf)."""
HISTORY_ORDERS = ("newest_first", "oldest_first")
NUMBER_KEYS = ("action_scale", "action_clip", "kp", "kd", "control_period_s", "torque_limit_Nm", "t_max_C")


class PolicySpecError(InputError):
    """A ``policy.json`` that a controller cannot run: a key missing, of the wrong size or unknown."""


@dataclass(frozen=True)
class RobotState:
    """One low-level state of the robot, joints in the robot's order (:data:`ROBOT_JOINTS`)."""

    quaternion_wxyz: np.ndarray
    """(4,) trunk orientation, body to world, scalar first (the IMU's)."""
    gyroscope: np.ndarray
    """(3,) trunk angular velocity [rad/s], body frame."""
    joint_pos: np.ndarray
    """(12,) [rad]"""
    joint_vel: np.ndarray
    """(12,) [rad/s]"""
    joint_torque: np.ndarray
    """(12,) the motors' estimated torque [N m]."""
    motor_temperature: np.ndarray
    """(12,) [C], as the motors report them (whole degrees on the A1)."""
    tick: int
    """The robot's clock [us]; a new state has a new tick."""


def projected_gravity(quaternion_wxyz: np.ndarray) -> np.ndarray:
    """Gravity's unit direction in the body frame, ``R^T (0, 0, -1)``, of a unit quaternion (w, x, y, z)."""
    w, x, y, z = (float(v) for v in quaternion_wxyz)
    return np.array([-2.0 * (x * z - w * y), -2.0 * (y * z + w * x), -(1.0 - 2.0 * (x * x + y * y))])


@dataclass(frozen=True)
class DeploySpec:
    """What a controller reads from ``policy.json``; see the module docstring."""

    blocks: tuple[tuple[str, int], ...]
    offset: np.ndarray
    """(frame_dim,) per-entry offset, in the policy's joint order."""
    scale: np.ndarray
    """(frame_dim,) per-entry scale."""
    history_length: int
    history_order: str
    joint_names: tuple[str, ...]
    default_joint_pos: np.ndarray
    """(12,) [rad], in the policy's joint order."""
    action_scale: float
    action_clip: float
    kp: float
    """[N m/rad]"""
    kd: float
    """[N m s/rad]"""
    control_period_s: float
    torque_limit_Nm: float
    t_max_C: float
    quanta: dict[str, float]
    """Each quantised block's resolution (0: none), from ``policy.json`` (``temperature_quantum_C``)."""
    robot_index: np.ndarray
    """(12,) int: the robot's index (:data:`ROBOT_JOINTS`) of each policy joint."""

    @property
    def frame_dim(self) -> int:
        return int(self.offset.shape[0])

    @property
    def obs_dim(self) -> int:
        return self.frame_dim * self.history_length

    def to_robot(self, policy_values: np.ndarray) -> np.ndarray:
        """(12,) values in the policy's joint order, in the robot's."""
        out = np.empty(12)
        out[self.robot_index] = policy_values
        return out

    def joint_targets(self, action: np.ndarray) -> np.ndarray:
        """Joint position targets [rad] in the robot's order from a policy action (policy order): clipped,
        ``default_joint_pos + action_scale * action`` (``policy.json``'s ``target``)."""
        clipped = np.clip(action, -self.action_clip, self.action_clip)
        return self.to_robot(self.default_joint_pos + self.action_scale * clipped)

    @classmethod
    def from_json(cls, spec: dict[str, Any], source: str | Path = "policy.json") -> DeploySpec:
        """Check ``spec`` (the JSON object of ``policy.json``) and keep what a controller needs.

        Raises:
            PolicySpecError: A key missing, of the wrong type or size, an unknown block or joint name.
        """

        def fail(message: str) -> PolicySpecError:
            return PolicySpecError(f"{source}: {message}")

        needed = (
            "obs_layout",
            "obs_offset",
            "obs_scale",
            "history_length",
            "joint_names",
            "default_joint_pos",
        )
        missing = [key for key in (*needed, *NUMBER_KEYS) if key not in spec]
        if missing:
            raise fail(
                f"lacks {', '.join(missing)}; re-export the policy with legged_thermal.learning.export"
            )
        numbers = {}
        for key in NUMBER_KEYS:
            value = spec[key]
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise fail(f"{key} = {value!r}: expected a finite number")
            numbers[key] = float(value)
        if min(numbers["control_period_s"], numbers["kp"], numbers["torque_limit_Nm"]) <= 0.0:
            raise fail("control_period_s, kp and torque_limit_Nm must be > 0")
        blocks = []
        for item in spec["obs_layout"]:
            name, size = item.get("name"), item.get("size")
            block = OBSERVATION_TABLE.get(name)
            if block is None:
                known = ", ".join(OBSERVATION_TABLE.names())
                raise fail(f"obs_layout block {name!r} is unknown; expected blocks of {known}")
            if size != block.size:
                raise fail(f"obs_layout block {name!r} has size {size!r}; expected {block.size}")
            blocks.append((name, size))
        frame_dim = sum(size for _, size in blocks)
        if spec.get("obs_frame_dim", frame_dim) != frame_dim:
            raise fail(f"obs_frame_dim {spec['obs_frame_dim']!r} is not the layout's {frame_dim}")
        arrays = {}
        for key in ("obs_offset", "obs_scale"):
            arrays[key] = np.asarray(spec[key], dtype=float)
            if arrays[key].shape != (frame_dim,) or not np.isfinite(arrays[key]).all():
                raise fail(f"{key} has {arrays[key].size} entries; expected {frame_dim} finite numbers")
        history = spec["history_length"]
        if not isinstance(history, int) or history < 1:
            raise fail(f"history_length = {history!r}: expected an integer >= 1")
        if spec.get("obs_dim", frame_dim * history) != frame_dim * history:
            raise fail(f"obs_dim {spec['obs_dim']!r} is not history_length x frame = {frame_dim * history}")
        order = spec.get("history_order", "newest_first")
        if order not in HISTORY_ORDERS:
            raise fail(f"history_order = {order!r}: expected one of {', '.join(HISTORY_ORDERS)}")
        names = tuple(spec["joint_names"])
        if sorted(names) != sorted(ROBOT_JOINTS):
            unknown = sorted(set(names) - set(ROBOT_JOINTS)) or "a repeated name"
            raise fail(
                f"joint_names {list(names)} do not name the A1's 12 joints ({unknown}); expected "
                f"{', '.join(ROBOT_JOINTS)} in any order"
            )
        default = np.asarray(spec["default_joint_pos"], dtype=float)
        if default.shape != (12,):
            raise fail(f"default_joint_pos has {default.size} entries; expected 12")
        if spec.get("num_actions", 12) != 12:
            raise fail(f"num_actions = {spec['num_actions']!r}: expected 12 (one per joint)")
        return cls(
            blocks=tuple(blocks),
            offset=arrays["obs_offset"],
            scale=arrays["obs_scale"],
            history_length=history,
            history_order=order,
            joint_names=names,
            default_joint_pos=default,
            quanta={
                name: float(spec.get(OBSERVATION_TABLE.get(name).spec_quantum_key, 0.0))
                for name, _ in blocks
                if OBSERVATION_TABLE.get(name).quantum
            },
            robot_index=np.array([ROBOT_JOINTS.index(name) for name in names]),
            **numbers,
        )


def load_deploy_spec(policy: str | Path) -> tuple[Path, DeploySpec]:
    """The ``policy.pt`` path and the checked spec of the ``policy.json`` beside it.

    Raises:
        FileNotFoundError: ``policy.pt`` or ``policy.json`` is missing.
        InputError: ``policy.json`` is not a spec of this format, or not one a controller can run.
    """
    from legged_thermal.learning.export import read_policy_spec

    path, spec = read_policy_spec(policy)
    return path, DeploySpec.from_json(spec, path.with_name("policy.json"))


@dataclass(frozen=True)
class Reading:
    """What a controller reads o_t from at one control period."""

    state: RobotState
    command: np.ndarray
    """(3,) v_x, v_y [m/s], yaw rate [rad/s]."""
    last_action: np.ndarray
    """(12,) the policy's previous action (policy order; zeros before the first)."""
    robot_index: np.ndarray
    """(12,) int: the robot's index of each policy joint."""

    def joints(self, robot_values: np.ndarray) -> np.ndarray:
        """(12,) values in the robot's joint order, in the policy's."""
        return np.asarray(robot_values, dtype=float)[self.robot_index]


ROBOT_READERS: dict[str, Callable[[Reading], np.ndarray]] = {
    "command": lambda r: r.command,
    "base_ang_vel": lambda r: r.state.gyroscope,
    "projected_gravity": lambda r: projected_gravity(r.state.quaternion_wxyz),
    "joint_pos": lambda r: r.joints(r.state.joint_pos),
    "joint_vel": lambda r: r.joints(r.state.joint_vel),
    "motor_temperature": lambda r: r.joints(r.state.motor_temperature),
    "last_action": lambda r: r.last_action,
}
"""Each block's raw reading (size,) in physical units, policy joint order, before the block's quantum."""


class ObservationBuilder:
    """The policy's ``obs_history`` (obs_dim,) from robot states; see the module docstring.

    Args:
        spec: The policy's :class:`DeploySpec`.
    """

    def __init__(self, spec: DeploySpec) -> None:
        missing = [name for name, _ in spec.blocks if name not in ROBOT_READERS]
        if missing:
            raise KeyError(f"observation blocks {missing} have no robot reader in ROBOT_READERS")
        self.spec = spec
        bound = OBSERVATION_TABLE.clip_bounds([name for name, _ in spec.blocks])
        self._clip = None if bound is None else np.array(bound)
        """(frame_dim,) bound on the scaled entries, or None."""
        self._history: list[np.ndarray] = []
        """Frames, newest first."""

    def reset(self) -> None:
        """Forget the history: the next frame fills it (a new run)."""
        self._history = []

    def frame(self, state: RobotState, command: np.ndarray, last_action: np.ndarray) -> np.ndarray:
        """o_t (frame_dim,) of one state.

        Args:
            state: The robot's state (its joint order).
            command: (3,) v_x, v_y [m/s], yaw rate [rad/s].
            last_action: (12,) the policy's previous action (policy order; zeros before the first).
        """
        spec = self.spec
        reading = Reading(state, command, last_action, spec.robot_index)
        raw = [
            quantise(np.asarray(ROBOT_READERS[name](reading), dtype=float), spec.quanta.get(name, 0.0))
            for name, _ in spec.blocks
        ]
        frame = (np.concatenate(raw) - spec.offset) * spec.scale
        return frame if self._clip is None else np.clip(frame, -self._clip, self._clip)

    def update(self, state: RobotState, command: np.ndarray, last_action: np.ndarray) -> np.ndarray:
        """Add the frame of ``state`` to the history; returns ``obs_history`` (obs_dim,) float32."""
        frame = self.frame(state, command, last_action)
        length = self.spec.history_length
        self._history = [frame] * length if not self._history else [frame, *self._history[: length - 1]]
        frames = self._history if self.spec.history_order == "newest_first" else self._history[::-1]
        return np.concatenate(frames).astype(np.float32)
