"""Shared fixtures for the cross-process, real-time and SocketCAN tests.

* :func:`free_port` -- a free TCP port on 127.0.0.1 (servers here never bind anything else);
* ``processes`` -- starts bounded subprocesses in their own process groups and kills every group
  that is still alive at teardown (also when the test fails);
* ``remote_server`` -- a python-can-remote server (``python -m can_remote``) on a private virtual
  channel, bound to 127.0.0.1; yields the ``ws://`` URL;
* ``observers`` -- opens observer buses: a reader thread records every frame with its decoded
  payload, and the observer can send its own frames through an :class:`Endpoint` (own alive
  counters, correct CRC).
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import can
import pytest

from sea_hil.config.loading import load_config
from sea_hil.protocol.codec import Codec, Endpoint
from sea_hil.protocol.frames import (
    AmpCommand,
    AmpStatus,
    Emergency,
    EncoderFeedback,
    Heartbeat,
    Node,
    Payload,
    Received,
    Sync,
)

LOCALHOST = "127.0.0.1"

#: Config overrides for the wall-clock runs of these tests. Only timing watchdogs are widened,
#: never the physics checks (the momentum check and the passivity monitor use the measured sample
#: times, so their shipped tolerances hold in real time). On this shared 2-core VM the OS sometimes
#: deschedules a process for 10-50 ms (the bare sleep-loop floor in docs/performance.md shows it),
#: which the shipped 2-sample feedback tolerance and the amplifier's 20 ms command timeout rightly
#: treat as a fault. These tests are about processes, buses and threads working end to end; the
#: timing watchdogs themselves are tested exactly in lockstep (test_driver.py) and the stall
#: watchdog with its shipped 15 ms (test_realtime.py).
REALTIME_OVERRIDES = ("supervisor.max_missed_samples=10", "supervisor.max_consecutive_overruns=20",
                      "rig.amplifier.command_timeout=0.1")
#: For the driver *process* (the rig process keeps its shipped 20 ms command timeout, which the
#: kill -9 test measures): 200 ms of bridged feedback over python-can-remote's websocket, a 200 ms
#: stall timeout;
#: and the energy monitor and momentum check told how uncertain the moment a command takes effect is over that
#: websocket (up to a period, not the 1 ms of a CAN bus), so it judges the energy balance with the
#: transport's real timing instead of reporting its latency as active behaviour; the websocket's 1-2 ms
#: command latency is beyond what the loop is verified for, so the host-timing monitor only warns (as
#: the development-bus profile has it).
CROSSPROCESS_OVERRIDES = ("supervisor.max_missed_samples=40", "supervisor.stall_timeout_periods=40",
                          "supervisor.host_timing_action=log",
                          "supervisor.max_consecutive_overruns=80",
                          "rig.bus.timing_uncertainty=0.005")
#: stops a scheduling hiccup of the machine can cause in a wall-clock run (missed feedback, stall,
#: overruns, the amplifier's command timeout), and the passivity monitor's: a starved machine sends
#: commands later than the latency the loop is checked stable for (rig.bus.command_latency), which
#: can make the loop active in fact (test_realtime's smoke test checks that such a stop was late).
#: HOST_TIMING is the monitor of exactly that: the loop's latency left the verified range.
#: The watchdogs and monitors themselves are tested exactly in lockstep.
MACHINE_TIMING_STOPS = ("FEEDBACK_LOST", "STALL", "LOOP_OVERRUN", "HOST_TIMING", "EMERGENCY",
                        "AMPLIFIER_FAULT", "ACTIVE_BEHAVIOUR")


#: what every stop's text says when the host's timing was out of the verified range before it
#: (supervisor.timing_note): whatever its own reason, the machine's timing came first
TIMING_NOTE = "host timing out of range for"


def timing_excused(reason: str | None, reason_text: str) -> bool:
    """A stop a busy machine explains: a machine-timing reason, or any stop whose text says the
    host's timing was out of the verified range before it."""
    return reason in MACHINE_TIMING_STOPS or TIMING_NOTE in " ".join(reason_text.split())


