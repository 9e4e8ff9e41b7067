"""The host's end-to-end link to the rig: send with its own alive counters, receive with checks.

Every frame goes through here, so every frame is logged exactly once, with its E2E verdict:

* sending (:meth:`RigLink.send`): the next alive counter and the CRC, a bounded send; a send
  failure is remembered as a bus error.  Once torque is latched off (:meth:`RigLink.latch_off`
  at shutdown, or the stall watchdog), no AmpCommand can enable the amplifier again: it goes out
  as a disable.
* receiving (:meth:`RigLink.receive`): length, CRC and alive counter (the protocol
  :class:`~sea_hil.protocol.codec.Endpoint`); a valid, fresh frame is handed to the node monitor,
  which may still find it stale (a heartbeat whose uptime does not advance); a rejected one is
  counted by reason; a CAN error frame is counted (``error_frames``; the supervisor trips on
  their rate); replies to Sync with a good CRC are counted per frame ID and SyncEcho: the same
  SyncEcho twice, for :data:`DUPLICATE_ECHOES` Syncs in a row, means a second node answers with
  that ID (``duplicate``; a late reply carries its own, older SyncEcho and does not count);
* one Sync exchange (:meth:`RigLink.exchange`): Sync(k), then EncoderFeedback(k) and
  AmpStatus(k) -- a reply counts only with the SyncEcho of this Sync -- until a deadline.  The
  control cycle, bring-up and the observation after a stop all use it.
"""

from __future__ import annotations

import contextlib
import math
import threading
from collections.abc import Callable

import can

from sea_hil.host.clock import Clock
from sea_hil.host.transport import Exchange
from sea_hil.log.contract import Logger
from sea_hil.protocol.codec import Codec, Endpoint
from sea_hil.protocol.frames import (
    AmpCommand,
    AmpStatus,
    EncoderFeedback,
    Heartbeat,
    Node,
    NodeState,
    Payload,
    Received,
    Rejected,
    RejectReason,
    Sync,
)

#: frames handled after a receive deadline (already queued when it passed), at most
MAX_LATE_FRAMES = 64
#: the verdict of a frame that passed the E2E checks but repeats old contents (a replayed heartbeat)
STALE = "stale"
#: s a late receive waits on a bus that filters in software: python-can's ``recv(timeout=0)``
#: returns None for a filtered frame even with wanted frames queued behind it
LATE_WAIT = 1e-4
#: consecutive Syncs answered twice with one frame ID (the same SyncEcho): a second node answers
DUPLICATE_ECHOES = 2
#: rejections that still prove a node sent the frame (its CRC was good)
_SENT_BY_A_NODE = (RejectReason.REPEATED_COUNTER, RejectReason.WRONG_SEQUENCE)


