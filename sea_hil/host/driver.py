"""The host driver: bring-up, the control loop, the stall watchdog, shutdown.

This is the imperative shell around the pure core (controller, supervisor).  It
talks to the rig only through a ``can.BusABC`` and the typed protocol, so the
same code drives the in-process virtual rig (lockstep or real time), a virtual
rig in another process (``remote``), or real hardware on SocketCAN, PCAN, ....

One cycle (see docs/architecture.md)::

    sleep to t0 + k*period -> Sync(k) -> collect EncoderFeedback(k), AmpStatus(k)
    until the feedback deadline -> controller.step -> supervisor.step -> AmpCommand(k)
    -> hand frames and records to the log queue

Nothing on this path touches the disk, blocks beyond the feedback deadline or
formats log strings; frames and records go to :class:`McapLogger`'s queue.
"""

from __future__ import annotations

import contextlib
import threading
import time
from array import array
from collections.abc import Callable
from dataclasses import dataclass, field

import can
import numpy as np

from sea_hil.config.model import Config
from sea_hil.control.controller import ControlOutput, SafetyController, Sample
from sea_hil.control.reference import REGULATION, Reference
from sea_hil.errors import BringupError
from sea_hil.host.clock import LockstepClock, RealTimeClock, RealtimeSettings
from sea_hil.log.contract import Logger
from sea_hil.protocol.codec import Codec, Endpoint
from sea_hil.protocol.frames import (
    Ack,
    AckedMessage,
    AckResult,
    AmpCommand,
    AmpState,
    AmpStatus,
    Configure,
    Emergency,
    EncoderFeedback,
    FaultReset,
    Heartbeat,
    Node,
    NodeState,
    Payload,
    Received,
    Rejected,
    Sync,
)
from sea_hil.protocol.units import CountUnwrapper, EncoderScale
from sea_hil.safety.supervisor import NORMAL_REASONS, Decision, Observation, Reason, State, Supervisor

#: Nodes whose heartbeats the host consumes.
WATCHED_NODES = (Node.ENCODER, Node.AMPLIFIER)


@dataclass(frozen=True, slots=True)
class CycleTiming:
    """Timing of one cycle in s: ``scheduled`` is clock time, the rest relative to it.

    ``compute`` is CPU time from feedback to command (the clock's ``perf``: perf_counter, real
    even in lockstep, except in a reproducible lockstep log, where it is 0); ``overrun`` means
    the command went out after the next cycle was due.
    """

    cycle: int
    scheduled: float
    lateness: float
    feedback_arrival: float  # NaN when feedback was missing
    compute: float
    send: float
    overrun: bool
    missed_feedback: bool


@dataclass(frozen=True, slots=True)
class SupervisorRecord:
    """Supervisor state for the log (/safety/supervisor)."""

    t: float
    state: str
    reason_code: int
    reason: str
    reason_text: str
    stop_category: int | None  # None while no stop is in progress
    changed: bool


@dataclass
class RunSummary:
    """What a run did; returned by :meth:`Driver.run`."""

    cycles: int = 0
    final_state: str = ""
    reason: str = ""
    reason_text: str = ""
    stop_category: int | None = None
    fault: bool = False
    overruns: int = 0
    missed_feedback: int = 0
    rejected_frames: dict[str, int] = field(default_factory=dict)
    lateness: dict[str, float] = field(default_factory=dict)
    compute: dict[str, float] = field(default_factory=dict)
    peaks: dict[str, float] = field(default_factory=dict)
    realtime_report: list[str] = field(default_factory=list)
    transitions: list[tuple[float, str, str, str]] = field(default_factory=list)


def percentiles(values: array | np.ndarray) -> dict[str, float]:
    """p50/p99/p99.9/max of a series (s); empty -> {}."""
    data = np.asarray(values, dtype=float)
    if data.size == 0:
        return {}
    p50, p99, p999 = np.percentile(data, [50, 99, 99.9])
    return {"p50": float(p50), "p99": float(p99), "p99.9": float(p999), "max": float(data.max())}


