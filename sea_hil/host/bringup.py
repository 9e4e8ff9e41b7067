"""Bring-up: from a silent bus to an enabled amplifier at zero current, each step with a timeout.

1. heartbeats of the encoder board and the amplifier, and their protocol major version;
2. the amplifier disabled (and a latched fault of a previous host reset with FaultReset);
3. Configure (command timeout, current limit, host heartbeat timeout), answered by Ack;
4. encoders and amplifier answering Sync;
5. enable with zero current until AmpStatus says ENABLED (a host heartbeat or command timeout
   latched meanwhile, torque still off, is reset and the enable retried, at most twice).

Every failure is a :class:`~sea_hil.errors.BringupError` that names the node, the frame ID
expected and the time waited.  PROTOCOL.md section 7 is the same sequence seen by firmware.
"""

from __future__ import annotations

from collections.abc import Callable

from sea_hil.config.model import Config
from sea_hil.errors import BringupError
from sea_hil.host.clock import Clock
from sea_hil.host.cycle import ControlCycle
from sea_hil.host.link import RigLink
from sea_hil.host.nodes import WATCHED_NODES, NodeMonitor
from sea_hil.protocol.frames import (
    Ack,
    AckedMessage,
    AckResult,
    AmpCommand,
    AmpFault,
    AmpState,
    AmpStatus,
    Configure,
    FaultReset,
    Heartbeat,
    Node,
    Received,
)

Event = Callable[[str, str], None]  # (level, text)

#: faults a late host causes (a scheduling hiccup), reset during bring-up while torque is off
TIMING_FAULTS = AmpFault.HOST_HEARTBEAT_LOST | AmpFault.COMMAND_TIMEOUT
#: how often bring-up resets such faults before it gives up
MAX_TIMING_RESETS = 2


def _heartbeat_of(node: Node) -> Callable[[Received], bool]:
    def match(r: Received) -> bool:
        return isinstance(r.payload, Heartbeat) and r.payload.node is node
    return match