class RigLink:
    """Send and receive protocol frames on one axis; see the module docstring.

    ``on_received`` gets every valid, fresh frame (the node monitor) and says whether it is
    fresh by its contents too (False: stale, dropped); ``period`` (s) bounds a send.
    """

    def __init__(self, bus: can.BusABC, codec: Codec, clock: Clock, period: float, *,
                 logger: Logger | None = None, channel: str = "",
                 on_received: Callable[[Received], bool] | None = None) -> None:
        self.bus = bus
        self.codec = codec
        self.clock = clock
        self.period = period
        self.logger = logger
        self.channel = channel
        self.on_received = on_received or (lambda r: True)
        self.endpoint = Endpoint(codec)
        self.rejected_frames: dict[str, int] = {}
        self.bus_error = ""
        self.error_frames = 0  # CAN error frames received so far
        #: "" or which frame ID a second node answers with (DUPLICATE_ECHOES Syncs in a row)
        self.duplicate = ""
        self._reply_ids = {codec.frame_id(n): n for n in ("EncoderFeedback", "AmpStatus")}
        #: per reply frame ID: the last SyncEcho seen, how often, and how many Syncs in a row twice
        self._last_echo = dict.fromkeys(self._reply_ids, -1)
        self._echo_count = dict.fromkeys(self._reply_ids, 0)
        self._twice = dict.fromkeys(self._reply_ids, 0)
        self.cycle = 0  # counter of the last Sync sent
        self._echo = -1  # SyncEcho a reply must carry to answer the current Sync
        self._send_lock = threading.Lock()
        self._latched_off = threading.Event()
        self._next_heartbeat = 0.0
        self._heartbeat_period = codec.heartbeat_period(Node.HOST)
        #: the host's node state in its heartbeat (BOOT, PREOP during bring-up, OPERATIONAL)
        self.host_state = NodeState.BOOT
        #: clock time bring-up started: the heartbeat's uptime counts from here
        self.t0 = clock.now()
        self._late_wait = 0.0 if getattr(bus, "filters_each_frame", False) else LATE_WAIT
        self._set_filters()

    # -- sending

    def _set_filters(self) -> None:
        """Only the rig's frames (an optimisation where the interface filters in hardware)."""
        rig_ids = [self.codec.frame_id(m.name) for m in self.codec.db.messages if "HOST" not in m.senders]
        with contextlib.suppress(NotImplementedError, can.CanError):
            self.bus.set_filters([{"can_id": i, "can_mask": 0x7FF, "extended": False} for i in rig_ids])

    def send(self, payload: Payload) -> can.Message | None:
        """Encode with the next alive counter, send, log; None when the send failed (a bus error)."""
        with self._send_lock:
            if isinstance(payload, AmpCommand) and payload.enable and self._latched_off.is_set():
                payload = AmpCommand(current=0.0, enable=False, sync_echo=payload.sync_echo)
            msg = self.endpoint.make(payload)
            try:
                self.bus.send(msg, timeout=self.period)
            except can.CanError as exc:
                self.bus_error = f"send of {type(payload).__name__} failed: {exc}"
                return None
        if self.logger is not None:
            self.logger.log_frame("tx", msg, self.clock.wall_ns(), channel=self.channel)
        return msg

    def disable(self) -> can.Message | None:
        """AmpCommand with Enable = 0 for the current cycle."""
        return self.send(AmpCommand(current=0.0, enable=False, sync_echo=self.cycle))

    def latch_off(self) -> None:
        """From now on no AmpCommand may enable the amplifier (shutdown, stall watchdog)."""
        with self._send_lock:
            self._latched_off.set()

    @property
    def latched_off(self) -> bool:
        return self._latched_off.is_set()

    def disable_from_watchdog(self) -> None:
        """The stall watchdog's disable: latch off, then send without waiting long for the lock.

        The alive counter comes from the same thread-safe source as the control thread's, so the
        amplifier never sees this disable as a repeated frame.
        """
        self._latched_off.set()
        got = self._send_lock.acquire(timeout=self.period)
        msg = self.endpoint.make(AmpCommand(current=0.0, enable=False, sync_echo=self.cycle))
        try:
            self.bus.send(msg, timeout=self.period)
        except can.CanError as exc:
            self.bus_error = f"stall watchdog could not send the disable: {exc}"
        finally:
            if got:
                self._send_lock.release()
        if self.logger is not None:
            self.logger.log_frame("tx", msg, self.clock.wall_ns(), channel=self.channel)

    def heartbeat(self, force: bool = False) -> None:
        """The host's heartbeat when due (every GenMsgCycleTime of HeartbeatHost), or now."""
        now = self.clock.now()
        if force or now >= self._next_heartbeat:
            major, minor = self.codec.version
            self.send(Heartbeat(Node.HOST, self.host_state, major, minor, now - self.t0))
            self._next_heartbeat = now + self._heartbeat_period

    # -- receiving

    def handle(self, msg: can.Message) -> Received | None:
        """Check one received frame and log it; return it if valid and fresh."""
        if msg.is_error_frame:
            self.error_frames += 1
        result = self.endpoint.receive(msg)
        frame_id = msg.arbitration_id
        if frame_id in self._reply_ids and (
                not isinstance(result, Rejected) or result.reason in _SENT_BY_A_NODE):
            self._count_reply(frame_id, result, msg)
        if isinstance(result, Rejected):
            key = result.reason.value
        elif not self.on_received(result):
            key = STALE
        else:
            if self.logger is not None:
                verdict = self.endpoint.last_verdict
                self.logger.log_frame("rx", msg, self.clock.wall_ns(), channel=self.channel,
                                      e2e=verdict.value if verdict else "ok")
            return result
        self.rejected_frames[key] = self.rejected_frames.get(key, 0) + 1
        if self.logger is not None:
            self.logger.log_frame("rx", msg, self.clock.wall_ns(), channel=self.channel, e2e=key)
        return None

    def receive_until(self, until: float, want: Callable[[Received], bool] | None = None) -> Received | None:
        """Handle frames until clock time ``until``, or until ``want`` accepts one (returned).

        Frames already queued at ``until`` arrived before it and are handled too (at most
        :data:`MAX_LATE_FRAMES`, so a flooded bus cannot hold the cycle).
        """
        late = 0
        while True:
            remaining = until - self.clock.now()
            if remaining <= 0:
                late += 1
                if late > MAX_LATE_FRAMES:
                    return None
            msg = self.bus.recv(timeout=remaining if remaining > 0 else self._late_wait)
            if msg is None:
                return None
            got = self.handle(msg)
            if got is not None and want is not None and want(got):
                return got

    def drain(self, timeout: float = 0.0) -> None:
        """Handle (and so log) every frame still queued on the bus; stops at the first quiet timeout."""
        for _ in range(10_000):  # bounded: a babbling node cannot keep this busy forever
            try:
                msg = self.bus.recv(timeout=timeout)
            except can.CanError:
                return
            if msg is None:
                return
            self.handle(msg)

    def answers_this_sync(self, r: Received) -> bool:
        """A fresh reply to the current Sync: feedback or status whose SyncEcho is this cycle's."""
        p = r.payload
        return isinstance(p, EncoderFeedback | AmpStatus) and p.sync_echo == self._echo

    def exchange(self, deadline: float, since: float) -> Exchange:
        """Sync(next cycle), then collect its EncoderFeedback and AmpStatus until clock time ``deadline``.

        ``arrival`` is measured from ``since`` (the cycle's scheduled start), in s.
        """
        self.cycle += 1
        self._echo = self.codec.sync_echo(self.cycle)
        self.send(Sync(self.cycle))
        t_sync = self.clock.now()
        feedback: EncoderFeedback | None = None
        status: AmpStatus | None = None
        arrival = round_trip = math.nan
        while feedback is None or status is None:
            r = self.receive_until(deadline, self.answers_this_sync)
            if r is None:
                break
            if isinstance(r.payload, EncoderFeedback):
                feedback = r.payload
                now = self.clock.now()
                arrival, round_trip = now - since, now - t_sync
            elif isinstance(r.payload, AmpStatus):
                status = r.payload
        return Exchange(self.cycle, t_sync, feedback, status, arrival, round_trip)

    def forget_duplicates(self) -> None:
        """Start the duplicate-node check afresh (a new bring-up)."""
        self.duplicate = ""
        for frame_id in self._reply_ids:
            self._last_echo[frame_id], self._echo_count[frame_id], self._twice[frame_id] = -1, 0, 0

    def _count_reply(self, frame_id: int, result: Received | Rejected, msg: can.Message) -> None:
        """A reply with a good CRC: the same SyncEcho twice, Syncs in a row, is a second node."""
        if isinstance(result, Received):
            echo = getattr(result.payload, "sync_echo", -1)
        else:  # rejected for its alive counter only: its contents are a node's
            echo = int(self.codec.decode_signals(msg).get("SyncEcho", -1))
        if echo != self._last_echo[frame_id]:
            if self._echo_count[frame_id] < 2 and self._last_echo[frame_id] >= 0:
                self._twice[frame_id] = 0  # the last Sync was answered once
            self._last_echo[frame_id], self._echo_count[frame_id] = echo, 1
            return
        self._echo_count[frame_id] += 1
        if self._echo_count[frame_id] == 2:
            self._twice[frame_id] += 1
            if self._twice[frame_id] >= DUPLICATE_ECHOES and not self.duplicate:
                name = self._reply_ids[frame_id]
                self.duplicate = (f"two nodes answer with {name} (frame ID 0x{frame_id:03X}): each of "
                                  f"{self._twice[frame_id]} Syncs in a row answered twice")

    # -- the bus itself

    def bus_state_problem(self) -> tuple[str, bool]:
        """(bus error text, error-passive) where the interface reports its controller's state."""
        try:
            state = self.bus.state
        except (NotImplementedError, can.CanError):
            return "", False
        if state is can.BusState.ERROR:
            return "CAN controller reports bus-off / error state", False
        return "", state is can.BusState.PASSIVE
