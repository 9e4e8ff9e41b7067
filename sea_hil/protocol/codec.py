"""Typed frames <-> ``can.Message`` over the DBC, for one axis (cantools).

Decoding never raises on bad input: :meth:`Codec.decode` returns either a
:class:`~sea_hil.protocol.frames.Received` or a :class:`~sea_hil.protocol.frames.Rejected`
naming the reason.  :class:`Endpoint` adds one node's alive counters on both sides.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can
import cantools

from sea_hil.errors import ProtocolError
from sea_hil.protocol.dbc import load_dbc
from sea_hil.protocol.e2e import (
    COUNTER_MODULO,
    COUNTER_SIGNAL,
    CRC_SIGNAL,
    CounterMonitor,
    CounterSource,
    e2e_crc,
)
from sea_hil.protocol.frames import (
    HEARTBEAT_NAMES,
    PAYLOAD_TYPES,
    CounterVerdict,
    EncoderFeedback,
    Heartbeat,
    Node,
    Payload,
    Received,
    Rejected,
    RejectReason,
    dbc_name,
)
from sea_hil.protocol.packing import MessagePacker
from sea_hil.resources import DBC_PATH


class Codec:
    """Encode typed payloads to ``can.Message`` and decode them back, for one axis.

    Frame IDs for axis ``n`` are the DBC's IDs + ``n`` (the DBC attribute
    ``AxisFieldBits`` says how many low ID bits the axis takes).
    """

    def __init__(self, axis: int = 0, dbc_path: Path | str = DBC_PATH) -> None:
        self.dbc_path = Path(dbc_path)
        self.db = load_dbc(self.dbc_path)
        attrs = self.db.dbc.attributes if self.db.dbc else {}
        try:
            self.version = (int(attrs["ProtocolVersionMajor"].value),
                            int(attrs["ProtocolVersionMinor"].value))
            self.axis_bits = int(attrs["AxisFieldBits"].value)
        except KeyError as exc:
            raise ProtocolError(f"{self.dbc_path}: missing database attribute {exc}") from None
        if not 0 <= axis < (1 << self.axis_bits):
            raise ProtocolError(f"axis {axis} out of range [0, {(1 << self.axis_bits) - 1}]")
        self.axis = axis
        self._by_name = {m.name: m for m in self.db.messages}
        self._by_id: dict[int, cantools.database.Message] = {}
        for m in self.db.messages:
            if m.frame_id & ((1 << self.axis_bits) - 1):
                raise ProtocolError(f"{m.name}: DBC frame ID 0x{m.frame_id:03X} uses axis bits")
            if m.length != 8:
                raise ProtocolError(f"{m.name}: expected 8 data bytes, DBC says {m.length}")
            self._by_id[m.frame_id + axis] = m
        self._packers = {m.name: MessagePacker(m) for m in self.db.messages}
        for name in [*PAYLOAD_TYPES, *HEARTBEAT_NAMES.values()]:
            if name not in self._by_name:
                raise ProtocolError(f"{self.dbc_path}: message {name} missing")
        self._heartbeat_node = {self._by_name[n].frame_id + axis: node
                                for node, n in HEARTBEAT_NAMES.items()}
        for n in HEARTBEAT_NAMES.values():
            if not self._by_name[n].cycle_time:
                raise ProtocolError(f"{self.dbc_path}: {n} has no GenMsgCycleTime (the heartbeat period)")
        self.counts_modulo = 1 << self.signal_bits("EncoderFeedback", "MotorCounts")
        self._echo_mask = (1 << self.signal_bits("EncoderFeedback", "SyncEcho")) - 1
        self.rejected_modulo = 1 << self.signal_bits("AmpStatus", "RejectedCommands")
        self.sha256 = hashlib.sha256(self.dbc_path.read_bytes()).hexdigest()

    # -- IDs and metadata

    def frame_id(self, name: str) -> int:
        """Arbitration ID of DBC message ``name`` on this axis."""
        return self._by_name[name].frame_id + self.axis

    def message(self, name_or_id: str | int) -> cantools.database.Message:
        """The cantools message for a DBC name or an (axis) frame ID."""
        if isinstance(name_or_id, str):
            return self._by_name[name_or_id]
        return self._by_id[name_or_id]

    def frame_ids(self) -> list[int]:
        """Every frame ID of this axis."""
        return sorted(self._by_id)

    def cycle_time(self, name: str) -> float | None:
        """The DBC's GenMsgCycleTime of ``name`` in s, or None if event-driven."""
        ms = self._by_name[name].cycle_time
        return ms / 1000.0 if ms else None

    def sync_echo(self, cycle: int) -> int:
        """The SyncEcho that answers Sync ``cycle`` (the cycle counter's low bits)."""
        return cycle & self._echo_mask

    def heartbeat_period(self, node: Node) -> float:
        """Heartbeat period of ``node`` in s (its heartbeat's GenMsgCycleTime; always set)."""
        ms = self._by_name[HEARTBEAT_NAMES[node]].cycle_time
        assert ms, "checked at construction"
        return ms / 1000.0

    def quantizer(self, message: str, signal: str) -> Callable[[float], float]:
        """``f(value)``: what a receiver decodes when ``value`` is sent in ``message.signal`` (the
        DBC's scaling, raw = round((value - offset) / scale), then back), without a frame."""
        conv = self._by_name[message].get_signal_by_name(signal).conversion
        inner = getattr(conv, "_conversion", conv)
        scale, offset = float(inner.scale), float(inner.offset)

        def quantize(value: float) -> float:
            return round((value - offset) / scale) * scale + offset

        return quantize

    def signal_bits(self, message: str, signal: str) -> int:
        """Bit length of a signal (e.g. the encoder counter width)."""
        return self._by_name[message].get_signal_by_name(signal).length

    # -- encode

    def encode(self, payload: Payload, counter: int, timestamp: float = 0.0) -> can.Message:
        """A classic 8-byte frame for ``payload`` with alive counter and CRC set."""
        name = dbc_name(payload)
        msg_def = self._by_name[name]
        sig: dict[str, Any] = payload.signals()
        if name == EncoderFeedback.DBC_NAME:  # counts wrap modulo 2^bits (see PROTOCOL.md)
            sig["MotorCounts"] %= self.counts_modulo
            sig["LoadCounts"] %= self.counts_modulo
        sig[COUNTER_SIGNAL] = counter % COUNTER_MODULO
        sig[CRC_SIGNAL] = 0
        data = bytearray(self._packers[name].encode(sig))
        frame_id = msg_def.frame_id + self.axis
        data[0] = e2e_crc(frame_id, data)
        return can.Message(arbitration_id=frame_id, data=data, is_extended_id=False,
                           dlc=8, timestamp=timestamp)

    # -- decode

    def decode(self, msg: can.Message) -> Received | Rejected:
        """Check and decode one frame; never raises for bad frames."""
        ts = msg.timestamp
        fid = msg.arbitration_id
        if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id or msg.is_fd:
            return Rejected(fid, RejectReason.NOT_CLASSIC_DATA,
                            f"frame 0x{fid:X}: error={msg.is_error_frame} remote={msg.is_remote_frame} "
                            f"extended={msg.is_extended_id} fd={msg.is_fd}", ts)
        msg_def = self._by_id.get(fid)
        if msg_def is None:
            base = fid & ~((1 << self.axis_bits) - 1)
            if any(m.frame_id == base for m in self.db.messages):
                return Rejected(fid, RejectReason.WRONG_AXIS,
                                f"frame 0x{fid:03X} is for axis {fid - base}, not {self.axis}", ts)
            return Rejected(fid, RejectReason.UNKNOWN_ID, f"frame 0x{fid:03X} is not in the DBC", ts)
        data = bytes(msg.data)
        if len(data) != msg_def.length or msg.dlc != msg_def.length:
            return Rejected(fid, RejectReason.WRONG_LENGTH,
                            f"{msg_def.name} (0x{fid:03X}): {len(data)} bytes, expected {msg_def.length}",
                            ts, msg_def.name)
        expected = e2e_crc(fid, data)
        if data[0] != expected:
            return Rejected(fid, RejectReason.BAD_CRC,
                            f"{msg_def.name} (0x{fid:03X}): CRC 0x{data[0]:02X}, expected 0x{expected:02X}",
                            ts, msg_def.name)
        try:
            sig = self._packers[msg_def.name].decode(data)
            node = self._heartbeat_node.get(fid)
            if node is not None:
                payload: Payload = Heartbeat.from_signals_for(node, sig)
            else:
                payload = PAYLOAD_TYPES[msg_def.name].from_signals(sig)
        except (ValueError, KeyError) as exc:
            return Rejected(fid, RejectReason.UNDECODABLE,
                            f"{msg_def.name} (0x{fid:03X}): {exc}", ts, msg_def.name)
        return Received(fid, msg_def.name, payload, int(sig[COUNTER_SIGNAL]), ts)

    def decode_signals(self, msg: can.Message) -> dict[str, int | float]:
        """Scaled signal values of a frame of this axis (no E2E check); KeyError for an unknown ID."""
        return self.packer(msg.arbitration_id).decode(bytes(msg.data))

    def packer(self, name_or_id: str | int) -> MessagePacker:
        """The compiled packer of a DBC message (by name or frame ID of this axis)."""
        return self._packers[name_or_id if isinstance(name_or_id, str) else self._by_id[name_or_id].name]


