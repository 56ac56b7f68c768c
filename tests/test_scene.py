"""The robot's 3D scene, the Foxglove layout, the live view and the video: colours, shapes, protocols."""

from __future__ import annotations

import asyncio
import base64
import json
import math
import os
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from legged_thermal.sim.robot import JOINT_NAMES, a1_mjcf_path
from legged_thermal.sim.terrain import HeightfieldTerrain
from legged_thermal.telemetry import McapWriter, RobotTelemetry
from legged_thermal.telemetry.layout import foxglove_layout, layout_topics
from legged_thermal.telemetry.live import LiveServer, TelemetryTee
from legged_thermal.telemetry.robot import SNAPSHOT_KEYS
from legged_thermal.telemetry.scene import (
    ARROW_M_PER_MPS,
    SCENE_SCHEMA,
    TERRAIN_TOPIC,
    TRUNK_RGBA,
    RobotScene,
    colour_legend,
    read_geometry,
    temperature_rgb,
)
from legged_thermal.telemetry.schemas import GOVERNOR_TOPICS, ROBOT_TOPICS, TF_TOPIC

ROOT = Path(__file__).resolve().parent.parent
BLUE, GREEN, YELLOW, RED = (0.1, 0.3, 1.0), (0.1, 0.8, 0.3), (1.0, 0.85, 0.0), (1.0, 0.0, 0.0)
AMBIENT, T_MAX, DT = 25.0, 60.0, 0.02


@pytest.fixture(scope="module")
def geometry():
    return read_geometry(a1_mjcf_path(), JOINT_NAMES)


def make_scene(geometry, **kwargs) -> RobotScene:
    return RobotScene(
        geometry, list(geometry.shapes), JOINT_NAMES, ambient_C=AMBIENT, t_max_C=T_MAX, **kwargs
    )


def heating_temperature(step: int) -> np.ndarray:
    """Motor j at 25 + (1 + j / 11) * step C: every motor at ambient at step 0, all past T_max by 35."""
    return AMBIENT + (1.0 + np.arange(12) / 11.0) * step


def heating_snapshot(step: int, links: list[str]) -> dict:
    """A one-env snapshot with random poses, a 1 m/s command and :func:`heating_temperature`."""
    rng = np.random.default_rng(step)
    sizes = {"J": 12, "F": 4, "B": len(links)}
    snapshot = {
        key: rng.normal(size=(1, *(sizes.get(d) or int(d) for d in dims))).astype(np.float32)
        for key, dims in SNAPSHOT_KEYS.items()
    }
    snapshot["base_quat_xyzw"] = np.array([[0.0, 0.0, 0.0, 1.0]])
    snapshot["motor_temperature"] = heating_temperature(step)[None]
    snapshot["overheat"] = snapshot["motor_temperature"] >= T_MAX
    snapshot["command"] = np.array([[1.0, 0.0, 0.0]])
    snapshot["reward_terms"] = {"tracking": np.zeros(1)}
    return snapshot


def rgb(colour) -> tuple[float, float, float]:
    return (colour.r, colour.g, colour.b)


def entities_of(update) -> dict:
    return {entity.id: entity for entity in update.entities}


def decoded(decode_scene, update) -> dict:
    """The entities of a foxglove-sdk SceneUpdate, by id (the SDK's classes expose no fields)."""
    return entities_of(decode_scene(SCENE_SCHEMA.data, update.encode()))


# ------------------------------------------------------------------------------------------ colour scale


def test_colour_scale_hand_values() -> None:
    temperatures = [10.0, 25.0, 25.0 + 35.0 / 3, 42.5, 25.0 + 70.0 / 3, 60.0, 95.0]
    halfway = ((0.1 + 1.0) / 2, (0.8 + 0.85) / 2, (0.3 + 0.0) / 2)  # 42.5 C: between green and yellow
    expected = [BLUE, BLUE, GREEN, halfway, YELLOW, RED, RED]
    np.testing.assert_allclose(temperature_rgb(temperatures, AMBIENT, T_MAX), expected, atol=1e-12)
    assert temperature_rgb(np.zeros((2, 3)), AMBIENT, T_MAX).shape == (2, 3, 3)
    with pytest.raises(ValueError, match="T_max above ambient"):
        temperature_rgb(30.0, 60.0, 60.0)


def test_colour_legend_names_the_scale() -> None:
    assert colour_legend(25.0, 60.0) == "blue 25.0 C, green 36.7 C, yellow 48.3 C, red 60.0 C and above"


