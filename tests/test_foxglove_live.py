"""The live view: the log's topics over the Foxglove WebSocket protocol (issue 10, section 3).

A WebSocket client of our own speaks the protocol as Foxglove and Lichtblick do (subprotocol
``foxglove.sdk.v1``): it reads the server's ``advertise``, checks every advertised schema
against the viewer's rules, subscribes and decodes the binary message frames
(opcode 1: subscription id u32, log time u64, payload) and time frames (opcode 2: u64).
"""

from __future__ import annotations

import json
import struct
import time
from collections.abc import Iterator
from contextlib import contextmanager

import pytest
from conftest import (
    REALTIME_OVERRIDES,
    Processes,
    free_port,
    machine_timing_stop,
    sea_hil_command,
    wait_for_tcp,
)

from sea_hil.log.contract import TOPICS
from sea_hil.log.live import LiveSettings, LiveView, parse_endpoint
from sea_hil.log.viewer_rules import channel_error

websockets_sync = pytest.importorskip("websockets.sync.client")
ConnectionClosed = pytest.importorskip("websockets.exceptions").ConnectionClosed

SUBPROTOCOL = "foxglove.sdk.v1"
OP_MESSAGE_DATA, OP_TIME = 1, 2


class Client:
    """A minimal Foxglove WebSocket client (what the viewer does, no more)."""

    def __init__(self, ws) -> None:
        self.ws = ws
        assert ws.subprotocol == SUBPROTOCOL
        self.channels: dict[str, dict] = {}
        self.subscriptions: dict[int, str] = {}
        self.times: list[int] = []

    def read(self, timeout: float) -> tuple[str, int, dict] | None:
        """Handle frames until a message on a subscribed channel arrives: (topic, log time, JSON)."""
        deadline = time.monotonic() + timeout
        while (remaining := deadline - time.monotonic()) > 0:
            try:
                frame = self.ws.recv(timeout=remaining)
            except TimeoutError:
                return None
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg.get("op") == "advertise":
                    for ch in msg["channels"]:
                        self.channels[ch["topic"]] = ch
                continue
            if frame[0] == OP_TIME:
                self.times.append(struct.unpack_from("<Q", frame, 1)[0])
            elif frame[0] == OP_MESSAGE_DATA:
                sub, log_time = struct.unpack_from("<IQ", frame, 1)
                return self.subscriptions[sub], log_time, json.loads(frame[13:])
        return None

    def wait_for_channel(self, topic: str, timeout: float) -> dict:
        deadline = time.monotonic() + timeout
        while topic not in self.channels and time.monotonic() < deadline:
            self.read(0.2)
        assert topic in self.channels, f"{topic} not advertised; got {sorted(self.channels)}"
        return self.channels[topic]

    def subscribe(self, topic: str) -> None:
        sub = len(self.subscriptions) + 1
        self.subscriptions[sub] = topic
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": sub, "channelId": self.channels[topic]["id"]}]}))



