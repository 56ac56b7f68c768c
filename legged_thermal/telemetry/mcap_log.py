"""A small MCAP writer and reader for JSON messages stamped with simulation time.

Channels carry JSON messages (``message_encoding="json"``) described by a JSON schema
(``schema_encoding="jsonschema"``), so Foxglove shows them without any plugin; channels of messages that
the caller encodes (:meth:`McapWriter.add_encoded_channel`, e.g. foxglove-sdk's protobuf
``foxglove.SceneUpdate``) are written too, and skipped by the reader. Log and publish times are
the simulation time in nanoseconds, ``int(round(t_s * 1e9))``, not the wall clock.

Writing::

    with McapWriter("run.mcap", metadata={"task": "a1_flat"}) as writer:
        writer.add_channel("/env0/command", "legged_thermal.Command", COMMAND_SCHEMA)
        writer.log("/env0/command", t_s, {"vx": 1.0, "vy": 0.0, "yaw_rate": 0.0})
        writer.log_scalars("/train/loss", t_s, {"value": 0.3, "surrogate": -0.01})

The file is finished (chunk, indexes, summary and footer written) by :meth:`McapWriter.close`, by leaving
the ``with`` block for any reason (an exception or a ``KeyboardInterrupt`` raised inside it included), and
at interpreter exit for writers that were never closed. A ``KeyboardInterrupt`` that arrives while a
message is being added is held back until the message is complete, so the file never holds half a
record. Only a hard kill (``SIGKILL``, power loss) leaves an unfinished file; what was flushed before it
(every ``flush_every_s`` [s] of wall time, and every full chunk) can still be read with
``read_mcap(path, allow_truncated=True)``.

Reading::

    messages = read_mcap("run.mcap")          # {topic: [(t_s, message_dict), ...]}
    arrays = load_arrays("run.mcap", "/env0/command")  # {"t": (T,), "vx": (T,), ...}

NaN and infinite floats are written as JSON ``null`` (JSON has no NaN, and Foxglove's parser rejects
it); :func:`load_arrays` turns ``null`` back into NaN in numeric fields.
"""

from __future__ import annotations

import atexit
import contextlib
import json
import math
import os
import struct
import time
import weakref
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
from mcap.exceptions import EndOfFile, McapError
from mcap.records import Channel, Message, Metadata
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from legged_thermal.errors import InputError
from legged_thermal.interrupts import sigint_deferred
from legged_thermal.registry import closest

SCALARS_SCHEMA_NAME = "legged_thermal.Scalars"
SCALARS_SCHEMA: dict[str, Any] = {
    "title": SCALARS_SCHEMA_NAME,
    "description": "Named scalar values, e.g. losses or reward terms",
    "type": "object",
    "additionalProperties": {"type": ["number", "null"]},
}
"""JSON schema of the channels that :meth:`McapWriter.log_scalars` creates: an object of numbers."""

METADATA_NAME = "legged_thermal"
"""Name of the MCAP metadata record that holds ``McapWriter(metadata=...)``."""

_MCAP_MAGIC = b"\x89MCAP0\r\n"


class McapReadError(InputError):
    """An MCAP file that cannot be read: truncated, corrupt or not MCAP at all."""


class NotMcapFileError(McapReadError):
    """A file that is not MCAP (wrong magic bytes), e.g. a PNG or a text file."""


class TopicNotFoundError(InputError, KeyError):
    """A topic that a file or a writer does not have; the message lists the topics that exist."""

    def __str__(self) -> str:  # KeyError would print the message with quotes around it
        return str(self.args[0])


# ----------------------------------------------------------------------------------------------------------
# Writing
# ----------------------------------------------------------------------------------------------------------

_OPEN_WRITERS: weakref.WeakSet[McapWriter] = weakref.WeakSet()


@atexit.register
def _close_open_writers() -> None:
    for writer in list(_OPEN_WRITERS):
        with contextlib.suppress(Exception):
            writer.close()


def to_jsonable(value: Any) -> Any:
    """Convert a message to plain JSON types.

    numpy arrays and scalars, torch tensors (duck-typed through ``.detach().cpu().numpy()``, so torch
    is never imported here) and anything with ``.tolist()`` become lists and Python numbers; NaN and
    infinite floats become ``None``; mapping keys become strings.

    Args:
        value: A dict, list, tuple, number, string, bool, None, array or tensor, nested freely.

    Returns:
        The same value built from dict, list, str, int, float, bool and None only.

    Raises:
        TypeError: For a value of any other type; the message names the type.
    """
    if value is None or isinstance(value, str | bool | int):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(key): to_jsonable(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(item) for item in value]
    if isinstance(value, np.generic):
        return to_jsonable(value.item())
    if not isinstance(value, np.ndarray) and hasattr(value, "cpu") and hasattr(value, "detach"):
        value = value.detach().cpu().numpy()  # a torch tensor
    if isinstance(value, np.ndarray):
        if value.dtype.kind == "f" and not np.isfinite(value).all():
            value = np.where(np.isfinite(value), value, None)
        return value.tolist()
    if callable(getattr(value, "tolist", None)):
        return to_jsonable(value.tolist())
    raise TypeError(f"cannot write a value of type {type(value).__name__} to JSON: {value!r}")


