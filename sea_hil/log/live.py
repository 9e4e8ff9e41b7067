"""Live view: the log's topics served over the Foxglove WebSocket protocol (foxglove-sdk).

``sea-hil run --foxglove [HOST:]PORT`` (and ``sea-hil sim --foxglove``) serve the same topics,
schemas and JSON bytes that go into the MCAP file, so a run can be watched in Foxglove or
Lichtblick as it happens: *Open connection -> Foxglove WebSocket -> ws://127.0.0.1:PORT*.

:class:`LiveView` lives on the log writer's side (the writer thread in lockstep, the writer
process in real time), never on the control thread: the writer serialises each record once and
hands the same bytes to the file and to the server (about 0.4 us per message with nobody
subscribed).  The server binds 127.0.0.1 unless a host is given, speaks the subprotocol
``foxglove.sdk.v1``, and advertises the Time capability: it broadcasts the log time, so a
lockstep run (faster than real time) can be followed too.  ``decimate`` N sends every N-th
message of the per-cycle and frame topics to the viewer (the file always keeps all of them).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

DEFAULT_HOST = "127.0.0.1"
#: topics that are never decimated (rare, and each one matters)
ALWAYS_SENT = frozenset({"/log", "/safety/supervisor"})
#: the server time is broadcast at most this often, in log time (ns)
TIME_BROADCAST_NS = 50_000_000


@dataclass(frozen=True)
class LiveSettings:
    """Where to serve the live view (picklable: the writer process builds the server)."""

    port: int
    host: str = DEFAULT_HOST
    decimate: int = 1

    def __post_init__(self) -> None:
        if not 0 <= self.port <= 65535:
            raise ValueError(f"live view port {self.port} out of range [0, 65535]")
        if self.decimate < 1:
            raise ValueError(f"live view decimation {self.decimate} must be >= 1")


def parse_endpoint(text: str) -> tuple[str, int]:
    """``8765`` -> ('127.0.0.1', 8765); ``0.0.0.0:8765`` -> ('0.0.0.0', 8765)."""
    host, sep, port = text.rpartition(":")
    if not sep:
        host = DEFAULT_HOST
    try:
        number = int(port)
    except ValueError:
        raise ValueError(f"--foxglove {text!r}: expected [HOST:]PORT, e.g. 8765 or 127.0.0.1:8765") from None
    if not 0 <= number <= 65535:
        raise ValueError(f"--foxglove {text!r}: port {number} out of range [0, 65535]")
    return host or DEFAULT_HOST, number


class LiveView:
    """A Foxglove WebSocket server with one channel per topic (created on first use)."""

    def __init__(self, settings: LiveSettings, name: str = "sea-hil") -> None:
        import foxglove
        from foxglove import Capability

        self.settings = settings
        self._foxglove = foxglove
        self._context = foxglove.Context()
        self._server = foxglove.start_server(name=name, host=settings.host, port=settings.port,
                                             capabilities=[Capability.Time], context=self._context)
        self._channels: dict[str, Any] = {}
        self._counts: dict[str, int] = {}
        self._next_time = 0
        self.sent = 0

    @property
    def port(self) -> int:
        """The port the server listens on (the chosen one when ``settings.port`` is 0)."""
        return int(self._server.port)

    @property
    def url(self) -> str:
        """``ws://HOST:PORT`` for Foxglove's *Open connection*."""
        return f"ws://{self.settings.host}:{self.port}"

    def publish(self, topic: str, schema_name: str, schema: dict[str, Any], data: bytes,
                log_time_ns: int) -> None:
        """Send one JSON message (already serialised) to subscribed viewers."""
        channel = self._channels.get(topic)
        if channel is None:
            channel = self._channels[topic] = self._foxglove.Channel(
                topic, schema=self._foxglove.Schema(name=schema_name, encoding="jsonschema",
                                                    data=_schema_bytes(schema)),
                message_encoding="json", context=self._context)
        decimate = self.settings.decimate
        if decimate > 1 and topic not in ALWAYS_SENT:
            n = self._counts.get(topic, 0)
            self._counts[topic] = n + 1
            if n % decimate:
                return
        channel.log(data, log_time=log_time_ns)
        self.sent += 1
        if log_time_ns >= self._next_time:
            self._server.broadcast_time(log_time_ns)
            self._next_time = log_time_ns + TIME_BROADCAST_NS

    def close(self) -> None:
        """Stop the server (connected viewers see the connection end)."""
        for channel in self._channels.values():
            channel.close()
        self._server.stop()


def _schema_bytes(schema: dict[str, Any]) -> bytes:
    import json

    return json.dumps(schema).encode()
