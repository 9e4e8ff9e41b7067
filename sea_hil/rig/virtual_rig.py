"""The virtual rig: encoder and amplifier firmware on a ``can.BusABC``, around :class:`Plant`.

The two nodes speak only DBC frames through :class:`sea_hil.protocol.Codec`. This docstring is
the firmware's behaviour as implemented (for ``firmware_protocol/PROTOCOL.md``):

Receiving. Every host frame is checked for length, E2E CRC and alive counter (``Endpoint``,
max counter advance 3). Only a valid, fresh frame is acted on; a rejected AmpCommand (bad CRC,
repeated or out-of-sequence counter, undecodable) is counted in ``AmpStatus.RejectedCommands``
(mod 256) and does NOT feed the command watchdog. ``AmpCommand.SyncEcho`` is not checked.

Sync. On each valid Sync the plant advances (lockstep: exactly one control period, except on
the very first Sync, which samples t = 0; real time: the plant runs continuously), the
watchdogs are evaluated, then the encoder node answers ``EncoderFeedback`` (counts = floor of the
true angle, ``protocol.EncoderScale``; SyncEcho = CycleCounter mod 256) and the amplifier node
``AmpStatus`` (state, actual current, latched faults, rejected-command count, SyncEcho, supply
voltage). An invalid Sync is ignored: no advance, no answer.

Amplifier states. DISABLED (power-on; current 0) -> ENABLED on a valid AmpCommand with Enable=1
and no latched fault; ENABLED -> DISABLED on Enable=0; any fault -> FAULT (power stage off: the
current is 0 at once). The current setpoint is clamped to the configured CurrentLimit (and the
hardware's ``amplifier.current_limit``), follows a first-order lag and is held (ZOH) until the
next valid command.

Watchdogs (evaluated on every frame and every pump, in ``clock()`` time):
* command watchdog, armed while ENABLED: no valid, fresh AmpCommand for ``CommandTimeout``
  (power-on default ``amplifier.command_timeout``) -> latch COMMAND_TIMEOUT;
* host heartbeat, armed from the first valid HeartbeatHost: none for ``HostHeartbeatTimeout``
  -> latch HOST_HEARTBEAT_LOST (in any state);
* overvelocity: |theta_dot| > ``amplifier.max_velocity`` -> OVERVELOCITY;
* overcurrent: |current| above the configured limit (only reachable by injection) -> OVERCURRENT.
Every fault edge (raised or cleared) sends ``Emergency`` (NodeId AMPLIFIER, ErrorCode of that
fault, FaultBits = all latched bits after the edge, Active).

Configure (valid): Ack ACCEPTED and applied only when DISABLED; WRONG_STATE otherwise;
OUT_OF_RANGE when CurrentLimit is 0 or above the hardware limit, or a timeout is outside its
DBC range. FaultReset (valid): each latched
fault whose cause is gone is cleared (command timeout: a valid AmpCommand arrived within the
timeout; host heartbeat: one arrived within its timeout; overvelocity: speed below the limit;
injected faults: when their injection window has ended); Ack ACCEPTED when none is left (state
DISABLED: the next Enable=1 command enables), CAUSE_ACTIVE otherwise (state stays FAULT). A
Configure or FaultReset with bad CRC or a stale counter gets Ack BAD_E2E (AckedCounter = the
frame's counter nibble).

Heartbeats. Both nodes send their heartbeat at the DBC's GenMsgCycleTime (first one at power-on
with state BOOT). Encoder: PREOP until the first valid Sync, then OPERATIONAL. Amplifier: PREOP
when DISABLED, OPERATIONAL when ENABLED, FAULT in FAULT. Uptime = clock() since power-on.
The amplifier sends ``EmergencyAmplifier`` frames; the emulated encoder board has no error
sources of its own, so it never sends ``EmergencyEncoder``.

Time. Lockstep (default): no thread; :meth:`VirtualRig.pump` handles every pending frame with
``recv(timeout=0)``, sends the replies and due heartbeats, and returns; the plant advances one
period per valid Sync, so runs are deterministic. Real time: :meth:`start` runs the same firmware
in a daemon thread against ``time.monotonic``; the plant advances in whole sub-steps to "now"
before each frame is handled, so commands take effect when they arrive.

Fault injection (:class:`sea_hil.scenario.FaultSpec`, from the scenario's schedule in plant time
or from :meth:`inject`): see ``docs/scenarios.md``. Every start/end of an injection and every
firmware event is reported through ``on_event(t, level, text)``.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import random
import threading
import time
from collections.abc import Callable

import can

from sea_hil.config.model import Config
from sea_hil.config.scenario import (
    AmplifierFaultCause,
    EncoderChannel,
    FaultKind,
    FaultNode,
    FaultSpec,
    Scenario,
)
from sea_hil.protocol.codec import Codec, Endpoint
from sea_hil.protocol.e2e import COUNTER_SIGNAL, CounterSource
from sea_hil.protocol.frames import (
    Ack,
    AckedMessage,
    AckResult,
    AmpCommand,
    AmpFault,
    AmpState,
    AmpStatus,
    Configure,
    Emergency,
    EncoderFeedback,
    ErrorCode,
    Heartbeat,
    Node,
    NodeState,
    Received,
    Rejected,
    Sync,
    dbc_name,
)
from sea_hil.rig.plant import EncoderModel, Plant, PlantState, Truth
from sea_hil.rig.world import World

#: bits of one classic 8-byte standard-ID frame without stuff bits (incl. 3 bits interframe space)
FRAME_BITS = 111

ERROR_CODES = {
    AmpFault.COMMAND_TIMEOUT: ErrorCode.COMMAND_TIMEOUT,
    AmpFault.BAD_E2E: ErrorCode.BAD_E2E,
    AmpFault.OVERCURRENT: ErrorCode.OVERCURRENT,
    AmpFault.OVERVELOCITY: ErrorCode.OVERVELOCITY,
    AmpFault.UNDERVOLTAGE: ErrorCode.UNDERVOLTAGE,
    AmpFault.OVERTEMPERATURE: ErrorCode.OVERTEMPERATURE,
    AmpFault.HOST_HEARTBEAT_LOST: ErrorCode.HOST_HEARTBEAT_LOST,
    AmpFault.INTERNAL: ErrorCode.INTERNAL,
}
_INJECTED_CAUSE = {
    AmplifierFaultCause.INTERNAL: AmpFault.INTERNAL,
    AmplifierFaultCause.OVERCURRENT: AmpFault.OVERCURRENT,
    AmplifierFaultCause.OVERTEMPERATURE: AmpFault.OVERTEMPERATURE,
    AmplifierFaultCause.UNDERVOLTAGE: AmpFault.UNDERVOLTAGE,
}
_TOLERANCE = 1e-9  # s, timer comparisons in simulated time


@dataclasses.dataclass
class _Injection:
    """A scheduled or injected fault and its run-time state."""

    spec: FaultSpec
    rng: random.Random
    started: bool = False
    ended: bool = False
    sent: int = 0  # babble frames sent
    babble_t0: float = 0.0
    hold: tuple[int, int] | None = None  # stuck encoder sample

    def applies_to(self, node: Node) -> bool:
        n = self.spec.node
        return n is FaultNode.ALL or (n is FaultNode.ENCODER) == (node is Node.ENCODER)


class VirtualRig:
    """Encoder + amplifier firmware emulation around the plant, on a python-can bus."""

    def __init__(self, bus: can.BusABC, config: Config, scenario: Scenario, *, lockstep: bool = True,
                 clock: Callable[[], float] | None = None,
                 on_truth: Callable[[Truth], None] | None = None,
                 on_event: Callable[[float, str, str], None] | None = None,
                 codec: Codec | None = None) -> None:
        rig = config.rig
        self.world = World(scenario.config, scenario.source)
        self.world.check(rig)
        self.bus = bus
        self.config = config
        self.scenario = scenario
        self.lockstep = lockstep
        self.codec = codec or Codec(axis=rig.bus.axis)
        self.plant = Plant(rig, rig.period)
        self.encoders = EncoderModel(rig)
        self.on_truth = on_truth
        self.on_event = on_event
        self.dt = rig.period
        self.state: PlantState = self.world.initial_state(rig)
        self.t = 0.0  # plant (scenario) time, s
        if clock is None:
            clock = (lambda: self.t) if lockstep else time.monotonic
        self.clock = clock
        self.truth: Truth | None = None
        # protocol
        self._rx = Endpoint(self.codec)
        self._tx = {Node.ENCODER: CounterSource(), Node.AMPLIFIER: CounterSource()}
        self._last_counter: dict[tuple[Node, str], int] = {}
        amp = rig.amplifier
        self._hb_period = self.codec.heartbeat_period(Node.ENCODER)  # both nodes share the DBC period
        # amplifier firmware state
        self.amp_state = AmpState.DISABLED
        self.faults = AmpFault.NONE
        self.rejected_commands = 0
        self.command_timeout = amp.command_timeout
        self.current_limit = amp.current_limit
        self.host_heartbeat_timeout = amp.host_heartbeat_timeout
        self.setpoint = 0.0  # A, last valid command (ZOH)
        self._last_command: float | None = None  # clock of the last valid AmpCommand
        self._last_host_hb: float | None = None
        self._synced = False
        self._injected_causes: dict[AmpFault, _Injection] = {}
        # heartbeats
        self._t_boot: float | None = None
        self._next_hb: float | None = None
        self._encoder_operational = False
        # fault injection
        self._injections: list[_Injection] = [self._make_injection(f) for f in scenario.faults]
        self._pending: collections.deque[_Injection] = collections.deque()
        self._delayed: collections.deque[tuple[float, can.Message]] = collections.deque()
        self._jump = {EncoderChannel.MOTOR: 0, EncoderChannel.LOAD: 0}
        self._last_sample = (0, 0)
        # real time
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._rt_plant_clock = 0.0

    # ------------------------------------------------------------------ public API

    def pump(self, timeout: float = 0.0) -> int:
        """Lockstep: handle every pending frame, send replies and due heartbeats; frames handled.

        ``timeout`` (s) is how long to wait for the first frame (0 = do not wait).
        """
        n = 0
        msg = self.bus.recv(timeout=timeout)
        while msg is not None:
            self._handle(msg, self.clock())
            n += 1
            msg = self.bus.recv(timeout=0)
        self._housekeeping(self.clock())
        return n

    def start(self) -> None:
        """Real time: run the firmware in a daemon thread against ``clock`` (time.monotonic)."""
        if self._thread is not None:
            raise RuntimeError("virtual rig already running")
        self._stop.clear()
        self._rt_plant_clock = self.clock()
        self._thread = threading.Thread(target=self._run, name="sea-hil-virtual-rig", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the real-time thread (joins it) and switch the amplifier off."""
        if self._thread is not None:
            self._stop.set()
            self._thread.join()
            self._thread = None
        self.shutdown()

    def shutdown(self) -> None:
        """Amplifier off: power stage disabled, current 0."""
        if self.amp_state is AmpState.ENABLED:
            self._event("info", "amplifier: disabled (shutdown)")
        if self.amp_state is not AmpState.FAULT:
            self.amp_state = AmpState.DISABLED
        self._cut_current()

    def inject(self, fault: FaultSpec) -> None:
        """Inject a fault from Python; it starts at ``max(fault.at, now)`` (plant time)."""
        self._pending.append(self._make_injection(fault))

    # ------------------------------------------------------------------ helpers

    def _make_injection(self, spec: FaultSpec) -> _Injection:
        return _Injection(spec=spec, rng=random.Random(spec.seed))

    def _event(self, level: str, text: str) -> None:
        if self.on_event is not None:
            self.on_event(self.t, level, text)

    def _cut_current(self) -> None:
        self.setpoint = 0.0
        if self.state.current != 0.0:
            self.state = dataclasses.replace(self.state, current=0.0)

    def _applied_command(self) -> float:
        return self.setpoint if self.amp_state is AmpState.ENABLED else 0.0

    def _advance_period(self) -> None:
        self.state = self.plant.step(self.state, self._applied_command(), self.world, self.t,
                                     self.current_limit)
        self.t += self.dt

    def _advance_realtime(self, now: float) -> None:
        """Whole sub-steps up to ``now`` (no matrix exponential in the loop)."""
        h = self.plant.h
        n = int((now - self._rt_plant_clock) / h)
        if n <= 0:
            return
        n = min(n, round(1.0 / h))  # never integrate more than 1 s in one go (stalled thread)
        self.state = self.plant.advance(self.state, self._applied_command(), self.world, self.t,
                                        n * h, self.current_limit)
        self.t += n * h
        self._rt_plant_clock += n * h
        if now - self._rt_plant_clock > 1.0:
            self._rt_plant_clock = now

    # ------------------------------------------------------------------ receive

    def _handle(self, msg: can.Message, now: float) -> None:
        if not self.lockstep:
            self._advance_realtime(now)
        result = self._rx.receive(msg)
        if isinstance(result, Rejected):
            self._rejected(result, msg)
            return
        name = result.name
        if name == "Sync":
            self._on_sync(result, now)
        elif name == "AmpCommand":
            self._on_command(result, now)
        elif name == "HeartbeatHost":
            self._last_host_hb = now
        elif name == "Configure":
            self._on_configure(result, now)
        elif name == "FaultReset":
            self._on_fault_reset(result, now)
        # frames of other nodes are ignored

    def _rejected(self, r: Rejected, msg: can.Message) -> None:
        if r.name == "AmpCommand":
            self.rejected_commands += 1
        elif r.name in ("Configure", "FaultReset"):
            acked = AckedMessage.CONFIGURE if r.name == "Configure" else AckedMessage.FAULT_RESET
            try:
                counter = int(self.codec.decode_signals(msg)[COUNTER_SIGNAL])
            except (ValueError, KeyError):
                counter = 0
            self._event("warning", f"amplifier: {r.name} rejected ({r.reason.value}): {r.detail}")
            self._send(Node.AMPLIFIER, Ack(acked, AckResult.BAD_E2E, counter))

    def _on_sync(self, r: Received, now: float) -> None:
        sync = r.payload
        assert isinstance(sync, Sync)
        if self.lockstep and self._synced:
            self._advance_period()
        self._synced = True
        self._encoder_operational = True
        self._housekeeping(now)
        echo = self.codec.sync_echo(sync.cycle)
        s = self.state
        counts = self._sample(s)
        self._send(Node.ENCODER, EncoderFeedback(sync_echo=echo, motor_counts=counts[0],
                                                 load_counts=counts[1]))
        self._send(Node.AMPLIFIER, AmpStatus(state=self.amp_state, current=s.current, faults=self.faults,
                                             rejected_commands=self.rejected_commands, sync_echo=echo,
                                             bus_voltage=self.config.rig.amplifier.supply_voltage))
        self.truth = self.plant.truth(s, self.world, self.t)
        if self.on_truth is not None:
            self.on_truth(self.truth)

    def _sample(self, s: PlantState) -> tuple[int, int]:
        motor, load = self.encoders.sample(s.theta, s.q)
        motor += self._jump[EncoderChannel.MOTOR]
        load += self._jump[EncoderChannel.LOAD]
        for inj in self._injections:
            if inj.started and not inj.ended and inj.spec.kind is FaultKind.ENCODER_STUCK:
                if inj.hold is None:
                    inj.hold = self._last_sample
                if inj.spec.encoder is EncoderChannel.MOTOR:
                    motor = inj.hold[0]
                else:
                    load = inj.hold[1]
        self._last_sample = (motor, load)
        return motor, load

    def _on_command(self, r: Received, now: float) -> None:
        cmd = r.payload
        assert isinstance(cmd, AmpCommand)
        self._last_command = now
        if self.amp_state is AmpState.FAULT:
            return
        if not cmd.enable:
            if self.amp_state is AmpState.ENABLED:
                self._event("info", "amplifier: disabled by host")
            self.amp_state = AmpState.DISABLED
            self._cut_current()
            return
        if self.amp_state is AmpState.DISABLED:
            self.amp_state = AmpState.ENABLED
            self._event("info", "amplifier: enabled by host")
        self.setpoint = cmd.current if math.isfinite(cmd.current) else 0.0

    def _on_configure(self, r: Received, now: float) -> None:
        c = r.payload
        assert isinstance(c, Configure)
        hw = self.config.rig.amplifier.current_limit
        if self.amp_state is not AmpState.DISABLED:
            result = AckResult.WRONG_STATE
        elif not (0.0 < c.current_limit <= hw) or not self._in_dbc_range(
                "CommandTimeout", c.command_timeout) or not self._in_dbc_range(
                "HostHeartbeatTimeout", c.host_heartbeat_timeout):
            result = AckResult.OUT_OF_RANGE
        else:
            result = AckResult.ACCEPTED
            self.command_timeout = c.command_timeout
            self.current_limit = c.current_limit
            self.host_heartbeat_timeout = c.host_heartbeat_timeout
        self._event("info" if result is AckResult.ACCEPTED else "warning",
                    f"amplifier: Configure {c} -> {result.name}")
        self._send(Node.AMPLIFIER, Ack(AckedMessage.CONFIGURE, result, r.counter))

    def _in_dbc_range(self, signal: str, value: float) -> bool:
        """``value`` (SI) within the DBC's [minimum, maximum] of Configure.``signal``."""
        sig = self.codec.message("Configure").get_signal_by_name(signal)
        return (sig.minimum is None or value >= sig.minimum - 1e-12) and (
            sig.maximum is None or value <= sig.maximum + 1e-12)

    def _cause_active(self, bit: AmpFault, now: float) -> bool:
        if bit is AmpFault.COMMAND_TIMEOUT:
            return self._last_command is None or now - self._last_command > self.command_timeout + _TOLERANCE
        if bit is AmpFault.HOST_HEARTBEAT_LOST:
            return (self._last_host_hb is None
                    or now - self._last_host_hb > self.host_heartbeat_timeout + _TOLERANCE)
        if bit is AmpFault.OVERVELOCITY:
            return abs(self.state.theta_dot) > self.config.rig.amplifier.max_velocity
        inj = self._injected_causes.get(bit)
        if inj is not None:
            return inj.spec.duration > 0.0 and inj.spec.active(self.t)
        return False

    def _on_fault_reset(self, r: Received, now: float) -> None:
        remaining = AmpFault.NONE
        for bit in ERROR_CODES:
            if self.faults & bit:
                if self._cause_active(bit, now):
                    remaining |= bit
                else:
                    self._clear(bit)
        if remaining:
            result = AckResult.CAUSE_ACTIVE
            self._event("warning", f"amplifier: FaultReset refused, cause active: {remaining!r}")
        else:
            result = AckResult.ACCEPTED
            if self.amp_state is AmpState.FAULT:
                self.amp_state = AmpState.DISABLED
                self._event("info", "amplifier: faults reset, DISABLED")
        self._send(Node.AMPLIFIER, Ack(AckedMessage.FAULT_RESET, result, r.counter))

    # ------------------------------------------------------------------ faults

    def _latch(self, bit: AmpFault, why: str) -> None:
        if self.faults & bit:
            return
        self.faults |= bit
        self.amp_state = AmpState.FAULT
        self._cut_current()
        self._event("error", f"amplifier: FAULT {bit.name} ({why}); current off")
        self._send(Node.AMPLIFIER, Emergency(Node.AMPLIFIER, ERROR_CODES[bit], self.faults, True))

    def _clear(self, bit: AmpFault) -> None:
        self.faults &= ~bit
        self._injected_causes.pop(bit, None)
        self._event("info", f"amplifier: fault {bit.name} cleared")
        self._send(Node.AMPLIFIER, Emergency(Node.AMPLIFIER, ERROR_CODES[bit], self.faults, False))

    def _watchdogs(self, now: float) -> None:
        last_cmd, last_hb = self._last_command, self._last_host_hb
        if (self.amp_state is AmpState.ENABLED and last_cmd is not None
                and now - last_cmd > self.command_timeout + _TOLERANCE):
            self._latch(AmpFault.COMMAND_TIMEOUT, f"no valid AmpCommand for {now - last_cmd:.4f} s")
        if last_hb is not None and now - last_hb > self.host_heartbeat_timeout + _TOLERANCE:
            self._latch(AmpFault.HOST_HEARTBEAT_LOST,
                        f"no valid HeartbeatHost for {now - self._last_host_hb:.4f} s")
        if abs(self.state.theta_dot) > self.config.rig.amplifier.max_velocity:
            self._latch(AmpFault.OVERVELOCITY, f"|theta_dot| = {abs(self.state.theta_dot):.1f} rad/s")
        if abs(self.state.current) > self.current_limit + 1e-3:
            self._latch(AmpFault.OVERCURRENT, f"|i| = {abs(self.state.current):.3f} A")

    def _housekeeping(self, now: float) -> None:
        while self._pending:
            inj = self._pending.popleft()
            if inj.spec.at < self.t:
                inj.spec = dataclasses.replace(inj.spec, at=self.t)
            self._injections.append(inj)
        self._schedule(now)
        self._watchdogs(now)
        self._heartbeats(now)
        self._flush_delayed(now)

    def _schedule(self, now: float) -> None:
        for inj in self._injections:
            spec = inj.spec
            if not inj.started and self.t >= spec.at - _TOLERANCE:
                inj.started = True
                inj.babble_t0 = now
                self._event("warning", f"inject: {_describe(spec)}")
                self._start_injection(inj)
            if inj.started and not inj.ended and self.t >= spec.end - _TOLERANCE:
                inj.ended = True
                self._event("info", f"inject end: {spec.kind.value} ({spec.node.value})")
                if spec.kind is FaultKind.ENCODER_JUMP:
                    self._jump[spec.encoder] -= spec.counts
            if inj.started and not inj.ended and spec.kind is FaultKind.BABBLE:
                self._babble(inj, now)

    def _start_injection(self, inj: _Injection) -> None:
        spec = inj.spec
        if spec.kind is FaultKind.ENCODER_JUMP:
            self._jump[spec.encoder] += spec.counts
        elif spec.kind is FaultKind.AMPLIFIER_FAULT:
            bit = _INJECTED_CAUSE[spec.fault]
            self._injected_causes[bit] = inj
            self._latch(bit, "injected")
            if spec.duration == 0.0:
                inj.ended = True

    def _babble(self, inj: _Injection, now: float) -> None:
        """Flood at the bus's frame rate until ``count`` frames are out."""
        rate = self.config.rig.bus.bitrate / FRAME_BITS  # frames/s
        due = min(inj.spec.count, 1 + int((now - inj.babble_t0) * rate))
        data = bytes([0xFF] * 8)
        while inj.sent < due:
            self._transmit(can.Message(arbitration_id=inj.spec.frame_id, data=data, is_extended_id=False,
                                       dlc=8, timestamp=now))
            inj.sent += 1
        if inj.sent >= inj.spec.count:
            inj.ended = True
            self._event("info", f"inject end: babble, {inj.sent} frames sent")

    # ------------------------------------------------------------------ transmit

    def _active(self, kind: FaultKind, node: Node) -> _Injection | None:
        for inj in self._injections:
            if inj.started and not inj.ended and inj.spec.kind is kind and inj.applies_to(node):
                return inj
        return None

    def _send(self, node: Node, payload) -> None:
        name = dbc_name(payload)
        now = self.clock()
        key = (node, name)
        if self._active(FaultKind.FREEZE_COUNTER, node) is not None and key in self._last_counter:
            counter = self._last_counter[key]
        else:
            counter = self._tx[node].next(name)
            self._last_counter[key] = counter
        msg = self.codec.encode(payload, counter, now)
        if self._active(FaultKind.SILENT, node) is not None:
            return
        drop = self._active(FaultKind.DROP, node)
        if drop is not None and drop.rng.random() < drop.spec.probability:
            return
        corrupt = self._active(FaultKind.CORRUPT_CRC, node)
        if corrupt is not None and corrupt.rng.random() < corrupt.spec.probability:
            msg.data[0] ^= 0xFF
        delay = self._active(FaultKind.DELAY, node)
        if delay is not None:
            self._delayed.append((now + delay.spec.delay, msg))
            return
        free = self._bus_free_at(msg.arbitration_id)
        if free is not None:  # a higher-priority babbler holds the bus: lose arbitration until it stops
            self._delayed.append((free, msg))
            return
        self._transmit(msg)

    def _bus_free_at(self, frame_id: int) -> float | None:
        """When a babbling node with a lower (winning) ID stops flooding, or None if none does."""
        rate = self.config.rig.bus.bitrate / FRAME_BITS
        for inj in self._injections:
            spec = inj.spec
            if (spec.kind is FaultKind.BABBLE and inj.started and not inj.ended
                    and spec.frame_id < frame_id):
                return inj.babble_t0 + spec.count / rate
        return None

    def _flush_delayed(self, now: float) -> None:
        while self._delayed and self._delayed[0][0] <= now + _TOLERANCE:
            self._transmit(self._delayed.popleft()[1])

    def _transmit(self, msg: can.Message) -> None:
        try:
            self.bus.send(msg)
        except can.CanError as exc:
            self._event("warning", f"bus send failed: {exc}")

    def _heartbeats(self, now: float) -> None:
        if self._next_hb is None:
            self._t_boot = now
            self._send_heartbeats(now, boot=True)
            self._next_hb = now + self._hb_period
            return
        if now + _TOLERANCE >= self._next_hb:
            self._send_heartbeats(now, boot=False)
            self._next_hb += self._hb_period
            if self._next_hb <= now:  # fell behind (stall): no catch-up burst
                self._next_hb = now + self._hb_period

    def _send_heartbeats(self, now: float, boot: bool) -> None:
        v = self.codec.version
        up = now - (now if self._t_boot is None else self._t_boot)
        if boot:
            enc = amp = NodeState.BOOT
        else:
            enc = NodeState.OPERATIONAL if self._encoder_operational else NodeState.PREOP
            amp = {AmpState.DISABLED: NodeState.PREOP, AmpState.ENABLED: NodeState.OPERATIONAL,
                   AmpState.FAULT: NodeState.FAULT}[self.amp_state]
        self._send(Node.ENCODER, Heartbeat(Node.ENCODER, enc, v[0], v[1], up))
        self._send(Node.AMPLIFIER, Heartbeat(Node.AMPLIFIER, amp, v[0], v[1], up))

    # ------------------------------------------------------------------ real time

    def _run(self) -> None:
        # Frames are handled the moment they arrive (the plant is first advanced to "now"); between
        # frames the thread wakes only for heartbeats and watchdogs, at 1 ms resolution, so an
        # in-process rig leaves the host's control thread the CPU (and the GIL).
        poll = 1e-3
        while not self._stop.is_set():
            try:
                msg = self.bus.recv(timeout=poll)
            except can.CanError as exc:
                self._event("error", f"bus receive failed: {exc}")
                self._stop.wait(0.1)
                continue
            now = self.clock()
            self._advance_realtime(now)
            while msg is not None:
                self._handle(msg, self.clock())
                msg = self.bus.recv(timeout=0)
            self._housekeeping(self.clock())


def _describe(spec: FaultSpec) -> str:
    """One line for the event log."""
    k = spec.kind
    until = f"until {spec.end:.3f} s" if math.isfinite(spec.end) else "until the end"
    if k is FaultKind.DROP or k is FaultKind.CORRUPT_CRC:
        return f"{k.value} {spec.node.value} frames, p = {spec.probability}, seed {spec.seed}, {until}"
    if k is FaultKind.DELAY:
        return f"delay {spec.node.value} frames by {spec.delay} s, {until}"
    if k is FaultKind.ENCODER_JUMP:
        return f"{spec.encoder.value} encoder jumps by {spec.counts} counts"
    if k is FaultKind.ENCODER_STUCK:
        return f"{spec.encoder.value} encoder stuck, {until}"
    if k is FaultKind.AMPLIFIER_FAULT:
        return f"amplifier fault {spec.fault.value}"
    if k is FaultKind.BABBLE:
        return f"{spec.node.value} babbles {spec.count} frames of ID 0x{spec.frame_id:03X}"
    return f"{k.value} {spec.node.value}, {until}"