class BringUp:
    """The bring-up sequence over a :class:`RigLink`; see the module docstring."""

    def __init__(self, config: Config, link: RigLink, nodes: NodeMonitor, cycle: ControlCycle,
                 clock: Clock, event: Event, before_enable: Callable[[], None] | None = None) -> None:
        """``before_enable`` runs while the amplifier is still disabled (process-wide real-time set-up)."""
        self.config = config
        self.link = link
        self.nodes = nodes
        self.cycle = cycle
        self.clock = clock
        self.event = event
        self.before_enable = before_enable
        self.timeout = config.supervisor.bringup_timeout
        self.period = config.rig.period
        self._heartbeat_period = link.codec.heartbeat_period(Node.HOST)

    def run(self) -> None:
        """Heartbeats, versions, configure + ack, reset latched faults, encoders on Sync, enable."""
        link, nodes, timeout = self.link, self.nodes, self.timeout
        major, minor = link.codec.version
        for node in WATCHED_NODES:
            if node not in nodes.last_heartbeat:
                name = "HeartbeatEncoder" if node is Node.ENCODER else "HeartbeatAmplifier"
                self._wait_for("its heartbeat", node, name, _heartbeat_of(node))
            version = nodes.versions[node]
            if version[0] != major:
                raise BringupError(
                    f"{node.name} speaks protocol {version[0]}.{version[1]}, host speaks "
                    f"{major}.{minor}: major versions must match (PROTOCOL.md, versioning)")
        self.event("INFO", f"heartbeats OK: encoder {nodes.versions[Node.ENCODER]}, "
                           f"amplifier {nodes.versions[Node.AMPLIFIER]}")

        # The amplifier accepts Configure only when DISABLED: make sure it is. A fault latched before
        # this run (e.g. COMMAND_TIMEOUT / HOST_HEARTBEAT_LOST after a previous host process died)
        # keeps it in FAULT, where Configure is refused with WRONG_STATE: reset such faults first.
        link.send(AmpCommand(current=0.0, enable=False))
        status = self.sync_until_fresh()
        if status.faults:
            self._reset_latched_faults(status)
        amp = self.config.rig.amplifier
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
            resend=lambda: link.send(configure))
        assert isinstance(ack.payload, Ack)
        if ack.payload.result is not AckResult.ACCEPTED:
            raise BringupError(f"AMPLIFIER refused Configure {configure}: {ack.payload.result.name}")
        self.event("INFO", f"amplifier configured: command_timeout {amp.command_timeout} s, "
                           f"current_limit {amp.current_limit} A")

        status = self.sync_until_fresh()
        if status.faults:
            status = self._reset_latched_faults(status)
        self.cycle.set_rejected_baseline(status.rejected_commands)
        self.event("INFO", "encoders answer Sync")

        if self.before_enable is not None:
            self.before_enable()
        # Enable: zero current with Enable=1, until AmpStatus says ENABLED.
        deadline = self.clock.now() + timeout
        resets = 0
        while True:
            link.send(AmpCommand(current=0.0, enable=True, sync_echo=link.cycle))
            status = self.sync_until_fresh()
            if status.state is AmpState.ENABLED:
                break
            if (status.state is AmpState.FAULT and resets < MAX_TIMING_RESETS
                    and status.faults & ~TIMING_FAULTS == AmpFault.NONE):
                # The host was late with its heartbeat or a command while the torque was still off
                # (a scheduling hiccup of the host machine): reset once and enable again.
                resets += 1
                status = self._reset_latched_faults(status, during="bring-up")
                continue
            if status.state is AmpState.FAULT or self.clock.now() > deadline:
                raise BringupError(f"AMPLIFIER did not enable: state {status.state.name}, faults "
                                   f"{status.faults!r} (AmpStatus 0x{link.codec.frame_id('AmpStatus'):03X})")

    def _wait_for(self, what: str, node: Node, frame: str, pred: Callable[[Received], bool],
                  resend: Callable[[], object] | None = None) -> Received:
        """Receive until ``pred`` accepts a frame; ``resend`` every heartbeat period; heartbeats go on."""
        start = self.clock.now()
        deadline = start + self.timeout
        next_resend = start
        while self.clock.now() < deadline:
            if resend is not None and self.clock.now() >= next_resend:
                resend()
                next_resend = self.clock.now() + self._heartbeat_period
            self.link.heartbeat()
            got = self.link.receive_until(min(deadline, self.clock.now() + self._heartbeat_period / 2), pred)
            if got is not None:
                return got
        frame_id = self.link.codec.frame_id(frame)
        raise BringupError(
            f"{node.name} did not answer: expected {frame} (frame ID 0x{frame_id:03X}) for {what}; "
            f"waited {self.clock.now() - start:.3f} s on {self.link.channel or 'the bus'}")

    def _reset_latched_faults(self, status: AmpStatus, during: str = "") -> AmpStatus:
        """FaultReset until ACCEPTED (or the bring-up timeout); return a fresh status afterwards.

        Each attempt is preceded by a disabling AmpCommand, so a latched COMMAND_TIMEOUT's cause is
        gone ("a valid AmpCommand within CommandTimeout", PROTOCOL.md section 7). BAD_E2E (alive
        counter of a previous host) and CAUSE_ACTIVE (e.g. the first HeartbeatHost of this run was
        rejected for its counter) are retried with the next counters until the timeout.
        """
        when = f"during {during}" if during else "from before this run"
        if not during and status.faults & ~AmpFault.HOST_HEARTBEAT_LOST == AmpFault.NONE:
            # the previous host's run ended and its heartbeat stopped: how every reconnect begins
            self.event("INFO", "amplifier reports the previous host gone (HOST_HEARTBEAT_LOST latched "
                               "after its run); sending FaultReset as part of bring-up")
        else:
            self.event("WARNING", f"amplifier has latched faults {status.faults!r} {when}; "
                                  "sending FaultReset as part of bring-up")
        results: list[AckResult] = []

        def resend() -> None:
            self.link.disable()
            self.link.send(FaultReset())

        def accepted(r: Received) -> bool:
            if isinstance(r.payload, Ack) and r.payload.acked is AckedMessage.FAULT_RESET:
                results.append(r.payload.result)
                return r.payload.result is AckResult.ACCEPTED
            return False

        try:
            self._wait_for("FaultReset", Node.AMPLIFIER, "Ack", accepted, resend=resend)
        except BringupError:
            if results:
                raise BringupError(f"AMPLIFIER refused FaultReset: {results[-1].name} "
                                   f"(faults {status.faults!r})") from None
            raise
        # An Emergency frame the amplifier sent when it latched these faults is answered by the
        # accepted reset; an emergency still active shows again in the fresh status's faults.
        self.nodes.emergency = ""
        return self.sync_until_fresh()

    def sync_until_fresh(self) -> AmpStatus:
        """Send Sync until both EncoderFeedback and AmpStatus of that Sync arrive; return the status."""
        start = self.clock.now()
        while self.clock.now() - start < self.timeout:
            end = self.clock.now() + self.period
            got = self.link.exchange(end, since=start)
            self.clock.sleep_until(end)
            self.link.heartbeat()
            if got.feedback is not None and got.status is not None:
                self.cycle.take_counts(got.feedback)
                return got.status
        missing = "EncoderFeedback" if self.nodes.last_status is not None else "EncoderFeedback/AmpStatus"
        node = Node.ENCODER if self.nodes.last_status is not None else Node.AMPLIFIER
        ids = ", ".join(f"0x{self.link.codec.frame_id(n):03X}" for n in ("EncoderFeedback", "AmpStatus"))
        raise BringupError(
            f"{node.name} did not answer Sync: expected {missing} (frame IDs {ids}) with SyncEcho of "
            f"the Sync; waited {self.clock.now() - start:.3f} s")
