"""Fixtures shared by several test modules: Foxglove scenes decoded through the published schema, a
simulator world's state made non-finite, and an entry point's exit status."""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path
from typing import Any

import fault_trials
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


@pytest.fixture
def poison_world() -> Callable[[Any, int], None]:
    """``poison_world(sim, env_id)``: put a NaN in a joint speed and an inf in the trunk position of one
    world of a simulator (either backend), as a solver blow-up would (``tests/fault_trials.py``)."""
    return fault_trials.poison


def _exit_status(main: Callable[[list[str]], Any], argv: list[str]) -> int:
    """The exit status of an entry point's ``main(argv)`` as its command line answers it: argparse's exit,
    or :func:`legged_thermal.cli.run_main`'s (2 for bad input, with its one line on stderr)."""
    from legged_thermal.cli import run_main

    try:
        return run_main(lambda: main(argv))
    except SystemExit as error:
        return error.code if isinstance(error.code, int) else 1


@pytest.fixture
def exit_status() -> Callable[[Callable[[list[str]], Any], list[str]], int]:
    """``exit_status(main, argv)``: the exit status of an entry point's ``main`` for ``argv``."""
    return _exit_status
