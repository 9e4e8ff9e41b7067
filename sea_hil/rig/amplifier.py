"""The current amplifier's firmware as a pure state machine: no bus, no clock, no thread.

Inputs are valid, decoded payloads (or the verdict on a rejected frame) with the time ``now`` (s,
the rig's ``clock()``) and, where a rule needs them, the measured flywheel speed (rad/s) and
current (A) or the plant time (s). Every input returns a :class:`Reaction`: the frames to send
(Ack, Emergency) and the events to report, in order, and whether the power stage just switched
off (the actual current is 0 at once). This is the behaviour of ``firmware_protocol/PROTOCOL.md``:

States. DISABLED (power-on; current 0) -> ENABLED on a valid AmpCommand with Enable=1 and no
latched fault; ENABLED -> DISABLED on Enable=0; any fault -> FAULT (power stage off: the current
is 0 at once); in FAULT, AmpCommands are ignored (they only feed the command watchdog). The
current setpoint is clamped to the configured CurrentLimit (and the hardware's
``amplifier.current_limit``) by the plant, follows its first-order lag and is held (ZOH) until
the next valid command.

Watchdogs (:meth:`Amplifier.check`, in ``clock()`` time):

* command watchdog, armed while ENABLED: no valid, fresh AmpCommand for ``CommandTimeout``
  (power-on default ``amplifier.command_timeout``) -> latch COMMAND_TIMEOUT;
* host heartbeat, armed from the first valid HeartbeatHost: none for ``HostHeartbeatTimeout``
  -> latch HOST_HEARTBEAT_LOST (in any state);
* overvelocity: |theta_dot| > ``amplifier.max_velocity`` -> OVERVELOCITY;
* overcurrent: |current| above the configured limit (only reachable by injection) -> OVERCURRENT.

Every fault edge (raised or cleared) sends ``Emergency`` (NodeId AMPLIFIER, the fault's ErrorCode,
FaultBits = all latched bits after the edge, Active).

Configure (valid): Ack ACCEPTED and applied only when DISABLED; WRONG_STATE otherwise;
OUT_OF_RANGE when CurrentLimit is 0 or above the hardware limit, or a timeout is outside its
DBC range (:class:`ConfigureRanges`). FaultReset (valid): each latched fault whose cause is gone is
cleared (command timeout: a valid AmpCommand arrived within the timeout; host heartbeat: one
arrived within its timeout; overvelocity: speed below the limit; injected faults: when their
injection window has ended); Ack ACCEPTED when none is left (state DISABLED: the next Enable=1
command enables), CAUSE_ACTIVE otherwise (state stays FAULT). A rejected AmpCommand (bad CRC,
repeated or out-of-sequence counter, undecodable) is counted in ``AmpStatus.RejectedCommands``
(mod 256) and does NOT feed the command watchdog; a rejected Configure or FaultReset gets Ack
BAD_E2E (AckedCounter = the frame's counter nibble). An AmpCommand with Enable=1 must also be
fresh for the current cycle: the SyncEcho of the latest valid Sync, the first such command of
that Sync (:meth:`Amplifier.command`); a stale one is rejected and counted the same way, so a
frame recorded earlier and re-sent (which can pass the 4-bit alive counter) never turns torque
back on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from sea_hil.config.model import AmplifierConfig
from sea_hil.config.scenario import AmplifierFaultCause, FaultSpec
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
    ErrorCode,
    FaultReset,
    Node,
    NodeState,
    Rejected,
)
from sea_hil.rig.timing import TOLERANCE

#: the Emergency ErrorCode of each fault bit (also the order in which FaultReset clears them)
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
#: the fault bit an injected ``amplifier_fault`` latches
INJECTED_FAULTS = {
    AmplifierFaultCause.INTERNAL: AmpFault.INTERNAL,
    AmplifierFaultCause.OVERCURRENT: AmpFault.OVERCURRENT,
    AmplifierFaultCause.OVERTEMPERATURE: AmpFault.OVERTEMPERATURE,
    AmplifierFaultCause.UNDERVOLTAGE: AmpFault.UNDERVOLTAGE,
}
#: the requests the amplifier answers with an Ack, by DBC name
ACKED_REQUESTS = {Configure.DBC_NAME: AckedMessage.CONFIGURE, FaultReset.DBC_NAME: AckedMessage.FAULT_RESET}
#: the heartbeat NodeState of each amplifier state
NODE_STATES = {AmpState.DISABLED: NodeState.PREOP, AmpState.ENABLED: NodeState.OPERATIONAL,
               AmpState.FAULT: NodeState.FAULT}
_OVERCURRENT_MARGIN = 1e-3  # A, above the configured limit


@dataclass(frozen=True, slots=True)
class Event:
    """A firmware event for the rig's ``on_event``: level (info, warning, error) and text."""

    level: str
    text: str


