"""MCAP writer/reader and robot telemetry channels: round trip, schemas, damaged files, interrupts."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from legged_thermal.interrupts import sigint_deferred
from legged_thermal.telemetry import (
    McapReadError,
    McapWriter,
    NotMcapFileError,
    RobotTelemetry,
    TopicNotFoundError,
    env_topic,
    load_arrays,
    load_robot_log,
    mcap_log,
    read_mcap,
    read_metadata,
)
from legged_thermal.telemetry.robot import (
    FRAME_TRANSFORMS_SCHEMA,
    ROBOT_TOPICS,
    SNAPSHOT_KEYS,
    TF_TOPIC,
    quat_to_rpy,
)

JOINTS = [f"{leg}_{part}_joint" for leg in ("FR", "FL", "RR", "RL") for part in ("hip", "thigh", "calf")]
LINKS = ["trunk", "FR_thigh", "FR_calf", "RL_calf"]
NUM_ENVS, ENV_IDS, STEPS, DT = 3, [0, 2], 50, 0.02
SIZES = {"J": len(JOINTS), "F": 4, "B": len(LINKS)}


def random_snapshot(rng: np.random.Generator) -> dict:
    """A snapshot of NUM_ENVS envs with random values, in float32 like the simulator's."""
    snapshot = {
        key: rng.normal(size=(NUM_ENVS, *(SIZES.get(d) or int(d) for d in dims))).astype(np.float32)
        for key, dims in SNAPSHOT_KEYS.items()
    }
    quat = rng.normal(size=(NUM_ENVS, 4))
    snapshot["base_quat_xyzw"] = quat / np.linalg.norm(quat, axis=-1, keepdims=True)
    snapshot["overheat"] = rng.random((NUM_ENVS, len(JOINTS))) > 0.8
    snapshot["reward_terms"] = {
        "tracking": rng.normal(size=NUM_ENVS),
        "motor_temperature_cbf": -rng.random(NUM_ENVS),
    }
    return snapshot


@pytest.fixture(scope="module")
def logged(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[dict]]:
    path = tmp_path_factory.mktemp("telemetry") / "run.mcap"
    rng = np.random.default_rng(0)
    snapshots = []
    with McapWriter(path, metadata={"task": "a1_flat", "seed": "0"}) as writer:
        telemetry = RobotTelemetry(writer, JOINTS, LINKS, ENV_IDS)
        for step in range(STEPS):
            snapshot = random_snapshot(rng)
            telemetry.log_step(step * DT, snapshot)
            snapshots.append(snapshot)
    return path, snapshots


def test_every_channel_has_one_message_per_step_at_sim_time(logged):
    path, _ = logged
    messages = read_mcap(path)
    expected = {env_topic(env, name) for env in ENV_IDS for name in ROBOT_TOPICS} | {TF_TOPIC}
    assert set(messages) == expected
    for topic in expected:
        assert len(messages[topic]) == STEPS, topic
        times = np.array([t for t, _ in messages[topic]])
        np.testing.assert_allclose(times, np.arange(STEPS) * DT, atol=1e-9)
    assert read_metadata(path)["legged_thermal"] == {"task": "a1_flat", "seed": "0"}


def test_logged_values_read_back(logged):
    path, snapshots = logged
    for row, env in enumerate(ENV_IDS):
        log = load_robot_log(path, env=env)
        assert list(log["joint_names"]) == JOINTS
        assert list(log["link_names"]) == LINKS
        for key in SNAPSHOT_KEYS:
            expected = np.stack([snapshot[key][ENV_IDS][row] for snapshot in snapshots])
            assert log[key].shape == expected.shape, key
            np.testing.assert_allclose(log[key], expected, rtol=1e-6, err_msg=key)
        for name in ("tracking", "motor_temperature_cbf"):
            expected = [snapshot["reward_terms"][name][ENV_IDS][row] for snapshot in snapshots]
            np.testing.assert_allclose(log[f"reward/{name}"], expected)
        rpy = quat_to_rpy(log["base_quat_xyzw"])
        np.testing.assert_allclose(np.stack([log["roll"], log["pitch"], log["yaw"]], -1), rpy, atol=1e-12)
        np.testing.assert_allclose(log["height"], log["base_pos"][:, 2])
        temperature = log["motor_temperature"]
        np.testing.assert_array_equal(log["overheat_tripped"], log["overheat"].any(axis=1))
        np.testing.assert_allclose(log["max_temperature_C"], temperature.max(axis=1), rtol=1e-6)
        assert list(log["hottest_motor"]) == [JOINTS[i] for i in temperature.argmax(axis=1)]