def machine_timing_stop(output: str) -> str | None:
    """The machine-timing stop a run's summary reports (``"FEEDBACK_LOST, torque off"``), or None:
    also any stop whose reason (wrapped over the summary's lines) carries the timing note."""
    flat = " ".join(output.split())
    for line in output.splitlines():
        head, _, reason = line.partition("stop: ")
        if reason and "ended" in head and (reason.startswith(MACHINE_TIMING_STOPS) or TIMING_NOTE in flat):
            return reason.strip()
    return None


def free_port() -> int:
    """A TCP port that is free on 127.0.0.1 right now (bind to port 0, read it back)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((LOCALHOST, 0))
        return int(s.getsockname()[1])


def free_udp_port() -> int:
    """A UDP port free right now.  A udp_multicast bus of its own needs one: on Linux every group
    joined on a port reaches every socket bound to that port, whatever group it joined."""
    with socket.socket(socket.AF_INET6, socket.SOCK_DGRAM) as s:
        s.bind(("::", 0))
        return int(s.getsockname()[1])


def dev_bus() -> tuple[list[str], dict[str, object]]:
    """A private development bus: (``sea-hil`` arguments, ``can.Bus`` keyword arguments)."""
    port = free_udp_port()
    group = "ff11::5ea"
    return (["--bus", f"udp_multicast:{group}", "--bus-option", f"port={port}"],
            {"interface": "udp_multicast", "channel": group, "port": port})


def sea_hil_command(*args: str) -> list[str]:
    """``sea-hil ARGS`` with the console script of this interpreter's environment."""
    script = Path(sys.executable).with_name("sea-hil")
    if script.exists():
        return [str(script), *args]
    return [sys.executable, "-m", "sea_hil", *args]


@dataclass
class Proc:
    """A subprocess started by :class:`Processes`; output goes to files (no pipe can fill up)."""

    name: str
    popen: subprocess.Popen
    stdout_path: Path
    stderr_path: Path

    @property
    def pid(self) -> int:
        return self.popen.pid

    def alive(self) -> bool:
        return self.popen.poll() is None

    def kill(self, sig: int = signal.SIGKILL) -> None:
        """Signal the whole process group (the process and anything it started)."""
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.popen.pid, sig)

    def wait(self, timeout: float) -> int:
        return self.popen.wait(timeout=timeout)

    def output(self) -> str:
        out = self.stdout_path.read_text(errors="replace") if self.stdout_path.exists() else ""
        err = self.stderr_path.read_text(errors="replace") if self.stderr_path.exists() else ""
        return f"--- {self.name} stdout ---\n{out}\n--- {self.name} stderr ---\n{err}"


class Processes:
    """Starts subprocesses in new sessions; :meth:`cleanup` SIGKILLs every group still alive."""

    def __init__(self, workdir: Path) -> None:
        self.workdir = workdir
        self.procs: list[Proc] = []

    def start(self, name: str, args: list[str], env: dict[str, str] | None = None) -> Proc:
        out, err = self.workdir / f"{name}.stdout", self.workdir / f"{name}.stderr"
        with open(out, "wb") as fo, open(err, "wb") as fe:
            popen = subprocess.Popen(args, stdout=fo, stderr=fe, stdin=subprocess.DEVNULL,
                                     start_new_session=True,
                                     env={**os.environ, "PYTHONFAULTHANDLER": "1", **(env or {})})
        proc = Proc(name, popen, out, err)
        self.procs.append(proc)
        return proc

    def cleanup(self) -> None:
        for proc in reversed(self.procs):
            proc.kill(signal.SIGKILL)
        for proc in self.procs:
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.popen.wait(timeout=5.0)


@pytest.fixture
def processes(tmp_path: Path) -> Iterator[Processes]:
    procs = Processes(tmp_path)
    try:
        yield procs
    finally:
        procs.cleanup()