@dataclass(slots=True)
class Reaction:
    """What one input made the amplifier do: frames to send and events, in order."""

    outputs: list[Ack | Emergency | Event] = field(default_factory=list)
    current_off: bool = False  # the power stage switched off: the actual current is 0 at once

    def event(self, level: str, text: str) -> None:
        self.outputs.append(Event(level, text))

    def send(self, frame: Ack | Emergency) -> None:
        self.outputs.append(frame)


@dataclass(frozen=True, slots=True)
class Range:
    """A closed interval in SI units, as a DBC signal's [minimum, maximum]; None = unbounded."""

    minimum: float | None = None
    maximum: float | None = None

    def __contains__(self, value: float) -> bool:
        return (self.minimum is None or value >= self.minimum - 1e-12) and (
            self.maximum is None or value <= self.maximum + 1e-12)


@dataclass(frozen=True, slots=True)
class ConfigureRanges:
    """The values a Configure may set (its signals' DBC ranges), s."""

    command_timeout: Range
    host_heartbeat_timeout: Range


class Amplifier:
    """The amplifier firmware: states, latched faults, watchdogs, Configure, FaultReset, setpoint.

    ``config`` gives the hardware limits and the power-on defaults; ``ranges`` what Configure
    accepts.
    """

    def __init__(self, config: AmplifierConfig, ranges: ConfigureRanges) -> None:
        self.config = config
        self.ranges = ranges
        self.state = AmpState.DISABLED
        self.faults = AmpFault.NONE
        self.rejected_commands = 0
        self.command_timeout = config.command_timeout  # s
        self.current_limit = config.current_limit  # A
        self.host_heartbeat_timeout = config.host_heartbeat_timeout  # s
        self.setpoint = 0.0  # A, last valid command (ZOH)
        self._sync_echo: int | None = None  # SyncEcho of the latest valid Sync (None before one)
        self._enabled_this_sync = False  # an Enable=1 command was accepted for that Sync
        self._last_command: float | None = None  # clock of the last valid AmpCommand, s
        self._last_host_heartbeat: float | None = None  # clock of the last valid HeartbeatHost, s
        self._injected: dict[AmpFault, FaultSpec] = {}  # latched by injection: the cause's window

    # ------------------------------------------------------------------ outputs

    @property
    def applied_current(self) -> float:
        """The current command the power stage applies, A (0 unless ENABLED)."""
        return self.setpoint if self.state is AmpState.ENABLED else 0.0

    @property
    def node_state(self) -> NodeState:
        """The heartbeat's NodeState (PREOP when DISABLED, OPERATIONAL when ENABLED, FAULT)."""
        return NODE_STATES[self.state]

    def status(self, current: float, sync_echo: int) -> AmpStatus:
        """The AmpStatus answering a Sync; ``current`` is the actual current, A."""
        return AmpStatus(state=self.state, current=current, faults=self.faults,
                         rejected_commands=self.rejected_commands, sync_echo=sync_echo,
                         bus_voltage=self.config.supply_voltage)

    # ------------------------------------------------------------------ inputs

    def sync(self, sync_echo: int) -> None:
        """A valid Sync: the cycle whose SyncEcho an Enable=1 AmpCommand must carry from now on."""
        self._sync_echo = sync_echo
        self._enabled_this_sync = False

    def command(self, cmd: AmpCommand, now: float) -> Reaction:
        """An E2E-valid AmpCommand at ``now`` (s): feeds the watchdog, enables, disables, sets.

        Freshness (PROTOCOL.md section 4): Enable=1 is accepted only with the SyncEcho of the
        latest valid Sync, and only once per Sync; any other Enable=1 command is stale (a
        replayed or late frame) and rejected like a corrupt one: counted in RejectedCommands, no
        watchdog feed, no effect. Enable=0 is always accepted (it fails towards torque off).
        """
        out = Reaction()
        if cmd.enable and (cmd.sync_echo != self._sync_echo or self._enabled_this_sync):
            self.rejected_commands += 1
            why = "a second enable for" if cmd.sync_echo == self._sync_echo else "not the SyncEcho of"
            out.event("warning", f"amplifier: AmpCommand rejected (stale): SyncEcho {cmd.sync_echo} is "
                                 f"{why} the latest Sync ({self._sync_echo})")
            return out
        self._last_command = now
        if self.state is AmpState.FAULT:
            return out
        if not cmd.enable:
            if self.state is AmpState.ENABLED:
                out.event("info", "amplifier: disabled by host")
            self.state = AmpState.DISABLED
            self._power_off(out)
            return out
        self._enabled_this_sync = True
        if self.state is AmpState.DISABLED:
            self.state = AmpState.ENABLED
            out.event("info", "amplifier: enabled by host")
        self.setpoint = cmd.current if math.isfinite(cmd.current) else 0.0
        return out

    def host_heartbeat(self, now: float) -> None:
        """A valid HeartbeatHost at ``now`` (s): arms and feeds the host-heartbeat watchdog."""
        self._last_host_heartbeat = now

    def configure(self, c: Configure, counter: int) -> Reaction:
        """A valid Configure with alive counter ``counter``: applied only when DISABLED, in range."""
        if self.state is not AmpState.DISABLED:
            result = AckResult.WRONG_STATE
        elif (not 0.0 < c.current_limit <= self.config.current_limit
              or c.command_timeout not in self.ranges.command_timeout
              or c.host_heartbeat_timeout not in self.ranges.host_heartbeat_timeout):
            result = AckResult.OUT_OF_RANGE
        else:
            result = AckResult.ACCEPTED
            self.command_timeout = c.command_timeout
            self.current_limit = c.current_limit
            self.host_heartbeat_timeout = c.host_heartbeat_timeout
        out = Reaction()
        out.event("info" if result is AckResult.ACCEPTED else "warning",
                  f"amplifier: Configure {c} -> {result.name}")
        out.send(Ack(AckedMessage.CONFIGURE, result, counter))
        return out

    def fault_reset(self, counter: int, now: float, *, t: float, theta_dot: float) -> Reaction:
        """A valid FaultReset with alive counter ``counter``: clear the faults whose cause is gone.

        ``now`` is the clock (s), ``t`` the plant time (s) of injection windows, ``theta_dot`` the
        flywheel speed (rad/s).
        """
        out = Reaction()
        remaining = AmpFault.NONE
        for bit in ERROR_CODES:
            if self.faults & bit:
                if self._cause_active(bit, now, t, theta_dot):
                    remaining |= bit
                else:
                    self._clear(bit, out)
        if remaining:
            result = AckResult.CAUSE_ACTIVE
            out.event("warning", f"amplifier: FaultReset refused, cause active: {remaining!r}")
        else:
            result = AckResult.ACCEPTED
            if self.state is AmpState.FAULT:
                self.state = AmpState.DISABLED
                out.event("info", "amplifier: faults reset, DISABLED")
        out.send(Ack(AckedMessage.FAULT_RESET, result, counter))
        return out

    def reject(self, frame: Rejected, counter: int = 0) -> Reaction:
        """A frame that failed the E2E checks: an AmpCommand is counted, a request gets BAD_E2E.

        ``counter`` is the request's alive counter as received (0 if unreadable).
        """
        out = Reaction()
        if frame.name == AmpCommand.DBC_NAME:
            self.rejected_commands += 1
        acked = ACKED_REQUESTS.get(frame.name or "")
        if acked is not None:
            out.event("warning", f"amplifier: {frame.name} rejected ({frame.reason.value}): {frame.detail}")
            out.send(Ack(acked, AckResult.BAD_E2E, counter))
        return out

    def check(self, now: float, *, theta_dot: float, current: float) -> Reaction:
        """The watchdogs and limits at ``now`` (s) for flywheel speed (rad/s) and actual current (A)."""
        out = Reaction()
        last_cmd, last_hb = self._last_command, self._last_host_heartbeat
        if (self.state is AmpState.ENABLED and last_cmd is not None
                and self._expired(last_cmd, self.command_timeout, now)):
            self._latch(AmpFault.COMMAND_TIMEOUT, f"no valid AmpCommand for {now - last_cmd:.4f} s", out)
        if last_hb is not None and self._expired(last_hb, self.host_heartbeat_timeout, now):
            self._latch(AmpFault.HOST_HEARTBEAT_LOST,
                        f"no valid HeartbeatHost for {now - last_hb:.4f} s", out)
        if self._overspeed(theta_dot):
            self._latch(AmpFault.OVERVELOCITY, f"|theta_dot| = {abs(theta_dot):.1f} rad/s", out)
        if out.current_off:  # a fault above switched the power stage off
            current = 0.0
        if abs(current) > self.current_limit + _OVERCURRENT_MARGIN:
            self._latch(AmpFault.OVERCURRENT, f"|i| = {abs(current):.3f} A", out)
        return out

    def next_deadline(self) -> float:
        """Clock time (s) at which a watchdog would expire next without new frames (inf: none armed)."""
        deadline = float("inf")
        if self.state is AmpState.ENABLED and self._last_command is not None:
            deadline = self._last_command + self.command_timeout
        if self._last_host_heartbeat is not None:
            deadline = min(deadline, self._last_host_heartbeat + self.host_heartbeat_timeout)
        return deadline

    def inject(self, spec: FaultSpec) -> Reaction:
        """Latch an injected ``amplifier_fault``; its cause lasts for the spec's window (plant time)."""
        out = Reaction()
        bit = INJECTED_FAULTS[spec.fault]
        self._injected[bit] = spec
        self._latch(bit, "injected", out)
        return out

    def shutdown(self) -> Reaction:
        """Power stage off, current 0; a latched fault stays."""
        out = Reaction()
        if self.state is AmpState.ENABLED:
            out.event("info", "amplifier: disabled (shutdown)")
        if self.state is not AmpState.FAULT:
            self.state = AmpState.DISABLED
        self._power_off(out)
        return out

    # ------------------------------------------------------------------ faults

    def _power_off(self, out: Reaction) -> None:
        self.setpoint = 0.0
        out.current_off = True

    def _latch(self, bit: AmpFault, why: str, out: Reaction) -> None:
        if self.faults & bit:
            return
        was_disabled = self.state is AmpState.DISABLED
        self.faults |= bit
        self.state = AmpState.FAULT
        self._power_off(out)
        if bit is AmpFault.HOST_HEARTBEAT_LOST and was_disabled:
            # torque was already off: the host ended its run and left, the normal way to go
            out.event("info", f"amplifier: the host left ({why}, torque off): latched {bit.name} until "
                              "the next host's bring-up resets it")
        else:
            out.event("error", f"amplifier: FAULT {bit.name} ({why}); current off")
        out.send(Emergency(Node.AMPLIFIER, ERROR_CODES[bit], self.faults, True))

    def _clear(self, bit: AmpFault, out: Reaction) -> None:
        self.faults &= ~bit
        self._injected.pop(bit, None)
        out.event("info", f"amplifier: fault {bit.name} cleared")
        out.send(Emergency(Node.AMPLIFIER, ERROR_CODES[bit], self.faults, False))

    def _cause_active(self, bit: AmpFault, now: float, t: float, theta_dot: float) -> bool:
        if bit is AmpFault.COMMAND_TIMEOUT:
            last = self._last_command
            return last is None or self._expired(last, self.command_timeout, now)
        if bit is AmpFault.HOST_HEARTBEAT_LOST:
            last = self._last_host_heartbeat
            return last is None or self._expired(last, self.host_heartbeat_timeout, now)
        if bit is AmpFault.OVERVELOCITY:
            return self._overspeed(theta_dot)
        spec = self._injected.get(bit)
        if spec is not None:
            return spec.duration > 0.0 and spec.active(t)
        return False

    @staticmethod
    def _expired(since: float, timeout: float, now: float) -> bool:
        return now - since > timeout + TOLERANCE

    def _overspeed(self, theta_dot: float) -> bool:
        return abs(theta_dot) > self.config.max_velocity