@contextmanager
def client(url: str, timeout: float = 20.0) -> Iterator[Client]:
    """Connect (retrying until ``timeout`` s while the server starts) and yield a client."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            connection = websockets_sync.connect(url, subprotocols=[SUBPROTOCOL], open_timeout=10)
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)
    with connection as ws:
        yield Client(ws)


def test_parse_endpoint() -> None:
    assert parse_endpoint("8765") == ("127.0.0.1", 8765)
    assert parse_endpoint("0.0.0.0:9000") == ("0.0.0.0", 9000)
    for bad in ("x", "127.0.0.1:", "70000"):
        with pytest.raises(ValueError):
            parse_endpoint(bad)


def test_live_view_serves_json_with_the_log_schema_and_broadcasts_log_time() -> None:
    view = LiveView(LiveSettings(port=0, decimate=2))
    spec = TOPICS["/safety/energy"]
    try:
        assert view.url.startswith("ws://127.0.0.1:")
        t0 = 1_700_000_000_000_000_000
        view.publish("/safety/energy", spec.schema_name, spec.schema, b'{"t":0.0,"E_p":0.1}', t0)
        with client(view.url) as c:
            ch = c.wait_for_channel("/safety/energy", 5.0)
            assert ch["encoding"] == "json" and ch["schemaEncoding"] == "jsonschema"
            assert channel_error("json", ch["schemaEncoding"], ch["schema"].encode()) is None
            c.subscribe("/safety/energy")
            time.sleep(0.2)  # the subscription reaches the server
            for i in range(1, 21):  # simulated time, 10 x faster than real time
                view.publish("/safety/energy", spec.schema_name, spec.schema,
                             json.dumps({"t": i * 0.005, "E_p": 0.1}).encode(), t0 + i * 5_000_000)
            got = []
            while (m := c.read(2.0)) is not None:
                got.append(m)
        assert [round(m[2]["t"] / 0.005) for m in got] == list(range(2, 21, 2))  # every 2nd (decimate 2)
        assert [m[1] for m in got] == sorted(m[1] for m in got)
        assert c.times and c.times == sorted(c.times) and c.times[-1] >= t0  # the viewer can follow
    finally:
        view.close()


def test_a_late_viewer_gets_the_bring_up_and_watching_is_known() -> None:
    view = LiveView(LiveSettings(port=0))
    spec = TOPICS["/log"]
    try:
        t0 = 1_700_000_000_000_000_000
        for i, text in enumerate(("bring-up started", "amplifier configured", "supervisor -> RUNNING")):
            view.publish("/log", spec.schema_name, spec.schema,
                         json.dumps({"message": text, "level": 2, "name": "sea-hil"}).encode(), t0 + i)
        assert not view.watched.is_set()
        with client(view.url) as c:  # connects after the bring-up was published
            c.wait_for_channel("/log", 5.0)
            c.subscribe("/log")
            got = []
            while len(got) < 3 and (m := c.read(3.0)) is not None:
                got.append(m[2]["message"])
            assert got == ["bring-up started", "amplifier configured", "supervisor -> RUNNING"]
            assert view.watched.is_set() and view.wait_for_viewer(0.0)
        deadline = time.monotonic() + 5.0
        while view.watched.is_set() and time.monotonic() < deadline:  # the viewer left
            time.sleep(0.05)
        assert not view.watched.is_set()
    finally:
        view.close()


def test_a_lockstep_run_waits_for_its_viewer_and_is_paced_while_watched(tmp_path) -> None:
    # the session waits (bounded) for a viewer before bring-up, and a watched lockstep run goes no
    # faster than real time: 1 s of simulated time takes at least ~1 s of wall time
    import threading

    from sea_hil.config.loading import load_config, load_scenario
    from sea_hil.session import RunOptions, run_session

    port = free_port()
    seen: list[str] = []

    def viewer() -> None:
        with client(f"ws://127.0.0.1:{port}", timeout=30.0) as c:
            c.wait_for_channel("/log", 20.0)
            c.subscribe("/log")
            try:
                while (m := c.read(3.0)) is not None:
                    if m[0] == "/log":
                        seen.append(m[2]["message"])
            except ConnectionClosed:  # the run ended and its server with it
                pass

    thread = threading.Thread(target=viewer, daemon=True)
    thread.start()
    t0 = time.monotonic()
    result = run_session(load_config(), load_scenario("free-release"), RunOptions(
        duration=1.0, lockstep=True, log_path=tmp_path / "watched.mcap",
        live=LiveSettings(port=port, wait=20.0)))
    wall = time.monotonic() - t0
    thread.join(timeout=30.0)
    assert result.summary.reason == "END_OF_RUN", result.summary.reason_text
    assert any("a viewer subscribed" in m for m in seen), seen
    assert wall >= 0.9, f"1 s of lockstep time in {wall:.2f} s of wall time while watched"


@pytest.mark.realtime
def test_a_realtime_run_can_be_watched_live(processes: Processes) -> None:
    port = free_port()
    run = processes.start("run", sea_hil_command(
        "run", "--realtime", "--duration", "20", "--no-log", "--quiet", "--foxglove", f"127.0.0.1:{port}",
        *[a for o in REALTIME_OVERRIDES for a in ("--set", o)]))
    wait_for_tcp(port, run, timeout=30.0)
    received: list[tuple[int, float]] = []
    try:
        with client(f"ws://127.0.0.1:{port}") as c:
            ch = c.wait_for_channel("/safety/energy", 10.0)
            for topic, info in c.channels.items():  # every advertised schema, by the viewer's rule
                error = channel_error(info["encoding"], info["schemaEncoding"], info["schema"].encode())
                assert error is None, (topic, error)
            assert json.loads(ch["schema"]) == TOPICS["/safety/energy"].schema
            c.subscribe("/safety/energy")
            while len(received) < 400:
                m = c.read(5.0)
                assert m is not None, f"no message for 5 s after {len(received)}\n{run.output()}"
                topic, log_time, obj = m
                assert topic == "/safety/energy" and {"E_p", "P_act", "behaviour"} <= set(obj)
                received.append((log_time, time.time_ns()))
    except (ConnectionError, ConnectionClosed):
        # The run ended by itself: on this shared machine a scheduling hiccup can trip a timing
        # watchdog of a wall-clock run (a safety stop, exit 1), which closes the view.  That is
        # the watchdogs' business (tested exactly in lockstep), not this test's.
        assert run.wait(timeout=30.0) == 1, run.output()
        assert machine_timing_stop(run.output()) is not None, run.output()
        pytest.skip(f"the real-time run stopped on a machine-timing watchdog after {len(received)} "
                    "live messages (a shared machine's hiccup)")
    delays = sorted((now - t) / 1e6 for t, now in received)
    print(f"live view: {len(received)} messages, delivery delay p50 {delays[len(delays) // 2]:.2f} ms, "
          f"max {delays[-1]:.2f} ms")  # reported, not asserted (wall-clock timing)
    run.kill(2)  # SIGINT: the run stops
    run.wait(timeout=30.0)