def wait_for_tcp(port: int, proc: Proc, timeout: float) -> None:
    """Wait until something accepts TCP connections on 127.0.0.1:``port`` (or fail with its output)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not proc.alive():
            raise AssertionError(f"{proc.name} exited with {proc.popen.returncode}\n{proc.output()}")
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.settimeout(0.2)
            if s.connect_ex((LOCALHOST, port)) == 0:
                return
        time.sleep(0.05)
    raise AssertionError(f"{proc.name} did not listen on {LOCALHOST}:{port} within {timeout} s\n"
                         f"{proc.output()}")


@pytest.fixture
def remote_server(processes: Processes) -> str:
    """A python-can-remote server on a fresh virtual channel, on 127.0.0.1 only; yields its URL.

    Each client of the server gets its own ``virtual`` bus on that channel (receive_own_messages
    off, so a client does not see its own frames); the kwargs a client passes to
    ``can.Bus(interface="remote", ...)`` (e.g. ``bitrate``) are forwarded to that server-side bus,
    where ``virtual`` ignores them.  Frame timestamps are the server's ``time.time()`` when the
    frame entered the virtual channel: one clock for every client.
    """
    channel = f"sea-hil-test-{uuid.uuid4().hex[:8]}"
    for _attempt in range(3):  # the port could be taken between free_port() and the bind
        port = free_port()
        server = processes.start(f"can-remote-{port}", [
            sys.executable, "-m", "can_remote", "-i", "virtual", "-c", channel,
            "-H", LOCALHOST, "-p", str(port)])
        try:
            wait_for_tcp(port, server, timeout=20.0)
        except AssertionError:
            if server.alive():
                raise
            continue
        return f"ws://{LOCALHOST}:{port}/"
    raise AssertionError("could not start a can_remote server on a free port")


@dataclass(frozen=True)
class Seen:
    """One frame an observer received: the raw message and its decoded payload (None if rejected)."""

    msg: can.Message
    payload: Payload | None
    received_at: float  # observer's time.monotonic() when recv returned

    @property
    def timestamp(self) -> float:
        return float(self.msg.timestamp)


class Observer:
    """A third node on the bus: records every frame, can send protocol frames of its own.

    Frames are decoded with :meth:`Codec.decode` (CRC and value tables checked, no alive-counter
    state), so the observer judges each frame on its own.
    """

    def __init__(self, bus: can.BusABC, codec: Codec | None = None) -> None:
        self.bus = bus
        self.codec = codec or Codec()
        self.endpoint = Endpoint(self.codec)
        self.frames: list[Seen] = []
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._loop, name="test-observer", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        try:
            while not self._stop.is_set():
                msg = self.bus.recv(timeout=0.05)
                if msg is None:
                    continue
                result = self.codec.decode(msg)
                payload = result.payload if isinstance(result, Received) else None
                with self._cond:
                    self.frames.append(Seen(msg, payload, time.monotonic()))
                    self._cond.notify_all()
        except BaseException as exc:  # the bus went away: make it visible to the test
            if not self._stop.is_set():
                self.error = exc

    def snapshot(self) -> list[Seen]:
        with self._cond:
            return list(self.frames)

    def wait_for(self, pred: Callable[[list[Seen]], Seen | None], timeout: float) -> Seen | None:
        """Wait until ``pred(frames so far)`` returns a frame; None after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                found = pred(self.frames)
                if found is not None:
                    return found
                remaining = deadline - time.monotonic()
                if remaining <= 0 or self.error is not None:
                    return None
                self._cond.wait(timeout=min(remaining, 0.05))

    def send(self, payload: Payload) -> can.Message:
        msg = self.endpoint.make(payload)
        self.bus.send(msg)
        return msg

    def probe_status(self, attempts: int = 20) -> tuple[AmpStatus | None, int]:
        """The amplifier's answer to the observer's own Sync, and how many Syncs that took.

        The observer has its own alive counter: its first Sync may be rejected as repeated or
        out of sequence against the last host's counter; the next ones resync.
        """
        for i in range(attempts):
            cycle = 0x00AB_0000 + i
            start = len(self.snapshot())  # only answers to this Sync count, not older statuses
            self.send(Sync(cycle))

            def answer(fs: list[Seen], echo=cycle & 0xFF, start=start) -> Seen | None:
                for f in fs[start:]:
                    if isinstance(f.payload, AmpStatus) and f.payload.sync_echo == echo:
                        return f
                return None

            got = self.wait_for(answer, 0.1)
            if got is not None:
                assert isinstance(got.payload, AmpStatus)
                return got.payload, i + 1
        return None, attempts

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        with contextlib.suppress(Exception):
            self.bus.shutdown()


