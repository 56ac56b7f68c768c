"""The live view: telemetry channels served on Foxglove's WebSocket protocol while a policy walks.

:class:`LiveServer` is foxglove-sdk's WebSocket server behind the writer interface of
:class:`~legged_thermal.telemetry.McapWriter` (:class:`TelemetrySink`), so :class:`RobotTelemetry` writes
to it unchanged; :class:`TelemetryTee` writes to a file and the server at once::

    with McapWriter("run.mcap") as writer, LiveServer(port=8765) as server:
        telemetry = RobotTelemetry(TelemetryTee(writer, server), joints, links, [0], scene=scene)

The Foxglove app connects with "Open connection" -> "Foxglove WebSocket" -> ``ws://localhost:8765``.
Messages carry simulation time. The latest message of every channel is sent again to a client that
subscribes to it, so the static terrain, published once, reaches clients that connect later.
"""

from __future__ import annotations

import json
import time
from typing import Any, Protocol

from legged_thermal.telemetry.mcap_log import encode_json, time_ns


class TelemetrySink(Protocol):
    """What :class:`~legged_thermal.telemetry.RobotTelemetry` writes to: an MCAP file, a live server."""

    def add_channel(self, topic: str, schema_name: str, json_schema: dict[str, Any]) -> None:
        """Register a channel of JSON messages."""

    def add_encoded_channel(
        self, topic: str, schema_name: str, schema_encoding: str, schema: bytes, *, message_encoding: str
    ) -> None:
        """Register a channel of messages that the caller encodes (e.g. protobuf)."""

    def log(self, topic: str, t_s: float, message: dict[str, Any]) -> None:
        """Write one JSON message at simulation time ``t_s`` [s]."""

    def log_encoded(self, topic: str, t_s: float, data: bytes) -> None:
        """Write one encoded message at simulation time ``t_s`` [s]."""


class TelemetryTee:
    """Writes every channel and message to several sinks, e.g. an MCAP file and a :class:`LiveServer`."""

    def __init__(self, *sinks: TelemetrySink) -> None:
        self.sinks = sinks

    def add_channel(self, topic: str, schema_name: str, json_schema: dict[str, Any]) -> None:
        """Register the channel on every sink."""
        for sink in self.sinks:
            sink.add_channel(topic, schema_name, json_schema)

    def add_encoded_channel(
        self, topic: str, schema_name: str, schema_encoding: str, schema: bytes, *, message_encoding: str
    ) -> None:
        """Register the channel on every sink."""
        for sink in self.sinks:
            sink.add_encoded_channel(
                topic, schema_name, schema_encoding, schema, message_encoding=message_encoding
            )

    def log(self, topic: str, t_s: float, message: dict[str, Any]) -> None:
        """Write the message to every sink."""
        for sink in self.sinks:
            sink.log(topic, t_s, message)

    def log_encoded(self, topic: str, t_s: float, data: bytes) -> None:
        """Write the message to every sink."""
        for sink in self.sinks:
            sink.log_encoded(topic, t_s, data)


class LiveServer:
    """foxglove-sdk's WebSocket server, with the channels registered through :class:`TelemetrySink`.

    Args:
        host: Address to listen on (``"0.0.0.0"`` for other machines).
        port: Port to listen on; 0 picks a free one (see :attr:`port`).
        realtime: Hold each message back until its simulation time has passed on the wall clock since
            the first message, so that the app shows the walk at its real speed.

    Raises:
        OSError: If the server cannot listen on ``host:port`` (e.g. the port is taken).
    """

    def __init__(self, *, host: str = "127.0.0.1", port: int = 8765, realtime: bool = True) -> None:
        import foxglove
        from foxglove.websocket import ServerListener

        self._foxglove = foxglove
        self._context = foxglove.Context()
        self._channels: dict[str, Any] = {}
        self._latest: dict[str, tuple[bytes, int]] = {}
        self._realtime = realtime
        self._start: tuple[float, float] | None = None  # (simulation time [s], wall clock [s])
        server = self

        class _Latch(ServerListener):
            def on_subscribe(self, client: Any, channel: Any) -> None:
                server._resend(channel.topic)

        try:
            self._server = foxglove.start_server(
                name="legged_thermal", host=host, port=port, context=self._context, server_listener=_Latch()
            )
        except RuntimeError as error:  # the SDK reports a taken port as a RuntimeError
            raise OSError(f"cannot serve the live view on {host}:{port}: {error}") from error
        self.host = host

    @property
    def port(self) -> int:
        """The port the server listens on."""
        return self._server.port

    @property
    def url(self) -> str:
        """The address to open in the Foxglove app."""
        host = "localhost" if self.host in ("127.0.0.1", "0.0.0.0") else self.host
        return f"ws://{host}:{self.port}"

    def add_channel(self, topic: str, schema_name: str, json_schema: dict[str, Any]) -> None:
        """Advertise a channel of JSON messages."""
        schema = json.dumps(json_schema, sort_keys=True).encode()
        self.add_encoded_channel(topic, schema_name, "jsonschema", schema, message_encoding="json")

    def add_encoded_channel(
        self, topic: str, schema_name: str, schema_encoding: str, schema: bytes, *, message_encoding: str
    ) -> None:
        """Advertise a channel of messages that the caller encodes; a topic advertised before is kept."""
        if topic in self._channels:
            return
        sdk_schema = self._foxglove.Schema(name=schema_name, encoding=schema_encoding, data=schema)
        self._channels[topic] = self._foxglove.Channel(
            topic, schema=sdk_schema, message_encoding=message_encoding, context=self._context
        )

    def log(self, topic: str, t_s: float, message: dict[str, Any]) -> None:
        """Send one JSON message (arrays and tensors converted as by the MCAP writer)."""
        self.log_encoded(topic, t_s, encode_json(message))

    def log_encoded(self, topic: str, t_s: float, data: bytes) -> None:
        """Send one encoded message stamped with simulation time ``t_s`` [s]."""
        if self._realtime:
            if self._start is None:
                self._start = (t_s, time.monotonic())
            ahead = (t_s - self._start[0]) - (time.monotonic() - self._start[1])
            if ahead > 0.0:
                time.sleep(ahead)
        stamp = time_ns(t_s)
        self._latest[topic] = (data, stamp)
        self._channels[topic].log(data, log_time=stamp)

    def _resend(self, topic: str) -> None:
        """Send the latest message of ``topic`` again (for a client that has just subscribed)."""
        if topic in self._latest:
            data, stamp = self._latest[topic]
            self._channels[topic].log(data, log_time=stamp)

    def close(self) -> None:
        """Stop the server; calling it again does nothing."""
        self._server.stop()

    def __enter__(self) -> LiveServer:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
