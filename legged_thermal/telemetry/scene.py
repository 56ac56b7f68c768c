"""The robot's 3D scene for Foxglove: its shapes on the ``/tf`` link frames, coloured by motor temperature.

:class:`RobotScene` writes, through :class:`~legged_thermal.telemetry.RobotTelemetry` (``scene=``), two
kinds of ``foxglove.SceneUpdate`` channel, built with foxglove-sdk's message classes and encoded as
protobuf with the SDK's schema:

- ``/env{i}/scene``, every ``period_s`` of simulation time: one entity per link (id ``env{i}/<link>``,
  frame-locked to the link's frame ``env{i}/<link>`` on ``/tf``) holding the link's geoms from the MJCF
  (boxes, spheres, cylinders; a capsule is a cylinder and two spheres, Foxglove has no capsule), each
  motor's link coloured by its motor's temperature (:func:`temperature_rgb`; the entity's metadata holds
  the motor, its temperature and the colour legend); the payload (``env{i}/payload``, a box on the
  trunk, its mass in the metadata); and ``env{i}/velocity``: arrows of the commanded (white, wide) and
  measured (magenta, narrow) velocity in the x-y plane of the base frame, 0.5 m per m/s.
- ``/terrain``, once: the ground, a plane at z = 0 or the heightfield (triangles coloured by height,
  over a plane just below it) in the ``world`` frame.

The geoms are both the colliders and the visual-only shapes of the MJCF (hip cylinders, calf capsules),
so that every link has a shape; their poses are in the link's body frame, which is the frame on ``/tf``.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from foxglove import messages as fm

from legged_thermal.telemetry.mcap_log import time_ns
from legged_thermal.telemetry.schemas import env_topic

if TYPE_CHECKING:
    from legged_thermal.sim.terrain import HeightfieldTerrain
    from legged_thermal.telemetry.live import TelemetrySink

SCENE_CHANNEL = "scene"
"""Per-env scene channel: topic ``/env{i}/scene``."""
TERRAIN_TOPIC = "/terrain"
SCENE_SCHEMA = fm.SceneUpdate.get_schema()
"""foxglove-sdk's ``foxglove.SceneUpdate`` schema (protobuf FileDescriptorSet)."""

COLOUR_STOPS: tuple[tuple[float, str, tuple[float, float, float]], ...] = (
    (0.0, "blue", (0.1, 0.3, 1.0)),  # at ambient and below
    (1 / 3, "green", (0.1, 0.8, 0.3)),
    (2 / 3, "yellow", (1.0, 0.85, 0.0)),
    (1.0, "red", (1.0, 0.0, 0.0)),  # saturated, at T_max and above
)
"""The motor colour scale: (fraction of the way from ambient to T_max, name, RGB), linear in between."""
TRUNK_RGBA = (0.3, 0.3, 0.32, 1.0)
PAYLOAD_RGBA = (0.72, 0.55, 0.3, 1.0)
PAYLOAD_SIZE = (0.14, 0.08, 0.05)
"""Payload box drawn on top of the trunk [m] (the simulated payload is a mass, not a shape)."""
GROUND_RGBA = (0.6, 0.6, 0.62, 1.0)
PLANE_SIZE = 4000.0
"""Edge of the drawn ground plane [m]: 30 minutes at 1 m/s stay on it."""
ARROW_M_PER_MPS = 0.5
"""Arrow length per speed [m per m/s]."""


def temperature_rgb(temperature_C: Any, ambient_C: float, t_max_C: float) -> np.ndarray:
    """Colour of a motor at a temperature, on the fixed scale :data:`COLOUR_STOPS`.

    Args:
        temperature_C: Temperatures [degC], any shape.
        ambient_C: Temperature at the blue end of the scale [degC] (and below it).
        t_max_C: Temperature at the red end [degC]; at and above it the colour is (1, 0, 0).

    Returns:
        RGB in [0, 1], shape ``(*temperature_C.shape, 3)``.

    Raises:
        ValueError: If ``t_max_C`` is not above ``ambient_C``.
    """
    if not t_max_C > ambient_C:
        raise ValueError(f"the colour scale needs T_max above ambient, got {t_max_C} <= {ambient_C} C")
    fraction = np.clip((np.asarray(temperature_C, dtype=float) - ambient_C) / (t_max_C - ambient_C), 0, 1)
    stops = np.array([stop for stop, _, _ in COLOUR_STOPS])
    rgb = np.array([colour for _, _, colour in COLOUR_STOPS])
    return np.stack([np.interp(fraction, stops, rgb[:, channel]) for channel in range(3)], axis=-1)