class StallWatchdog:
    """Independent thread: disables the amplifier itself when the control thread stops feeding it."""

    def __init__(self, timeout: float, disable: Callable[[], None],
                 on_trip: Callable[[float], None] | None = None) -> None:
        self.timeout = timeout
        self._disable = disable
        self._on_trip = on_trip
        self._last = time.monotonic()
        self._armed = False
        self._stop = threading.Event()
        self.tripped = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="sea-hil-stall-watchdog", daemon=True)

    def start(self) -> None:
        self._last = time.monotonic()
        self._armed = True
        self._thread.start()

    def feed(self) -> None:
        """Called by the control thread once per cycle."""
        self._last = time.monotonic()

    def disarm(self) -> None:
        self._armed = False

    def stop(self) -> None:
        self._armed = False
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=1.0)

    def _loop(self) -> None:
        poll = self.timeout / 5.0
        while not self._stop.wait(poll):
            age = time.monotonic() - self._last
            if self._armed and age > self.timeout and not self.tripped.is_set():
                self.tripped.set()
                self._disable()
                if self._on_trip is not None:
                    self._on_trip(age)


class Driver:
    """Host side of one axis on any python-can bus.

    ``clock`` is a :class:`LockstepClock` (simulated time; an in-process rig
    registers its pump on it) or a :class:`RealTimeClock`.  ``pump`` is called
    after every frame the host sends (lockstep only: the in-process rig's
    ``pump``), so replies are on the bus when the host looks for them.
    """

    def __init__(self, bus: can.BusABC, config: Config, *, clock: LockstepClock | RealTimeClock,
                 pump: Callable[[], object] | None = None, logger: Logger | None = None,
                 reference: Callable[[float], Reference] | None = None, channel: str = "",
                 realtime: RealtimeSettings | None = None) -> None:
        self.bus = bus
        self.config = config
        self.clock = clock
        self.lockstep = clock.lockstep
        self.pump = pump or (lambda: None)
        self.logger = logger
        self.reference = reference or (lambda t: REGULATION)
        self.channel = channel
        self.realtime = realtime or RealtimeSettings(freeze_gc=not self.lockstep)
        self.period = config.rig.period
        self.codec = Codec(axis=config.rig.bus.axis)
        self.endpoint = Endpoint(self.codec)
        self.scale = EncoderScale.from_rig(config.rig)
        self.heartbeat_period = self.codec.heartbeat_period(Node.HOST)  # s, the host's own
        self.controller = SafetyController(config)
        # the watched nodes' heartbeat period sets the supervisor's heartbeat timeout
        self.supervisor = Supervisor(config, max(self.codec.heartbeat_period(n) for n in WATCHED_NODES))
        self.motor_unwrap = CountUnwrapper(self.codec.counts_modulo)
        self.load_unwrap = CountUnwrapper(self.codec.counts_modulo)
        self._send_lock = threading.Lock()
        self._shut_down = False  # set by shutdown(): no AmpCommand may enable the amplifier after it
        self._id_feedback = self.codec.frame_id("EncoderFeedback")
        self._id_status = self.codec.frame_id("AmpStatus")
        self.last_heartbeat: dict[Node, float] = {}
        self.node_versions: dict[Node, tuple[int, int]] = {}
        self.node_states: dict[Node, NodeState] = {}
        self.last_status: AmpStatus | None = None
        self.last_ack: Ack | None = None
        self._emergency = ""
        self._bus_error = ""
        self._bus_passive = False
        self._rejected_baseline = 0
        self.rejected_frames: dict[str, int] = {}
        self._next_heartbeat = 0.0
        self._host_state = NodeState.BOOT
        self._t0 = 0.0
        self._cycle = 0
        self._echo = 0  # SyncEcho expected from the replies to the current Sync
        self.stall: StallWatchdog | None = None
        self.last_output: ControlOutput | None = None
        self.realtime_report: list[str] = []  # what the real-time settings did (real time only)
        self._command_latency = 0.0  # s after its sample at which the last command was sent
        self._set_filters()

    # ------------------------------------------------------------------ bus plumbing

    def _set_filters(self) -> None:
        rig_ids = [self.codec.frame_id(m.name) for m in self.codec.db.messages if "HOST" not in m.senders]
        # Filtering is an optimisation (in hardware where the interface supports it);
        # decode() rejects foreign frames anyway.
        with contextlib.suppress(NotImplementedError, can.CanError):
            self.bus.set_filters([{"can_id": i, "can_mask": 0x7FF, "extended": False} for i in rig_ids])

    def _now_ns(self) -> int:
        return self.clock.wall_ns()

    def send(self, payload: Payload) -> can.Message | None:
        """Encode with the next alive counter, send, log; a send failure is a bus error.

        Once the amplifier was disabled for good (:meth:`shutdown`, or the stall watchdog), no
        AmpCommand can enable it again: such a command goes out as a disable.
        """
        with self._send_lock:
            if isinstance(payload, AmpCommand) and payload.enable and self._torque_latched_off():
                payload = AmpCommand(current=0.0, enable=False, sync_echo=payload.sync_echo)
            msg = self.endpoint.make(payload, timestamp=self.clock.now() if self.lockstep else 0.0)
            try:
                self.bus.send(msg, timeout=self.period)
            except can.CanError as exc:
                self._bus_error = f"send of {type(payload).__name__} failed: {exc}"
                return None
        if self.logger is not None:
            self.logger.log_frame("tx", msg, self._now_ns(), channel=self.channel)
        self.pump()
        return msg

    def _torque_latched_off(self) -> bool:
        return self._shut_down or (self.stall is not None and self.stall.tripped.is_set())

    def _send_disable_from_watchdog(self) -> None:
        """Stall watchdog path: disable without waiting long on a stalled control thread's lock.

        The alive counter comes from the same thread-safe counter source as the control thread's,
        so the amplifier never sees this disable as a repeated frame.
        """
        got = self._send_lock.acquire(timeout=self.period)
        msg = self.endpoint.make(AmpCommand(current=0.0, enable=False, sync_echo=self._cycle))
        try:
            self.bus.send(msg, timeout=self.period)
        except can.CanError as exc:
            self._bus_error = f"stall watchdog could not send the disable: {exc}"
        finally:
            if got:
                self._send_lock.release()
        if self.logger is not None:
            self.logger.log_frame("tx", msg, self._now_ns(), channel=self.channel)

    def _handle(self, msg: can.Message) -> Received | None:
        """Check one received frame, update node bookkeeping, log it; return it if valid."""
        now = self.clock.now()
        if msg.is_error_frame:
            self._bus_error = "error frame received"
        result = self.endpoint.receive(msg)
        if isinstance(result, Rejected):
            key = result.reason.value
            self.rejected_frames[key] = self.rejected_frames.get(key, 0) + 1
            if self.logger is not None:
                self.logger.log_frame("rx", msg, self._now_ns(), channel=self.channel, e2e=key)
            return None
        if self.logger is not None:
            verdict = self.endpoint.last_verdict
            self.logger.log_frame("rx", msg, self._now_ns(), channel=self.channel,
                                  e2e=verdict.value if verdict else "ok")
        payload = result.payload
        if isinstance(payload, Heartbeat):
            self.last_heartbeat[payload.node] = now
            self.node_versions[payload.node] = (payload.version_major, payload.version_minor)
            self.node_states[payload.node] = payload.state
        elif isinstance(payload, AmpStatus):
            self.last_status = payload
        elif isinstance(payload, Ack):
            self.last_ack = payload
        elif isinstance(payload, Emergency) and payload.active:
            self._emergency = (f"emergency from {payload.node.name}: {payload.error_code.name} "
                               f"(faults {payload.faults!r})")
        return result

    def _drain(self, until: float, want: Callable[[Received], bool] | None = None) -> Received | None:
        """Receive frames until ``until`` (clock time) or until ``want`` accepts one."""
        while True:
            remaining = until - self.clock.now()
            if self.lockstep:
                msg = self.bus.recv(timeout=0.0)
                if msg is None:
                    if remaining <= 0:
                        return None
                    self.clock.sleep_until(min(until, self.clock.now() + self.period / 5))
                    continue
            else:
                msg = self.bus.recv(timeout=max(remaining, 0.0))
                if msg is None:
                    return None
            got = self._handle(msg)
            if got is not None and want is not None and want(got):
                return got
            if remaining <= 0 and not self.lockstep:
                return None

    def _since_bringup(self) -> float:
        """The supervisor's time base: s since bring-up started (its transitions are in it)."""
        return self.clock.now() - self._t0

    def _answers_this_sync(self, r: Received) -> bool:
        """A fresh reply to the current Sync: feedback or status whose SyncEcho is ``_echo``."""
        p = r.payload
        return isinstance(p, (EncoderFeedback, AmpStatus)) and p.sync_echo == self._echo

    def _host_heartbeat(self, force: bool = False) -> None:
        now = self.clock.now()
        if force or now >= self._next_heartbeat:
            major, minor = self.codec.version
            self.send(Heartbeat(Node.HOST, self._host_state, major, minor, now - self._t0))
            self._next_heartbeat = now + self.heartbeat_period

    # --------------------------------------------------------------------- bring-up

    def _wait_for(self, what: str, node: Node, frame: str, pred: Callable[[Received], bool],
                  timeout: float, resend: Callable[[], object] | None = None) -> Received:
        start = self.clock.now()
        deadline = start + timeout
        next_resend = start
        while self.clock.now() < deadline:
            if resend is not None and self.clock.now() >= next_resend:
                resend()
                next_resend = self.clock.now() + self.heartbeat_period
            self._host_heartbeat()
            got = self._drain(min(deadline, self.clock.now() + self.heartbeat_period / 2), pred)
            if got is not None:
                return got
        raise BringupError(
            f"{node.name} did not answer: expected {frame} (frame ID 0x{self.codec.frame_id(frame):03X}) "
            f"for {what}; waited {self.clock.now() - start:.3f} s on {self.channel or 'the bus'}")

    def bring_up(self) -> None:
        """Heartbeats, versions, configure + ack, reset latched faults, encoders on Sync, enable."""
        cfg = self.config
        timeout = cfg.supervisor.bringup_timeout
        self._t0 = self.clock.now()
        self._event("INFO", self.supervisor.start_bringup(0.0).text)
        self._log_supervisor(True)
        self._host_state = NodeState.PREOP
        major, _minor = self.codec.version
        for node, name in ((Node.ENCODER, "HeartbeatEncoder"), (Node.AMPLIFIER, "HeartbeatAmplifier")):
            if node not in self.last_heartbeat:
                self._wait_for("its heartbeat", node, name,
                               lambda r, n=node: isinstance(r.payload, Heartbeat) and r.payload.node is n,
                               timeout)
            version = self.node_versions[node]
            if version[0] != major:
                raise BringupError(
                    f"{node.name} speaks protocol {version[0]}.{version[1]}, host speaks "
                    f"{major}.{self.codec.version[1]}: major versions must match (PROTOCOL.md, versioning)")
        self._event("INFO", f"heartbeats OK: encoder {self.node_versions[Node.ENCODER]}, "
                            f"amplifier {self.node_versions[Node.AMPLIFIER]}")

        # The amplifier accepts Configure only when DISABLED: make sure it is. A fault latched before
        # this run (e.g. COMMAND_TIMEOUT / HOST_HEARTBEAT_LOST after a previous host process died)
        # keeps it in FAULT, where Configure is refused with WRONG_STATE: reset such faults first.
        self.send(AmpCommand(current=0.0, enable=False))
        status = self._sync_until_fresh(timeout)
        if status.faults:
            self._reset_latched_faults(status, timeout)
        amp = cfg.rig.amplifier
        configure = Configure(command_timeout=amp.command_timeout, current_limit=amp.current_limit,
                              host_heartbeat_timeout=amp.host_heartbeat_timeout)
        # An Ack BAD_E2E is not an answer to wait for: the amplifier rejected that frame's alive
        # counter (after a host restart its counter monitor still holds the previous host's last
        # counter, so Configure with counter 0 can be "repeated"); the resend every heartbeat period
        # carries the next counter, which it accepts (PROTOCOL.md sections 3 and 7).
        ack = self._wait_for(
            "Configure", Node.AMPLIFIER, "Ack",
            lambda r: isinstance(r.payload, Ack) and r.payload.acked is AckedMessage.CONFIGURE
            and r.payload.result is not AckResult.BAD_E2E,
            timeout, resend=lambda: self.send(configure))
        assert isinstance(ack.payload, Ack)
        if ack.payload.result is not AckResult.ACCEPTED:
            raise BringupError(f"AMPLIFIER refused Configure {configure}: {ack.payload.result.name}")
        self._event("INFO", f"amplifier configured: command_timeout {amp.command_timeout} s, "
                            f"current_limit {amp.current_limit} A")

        status = self._sync_until_fresh(timeout)
        if status.faults:
            status = self._reset_latched_faults(status, timeout)
        self._rejected_baseline = status.rejected_commands
        self._event("INFO", "encoders answer Sync")

        if not self.lockstep:
            # Process-wide settings now, while the amplifier is still disabled: a full garbage
            # collection (~15-30 ms) between enabling and the first cycle is longer than the
            # amplifier's command timeout (20 ms), which would then fault before cycle 1.
            self.realtime_report = self.realtime.prepare()
        # Enable: zero current with Enable=1, until AmpStatus says ENABLED.
        deadline = self.clock.now() + timeout
        while True:
            self.send(AmpCommand(current=0.0, enable=True, sync_echo=self._cycle))
            status = self._sync_until_fresh(timeout)
            if status.state is AmpState.ENABLED:
                break
            if status.state is AmpState.FAULT or self.clock.now() > deadline:
                raise BringupError(f"AMPLIFIER did not enable: state {status.state.name}, "
                                   f"faults {status.faults!r} (AmpStatus 0x{self._id_status:03X})")
        self._host_state = NodeState.OPERATIONAL
        self._event("INFO", self.supervisor.bringup_complete(self._since_bringup()).text)
        self._log_supervisor(True)

    def _reset_latched_faults(self, status: AmpStatus, timeout: float) -> AmpStatus:
        """FaultReset until ACCEPTED (or the bring-up timeout); return a fresh status afterwards.

        Each attempt is preceded by a disabling AmpCommand, so a latched COMMAND_TIMEOUT's cause is
        gone ("a valid AmpCommand within CommandTimeout", PROTOCOL.md section 7). BAD_E2E (alive
        counter of a previous host) and CAUSE_ACTIVE (e.g. the first HeartbeatHost of this run was
        rejected for its counter) are retried with the next counters until the timeout.
        """
        self._event("WARNING", f"amplifier has latched faults {status.faults!r} from before this run; "
                               "sending FaultReset as part of bring-up")
        results: list[AckResult] = []

        def resend() -> None:
            self.send(AmpCommand(current=0.0, enable=False, sync_echo=self._cycle))
            self.send(FaultReset())

        def accepted(r: Received) -> bool:
            if isinstance(r.payload, Ack) and r.payload.acked is AckedMessage.FAULT_RESET:
                results.append(r.payload.result)
                return r.payload.result is AckResult.ACCEPTED
            return False

        try:
            self._wait_for("FaultReset", Node.AMPLIFIER, "Ack", accepted, timeout, resend=resend)
        except BringupError:
            if results:
                raise BringupError(f"AMPLIFIER refused FaultReset: {results[-1].name} "
                                   f"(faults {status.faults!r})") from None
            raise
        return self._sync_until_fresh(timeout)

    def _sync_until_fresh(self, timeout: float) -> AmpStatus:
        """Send Sync until both EncoderFeedback and AmpStatus of that Sync arrive; return the status."""
        start = self.clock.now()
        while self.clock.now() - start < timeout:
            self._cycle += 1
            echo = self.codec.sync_echo(self._cycle)
            self.send(Sync(self._cycle))
            got_fb = got_st = None
            end = self.clock.now() + self.period
            while (got_fb is None or got_st is None) and self.clock.now() < end:
                self._echo = echo
                r = self._drain(end, self._answers_this_sync)
                if r is None:
                    break
                if isinstance(r.payload, EncoderFeedback):
                    got_fb = r.payload
                else:
                    got_st = r.payload
            self.clock.sleep_until(end)
            self._host_heartbeat()
            if got_fb is not None and got_st is not None:
                self.motor_unwrap.update(got_fb.motor_counts)
                self.load_unwrap.update(got_fb.load_counts)
                return got_st
        missing = "EncoderFeedback" if self.last_status is not None else "EncoderFeedback/AmpStatus"
        node = Node.ENCODER if self.last_status is not None else Node.AMPLIFIER
        raise BringupError(
            f"{node.name} did not answer Sync: expected {missing} (frame IDs 0x{self._id_feedback:03X}, "
            f"0x{self._id_status:03X}) with SyncEcho of the Sync; waited {self.clock.now() - start:.3f} s")

    # ------------------------------------------------------------------------- loop

    def run(self, duration: float | None = None, stop: threading.Event | None = None) -> RunSummary:
        """Run the control loop until ``duration`` (s of clock time), ``stop``, or a safety stop."""
        summary = RunSummary()
        cfg = self.config
        period = self.period
        deadline_frac = cfg.supervisor.feedback_deadline
        n_max = None if duration is None else max(1, round(duration / period))
        lateness = array("d")
        compute = array("d")
        if not self.lockstep:
            self.realtime_report = self.realtime_report + self.realtime.apply_to_thread()
            summary.realtime_report = self.realtime_report
            for line in summary.realtime_report:
                self._event("INFO", f"real-time: {line}")
            if self.stall is not None:
                self.stall.stop()  # a watchdog of an earlier run() of this driver
            self.stall = StallWatchdog(cfg.supervisor.stall_timeout_periods * period,
                                       self._send_disable_from_watchdog, self._on_stall)
            self.stall.start()
            # Hold (zero current, enabled) so the amplifier's command watchdog restarts here: the
            # first cycle's command follows within ~1.5 periods, not bring-up + set-up + a period.
            self.send(AmpCommand(current=0.0, enable=True, sync_echo=self._cycle))
        peak_e = peak_p = peak_tau = peak_i = 0.0
        decision = Decision(self.supervisor.state, self.supervisor.reason, self.supervisor.text, None,
                            True, False, False)
        t_start = self.clock.now() + period
        k = 0
        last_sup_log = -1.0
        last_bus_check = -1.0
        overrun = False
        try:
            while True:
                if self.supervisor.state is State.SAFE:
                    break
                if stop is not None and stop.is_set():
                    decision = self.supervisor.trip(self._since_bringup(), Reason.USER_STOP, "stop requested")
                    self._log_supervisor(True)
                    self._command(decision, None)
                    break
                if n_max is not None and k >= n_max and self.supervisor.state is State.RUNNING:
                    decision = self.supervisor.trip(self._since_bringup(), Reason.END_OF_RUN, "end of run")
                    self._log_supervisor(True)
                    self._command(decision, None)
                    break
                scheduled = t_start + k * period
                self.clock.sleep_until(scheduled)
                woke = self.clock.now()
                self._cycle += 1
                echo = self.codec.sync_echo(self._cycle)
                self._echo = echo
                self.send(Sync(self._cycle))
                t_sync = self.clock.now()  # the nodes sample on Sync: this cycle's sample instant
                fb: EncoderFeedback | None = None
                st: AmpStatus | None = None
                arrival = float("nan")
                fb_deadline = scheduled + deadline_frac * period
                while fb is None or st is None:
                    r = self._drain(fb_deadline, self._answers_this_sync)
                    if r is None:
                        break
                    if isinstance(r.payload, EncoderFeedback):
                        fb = r.payload
                        arrival = self.clock.now() - scheduled
                    else:
                        st = r.payload
                t_compute = self.clock.perf()
                output, obs = self._step(t_sync - t_start, t_sync - self._t0, fb, st, decision, overrun)
                decision = self.supervisor.step(obs)
                self._command(decision, output)
                compute_s = self.clock.perf() - t_compute
                t_sent = self.clock.now()
                # When this command takes effect, as seen from this cycle's sample (the lockstep
                # rig applies it from the start of the next period).
                self._command_latency = 0.0 if self.lockstep else t_sent - t_sync
                self._host_heartbeat()
                if self.stall is not None:
                    self.stall.feed()
                overrun = (t_sent - scheduled) > period
                timing = CycleTiming(self._cycle, scheduled, woke - scheduled, arrival, compute_s,
                                     t_sent - scheduled, overrun, fb is None)
                lateness.append(woke - scheduled)
                compute.append(compute_s)
                summary.overruns += overrun
                summary.missed_feedback += fb is None
                # running peaks, without building anything per cycle
                if output.E_p > peak_e:
                    peak_e = output.E_p
                if output.P_act > peak_p:
                    peak_p = output.P_act
                if abs(output.tau) > peak_tau:
                    peak_tau = abs(output.tau)
                if abs(output.current) > peak_i:
                    peak_i = abs(output.current)
                self.last_output = output
                if self.logger is not None:
                    now_ns = self._now_ns()
                    self.logger.log("/sea/state", now_ns, output)
                    self.logger.log("/safety/impedance", now_ns, output)
                    self.logger.log("/safety/energy", now_ns, output)
                    self.logger.log("/loop/timing", now_ns, timing)
                    if decision.changed or woke - last_sup_log >= 1.0:
                        self._log_supervisor(decision.changed)
                        last_sup_log = woke
                if woke - last_bus_check >= 1.0:
                    self._check_bus_state()
                    last_bus_check = woke
                if decision.changed:
                    level = "INFO" if self.supervisor.reason in NORMAL_REASONS else "WARNING"
                    self._event(level, f"supervisor -> {decision.state.value}: "
                                       f"{decision.reason.name}: {decision.text}")
                k += 1
            self._observe_after_stop(t_start + k * period)
        except BaseException as exc:
            # Torque off from the control thread itself, at once, and say why in the log.
            decision = self.supervisor.trip(self._since_bringup(), Reason.EXCEPTION,
                                            f"control loop failed: {exc!r}")
            self._command(decision, None)
            self._log_supervisor(True)
            self._event("FATAL", f"control loop failed: {exc!r}")
            raise
        finally:
            if self.stall is not None:
                self.stall.disarm()
        summary.cycles = k
        summary.final_state = self.supervisor.state.value
        summary.reason = self.supervisor.reason.name
        summary.reason_text = self.supervisor.text
        summary.stop_category = self.supervisor.stop_category
        summary.fault = self.supervisor.reason not in NORMAL_REASONS
        summary.rejected_frames = dict(self.rejected_frames)
        summary.lateness = percentiles(lateness)
        summary.compute = percentiles(compute)
        summary.peaks = {"E_p": peak_e, "P_act": peak_p, "tau": peak_tau, "current": peak_i}
        summary.transitions = [(t, s.value, r.name, txt) for t, s, r, txt in self.supervisor.transitions]
        return summary

    def _check_bus_state(self) -> None:
        """Error-passive is logged; bus-off (ERROR) is a bus error (where the interface reports it)."""
        try:
            state = self.bus.state
        except (NotImplementedError, can.CanError):
            return
        if state is can.BusState.ERROR:
            self._bus_error = "CAN controller reports bus-off / error state"
        elif state is can.BusState.PASSIVE and not self._bus_passive:
            self._bus_passive = True
            self._event("WARNING", "CAN controller is error-passive (many bus errors)")

    def _observe_after_stop(self, t_next: float) -> None:
        """Keep the cycle going with torque off for ``post_stop_observation`` s (frames logged)."""
        period = self.period
        n = round(self.config.supervisor.post_stop_observation / period)
        for i in range(n):
            scheduled = t_next + i * period
            self.clock.sleep_until(scheduled)
            self._cycle += 1
            self.send(Sync(self._cycle))
            self._drain(scheduled + self.config.supervisor.feedback_deadline * period)
            self.send(AmpCommand(current=0.0, enable=False, sync_echo=self._cycle))
            self._host_heartbeat()
            if self.stall is not None:
                self.stall.feed()

    def _step(self, t: float, t_bringup: float, fb: EncoderFeedback | None, st: AmpStatus | None,
              decision: Decision, overrun: bool) -> tuple[ControlOutput, Observation]:
        """Controller and observation for one cycle (pure core calls).

        ``t``: the sample instant in s since the loop started (the reference trajectory's time);
        ``t_bringup``: the same instant in the supervisor's time base (s since bring-up started).
        """
        if fb is not None:
            motor = self.motor_unwrap.update(fb.motor_counts)
            load = self.load_unwrap.update(fb.load_counts)
        else:
            motor, load = self.motor_unwrap.value, self.load_unwrap.value
        sample = Sample(t=t, motor_counts=motor, load_counts=load, valid=fb is not None,
                        reference=self.reference(t), latency=self._command_latency)
        output = self.controller.step(sample, stop=decision.dissipative_stop)
        now = self.clock.now()
        hb_node, hb_age = "", 0.0
        for node in WATCHED_NODES:
            age = now - self.last_heartbeat.get(node, self._t0)
            if age > hb_age:
                hb_node, hb_age = node.name, age
        rejected_delta = 0
        if st is not None:
            rejected_delta = (st.rejected_commands - self._rejected_baseline) % self.codec.rejected_modulo
            self._rejected_baseline = st.rejected_commands
        obs = Observation(
            t=t_bringup, feedback_ok=fb is not None,
            encoder_error=fb is not None and (fb.motor_error or fb.load_error),
            q=self.scale.q(load), theta=self.scale.theta(motor), tau=output.tau,
            tau_m_applied=output.tau_m_applied,
            heartbeat_age=hb_age, heartbeat_node=hb_node,
            amp_fault=st is not None and st.state is AmpState.FAULT,
            amp_enabled=st is None or st.state is AmpState.ENABLED,
            amp_status_ok=st is not None,
            rejected_commands_delta=rejected_delta,
            emergency=self._emergency, bus_error=self._bus_error,
            overrun=overrun, E_p=output.E_p, P_act=output.P_act, active=output.active,
            stalled=self.stall is not None and self.stall.tripped.is_set())
        return output, obs

    def _command(self, decision: Decision, output: ControlOutput | None) -> None:
        if decision.torque_enabled and output is not None:
            self.send(AmpCommand(current=output.current, enable=True, sync_echo=self._cycle))
        else:
            self.send(AmpCommand(current=0.0, enable=False, sync_echo=self._cycle))

    def _on_stall(self, age: float) -> None:
        if self.logger is not None:
            self.logger.event(self._now_ns(), "ERROR",
                              f"stall watchdog: control thread not fed for {age * 1e3:.1f} ms; "
                              "amplifier disabled by the watchdog thread")

    # --------------------------------------------------------------------- shutdown

    def shutdown(self) -> None:
        """Disable the amplifier for good (a control thread still running cannot re-enable it),
        stop the watchdog thread, undo the real-time settings. The caller closes the bus."""
        with self._send_lock:
            self._shut_down = True
        try:
            self.send(AmpCommand(current=0.0, enable=False, sync_echo=self._cycle))
            self._host_state = NodeState.PREOP
            self._host_heartbeat(force=True)
        finally:
            if self.stall is not None:
                self.stall.stop()
            if not self.lockstep:
                self.realtime.restore()

    # ---------------------------------------------------------------------- logging

    def _event(self, level: str, text: str) -> None:
        if self.logger is not None:
            self.logger.event(self._now_ns(), level, text)

    def _log_supervisor(self, changed: bool) -> None:
        if self.logger is None:
            return
        sup = self.supervisor
        self.logger.log("/safety/supervisor", self._now_ns(), SupervisorRecord(
            t=self.clock.now() - self._t0, state=sup.state.value, reason_code=int(sup.reason),
            reason=sup.reason.name, reason_text=sup.text,
            stop_category=sup.stop_category, changed=changed))