# ----------------------------------------------------------------------------------------------- shapes


def test_geometry_is_read_from_the_mjcf(geometry) -> None:
    assert list(geometry.shapes) == ["trunk", *JOINT_NAMES]  # one body per joint, named as the joint
    assert geometry.motor_links == JOINT_NAMES and geometry.root == "trunk"
    (trunk,) = geometry.shapes["trunk"]
    assert trunk.kind == "box" and trunk.size == pytest.approx((0.125, 0.04, 0.057))
    assert geometry.root_top == pytest.approx(0.057)
    assert [shape.kind for shape in geometry.shapes["FR_calf"]] == ["capsule", "sphere"]  # leg and foot
    assert [shape.kind for shape in geometry.shapes["FR_hip"]] == ["cylinder"]
    with pytest.raises(ValueError, match="no joint"):
        read_geometry(a1_mjcf_path(), ["FR_knee"])


def test_capsule_is_a_cylinder_with_two_spheres(geometry, decode_scene) -> None:
    entities = decoded(
        decode_scene, make_scene(geometry).robot_update(0, 1.0, np.full(12, AMBIENT), (0, 0), (0, 0))
    )
    thigh = entities["env0/FR_thigh"]  # capsule: radius 0.015 m from z = -0.02 to -0.2 m
    (cylinder,) = thigh.cylinders
    assert (cylinder.size.x, cylinder.size.z) == pytest.approx((0.03, 0.18))
    assert (cylinder.bottom_scale, cylinder.top_scale) == (1.0, 1.0)
    assert cylinder.pose.position.z == pytest.approx(-0.11)
    assert sorted(sphere.pose.position.z for sphere in thigh.spheres) == pytest.approx([-0.2, -0.02])
    assert all(sphere.size.x == pytest.approx(0.03) for sphere in thigh.spheres)
    (hip,) = entities["env0/FR_hip"].cylinders  # the MJCF turns it a quarter about x
    assert (hip.pose.orientation.w, hip.pose.orientation.x) == pytest.approx((math.sqrt(0.5), math.sqrt(0.5)))
    (trunk,) = entities["env0/trunk"].cubes
    assert (trunk.size.x, trunk.size.y, trunk.size.z) == pytest.approx((0.25, 0.08, 0.114))
    assert (*rgb(trunk.color), trunk.color.a) == pytest.approx(TRUNK_RGBA)


def test_velocity_arrows_point_along_the_velocity(geometry, decode_scene) -> None:
    update = make_scene(geometry).robot_update(3, 1.0, np.full(12, AMBIENT), (1.0, 0.0), (0.0, 0.5))
    entities = decoded(decode_scene, update)
    velocity = entities["env3/velocity"]
    assert velocity.frame_id == "env3/base" and velocity.frame_locked
    command, measured = velocity.arrows
    for arrow, speed, yaw in ((command, 1.0, 0.0), (measured, 0.5, math.pi / 2)):
        assert arrow.shaft_length + arrow.head_length == pytest.approx(ARROW_M_PER_MPS * speed)
        assert (arrow.pose.orientation.w, arrow.pose.orientation.z) == pytest.approx(
            (math.cos(yaw / 2), math.sin(yaw / 2))
        )
    assert "env3/payload" not in entities  # no payload given


def test_heightfield_is_a_triangle_list_over_a_plane(geometry, decode_scene) -> None:
    heights = np.array([[0.0, 0.1, 0.2, 0.3], [0.05, 0.15, 0.25, 0.35], [0.1, 0.2, 0.3, 0.4]], np.float32)
    terrain = HeightfieldTerrain(heights=heights, cell=0.5)
    (entity,) = decoded(decode_scene, make_scene(geometry, terrain=terrain).terrain_update()).values()
    assert entity.frame_id == "world"
    (mesh,) = entity.triangles
    points = np.array([(p.x, p.y, p.z) for p in mesh.points])
    assert len(points) == len(mesh.colors) == 12
    first_row = [[-0.75, -0.5, 0.0], [-0.25, -0.5, 0.1], [0.25, -0.5, 0.2], [0.75, -0.5, 0.3]]
    np.testing.assert_allclose(points[:4], first_row, atol=1e-6)
    np.testing.assert_allclose(points[:, 2], heights.ravel(), atol=1e-6)
    triangles = points[np.array(mesh.indices).reshape(-1, 3)]
    assert len(triangles) == 2 * 2 * 3  # two per cell
    normals = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    assert (normals[:, 2] > 0).all()  # counter-clockwise seen from above: facing up
    (plane,) = entity.cubes
    assert plane.pose.position.z + plane.size.z / 2 < heights.min()