def test_load_arrays_flattens_nested_fields(logged):
    path, snapshots = logged
    arrays = load_arrays(path, "/env2/base")
    assert arrays["t"].shape == (STEPS,)
    np.testing.assert_allclose(arrays["orientation/w"], [s["base_quat_xyzw"][2, 3] for s in snapshots])
    assert arrays["position"].shape == (STEPS, 3)


def _check_required(instance: object, schema: dict) -> None:
    """Every field the schema requires is present, recursively, and has the schema's JSON type."""
    kinds = {
        "object": dict,
        "array": list,
        "string": str,
        "boolean": bool,
        "integer": int,
        "number": (int, float),
    }
    types = schema.get("type")
    if types is not None:
        allowed = tuple(kinds[t] for t in ([types] if isinstance(types, str) else types) if t in kinds)
        assert (instance is None and "null" in types) or isinstance(instance, allowed), (instance, schema)
    if isinstance(instance, dict):
        for key in schema.get("required", []):
            assert key in instance, f"missing required '{key}' in {sorted(instance)}"
        for key, sub in schema.get("properties", {}).items():
            if key in instance:
                _check_required(instance[key], sub)
    if isinstance(instance, list) and "items" in schema:
        for item in instance:
            _check_required(item, schema["items"])


def test_frame_transforms_follow_the_foxglove_schema(logged):
    path, snapshots = logged
    tf = read_mcap(path)[TF_TOPIC]
    for step, (t, message) in enumerate(tf):
        _check_required(message, FRAME_TRANSFORMS_SCHEMA)
        transforms = message["transforms"]
        assert len(transforms) == len(ENV_IDS) * (1 + len(LINKS))
        for transform in transforms:
            assert transform["parent_frame_id"] == "world"
            stamp = transform["timestamp"]
            assert stamp["sec"] + stamp["nsec"] * 1e-9 == pytest.approx(t, abs=1e-9)
        base = next(tf for tf in transforms if tf["child_frame_id"] == "env2/base")
        np.testing.assert_allclose(
            [base["translation"][a] for a in "xyz"], snapshots[step]["base_pos"][2], rtol=1e-6
        )
    jsonschema = pytest.importorskip("jsonschema")
    jsonschema.validate(tf[0][1], FRAME_TRANSFORMS_SCHEMA)


def test_every_robot_message_validates_against_its_channel_schema(logged):
    jsonschema = pytest.importorskip("jsonschema")
    path, _ = logged
    messages = read_mcap(path)
    for env in ENV_IDS:
        for name, (_, schema) in ROBOT_TOPICS.items():
            for _, message in messages[env_topic(env, name)][:3]:
                jsonschema.validate(message, schema)


def test_snapshot_contract_errors(tmp_path):
    rng = np.random.default_rng(1)
    with McapWriter(tmp_path / "bad.mcap") as writer:
        telemetry = RobotTelemetry(writer, JOINTS, LINKS, ENV_IDS)
        snapshot = random_snapshot(rng)
        snapshot["joint_torques"] = snapshot.pop("joint_torque")
        with pytest.raises(KeyError, match="did you mean 'joint_torque'"):
            telemetry.log_step(0.0, snapshot)
        snapshot = random_snapshot(rng)
        snapshot["joint_pos"] = snapshot["joint_pos"][:, :6]
        with pytest.raises(ValueError, match=r"joint_pos.*expected \(N, 12\)"):
            telemetry.log_step(0.0, snapshot)