def colour_legend(ambient_C: float, t_max_C: float) -> str:
    """The colour scale in words: ``"blue 25.0 C, green 36.7 C, yellow 48.3 C, red 60.0 C and above"``."""
    return (
        ", ".join(
            f"{name} {ambient_C + stop * (t_max_C - ambient_C):.1f} C" for stop, name, _ in COLOUR_STOPS
        )
        + " and above"
    )


@dataclass(frozen=True)
class Shape:
    """One MJCF geom in its body's frame."""

    kind: str
    """``"box"``, ``"sphere"``, ``"capsule"`` or ``"cylinder"``."""
    size: tuple[float, float, float]
    """MuJoCo's geom size [m]: half extents (box), radius (sphere), radius and half length (capsule,
    cylinder, along the geom's z)."""
    pos: tuple[float, float, float]
    """Centre in the body frame [m]."""
    quat_wxyz: tuple[float, float, float, float]
    """Orientation in the body frame, scalar first as in MuJoCo."""


@dataclass(frozen=True)
class RobotGeometry:
    """The shapes of a robot's links and the link each motor turns, read from its MJCF."""

    shapes: dict[str, list[Shape]]
    """Body name -> its geoms (bodies without geoms map to an empty list)."""
    motor_links: list[str]
    """The body each joint moves, in the order of ``joint_names``."""
    root: str
    """The floating base's body (the trunk)."""
    root_top: float
    """Height of the top of the root's first box above its frame [m], where the payload sits."""


def read_geometry(mjcf_path: str | os.PathLike[str], joint_names: Sequence[str]) -> RobotGeometry:
    """The shapes and motor links of the robot in an MJCF file (with the ``mujoco`` package).

    Raises:
        ValueError: If a joint is not in the MJCF, or a geom is of a type other than box, sphere,
            capsule and cylinder.
    """
    import mujoco

    model = mujoco.MjModel.from_xml_path(str(mjcf_path))
    kinds = {
        mujoco.mjtGeom.mjGEOM_BOX: "box",
        mujoco.mjtGeom.mjGEOM_SPHERE: "sphere",
        mujoco.mjtGeom.mjGEOM_CAPSULE: "capsule",
        mujoco.mjtGeom.mjGEOM_CYLINDER: "cylinder",
    }
    shapes: dict[str, list[Shape]] = {model.body(b).name: [] for b in range(1, model.nbody)}
    for g in range(model.ngeom):
        kind = kinds.get(int(model.geom_type[g]))
        if kind is None:
            raise ValueError(f"{mjcf_path}: geom {g} is not one of {sorted(kinds.values())}")
        body = model.body(model.geom_bodyid[g]).name
        size, pos, quat = (
            tuple(map(float, x)) for x in (model.geom_size[g], model.geom_pos[g], model.geom_quat[g])
        )
        shapes[body].append(Shape(kind, size, pos, quat))
    joints = [model.joint(j).name for j in range(model.njnt)]
    missing = [name for name in joint_names if name not in joints]
    if missing:
        raise ValueError(f"{mjcf_path} has no joint(s) {missing}; its joints are {joints}")
    motor_links = [model.body(model.jnt_bodyid[model.joint(name).id]).name for name in joint_names]
    root = model.body(1).name
    boxes = [shape for shape in shapes[root] if shape.kind == "box"]
    root_top = boxes[0].pos[2] + boxes[0].size[2] if boxes else 0.0
    return RobotGeometry(shapes, motor_links, root, root_top)


def _pose(pos: Sequence[float] | np.ndarray, quat_wxyz: Sequence[float] = (1.0, 0.0, 0.0, 0.0)) -> fm.Pose:
    w, x, y, z = quat_wxyz
    return fm.Pose(
        position=fm.Vector3(x=pos[0], y=pos[1], z=pos[2]), orientation=fm.Quaternion(x=x, y=y, z=z, w=w)
    )


def _colour(rgba: Sequence[float]) -> fm.Color:
    return fm.Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])