# ------------------------------------------------------------------------------------ scene in an MCAP


@pytest.fixture(scope="module")
def heating_mcap(tmp_path_factory: pytest.TempPathFactory, geometry) -> Path:
    """40 steps of one env whose motors heat from ambient past T_max, logged with the scene."""
    path = tmp_path_factory.mktemp("scene") / "heating.mcap"
    links = list(geometry.shapes)
    with McapWriter(path) as writer:
        telemetry = RobotTelemetry(
            writer, JOINT_NAMES, links, [0], scene=make_scene(geometry, payload_kg=[3.0])
        )
        for step in range(40):
            telemetry.log_step(step * DT, heating_snapshot(step, links))
    return path


def test_scene_covers_every_link_with_temperature_colours(geometry, heating_mcap, read_scenes) -> None:
    scenes = read_scenes(heating_mcap, "/env0/scene")
    assert [round(t / DT) for t, _ in scenes] == list(range(0, 40, 5))  # every 0.1 s of simulated time
    for t, update in scenes:
        temperature = heating_temperature(round(t / DT))
        entities = entities_of(update)
        assert set(entities) == {f"env0/{link}" for link in geometry.shapes} | {
            "env0/payload",
            "env0/velocity",
        }
        for link in geometry.shapes:
            entity = entities[f"env0/{link}"]
            assert entity.frame_id == f"env0/{link}" and entity.frame_locked
            assert len(entity.cubes) + len(entity.spheres) + len(entity.cylinders) >= 1
            assert entity.timestamp.seconds + entity.timestamp.nanos * 1e-9 == pytest.approx(t)
        for j, joint in enumerate(JOINT_NAMES):
            entity = entities[f"env0/{joint}"]
            colours = [rgb(p.color) for p in [*entity.cubes, *entity.spheres, *entity.cylinders]]
            expected = temperature_rgb(temperature[j], AMBIENT, T_MAX)
            np.testing.assert_allclose(colours, [expected] * len(colours), atol=1e-12)
            metadata = {kv.key: kv.value for kv in entity.metadata}
            assert metadata["motor"] == joint and metadata["colour_scale"] == colour_legend(AMBIENT, T_MAX)
            assert float(metadata["temperature_C"]) == pytest.approx(temperature[j], abs=0.01)
        payload = entities["env0/payload"]
        assert payload.frame_id == "env0/base" and [(kv.key, kv.value) for kv in payload.metadata] == [
            ("mass_kg", "3")
        ]
    first, last = entities_of(scenes[0][1]), entities_of(scenes[-1][1])
    assert rgb(first["env0/RL_calf"].spheres[0].color) == pytest.approx(BLUE)  # ambient at t = 0
    assert rgb(last["env0/RL_calf"].spheres[0].color) == pytest.approx(RED)  # 95 C at step 35
    assert rgb(last["env0/trunk"].cubes[0].color) == rgb(first["env0/trunk"].cubes[0].color)  # no motor


def test_terrain_is_written_once_as_a_plane(heating_mcap, read_scenes) -> None:
    ((t, update),) = read_scenes(heating_mcap, TERRAIN_TOPIC)
    (entity,) = update.entities
    (plane,) = entity.cubes
    assert t == 0.0 and entity.frame_id == "world" and not entity.triangles
    assert plane.size.x >= 1000.0 and -0.01 < plane.pose.position.z + plane.size.z / 2 <= 0.0


# --------------------------------------------------------------------------------------------- layout


def test_shipped_layout_is_the_generated_one_and_reads_real_topics(geometry, tmp_path) -> None:
    from legged_thermal.resources import resource_path

    shipped = json.loads(resource_path("foxglove", "a1_thermal_layout.json").read_text())
    assert shipped == foxglove_layout(), "regenerate it: python -m legged_thermal.telemetry.layout"
    with McapWriter(tmp_path / "topics.mcap") as writer:
        scene = make_scene(geometry)
        RobotTelemetry(writer, JOINT_NAMES, list(geometry.shapes), [0], scene=scene, governor=True)
        written = set(writer.topics)
    assert layout_topics(shipped) <= written, layout_topics(shipped) - written
    topics = {**ROBOT_TOPICS, **GOVERNOR_TOPICS}
    schemas = {f"/env0/{name}": schema for name, (_, schema) in topics.items()}
    for panel in shipped["configById"].values():
        for series in panel.get("paths", []):
            topic, field = series["value"].split(".", 1)
            properties = schemas[topic]["properties"]
            for part in field.split("[")[0].split("."):  # a nested field: command.vx
                assert part in properties, series["value"]
                properties = properties[part].get("properties", {})
    three_dee = shipped["configById"]["3D!robot"]
    assert three_dee["followTf"] == "env0/base" and {"/env0/scene", TERRAIN_TOPIC} <= set(three_dee["topics"])


