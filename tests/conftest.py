"""Fixtures shared by several test modules: Foxglove scenes decoded through the published schema, a
simulator world's state made non-finite, and an entry point's exit status."""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest


@functools.cache
def _scene_class(schema: bytes) -> Any:
    """The protobuf class of ``foxglove.SceneUpdate`` built from a FileDescriptorSet."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    pool = descriptor_pool.DescriptorPool()
    for file in descriptor_pb2.FileDescriptorSet.FromString(schema).file:
        pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName("foxglove.SceneUpdate"))


def _decode_scene(schema: bytes, data: bytes) -> Any:
    """One SceneUpdate decoded with ``schema``, which must be foxglove-sdk's published schema."""
    from foxglove.messages import SceneUpdate

    assert schema == SceneUpdate.get_schema().data, "the schema is not foxglove-sdk's foxglove.SceneUpdate"
    return _scene_class(schema).FromString(data)


def _read_scenes(path: Path, topic: str) -> list[tuple[float, Any]]:
    """The SceneUpdate messages of ``topic`` in an MCAP file: (log time [s], protobuf message)."""
    from mcap.reader import make_reader

    scenes = []
    with open(path, "rb") as stream:
        for schema, channel, message in make_reader(stream).iter_messages(topics=[topic]):
            encodings = (schema.name, schema.encoding, channel.message_encoding)
            assert encodings == ("foxglove.SceneUpdate", "protobuf", "protobuf"), encodings
            scenes.append((message.log_time * 1e-9, _decode_scene(schema.data, message.data)))
    return scenes


@pytest.fixture
def decode_scene() -> Callable[[bytes, bytes], Any]:
    """``decode_scene(schema, data)``: a SceneUpdate message checked against foxglove-sdk's schema."""
    return _decode_scene


@pytest.fixture
def read_scenes() -> Callable[[Path, str], list[tuple[float, Any]]]:
    """``read_scenes(path, topic)``: the SceneUpdate messages of an MCAP topic, in file order."""
    return _read_scenes


def _poison_world(sim: Any, env_id: int) -> None:
    """A blow-up in world ``env_id`` of either backend: a NaN joint speed and an inf trunk position."""
    if hasattr(sim, "datas"):  # plain MuJoCo: its MjData holds the state (the tensors are copies)
        sim.datas[env_id].qvel[6] = float("nan")
        sim.datas[env_id].qpos[0] = float("inf")
    else:  # Newton: the tensors are views of the state
        sim.joint_vel[env_id, 0] = float("nan")
        sim.base_pos[env_id, 0] = float("inf")


@pytest.fixture
def poison_world() -> Callable[[Any, int], None]:
    """``poison_world(sim, env_id)``: put a NaN in a joint speed and an inf in the trunk position of one
    world of a simulator (either backend), as a solver blow-up would."""
    return _poison_world


def _exit_status(main: Callable[[list[str]], Any], args: list[str]) -> int:
    """The exit status of entry point ``main`` run on ``args`` as its ``__main__`` runs it
    (:func:`legged_thermal.cli.run_main`), a usage error's included."""
    from legged_thermal.cli import run_main

    try:
        return run_main(lambda: main(args))
    except SystemExit as exit_:
        return int(exit_.code)


@pytest.fixture
def exit_status() -> Callable[[Callable[[list[str]], Any], list[str]], int]:
    """``exit_status(main, args)``: the exit status of a command's ``main`` on ``args`` (2: bad input)."""
    return _exit_status