Placement = tuple[str, fm.Pose, fm.Vector3]
"""A primitive without its colour: SceneEntity field (``cubes``, ``spheres``, ``cylinders``), pose, size."""


def _placements(shapes: Sequence[Shape]) -> list[Placement]:
    """The primitives that draw ``shapes``: a capsule is a cylinder and a sphere at each end."""
    out: list[Placement] = []
    for shape in shapes:
        (a, b, c), pose = shape.size, _pose(shape.pos, shape.quat_wxyz)
        ball = fm.Vector3(x=2 * a, y=2 * a, z=2 * a)
        if shape.kind == "box":
            out.append(("cubes", pose, fm.Vector3(x=2 * a, y=2 * b, z=2 * c)))
        elif shape.kind == "sphere":
            out.append(("spheres", pose, ball))
        else:  # capsule or cylinder: radius a, half length b along the geom's z
            out.append(("cylinders", pose, fm.Vector3(x=2 * a, y=2 * a, z=2 * b)))
            if shape.kind == "capsule":
                axis = _rotate(shape.quat_wxyz, (0.0, 0.0, b))
                for sign in (1.0, -1.0):
                    out.append(("spheres", _pose(np.asarray(shape.pos) + sign * axis), ball))
    return out


def _primitives(placements: Sequence[Placement], colour: fm.Color) -> dict[str, list[Any]]:
    """SceneEntity keyword arguments (``cubes``, ``spheres``, ``cylinders``) of coloured primitives."""
    out: dict[str, list[Any]] = {"cubes": [], "spheres": [], "cylinders": []}
    for field, pose, size in placements:
        if field == "cubes":
            out[field].append(fm.CubePrimitive(pose=pose, size=size, color=colour))
        elif field == "spheres":
            out[field].append(fm.SpherePrimitive(pose=pose, size=size, color=colour))
        else:
            out[field].append(
                fm.CylinderPrimitive(pose=pose, size=size, bottom_scale=1.0, top_scale=1.0, color=colour)
            )
    return out


def _rotate(quat_wxyz: Sequence[float], vector: Sequence[float]) -> np.ndarray:
    """``vector`` rotated by the unit quaternion ``quat_wxyz``."""
    w, *xyz = quat_wxyz
    u, v = np.asarray(xyz, dtype=float), np.asarray(vector, dtype=float)
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


def _arrow(velocity_xy: Sequence[float], height: float, diameter: float, rgba: Sequence[float]) -> Any:
    """A horizontal arrow from (0, 0, height) of the base frame along ``velocity_xy`` [m/s]."""
    vx, vy = float(velocity_xy[0]), float(velocity_xy[1])
    length = ARROW_M_PER_MPS * math.hypot(vx, vy)
    yaw = math.atan2(vy, vx)
    head = min(0.06, 0.4 * length)
    return fm.ArrowPrimitive(
        pose=_pose((0.0, 0.0, height), (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))),
        shaft_length=length - head,
        shaft_diameter=diameter,
        head_length=head,
        head_diameter=2.0 * diameter,
        color=_colour(rgba),
    )


