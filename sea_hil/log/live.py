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

A viewer that connects late still sees how the run began: the rare topics (``/log``,
``/safety/supervisor``: bring-up, every state change) are kept (the last :data:`KEPT` of each) and
sent again when a channel gets its first subscriber.  :attr:`LiveView.watched` says whether any
viewer subscribes (``sea-hil run --foxglove-wait S`` waits for one before bring-up; a lockstep run
is paced to real time while one watches, so that it can be followed).
"""

from __future__ import annotations

import collections
import threading
from dataclasses import dataclass
from typing import Any, cast

DEFAULT_HOST = "127.0.0.1"
#: topics that are never decimated (rare, and each one matters)
ALWAYS_SENT = frozenset({"/log", "/safety/supervisor"})
#: the server time is broadcast at most this often, in log time (ns)
TIME_BROADCAST_NS = 50_000_000
#: messages of each ALWAYS_SENT topic kept for a viewer that subscribes late
KEPT = 2000


@dataclass(frozen=True)
class LiveSettings:
    """Where to serve the live view (picklable: the writer process builds the server)."""

    port: int
    host: str = DEFAULT_HOST
    decimate: int = 1
    wait: float = 0.0  # s to wait for a viewer to subscribe before the run starts (0: do not wait)
    pace: bool = True  # lockstep: run at most as fast as real time while a viewer watches

    def __post_init__(self) -> None:
        if not 0 <= self.port <= 65535:
            raise ValueError(f"live view port {self.port} out of range [0, 65535]")
        if self.decimate < 1:
            raise ValueError(f"live view decimation {self.decimate} must be >= 1")
        if not (0.0 <= self.wait <= 3600.0):
            raise ValueError(f"live view wait {self.wait} s out of range [0, 3600]")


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
        self._lock = threading.Lock()  # the server's listener thread and the writer's
        #: set while at least one viewer subscribes to a channel
        self.watched = threading.Event()
        self._subscribers: dict[int, set[int]] = {}  # channel id -> client ids
        self._kept: dict[str, collections.deque[tuple[bytes, int]]] = {}
        self._channels: dict[str, Any] = {}
        self._counts: dict[str, int] = {}
        self._next_time = 0
        self.sent = 0
        self._server = foxglove.start_server(name=name, host=settings.host, port=settings.port,
                                             capabilities=[Capability.Time], context=self._context,
                                             server_listener=cast(Any, _Listener(self)))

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
        with self._lock:
            channel = self._channels.get(topic)
            if channel is None:
                channel = self._channels[topic] = self._foxglove.Channel(
                    topic, schema=self._foxglove.Schema(name=schema_name, encoding="jsonschema",
                                                        data=_schema_bytes(schema)),
                    message_encoding="json", context=self._context)
            if topic in ALWAYS_SENT:
                kept = self._kept.get(topic)
                if kept is None:
                    kept = self._kept[topic] = collections.deque(maxlen=KEPT)
                kept.append((data, log_time_ns))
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

    def wait_for_viewer(self, timeout: float) -> bool:
        """Wait up to ``timeout`` s for a viewer to subscribe; whether one does."""
        return self.watched.wait(timeout)

    def _subscribed(self, client: int, channel_id: int, topic: str) -> None:
        """A viewer subscribed: the channel's first subscriber gets the kept messages again."""
        with self._lock:
            clients = self._subscribers.setdefault(channel_id, set())
            first = not clients
            clients.add(client)
            self.watched.set()
            channel = self._channels.get(topic)
            kept = list(self._kept.get(topic, ())) if first else []
        if channel is not None:
            for data, log_time in kept:
                channel.log(data, log_time=log_time)

    def _unsubscribed(self, client: int, channel_id: int) -> None:
        with self._lock:
            self._subscribers.get(channel_id, set()).discard(client)
            if not any(self._subscribers.values()):
                self.watched.clear()

    def close(self) -> None:
        """Stop the server (connected viewers see the connection end)."""
        for channel in self._channels.values():
            channel.close()
        self._server.stop()


class _Listener:
    """The server's callbacks (foxglove.websocket.ServerListener): who subscribes to what."""

    def __init__(self, view: LiveView) -> None:
        self.view = view

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self.view._subscribed(client.id, channel.id, channel.topic)

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        self.view._unsubscribed(client.id, channel.id)


def _schema_bytes(schema: dict[str, Any]) -> bytes:
    import json

    return json.dumps(schema).encode()