@pytest.fixture
def observers() -> Iterator[Callable[..., Observer]]:
    """Factory: ``observers(interface=..., channel=...)`` opens a bus and an :class:`Observer` on it."""
    opened: list[Observer] = []

    def open_observer(**bus_kwargs) -> Observer:
        obs = Observer(can.Bus(**bus_kwargs), Codec(axis=load_config().rig.bus.axis))
        opened.append(obs)
        return obs

    try:
        yield open_observer
    finally:
        for obs in opened:
            obs.close()


# ------------------------------------------------------------------ rig and driver in processes


def is_enabled_command(seen: Seen) -> bool:
    return isinstance(seen.payload, AmpCommand) and seen.payload.enable


@dataclass
class KillOutcome:
    """What the observer saw around a SIGKILL of the driver process."""

    enabled_commands_before_kill: int
    last_command: Seen  # the last AmpCommand on the bus (from the dead driver)
    emergency: Seen  # the first raised Emergency after it
    probe: AmpStatus  # the amplifier's answer to the observer's own Sync afterwards
    probe_syncs_sent: int

    @property
    def latency(self) -> float:
        """Bus time (s) from the last AmpCommand to the amplifier's Emergency."""
        return self.emergency.timestamp - self.last_command.timestamp


class CrossProcess:
    """The virtual rig (``sea-hil sim``) and the driver (``sea-hil run``) as separate processes."""

    def __init__(self, processes: Processes) -> None:
        self.processes = processes

    def start_sim(self, bus: str, observer: Observer, timeout: float = 30.0) -> Proc:
        """Start ``sea-hil sim --bus BUS --quiet`` (real time); wait for both nodes' heartbeats."""
        sim = self.processes.start("sim", sea_hil_command("sim", "--bus", bus, "--quiet"))
        names = {Node.ENCODER, Node.AMPLIFIER}

        def both(frames: list[Seen]) -> Seen | None:
            nodes = {f.payload.node for f in frames if isinstance(f.payload, Heartbeat)}
            return frames[-1] if names <= nodes else None

        if observer.wait_for(both, timeout) is None:
            raise AssertionError(f"no heartbeats of both rig nodes within {timeout} s "
                                 f"(observer error: {observer.error!r})\n{sim.output()}")
        return sim

    def start_driver(self, bus: str, *args: str) -> Proc:
        sets = [a for o in CROSSPROCESS_OVERRIDES for a in ("--set", o)]
        args = ("run", "--bus", bus, "--no-log", "--quiet", *sets, *args)
        return self.processes.start(f"driver-{len(self.processes.procs)}", sea_hil_command(*args))

    def wait_running(self, observer: Observer, driver: Proc, enabled_commands: int = 40,
                     timeout: float = 30.0, since: int = 0) -> int:
        """Wait until the observer has seen ``enabled_commands`` AmpCommands with Enable=1 (among
        its frames from index ``since`` on), or the driver has ended.

        Bring-up sends only a few enabling commands, so 40 (0.2 s at 200 Hz) means the control
        loop is running.
        """

        def enough(frames: list[Seen]) -> Seen | None:
            enabled = [f for f in frames[since:] if is_enabled_command(f)]
            if len(enabled) >= enabled_commands:
                return enabled[-1]
            return frames[-1] if frames and not driver.alive() else None  # it ended: stop waiting

        observer.wait_for(enough, timeout)
        if sum(1 for f in observer.snapshot()[since:] if is_enabled_command(f)) < enabled_commands:
            raise AssertionError(f"the run did not start within {timeout} s "
                                 f"(observer error: {observer.error!r})\n{driver.output()}")
        return sum(1 for f in observer.snapshot() if is_enabled_command(f))

    def start_running_driver(self, bus: str, observer: Observer, *args: str, attempts: int = 3) -> Proc:
        """A driver whose control loop runs (:meth:`wait_running`); a driver that a busy machine's
        timing stops first (the stop says so: :func:`machine_timing_stop`) is started again, at
        most ``attempts`` times."""
        for attempt in range(attempts):
            driver = self.start_driver(bus, *args)
            try:
                self.wait_running(observer, driver, since=len(observer.snapshot()))
            except AssertionError:
                if driver.alive() or machine_timing_stop(driver.output()) is None or attempt == attempts - 1:
                    raise
                continue
            return driver
        raise AssertionError("unreachable")

    def kill_driver_midrun(self, observer: Observer, driver: Proc, emergency_timeout: float = 5.0
                           ) -> KillOutcome:
        """SIGKILL the running driver; return the last command, the Emergency and a probe status."""
        assert driver.alive(), f"the driver ended before it was killed\n{driver.output()}"
        enabled = sum(1 for f in observer.snapshot() if is_enabled_command(f))
        driver.kill(signal.SIGKILL)
        driver.wait(timeout=10.0)
        assert driver.popen.returncode == -signal.SIGKILL, driver.popen.returncode

        def emergency_after_last_command(frames: list[Seen]) -> Seen | None:
            last_cmd = max((i for i, f in enumerate(frames) if isinstance(f.payload, AmpCommand)), default=-1)
            for f in frames[last_cmd + 1:]:
                if isinstance(f.payload, Emergency) and f.payload.active:
                    return f
            return None

        emergency = observer.wait_for(emergency_after_last_command, emergency_timeout)
        frames = observer.snapshot()
        commands = [f for f in frames if isinstance(f.payload, AmpCommand)]
        assert emergency is not None, (
            f"no Emergency within {emergency_timeout} s of the kill; last frames: "
            f"{[(hex(f.msg.arbitration_id), f.payload) for f in frames[-8:]]}")
        last_command = [f for f in commands if f.timestamp <= emergency.timestamp][-1]
        assert last_command.payload.enable, "the killed driver's last command must still have enabled torque"

        probe, sent = observer.probe_status()
        assert probe is not None, f"the amplifier did not answer {sent} Syncs of the observer"
        return KillOutcome(enabled, last_command, emergency, probe, sent)


@pytest.fixture
def crossprocess(processes: Processes) -> CrossProcess:
    return CrossProcess(processes)


@pytest.fixture
def realtime_config():
    """The shipped config with :data:`REALTIME_OVERRIDES` (for in-process wall-clock runs)."""
    return load_config(overrides=REALTIME_OVERRIDES)


def feedback_echoes(bus: can.BusABC, endpoint: Endpoint, want: int, keep_going: Callable[[], bool],
                    poll: float = 0.1) -> set[int]:
    """Send Syncs on ``bus`` until ``want`` distinct EncoderFeedback SyncEchoes came back or
    ``keep_going()`` is False; return the echoes (a host's minimal "is the rig answering" loop)."""
    got: set[int] = set()
    k = 0
    while len(got) < want and keep_going():
        bus.send(endpoint.make(Sync(k)))
        k += 1
        m = bus.recv(timeout=poll)
        while m is not None:
            r = endpoint.codec.decode(m)
            if isinstance(r, Received) and isinstance(r.payload, EncoderFeedback):
                got.add(r.payload.sync_echo)
            m = bus.recv(timeout=0)
    return got