def test_torch_tensors_are_accepted(tmp_path):
    torch = pytest.importorskip("torch")
    rng = np.random.default_rng(2)
    snapshot = random_snapshot(rng)
    tensors = {k: torch.as_tensor(v) for k, v in snapshot.items() if k != "reward_terms"}
    tensors["reward_terms"] = {k: torch.as_tensor(v) for k, v in snapshot["reward_terms"].items()}
    with McapWriter(tmp_path / "torch.mcap") as writer:
        RobotTelemetry(writer, JOINTS, LINKS, ENV_IDS).log_step(0.5, tensors)
        writer.log_scalars("/train/losses", 3.0, {"value": torch.tensor(0.25), "nan": float("nan")})
    log = load_robot_log(tmp_path / "torch.mcap", env=0)
    np.testing.assert_allclose(log["joint_vel"][0], snapshot["joint_vel"][0], rtol=1e-6)
    losses = load_arrays(tmp_path / "torch.mcap", "/train/losses")
    assert losses["value"][0] == 0.25 and np.isnan(losses["nan"][0]) and losses["t"][0] == 3.0


def test_truncated_file_raises_a_clear_error(logged, tmp_path):
    path, _ = logged
    data = path.read_bytes()
    for cut in (len(data) // 2, len(data) - 7, 5):
        damaged = tmp_path / "cut.mcap"
        damaged.write_bytes(data[:cut])
        with pytest.raises(McapReadError, match=r"cut\.mcap is truncated") as error:
            read_mcap(damaged)
        assert not isinstance(error.value, NotMcapFileError)
    damaged.write_bytes(data[: len(data) - 7])  # only the footer is damaged: every message is there
    with pytest.raises(McapReadError, match=f"{len(read_mcap(path)) * STEPS} messages were readable"):
        read_mcap(damaged)
    assert len(read_mcap(damaged, allow_truncated=True)[TF_TOPIC]) == STEPS


def test_flushed_messages_survive_a_hard_kill(tmp_path):
    path = tmp_path / "killed.mcap"
    writer = McapWriter(path)
    for step in range(10):
        writer.log_scalars("/x", step * 0.1, {"v": step})
    writer.flush()
    writer.log_scalars("/x", 1.0, {"v": 10})  # still in the chunk in progress: lost in the kill
    data = path.read_bytes()  # what a SIGKILL leaves on disk
    writer.close()
    path.write_bytes(data)
    with pytest.raises(McapReadError, match="10 messages were readable"):
        read_mcap(path)
    assert [m["v"] for _, m in read_mcap(path, allow_truncated=True)["/x"]] == list(range(10))


def test_foreign_and_missing_files(tmp_path):
    text = tmp_path / "notes.txt"
    text.write_text("not telemetry\n")
    png = tmp_path / "figure.png"
    png.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(100))
    for path in (text, png):
        with pytest.raises(NotMcapFileError, match="is not an MCAP file"):
            read_mcap(path)
    with pytest.raises(FileNotFoundError, match=r"missing\.mcap"):
        read_mcap(tmp_path / "missing.mcap")


def test_missing_topic_lists_the_topics_present(logged):
    path, _ = logged
    with pytest.raises(TopicNotFoundError, match=r"did you mean '/env0/joint_states'.*'/tf'"):
        load_arrays(path, "/env0/joint_state")
    with pytest.raises(TopicNotFoundError, match="no telemetry for env 1; it has \\['env0', 'env2'\\]"):
        load_robot_log(path, env=1)


def test_exception_inside_with_block_still_finishes_the_file(tmp_path):
    path = tmp_path / "interrupted.mcap"
    with pytest.raises(KeyboardInterrupt), McapWriter(path) as writer:
        for step in range(20):
            writer.log_scalars("/x", step * 0.01, {"v": step})
        raise KeyboardInterrupt
    assert writer.closed
    assert [m["v"] for _, m in read_mcap(path)["/x"]] == list(range(20))


def test_writer_errors(tmp_path):
    with McapWriter(tmp_path / "w.mcap") as writer:
        writer.add_channel("/a", "legged_thermal.Scalars", {"type": "object"})
        writer.add_channel("/a", "legged_thermal.Scalars", {"type": "object"})  # same schema: no-op
        with pytest.raises(ValueError, match="different schema"):
            writer.add_channel("/a", "other", {"type": "array"})
        with pytest.raises(TopicNotFoundError, match="did you mean '/a'"):
            writer.log("/b", 0.0, {})
        with pytest.raises(ValueError, match="non-negative"):
            writer.log("/a", -1.0, {})
        with pytest.raises(TypeError, match="object"):
            writer.log("/a", 0.0, {"x": object()})
    with pytest.raises(RuntimeError, match="closed"):
        writer.log("/a", 0.0, {})