# ------------------------------------------------------------------------------------------ live view


def test_live_server_serves_the_channels_and_the_scene(geometry, tmp_path, decode_scene) -> None:
    """A client on localhost gets the advertised channels, a scene, a JSON message, and the terrain
    that went out before it connected."""
    from websockets.asyncio.client import connect

    links = list(geometry.shapes)
    with McapWriter(tmp_path / "live.mcap") as writer, LiveServer(port=0, realtime=False) as server:
        sink = TelemetryTee(writer, server)
        telemetry = RobotTelemetry(sink, JOINT_NAMES, links, [0], scene=make_scene(geometry))
        telemetry.log_step(0.0, heating_snapshot(0, links))  # the terrain goes out now, to nobody

        async def session() -> tuple[dict[str, dict], dict[str, bytes]]:
            # foxglove-sdk 0.30 speaks "foxglove.sdk.v1", older Foxglove servers "foxglove.websocket.v1"
            async with connect(
                f"ws://127.0.0.1:{server.port}", subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"]
            ) as ws:
                assert json.loads(await ws.recv())["op"] == "serverInfo"
                channels: dict[int, dict] = {}
                while len(channels) < len(writer.topics):
                    message = json.loads(await ws.recv())
                    if message["op"] == "advertise":
                        channels.update({channel["id"]: channel for channel in message["channels"]})
                ids = list(channels)
                subscriptions = [{"id": sub, "channelId": channel} for sub, channel in enumerate(ids)]
                await ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))
                received: dict[str, bytes] = {}
                step = 1
                while not {"/env0/scene", TERRAIN_TOPIC, "/env0/motor_temperature"} <= set(received):
                    telemetry.log_step(step * 0.1, heating_snapshot(step, links))
                    step += 1
                    try:
                        while True:
                            frame = await asyncio.wait_for(ws.recv(), 0.2)
                            if isinstance(frame, bytes) and frame[0] == 1:  # message data
                                sub = struct.unpack_from("<I", frame, 1)[0]
                                received[channels[ids[sub]]["topic"]] = frame[13:]
                    except TimeoutError:
                        pass
                return {channel["topic"]: channel for channel in channels.values()}, received

        advertised, received = asyncio.run(asyncio.wait_for(session(), timeout=20))
    assert set(advertised) == set(writer.topics) and {TF_TOPIC, "/env0/scene", TERRAIN_TOPIC} <= set(
        advertised
    )
    scene = advertised["/env0/scene"]
    assert (scene["schemaName"], scene["encoding"]) == ("foxglove.SceneUpdate", "protobuf")
    schema = base64.b64decode(scene["schema"])
    update = decode_scene(schema, received["/env0/scene"])
    assert {entity.id for entity in update.entities} >= {f"env0/{link}" for link in links}
    assert [entity.id for entity in decode_scene(schema, received[TERRAIN_TOPIC]).entities] == ["terrain"]
    assert json.loads(received["/env0/motor_temperature"])["name"] == JOINT_NAMES


def test_live_server_on_a_taken_port_is_an_os_error() -> None:
    with LiveServer(port=0, realtime=False) as server, pytest.raises(OSError, match="cannot serve"):
        LiveServer(port=server.port)


# ---------------------------------------------------------------------------------------------- video