def encode_json(message: Any) -> bytes:
    """``message`` as compact JSON bytes, converted as :func:`to_jsonable` converts it (mapping keys must be
    strings or numbers).

    Plain values go straight to the C encoder, which calls :func:`to_jsonable` only for what it cannot take
    (arrays, tensors, numpy scalars); a message it refuses (a NaN among its plain floats, a bad type) is
    converted whole first, which writes NaN as ``null`` or raises the ``TypeError`` naming the type.
    """
    try:
        text = json.dumps(message, separators=(",", ":"), allow_nan=False, default=to_jsonable)
    except (ValueError, TypeError):
        text = json.dumps(to_jsonable(message), separators=(",", ":"), allow_nan=False)
    return text.encode()


def time_ns(t_s: float) -> int:
    """Simulation time [s] as MCAP nanoseconds [ns]."""
    return round(float(t_s) * 1e9)


class McapWriter:
    """Writes JSON messages on named channels to one MCAP file.

    Args:
        path: File to write; its parent folders are created. An existing file is replaced.
        profile: MCAP profile written in the header (empty for none).
        metadata: Key-value strings stored in a metadata record named ``"legged_thermal"`` (e.g. the
            task, the policy, the git revision).
        chunk_size: Uncompressed size of a chunk [bytes] before it is compressed and written.
        flush_every_s: Wall time [s] after which :meth:`log` also flushes the chunk in progress, which
            bounds what a hard kill can lose; ``None`` flushes only when a chunk is full.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        profile: str = "",
        metadata: Mapping[str, str] | None = None,
        chunk_size: int = 1024 * 1024,
        flush_every_s: float | None = 30.0,
    ) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._stream: BinaryIO = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        self._writer = Writer(self._stream, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile=profile, library="legged_thermal")
        if metadata:
            self._writer.add_metadata(METADATA_NAME, {str(k): str(v) for k, v in metadata.items()})
        self._schema_ids: dict[tuple[str, str, bytes], int] = {}  # (name, encoding, data) -> id
        self._channels: dict[str, tuple[int, tuple[str, str, bytes, str]]] = {}  # topic -> (id, schema)
        self._sequence: dict[str, int] = {}
        self._flush_every_s = flush_every_s
        self._last_flush = time.monotonic()
        self._closed = False
        _OPEN_WRITERS.add(self)

    @property
    def closed(self) -> bool:
        """Whether the file has been finished."""
        return self._closed

    @property
    def topics(self) -> list[str]:
        """Topics registered so far, in registration order."""
        return list(self._channels)

    def add_channel(self, topic: str, schema_name: str, json_schema: Mapping[str, Any]) -> None:
        """Register a channel of JSON messages.

        Registering a topic again with the same schema does nothing; with another schema it is an error.

        Args:
            topic: Channel name, e.g. ``"/env0/joint_states"``.
            schema_name: Schema name shown by Foxglove, e.g. ``"foxglove.FrameTransforms"``.
            json_schema: JSON schema of the messages.

        Raises:
            ValueError: If ``topic`` is registered with a different schema.
        """
        schema = json.dumps(json_schema, sort_keys=True).encode()
        self.add_encoded_channel(topic, schema_name, "jsonschema", schema, message_encoding="json")

    def add_encoded_channel(
        self, topic: str, schema_name: str, schema_encoding: str, schema: bytes, *, message_encoding: str
    ) -> None:
        """Register a channel of messages that the caller encodes, as :meth:`add_channel`; e.g. foxglove-sdk's
        ``foxglove.SceneUpdate``: both encodings ``"protobuf"``, ``schema`` its FileDescriptorSet.

        Raises:
            ValueError: If ``topic`` is registered with a different schema.
        """
        self._check_open()
        key = (schema_name, schema_encoding, bytes(schema))
        if topic in self._channels:
            if self._channels[topic][1] != (*key, message_encoding):
                raise ValueError(f"topic '{topic}' is already registered with a different schema")
            return
        if key not in self._schema_ids:
            with sigint_deferred():
                self._schema_ids[key] = self._writer.register_schema(
                    name=schema_name, encoding=schema_encoding, data=key[2]
                )
        with sigint_deferred():
            channel_id = self._writer.register_channel(
                topic=topic, message_encoding=message_encoding, schema_id=self._schema_ids[key]
            )
        self._channels[topic] = (channel_id, (*key, message_encoding))
        self._sequence[topic] = 0

    def log(self, topic: str, t_s: float, message: Mapping[str, Any]) -> None:
        """Write one JSON message.

        Args:
            topic: A topic registered with :meth:`add_channel`.
            t_s: Simulation time [s], written as log and publish time [ns].
            message: The message; arrays and tensors inside are converted (see :func:`to_jsonable`).

        Raises:
            TopicNotFoundError: If ``topic`` is not registered.
            ValueError: If ``t_s`` is negative (MCAP times are unsigned).
        """
        self._channel_id(topic)  # an unknown topic fails before the message is converted
        if self._channels[topic][1][3] != "json":
            raise ValueError(f"topic '{topic}' is not a JSON channel: write it with log_encoded")
        self.log_encoded(topic, t_s, encode_json(message))

    def log_encoded(self, topic: str, t_s: float, data: bytes) -> None:
        """Write one message encoded by the caller (JSON bytes on a JSON channel); as :meth:`log`."""
        channel_id = self._channel_id(topic)
        stamp = time_ns(t_s)
        if stamp < 0:
            raise ValueError(f"time must be non-negative, got {t_s} s on topic '{topic}'")
        with sigint_deferred():
            self._writer.add_message(
                channel_id=channel_id,
                log_time=stamp,
                publish_time=stamp,
                data=data,
                sequence=self._sequence[topic],
            )
        self._sequence[topic] += 1
        if self._flush_every_s is not None and time.monotonic() - self._last_flush > self._flush_every_s:
            self.flush()

    def log_scalars(self, topic: str, t_s: float, values: Mapping[str, float]) -> None:
        """Write named scalars, creating the channel (schema :data:`SCALARS_SCHEMA`) on first use.

        Args:
            topic: Channel name, e.g. ``"/train/losses"``.
            t_s: Time [s] (simulation time, or training iteration if that is the clock in use).
            values: Name to value; numpy and torch scalars are accepted.
        """
        if topic not in self._channels:
            self.add_channel(topic, SCALARS_SCHEMA_NAME, SCALARS_SCHEMA)
        self.log(topic, t_s, {str(name): float(value) for name, value in values.items()})

    def flush(self) -> None:
        """Write the chunk in progress and flush the file to the operating system."""
        self._check_open()
        with sigint_deferred():
            self._writer.flush()
        self._last_flush = time.monotonic()

    def close(self) -> None:
        """Finish the file (indexes, summary, footer) and close it; calling it again does nothing."""
        if self._closed:
            return
        self._closed = True
        _OPEN_WRITERS.discard(self)
        try:
            with sigint_deferred():
                self._writer.finish()
        finally:
            self._stream.close()

    def __enter__(self) -> McapWriter:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def __del__(self) -> None:
        with contextlib.suppress(Exception):
            self.close()

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError(f"MCAP writer for {self.path} is closed")

    def _channel_id(self, topic: str) -> int:
        self._check_open()
        if topic not in self._channels:
            raise TopicNotFoundError(
                f"topic '{topic}' is not registered{closest(topic, self.topics)}; "
                f"registered: {self.topics}; call add_channel first"
            )
        return self._channels[topic][0]


# ----------------------------------------------------------------------------------------------------------
# Reading
# ----------------------------------------------------------------------------------------------------------


def _scan(
    path: str | os.PathLike[str], topics: Iterable[str] | None, allow_truncated: bool
) -> tuple[dict[str, list[tuple[float, dict[str, Any]]]], dict[str, dict[str, str]]]:
    """Read a file record by record: {topic: [(t_s, message)]} and {metadata name: key-values}."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"MCAP file not found: {path}")
    with open(path, "rb") as stream:
        head = stream.read(len(_MCAP_MAGIC))
        if head != _MCAP_MAGIC:
            if head and _MCAP_MAGIC.startswith(head):
                raise McapReadError(f"{path} is truncated: it ends after {len(head)} bytes, in the header")
            what = "it is empty" if not head else f"it starts with {head!r}"
            raise NotMcapFileError(f"{path} is not an MCAP file ({what})")
        stream.seek(0)
        wanted = None if topics is None else set(topics)
        messages: dict[str, list[tuple[float, dict[str, Any]]]] = {}
        metadata: dict[str, dict[str, str]] = {}
        channels: dict[int, Channel] = {}
        count = 0
        try:
            for record in StreamReader(stream, validate_crcs=True).records:
                if isinstance(record, Channel):
                    channels[record.id] = record
                    if record.message_encoding == "json" and (wanted is None or record.topic in wanted):
                        messages.setdefault(record.topic, [])
                elif isinstance(record, Metadata):
                    metadata[record.name] = dict(record.metadata)
                elif isinstance(record, Message):
                    channel = channels.get(record.channel_id)
                    if channel is None:
                        raise McapError(f"message on unknown channel id {record.channel_id}")
                    if channel.topic not in messages:
                        continue
                    messages[channel.topic].append((record.log_time * 1e-9, json.loads(record.data)))
                    count += 1
        except Exception as error:
            # Damaged bytes surface from mcap (EndOfFile for a cut file), struct, zstandard, lz4 or json;
            # whichever it is, the file is damaged from here on.
            if not allow_truncated:
                if isinstance(error, EndOfFile | struct.error):
                    damage = "truncated: it ends in the middle of a record"
                else:
                    damage = f"corrupt ({type(error).__name__}: {error})"
                raise McapReadError(
                    f"{path} is {damage}; "
                    f"{count} messages were readable before the damage; "
                    "read_mcap(path, allow_truncated=True) returns them"
                ) from error
    for series in messages.values():
        series.sort(key=lambda item: item[0])  # stable: equal times keep file order
    return messages, metadata


