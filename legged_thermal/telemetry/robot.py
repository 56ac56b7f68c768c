"""Robot telemetry: the state of a few environments of a batch, written to MCAP every control step.

:class:`RobotTelemetry` registers these channels for every logged environment ``i`` (``env_ids``), all
JSON with a JSON schema, stamped with simulation time:

- ``/env{i}/joint_states`` (legged_thermal.JointStates): ``name[J]``, ``position[J]`` [rad],
  ``velocity[J]`` [rad/s], ``torque[J]`` [N*m], ``target[J]`` [rad] (PD position targets).
- ``/env{i}/motor_temperature`` (legged_thermal.MotorTemperature): ``name[J]``, ``temperature_C[J]``
  [degC], ``dTdt_K_per_min[J]`` [K/min], ``overheat[J]`` (bool).
- ``/env{i}/base`` (legged_thermal.BaseState): ``position[3]`` world [m], ``orientation`` {x, y, z, w}
  body to world, ``lin_vel_body[3]`` [m/s], ``ang_vel_body[3]`` [rad/s], ``roll``, ``pitch``, ``yaw``
  (ZYX Euler) [rad], ``height`` (world z of the base) [m].
- ``/env{i}/command`` (legged_thermal.Command): ``vx``, ``vy`` [m/s], ``yaw_rate`` [rad/s].
- ``/env{i}/foot_contact`` (legged_thermal.FootContact): ``name[F]``, ``force[F][3]`` world frame [N].
- ``/env{i}/reward_terms`` (legged_thermal.Scalars): ``{term name: value}``.
- ``/env{i}/overheat`` (legged_thermal.Overheat): ``tripped`` (bool, any motor over its limit),
  ``hottest_motor`` (joint name), ``max_temperature_C`` [degC].
- ``/env{i}/governor`` (legged_thermal.Governor), with ``governor=True``: the run-time thermal governor's
  ``mode`` (walk, stand, lie), ``scale`` on the operator's ``command`` {vx, vy, yaw_rate}, barrier
  ``violation_C`` [K], ``predicted_peak_C`` [degC], ``minutes_to_t_max`` (null: beyond the prediction),
  ``name[J]``, ``joule_scale[J]`` and ``joule_scale_pooled`` (the estimates) [-], ``ambient_C`` [degC].
- ``/tf`` (foxglove.FrameTransforms): world -> ``env{i}/base`` and world -> ``env{i}/<link>`` for every
  link, all logged envs in one message.

With a :class:`~legged_thermal.telemetry.scene.RobotScene` (``scene=``) it also writes the 3D scene:
``/env{i}/scene`` and ``/terrain`` (foxglove.SceneUpdate, protobuf; see that module).

J is ``len(joint_names)`` (12 on the A1), F is ``len(foot_names)`` (4). Frame ids are prefixed with the
env so that several robots can share Foxglove's 3D panel; the root frame is ``"world"``. Every link
transform is given from the world (the simulator's body poses are world poses), so the tree is flat.

:func:`load_robot_log` reads one environment back as arrays over time, keyed like the snapshot that
:meth:`RobotTelemetry.log_step` takes (see :data:`SNAPSHOT_KEYS`).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from legged_thermal.interrupts import sigint_deferred
from legged_thermal.registry import closest
from legged_thermal.sim.robot import FOOT_NAMES
from legged_thermal.telemetry.mcap_log import TopicNotFoundError, read_mcap, stack_messages, time_ns
from legged_thermal.telemetry.schemas import (
    FRAME_TRANSFORMS_SCHEMA,
    GOVERNOR_TOPICS,
    ROBOT_TOPICS,
    TF_TOPIC,
    env_topic,
)

if TYPE_CHECKING:
    from legged_thermal.telemetry.live import TelemetrySink
    from legged_thermal.telemetry.scene import RobotScene

WORLD_FRAME = "world"
DEFAULT_FOOT_NAMES = tuple(FOOT_NAMES)

SNAPSHOT_KEYS: dict[str, tuple[str, ...]] = {
    "joint_pos": ("J",),
    "joint_vel": ("J",),
    "joint_torque": ("J",),
    "joint_target": ("J",),
    "motor_temperature": ("J",),
    "motor_dTdt_K_per_min": ("J",),
    "overheat": ("J",),
    "base_pos": ("3",),
    "base_quat_xyzw": ("4",),
    "base_lin_vel_b": ("3",),
    "base_ang_vel_b": ("3",),
    "command": ("3",),
    "foot_contact_force": ("F", "3"),
    "body_pos_w": ("B", "3"),
    "body_quat_xyzw": ("B", "4"),
}
"""Array keys of a :meth:`RobotTelemetry.log_step` snapshot and their shapes after the env dimension N:
J joints, F feet, B links. The snapshot also holds ``"reward_terms"``: ``{name: (N,)}``, and with a
governor ``"governor"``: ``{key: (N, ...)}`` of :data:`GOVERNOR_KEYS`."""
GOVERNOR_KEYS: dict[str, tuple[str, ...]] = {
    "scale": (),
    "mode": (),
    "command": ("3",),
    "violation_C": (),
    "predicted_peak_C": (),
    "minutes_to_t_max": (),
    "joule_scale": ("J",),
    "joule_scale_pooled": (),
    "ambient_C": (),
}
"""The governor's entries of a snapshot and their shapes after N (``mode``: an index of
:data:`~legged_thermal.thermal.governor.MODE_NAMES`)."""

# ----------------------------------------------------------------------------------------------------------
# Writing
# ----------------------------------------------------------------------------------------------------------


def quat_to_rpy(quat_xyzw: np.ndarray) -> np.ndarray:
    """ZYX Euler angles of unit quaternions.

    Args:
        quat_xyzw: Quaternions (..., 4), scalar last, body to world.

    Returns:
        Roll, pitch, yaw (..., 3) [rad], with ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``.
    """
    x, y, z, w = np.moveaxis(np.asarray(quat_xyzw, dtype=float), -1, 0)
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


def to_numpy(value: Any) -> np.ndarray:
    """An array or tensor as a CPU numpy array (one device-to-host copy for a tensor)."""
    if hasattr(value, "detach") and hasattr(value, "cpu"):
        return value.detach().cpu().numpy()
    return np.asarray(value)


def _transform(stamp_ns: int, child: str, position: np.ndarray, quat_xyzw: np.ndarray) -> dict[str, Any]:
    sec, nsec = divmod(stamp_ns, 1_000_000_000)
    x, y, z = position.tolist()
    qx, qy, qz, qw = quat_xyzw.tolist()
    return {
        "timestamp": {"sec": sec, "nsec": nsec},
        "parent_frame_id": WORLD_FRAME,
        "child_frame_id": child,
        "translation": {"x": x, "y": y, "z": z},
        "rotation": {"x": qx, "y": qy, "z": qz, "w": qw},
    }


class RobotTelemetry:
    """Writes the channels listed in the module docstring for a few environments of a batch.

    Args:
        writer: An open :class:`~legged_thermal.telemetry.McapWriter`, a live server or both (a
            :class:`~legged_thermal.telemetry.live.TelemetrySink`); the channels are registered on it here.
        joint_names: Joint names in the order of the snapshot's joint arrays (J of them).
        link_names: Link names in the order of ``body_pos_w`` / ``body_quat_xyzw`` (B of them).
        env_ids: Rows of the batch to log, e.g. ``[0, 1]``.
        foot_names: Foot names in the order of ``foot_contact_force`` (F of them).
        scene: The robot's 3D scene, written with every step when given.
        governor: Whether the snapshots hold the governor's state (``"governor"``), written to its channel.

    Raises:
        ValueError: If ``env_ids`` is empty or repeats an id, or a link is named ``"base"`` (that frame
            id is the base's).
    """

    def __init__(
        self,
        writer: TelemetrySink,
        joint_names: Sequence[str],
        link_names: Sequence[str],
        env_ids: Sequence[int],
        *,
        foot_names: Sequence[str] = DEFAULT_FOOT_NAMES,
        scene: RobotScene | None = None,
        governor: bool = False,
    ) -> None:
        if not env_ids or len(set(env_ids)) != len(env_ids):
            raise ValueError(f"env_ids must be a non-empty list of distinct ids, got {list(env_ids)}")
        if "base" in link_names:
            raise ValueError("a link may not be named 'base': frame 'env{i}/base' is the floating base")
        self.writer = writer
        self.joint_names = [str(name) for name in joint_names]
        self.link_names = [str(name) for name in link_names]
        self.foot_names = [str(name) for name in foot_names]
        self.env_ids = [int(env_id) for env_id in env_ids]
        first, last = self.env_ids[0], self.env_ids[-1]
        consecutive = self.env_ids == list(range(first, last + 1))
        self._env_rows = slice(first, last + 1) if consecutive else self.env_ids
        """Index of the logged rows: a slice (a view, no gather) when the ids are consecutive."""
        self._env_rows_end = max(self.env_ids) + 1
        """Envs a snapshot must have at least."""
        sizes = {"J": len(self.joint_names), "F": len(self.foot_names), "B": len(self.link_names)}
        self._trailing = {
            trailing: tuple(sizes.get(dim, int(dim) if dim.isdigit() else 0) for dim in trailing)
            for trailing in {*SNAPSHOT_KEYS.values(), ()}
        }
        """Expected trailing shape of each entry of :data:`SNAPSHOT_KEYS` (and of a reward term)."""
        self.governor = governor
        topics = {**ROBOT_TOPICS, **GOVERNOR_TOPICS} if governor else ROBOT_TOPICS
        for env_id in self.env_ids:
            for name, (schema_name, schema) in topics.items():
                writer.add_channel(env_topic(env_id, name), schema_name, schema)
        writer.add_channel(TF_TOPIC, "foxglove.FrameTransforms", FRAME_TRANSFORMS_SCHEMA)
        self.scene = scene
        if scene is not None:
            scene.add_channels(writer, self.env_ids)

    def _check_keys(self, snapshot: Mapping[str, Any]) -> None:
        expected = [*SNAPSHOT_KEYS, "reward_terms", *(["governor"] if self.governor else [])]
        missing = [key for key in expected if key not in snapshot]
        unknown = [key for key in snapshot if key not in expected]
        if missing or unknown:
            hints = "".join(f"; '{key}' is unknown{closest(key, missing)}" for key in unknown)
            raise KeyError(f"telemetry snapshot is missing {missing}{hints}; expected keys: {expected}")

    def _rows(self, key: str, value: Any, trailing: tuple[str, ...]) -> np.ndarray:
        """The logged rows of one snapshot array, checked against its expected trailing shape."""
        shape = getattr(value, "shape", None)
        if shape is None or len(shape) == 0:
            raise ValueError(
                f"snapshot['{key}'] must be an array with a leading env dimension, got {value!r}"
            )
        if self._env_rows_end > shape[0]:
            raise ValueError(f"snapshot['{key}'] has {shape[0]} envs but env_ids asks for {self.env_ids}")
        expected = self._trailing[trailing]
        if tuple(shape[1:]) != expected:
            raise ValueError(
                f"snapshot['{key}'] has shape {tuple(shape)}, expected (N, {', '.join(map(str, expected))})"
            )
        return to_numpy(value[self._env_rows])

    def log_step(self, t_s: float, snapshot: Mapping[str, Any]) -> None:
        """Write one message on every channel for every logged env.

        Args:
            t_s: Simulation time [s].
            snapshot: Arrays or tensors with a leading env dimension N, keyed exactly as
                :data:`SNAPSHOT_KEYS` (shapes there) plus ``"reward_terms": {name: (N,)}``. Only the
                ``env_ids`` rows are copied to the host, one copy per array.

        Raises:
            KeyError: If a key is missing or unknown.
            ValueError: If an array has the wrong shape or too few envs.
        """
        self._check_keys(snapshot)
        rows = {key: self._rows(key, snapshot[key], trailing) for key, trailing in SNAPSHOT_KEYS.items()}
        rewards = {
            str(name): self._rows(f"reward_terms/{name}", value, ())
            for name, value in snapshot["reward_terms"].items()
        }
        governor = {}
        if self.governor:
            governor = {
                f"governor/{key}": self._rows(f"governor/{key}", snapshot["governor"][key], trailing)
                for key, trailing in GOVERNOR_KEYS.items()
            }
        with sigint_deferred():  # once for the step's messages rather than once per message
            self._log_rows(t_s, rows, rewards)
            if governor:
                self._log_governor(t_s, governor)

    def _log_rows(self, t_s: float, rows: dict[str, np.ndarray], rewards: dict[str, np.ndarray]) -> None:
        rpy = quat_to_rpy(rows["base_quat_xyzw"])
        stamp = time_ns(t_s)
        transforms: list[dict[str, Any]] = []
        log = self.writer.log
        for row, env_id in enumerate(self.env_ids):
            temperature = rows["motor_temperature"][row].astype(float)
            overheat = rows["overheat"][row].astype(bool)
            quat = rows["base_quat_xyzw"][row]
            roll, pitch, yaw = rpy[row].tolist()
            log(
                env_topic(env_id, "joint_states"),
                t_s,
                {
                    "name": self.joint_names,
                    "position": rows["joint_pos"][row],
                    "velocity": rows["joint_vel"][row],
                    "torque": rows["joint_torque"][row],
                    "target": rows["joint_target"][row],
                },
            )
            log(
                env_topic(env_id, "motor_temperature"),
                t_s,
                {
                    "name": self.joint_names,
                    "temperature_C": temperature,
                    "dTdt_K_per_min": rows["motor_dTdt_K_per_min"][row],
                    "overheat": overheat,
                },
            )
            log(
                env_topic(env_id, "base"),
                t_s,
                {
                    "position": rows["base_pos"][row],
                    "orientation": dict(zip("xyzw", quat.tolist(), strict=True)),
                    "lin_vel_body": rows["base_lin_vel_b"][row],
                    "ang_vel_body": rows["base_ang_vel_b"][row],
                    "roll": roll,
                    "pitch": pitch,
                    "yaw": yaw,
                    "height": float(rows["base_pos"][row, 2]),
                },
            )
            vx, vy, yaw_rate = rows["command"][row].tolist()
            log(env_topic(env_id, "command"), t_s, {"vx": vx, "vy": vy, "yaw_rate": yaw_rate})
            log(
                env_topic(env_id, "foot_contact"),
                t_s,
                {"name": self.foot_names, "force": rows["foot_contact_force"][row]},
            )
            log(env_topic(env_id, "reward_terms"), t_s, {name: float(v[row]) for name, v in rewards.items()})
            hottest = int(np.argmax(temperature))
            log(
                env_topic(env_id, "overheat"),
                t_s,
                {
                    "tripped": bool(overheat.any()),
                    "hottest_motor": self.joint_names[hottest],
                    "max_temperature_C": float(temperature[hottest]),
                },
            )
            transforms.append(_transform(stamp, f"env{env_id}/base", rows["base_pos"][row], quat))
            for link, (position, link_quat) in enumerate(
                zip(rows["body_pos_w"][row], rows["body_quat_xyzw"][row], strict=True)
            ):
                transforms.append(
                    _transform(stamp, f"env{env_id}/{self.link_names[link]}", position, link_quat)
                )
        log(TF_TOPIC, t_s, {"transforms": transforms})
        if self.scene is not None:
            self.scene.log(self.writer, t_s, self.env_ids, rows)

    def _log_governor(self, t_s: float, rows: dict[str, np.ndarray]) -> None:
        from legged_thermal.thermal.governor import MODE_NAMES  # torch: loaded by whoever has a governor

        for row, env_id in enumerate(self.env_ids):
            minutes = float(rows["governor/minutes_to_t_max"][row])
            vx, vy, yaw_rate = rows["governor/command"][row].tolist()
            self.writer.log(
                env_topic(env_id, "governor"),
                t_s,
                {
                    "mode": MODE_NAMES[int(rows["governor/mode"][row])],
                    "scale": float(rows["governor/scale"][row]),
                    "command": {"vx": vx, "vy": vy, "yaw_rate": yaw_rate},
                    "violation_C": float(rows["governor/violation_C"][row]),
                    "predicted_peak_C": float(rows["governor/predicted_peak_C"][row]),
                    "minutes_to_t_max": minutes if np.isfinite(minutes) else None,
                    "name": self.joint_names,
                    "joule_scale": rows["governor/joule_scale"][row],
                    "joule_scale_pooled": float(rows["governor/joule_scale_pooled"][row]),
                    "ambient_C": float(rows["governor/ambient_C"][row]),
                },
            )


# ----------------------------------------------------------------------------------------------------------
# Reading
# ----------------------------------------------------------------------------------------------------------


def load_robot_log(
    path: str | os.PathLike[str], env: int = 0, *, allow_truncated: bool = False
) -> dict[str, np.ndarray]:
    """Read one environment of a robot telemetry file as arrays over time, for plotting.

    Args:
        path: An MCAP file written through :class:`RobotTelemetry`.
        env: The env id to read (one of the logged ``env_ids``).
        allow_truncated: Read what a truncated file holds (see :func:`read_mcap`); every series is then
            cut to the length of the shortest.

    Returns:
        ``"t"`` (T,) [s]; the snapshot keys of :data:`SNAPSHOT_KEYS` as (T, ...) arrays (the link poses
        from ``/tf``); ``"roll"``, ``"pitch"``, ``"yaw"`` [rad] and ``"height"`` [m] (T,);
        ``"overheat_tripped"`` (T,) bool, ``"max_temperature_C"`` (T,), ``"hottest_motor"`` (T,) str;
        ``"reward/<term>"`` (T,); and the names ``"joint_names"`` (J,), ``"foot_names"`` (F,) and
        ``"link_names"`` (B,).

    Raises:
        TopicNotFoundError: If the file has no telemetry for ``env``; the message lists the envs it has.
    """
    topics = {name: env_topic(env, name) for name in ROBOT_TOPICS}
    messages = read_mcap(path, topics=[*topics.values(), TF_TOPIC], allow_truncated=allow_truncated)
    if topics["joint_states"] not in messages:
        envs = sorted(
            {topic.split("/")[1] for topic in read_mcap(path, allow_truncated=True) if "/env" in topic}
        )
        raise TopicNotFoundError(f"{path} has no telemetry for env {env}; it has {envs}")
    series = {name: stack_messages(messages[topic]) for name, topic in topics.items()}
    joints, temps, base = series["joint_states"], series["motor_temperature"], series["base"]
    foot, over = series["foot_contact"], series["overheat"]
    out: dict[str, np.ndarray] = {
        "t": joints["t"],
        "joint_pos": joints["position"],
        "joint_vel": joints["velocity"],
        "joint_torque": joints["torque"],
        "joint_target": joints["target"],
        "motor_temperature": temps["temperature_C"],
        "motor_dTdt_K_per_min": temps["dTdt_K_per_min"],
        "overheat": temps["overheat"].astype(bool),
        "base_pos": base["position"],
        "base_quat_xyzw": np.stack([base[f"orientation/{axis}"] for axis in "xyzw"], axis=-1),
        "base_lin_vel_b": base["lin_vel_body"],
        "base_ang_vel_b": base["ang_vel_body"],
        "roll": base["roll"],
        "pitch": base["pitch"],
        "yaw": base["yaw"],
        "height": base["height"],
        "command": np.stack([series["command"][key] for key in ("vx", "vy", "yaw_rate")], axis=-1),
        "foot_contact_force": foot["force"],
        "overheat_tripped": over["tripped"].astype(bool),
        "max_temperature_C": over["max_temperature_C"],
        "hottest_motor": over["hottest_motor"],
        "joint_names": joints["name"][0] if len(joints["t"]) else np.empty(0, dtype=str),
        "foot_names": foot["name"][0] if len(foot["t"]) else np.empty(0, dtype=str),
    }
    out.update({f"reward/{k}": v for k, v in series["reward_terms"].items() if k != "t"})
    out.update(_link_poses(messages.get(TF_TOPIC, []), env))
    length = min(len(value) for key, value in out.items() if not key.endswith("_names"))
    return {key: value if key.endswith("_names") else value[:length] for key, value in out.items()}


def _link_poses(tf_series: list[tuple[float, dict[str, Any]]], env: int) -> dict[str, np.ndarray]:
    """``body_pos_w`` (T, B, 3), ``body_quat_xyzw`` (T, B, 4) and ``link_names`` (B,) of one env."""
    prefix = f"env{env}/"
    names: list[str] = []
    positions, quats = [], []
    for _, message in tf_series:
        frames = [
            tf
            for tf in message["transforms"]
            if tf["child_frame_id"].startswith(prefix) and tf["child_frame_id"] != f"{prefix}base"
        ]
        if not names:
            names = [tf["child_frame_id"][len(prefix) :] for tf in frames]
        positions.append([[tf["translation"][axis] for axis in "xyz"] for tf in frames])
        quats.append([[tf["rotation"][axis] for axis in "xyzw"] for tf in frames])
    count = len(names)
    return {
        "body_pos_w": np.asarray(positions, dtype=float).reshape(len(tf_series), count, 3),
        "body_quat_xyzw": np.asarray(quats, dtype=float).reshape(len(tf_series), count, 4),
        "link_names": np.asarray(names, dtype=str),
    }