class RobotScene:
    """Builds and writes the scene channels described in the module docstring.

    Args:
        geometry: The robot's shapes (:func:`read_geometry`).
        link_names: Links in the order of the telemetry's ``body_pos_w`` (their frames are on ``/tf``).
        joint_names: Joints in the order of the snapshot's joint arrays.
        ambient_C: Blue end of the colour scale [degC].
        t_max_C: Red end of the colour scale [degC].
        payload_kg: Payload mass of every env of the batch, indexed by env id [kg]; 0 draws none.
        terrain: The heightfield, or None for a plane at z = 0.
        period_s: Simulation time between two scene messages of an env [s].

    Raises:
        ValueError: If a link is not a body of the geometry, or ``t_max_C`` is not above ``ambient_C``.
    """

    def __init__(
        self,
        geometry: RobotGeometry,
        link_names: Sequence[str],
        joint_names: Sequence[str],
        *,
        ambient_C: float,
        t_max_C: float,
        payload_kg: Sequence[float] = (),
        terrain: HeightfieldTerrain | None = None,
        period_s: float = 0.1,
    ) -> None:
        unknown = [link for link in link_names if link not in geometry.shapes]
        if unknown:
            raise ValueError(f"links {unknown} are not bodies of the MJCF: {list(geometry.shapes)}")
        temperature_rgb(ambient_C, ambient_C, t_max_C)  # raises for T_max <= ambient
        self.geometry = geometry
        self.link_names = list(link_names)
        self.joint_names = list(joint_names)
        self.ambient_C, self.t_max_C = float(ambient_C), float(t_max_C)
        self.payload_kg = [float(mass) for mass in payload_kg]
        self.terrain = terrain
        self.period_s = period_s
        self.legend = colour_legend(self.ambient_C, self.t_max_C)
        self._motor = {link: j for j, link in enumerate(geometry.motor_links)}
        self._placements = {link: _placements(geometry.shapes[link]) for link in self.link_names}
        self._next_t: float | None = None

    def add_channels(self, writer: TelemetrySink, env_ids: Sequence[int]) -> None:
        """Register ``/env{i}/scene`` for every env and ``/terrain`` on ``writer``."""
        schema = (SCENE_SCHEMA.name, SCENE_SCHEMA.encoding, SCENE_SCHEMA.data)
        for topic in [*(env_topic(env_id, SCENE_CHANNEL) for env_id in env_ids), TERRAIN_TOPIC]:
            writer.add_encoded_channel(topic, *schema, message_encoding="protobuf")

    def log(
        self, writer: TelemetrySink, t_s: float, env_ids: Sequence[int], rows: Mapping[str, np.ndarray]
    ) -> None:
        """Write the scene of every env when ``period_s`` has passed since the last (and the terrain first).

        Args:
            writer: The sink the channels were registered on.
            t_s: Simulation time [s].
            env_ids: The logged envs, in the order of the rows.
            rows: ``"motor_temperature"`` (E, J) [degC], ``"command"`` (E, 3) and ``"base_lin_vel_b"``
                (E, 3) [m/s] of the logged envs.
        """
        if self._next_t is None:
            writer.log_encoded(TERRAIN_TOPIC, t_s, self.terrain_update().encode())
            self._next_t = t_s
        if t_s < self._next_t - 1e-9:
            return
        self._next_t = t_s + self.period_s
        for row, env_id in enumerate(env_ids):
            update = self.robot_update(
                env_id,
                t_s,
                rows["motor_temperature"][row],
                rows["command"][row, :2],
                rows["base_lin_vel_b"][row, :2],
            )
            writer.log_encoded(env_topic(env_id, SCENE_CHANNEL), t_s, update.encode())

    def robot_update(
        self,
        env_id: int,
        t_s: float,
        temperature_C: Sequence[float],
        command_xy: Sequence[float],
        velocity_xy: Sequence[float],
    ) -> fm.SceneUpdate:
        """The scene of one robot: its links coloured by ``temperature_C`` (J,), payload and arrows."""
        stamp = fm.Timestamp(*divmod(time_ns(t_s), 1_000_000_000))

        def entity(frame: str, name: str, metadata: list[Any], **primitives: list[Any]) -> fm.SceneEntity:
            """An entity ``env{i}/<name>`` locked to the frame ``env{i}/<frame>`` of /tf."""
            return fm.SceneEntity(
                timestamp=stamp,
                frame_id=f"env{env_id}/{frame}",
                id=f"env{env_id}/{name}",
                frame_locked=True,
                metadata=metadata,
                **primitives,
            )

        rgb = temperature_rgb(temperature_C, self.ambient_C, self.t_max_C)
        entities = []
        for link in self.link_names:
            joint = self._motor.get(link)
            if joint is None:
                rgba, metadata = TRUNK_RGBA, []
            else:
                rgba = (*rgb[joint], 1.0)
                metadata = [
                    fm.KeyValuePair(key="motor", value=self.joint_names[joint]),
                    fm.KeyValuePair(key="temperature_C", value=f"{float(temperature_C[joint]):.2f}"),
                    fm.KeyValuePair(key="colour_scale", value=self.legend),
                ]
            entities.append(
                entity(link, link, metadata, **_primitives(self._placements[link], _colour(rgba)))
            )
        payload = self.payload_kg[env_id] if env_id < len(self.payload_kg) else 0.0
        if payload > 0.0:
            cube = fm.CubePrimitive(
                pose=_pose((0.0, 0.0, self.geometry.root_top + PAYLOAD_SIZE[2] / 2)),
                size=fm.Vector3(x=PAYLOAD_SIZE[0], y=PAYLOAD_SIZE[1], z=PAYLOAD_SIZE[2]),
                color=_colour(PAYLOAD_RGBA),
            )
            metadata = [fm.KeyValuePair(key="mass_kg", value=f"{payload:g}")]
            entities.append(entity("base", "payload", metadata, cubes=[cube]))
        arrows = [
            _arrow(command_xy, 0.16, 0.03, (1.0, 1.0, 1.0, 0.6)),
            _arrow(velocity_xy, 0.16, 0.015, (0.9, 0.1, 0.9, 1.0)),
        ]
        metadata = [
            fm.KeyValuePair(key="commanded", value="white, wide"),
            fm.KeyValuePair(key="measured", value="magenta, narrow"),
            fm.KeyValuePair(key="scale", value=f"{ARROW_M_PER_MPS:g} m per m/s"),
        ]
        entities.append(entity("base", "velocity", metadata, arrows=arrows))
        return fm.SceneUpdate(entities=entities)

    def terrain_update(self) -> fm.SceneUpdate:
        """The ground: a plane at z = 0, or the heightfield over a plane just below it."""
        ground = 0.0 if self.terrain is None else self.terrain.plane_height
        # The plane's top is 2 mm below the ground so that Foxglove's grid at z = 0 stays visible.
        thickness = 0.01
        plane = fm.CubePrimitive(
            pose=_pose((0.0, 0.0, ground - 0.002 - thickness / 2)),
            size=fm.Vector3(x=PLANE_SIZE, y=PLANE_SIZE, z=thickness),
            color=_colour(GROUND_RGBA),
        )
        triangles = [] if self.terrain is None else [_heightfield(self.terrain)]
        entity = fm.SceneEntity(id="terrain", frame_id="world", cubes=[plane], triangles=triangles)
        return fm.SceneUpdate(entities=[entity])