def test_motor_geoms_are_coloured_by_their_motor(geometry) -> None:
    """The frame colouring, without an OpenGL context: each motor's geoms take its colour."""
    from legged_thermal.eval.video import geom_motors, motor_geom_rgba, render_model

    model = render_model(a1_mjcf_path(), payload_kg=3.0)
    motors = geom_motors(model, JOINT_NAMES)
    temperature = heating_temperature(3)
    rgba = motor_geom_rgba(model.geom_rgba, motors, temperature, AMBIENT, T_MAX)
    for g in range(model.ngeom):
        body = model.body(model.geom_bodyid[g]).name
        if body in JOINT_NAMES:
            j = JOINT_NAMES.index(body)
            assert motors[g] == j
            np.testing.assert_allclose(
                rgba[g], [*temperature_rgb(temperature[j], AMBIENT, T_MAX), 1.0], atol=1e-6
            )
        else:  # trunk, payload, ground
            assert motors[g] == -1
            np.testing.assert_array_equal(rgba[g], model.geom_rgba[g])
    assert (motors >= 0).sum() == 4 * (1 + 1 + 2)  # hip cylinder, thigh capsule, calf capsule and foot


def test_missing_encoder_is_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    from legged_thermal.eval import video

    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # makes `import imageio_ffmpeg` fail
    with pytest.raises(video.VideoUnavailableError, match=r"imageio-ffmpeg.*\[video\]"):
        video._encoder()


def test_play_video_without_opengl_is_a_one_line_error(tmp_path: Path) -> None:
    """With EGL asked for but PyOpenGL bound to another platform, mujoco has no renderer at all."""
    env = {**os.environ, "MUJOCO_GL": "egl", "PYOPENGL_PLATFORM": "osmesa"}
    result = subprocess.run(
        [sys.executable, "play.py", "--seconds", "1", "--video", str(tmp_path / "out.mp4")],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2, result.stderr[-2000:]
    assert result.stderr.count("\n") == 1 and "no OpenGL context" in result.stderr, result.stderr
    assert "MUJOCO_GL=egl" in result.stderr and not (tmp_path / "out.mp4").exists()


@pytest.mark.parametrize(
    ("flag", "message"),
    [(["--live", "localhost"], "expected HOST:PORT"), (["--video", "out.avi"], "ending in .mp4")],
)
def test_bad_live_and_video_arguments(flag: list[str], message: str) -> None:
    result = subprocess.run(
        [sys.executable, "play.py", *flag], cwd=ROOT, capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 2 and message in result.stderr, result.stderr


FILM = """
import sys
import numpy as np
from legged_thermal.eval import video

video.prefer_headless_gl()  # before mujoco is imported: this process is new
try:
    video.check_available()
except video.VideoUnavailableError as error:
    print(error)
    sys.exit(3)
from legged_thermal.sim.robot import JOINT_NAMES, a1_mjcf_path, default_joint_pos

with video.VideoRecorder(
    sys.argv[1], mjcf_path=a1_mjcf_path(), joint_names=JOINT_NAMES, ambient_C=25.0, t_max_C=60.0,
    width=128, height=96,
) as recorder:
    for step, temperature in enumerate([25.0] * 4 + [70.0] * 4):
        snapshot = {
            "base_pos": np.array([[0.0, 0.0, 0.3]]),
            "base_quat_xyzw": np.array([[0.0, 0.0, 0.0, 1.0]]),
            "joint_pos": default_joint_pos().numpy()[None],
            "motor_temperature": np.full((1, 12), temperature),
        }
        recorder.log_step(step * 0.04, snapshot)  # 25 frames per second: one per call
    recorder.log_step(0.48, snapshot)  # 0.2 s later: the last frame again for the 5 frame times missed
print(recorder.frame_count)
"""


def test_video_frames_show_the_motor_colours(tmp_path: Path) -> None:
    """Where an OpenGL context and the encoder exist: cold motors film blue, hot ones red."""
    path = tmp_path / "out.mp4"
    result = subprocess.run(
        [sys.executable, "-c", FILM, str(path)], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    if result.returncode == 3:
        pytest.skip(result.stdout.strip())
    assert result.returncode == 0 and result.stdout.split() == ["13"], result.stderr[-2000:]
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(path))
    assert next(reader)["size"] == (128, 96)
    frames = [np.frombuffer(frame, np.uint8).reshape(96, 128, 3).astype(int) for frame in reader]
    assert len(frames) == 13

    def count(frame: np.ndarray, channel: int) -> int:
        """Pixels strongly of one colour channel."""
        others = np.delete(frame, channel, axis=-1)
        return int(((frame[..., channel] > 150) & (others.max(axis=-1) < 110)).sum())

    cold, hot = frames[1], frames[6]
    assert count(hot, 0) > 50 > count(cold, 0)  # red pixels
    assert count(cold, 2) > 50 > count(hot, 2)  # blue pixels