def test_messages_are_plain_json(logged):
    path, _ = logged
    _, message = read_mcap(path)["/env0/joint_states"][0]
    assert json.loads(json.dumps(message)) == message


def test_ctrl_c_while_a_message_is_added_waits_for_the_message(tmp_path):
    # Python's own handler, whatever earlier tests left; the Ctrl-C is delivered by calling the handler in
    # force, as the interpreter does (an OS-level signal raced with other threads in the CI runs)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    path = tmp_path / "sigint.mcap"
    completed = []
    try:
        with pytest.raises(KeyboardInterrupt), McapWriter(path) as writer:
            writer.log_scalars("/x", 0.0, {"v": 0})
            with sigint_deferred():
                signal.getsignal(signal.SIGINT)(signal.SIGINT, None)  # arrives mid-write: held back
                completed.append(True)
    finally:
        signal.signal(signal.SIGINT, previous)
    assert completed == [True]
    assert len(read_mcap(path)["/x"]) == 1


def test_unclosed_writer_is_finished_at_interpreter_exit(tmp_path):
    path = tmp_path / "atexit.mcap"
    script = (
        "from legged_thermal.telemetry import McapWriter\n"
        f"writer = McapWriter({str(path)!r})\n"
        "for step in range(5):\n"
        "    writer.log_scalars('/x', step * 0.1, {'v': step})\n"
    )
    subprocess.run([sys.executable, "-c", script], check=True, timeout=60)
    assert [m["v"] for _, m in read_mcap(path)["/x"]] == list(range(5))


def test_encode_json_is_to_jsonable_then_json(tmp_path):
    """The fast path (plain values straight to the C encoder) writes the bytes of the slow one."""
    import torch

    def slow(message: dict) -> bytes:
        return json.dumps(mcap_log.to_jsonable(message), separators=(",", ":"), allow_nan=False).encode()

    messages = [
        {"name": ["a", "b"], "position": np.array([0.1, 0.2], dtype=np.float32), "k": np.int64(3)},
        {"nested": {"t": torch.tensor([1.5, 2.5]), "flag": np.bool_(True), 7: (1, 2.0)}},
        {"array_nan": np.array([1.0, np.nan]), "x": 1.0},
        {"plain_nan": float("nan"), "inf": [float("inf"), 2.0]},  # refused by the C encoder: converted whole
    ]
    for message in messages:
        assert mcap_log.encode_json(message) == slow(message), message
    assert mcap_log.encode_json({"plain_nan": float("nan")}) == b'{"plain_nan":null}'
    with pytest.raises(TypeError, match="type object"):
        mcap_log.encode_json({"bad": object()})


def test_consecutive_env_ids_log_their_rows(tmp_path):
    """env_ids 1, 2 (a slice of the batch, not a gather): each env's channels hold its own row."""
    path = tmp_path / "slice.mcap"
    snapshot = random_snapshot(np.random.default_rng(1))
    with McapWriter(path) as writer:
        RobotTelemetry(writer, JOINTS, LINKS, [1, 2]).log_step(0.0, snapshot)
    for env in (1, 2):
        log = load_robot_log(path, env=env)
        np.testing.assert_allclose(log["joint_pos"][0], snapshot["joint_pos"][env])
        np.testing.assert_allclose(log["body_pos_w"][0], snapshot["body_pos_w"][env])
    with McapWriter(tmp_path / "short.mcap") as writer:
        telemetry = RobotTelemetry(writer, JOINTS, LINKS, [1, 2, 3])
        with pytest.raises(ValueError, match=r"has 3 envs but env_ids asks for \[1, 2, 3\]"):
            telemetry.log_step(0.0, snapshot)


def test_ctrl_c_inside_nested_deferrals_waits_for_the_outer_block():
    """A block inside another (RobotTelemetry's step around each message's) leaves it to the outer one."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    done = []
    try:
        with pytest.raises(KeyboardInterrupt), sigint_deferred():
            with sigint_deferred():
                signal.getsignal(signal.SIGINT)(signal.SIGINT, None)
                done.append("inner")
            done.append("outer")  # the inner block's end raised nothing
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, previous)
    assert done == ["inner", "outer"]