def _heightfield(terrain: HeightfieldTerrain) -> Any:
    """The heightfield as a triangle list in the world frame, greyer low and browner high."""
    heights = terrain.heights.astype(float)
    nrow, ncol = heights.shape
    xx, yy = np.meshgrid(
        -terrain.half_x + terrain.cell * np.arange(ncol), -terrain.half_y + terrain.cell * np.arange(nrow)
    )
    points = [
        fm.Point3(x=x, y=y, z=z)
        for x, y, z in zip(xx.ravel().tolist(), yy.ravel().tolist(), heights.ravel().tolist(), strict=True)
    ]
    span = max(float(np.ptp(heights)), 1e-6)
    low, high = np.array([0.5, 0.5, 0.52]), np.array([0.55, 0.45, 0.3])
    shade = low + np.outer((heights.ravel() - heights.min()) / span, high - low)
    colours = [fm.Color(r=r, g=g, b=b, a=1.0) for r, g, b in shade.tolist()]
    # Two counter-clockwise (seen from above) triangles per cell, corners indexed row by row.
    corner = (np.arange(nrow - 1)[:, None] * ncol + np.arange(ncol - 1)[None, :]).ravel()
    quads = np.stack(
        [corner, corner + 1, corner + ncol + 1, corner, corner + ncol + 1, corner + ncol], axis=1
    )
    return fm.TriangleListPrimitive(
        pose=_pose((0.0, 0.0, 0.0)), points=points, colors=colours, indices=quads.ravel().tolist()
    )


def env_scene(env: Any, *, period_s: float = 0.1) -> RobotScene:
    """The scene of an :class:`~legged_thermal.envs.a1_thermal.A1ThermalEnv`: its simulator's links,
    joints, payloads and terrain, coloured from the env's ambient temperature to its T_max."""
    from legged_thermal.sim.robot import a1_mjcf_path

    sim = env.sim
    return RobotScene(
        read_geometry(a1_mjcf_path(), sim.joint_names),
        sim.body_names,
        sim.joint_names,
        ambient_C=float(env.cfg.env.thermal.ambient),
        t_max_C=float(env.t_max),
        payload_kg=env.payload_mass.tolist(),
        terrain=getattr(sim, "terrain", None),
        period_s=period_s,
    )