def read_mcap(
    path: str | os.PathLike[str], *, topics: Iterable[str] | None = None, allow_truncated: bool = False
) -> dict[str, list[tuple[float, dict[str, Any]]]]:
    """Read the JSON messages of an MCAP file.

    Args:
        path: The file.
        topics: Topics to decode (all when ``None``); others are skipped.
        allow_truncated: Return the messages read before the damage in a truncated or corrupt file
            (e.g. one left by a killed process) instead of raising.

    Returns:
        ``{topic: [(t_s, message), ...]}`` in time order, with simulation time [s]; every channel in
        the file appears, with an empty list if it has no messages. Channels that are not JSON are
        left out.

    Raises:
        FileNotFoundError: If ``path`` does not exist.
        NotMcapFileError: If the file is not MCAP.
        McapReadError: If the file is truncated or corrupt (the message says how many messages were
            readable) and ``allow_truncated`` is false.
    """
    return _scan(path, topics, allow_truncated)[0]


def read_metadata(path: str | os.PathLike[str]) -> dict[str, dict[str, str]]:
    """The metadata records of an MCAP file, ``{name: {key: value}}``; ours is named ``"legged_thermal"``."""
    return _scan(path, topics=(), allow_truncated=False)[1]


def _flatten(message: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in message.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(_flatten(value, f"{name}/"))
        else:
            flat[name] = value
    return flat


def _stack(values: list[Any]) -> np.ndarray:
    """Stack one field over time; ``None`` (a missing field or a NaN written as null) becomes NaN."""
    try:
        array = np.asarray(values)
    except ValueError:  # ragged lists
        return np.asarray(values, dtype=object)
    if array.dtype == object:
        with contextlib.suppress(TypeError, ValueError):
            return np.asarray(values, dtype=float)
    return array


def stack_messages(series: list[tuple[float, Mapping[str, Any]]]) -> dict[str, np.ndarray]:
    """Stack the messages of one topic into arrays over time.

    Args:
        series: ``[(t_s, message), ...]`` as returned per topic by :func:`read_mcap`.

    Returns:
        ``{"t": (T,) [s], field: (T, ...)}``; nested objects are flattened into ``"outer/inner"``
        names. Numeric fields missing from some messages are NaN there.
    """
    flat = [_flatten(message) for _, message in series]
    names: dict[str, None] = {}
    for message in flat:
        names.update(dict.fromkeys(message))
    arrays = {"t": np.asarray([t for t, _ in series], dtype=float)}
    for name in names:
        arrays[name] = _stack([message.get(name) for message in flat])
    return arrays


def load_arrays(
    path: str | os.PathLike[str], topic: str, *, allow_truncated: bool = False
) -> dict[str, np.ndarray]:
    """Read one topic of an MCAP file as arrays over time (see :func:`stack_messages`).

    Args:
        path: The file.
        topic: The topic, e.g. ``"/env0/joint_states"``.
        allow_truncated: As in :func:`read_mcap`.

    Returns:
        ``{"t": (T,) [s], field: (T, ...)}``.

    Raises:
        TopicNotFoundError: If the file has no channel named ``topic``; the message lists those it has.
    """
    messages = read_mcap(path, allow_truncated=allow_truncated)
    if topic not in messages:
        present = sorted(messages)
        raise TopicNotFoundError(f"{path} has no topic '{topic}'{closest(topic, present)}; topics: {present}")
    return stack_messages(messages[topic])