class Endpoint:
    """One node's view of the protocol: encode with own counters, decode with checks.

    ``receive`` folds CRC and alive-counter checks into one verdict: a
    ``Received`` is a valid, fresh frame (the only kind that may feed a
    watchdog); anything else is a ``Rejected`` with its reason.
    """

    def __init__(self, codec: Codec, max_delta: int = 3) -> None:
        self.codec = codec
        self.counters = CounterSource()
        self.monitor = CounterMonitor(max_delta)
        self.last_verdict: CounterVerdict | None = None

    def make(self, payload: Payload, timestamp: float = 0.0) -> can.Message:
        """Encode ``payload`` with this endpoint's next alive counter."""
        return self.codec.encode(payload, self.counters.next(dbc_name(payload)), timestamp)

    def receive(self, msg: can.Message) -> Received | Rejected:
        """Decode ``msg`` and check its alive counter."""
        result = self.codec.decode(msg)
        if isinstance(result, Rejected):
            return result
        verdict = self.monitor.check(result.frame_id, result.counter)
        self.last_verdict = verdict
        if verdict is CounterVerdict.REPEATED:
            return Rejected(result.frame_id, RejectReason.REPEATED_COUNTER,
                            f"{result.name} (0x{result.frame_id:03X}): counter {result.counter} repeated",
                            result.timestamp, result.name)
        if verdict is CounterVerdict.WRONG_SEQUENCE:
            return Rejected(result.frame_id, RejectReason.WRONG_SEQUENCE,
                            f"{result.name} (0x{result.frame_id:03X}): counter jumped to {result.counter}",
                            result.timestamp, result.name)
        return result

