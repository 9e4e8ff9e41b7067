"""The rig's CAN protocol: typed frames over ``firmware_protocol/sea_rig.dbc``.

The DBC is the only place that knows frame IDs, layouts and scaling; this module
loads it once with cantools and maps each message to a frozen dataclass with SI
fields.  It adds and checks the end-to-end protection every frame carries:

* byte 0: CRC-8/SAE-J1850 (poly 0x1D, init 0xFF, xorout 0xFF, check 0x4B; AUTOSAR
  ``Crc_CalculateCRC8``) over the 11-bit CAN ID as two bytes (little endian) followed by payload
  bytes 1..7;
* bits 8..11: a 4-bit alive counter, incremented by the sender per frame ID.

Decoding never raises on bad input: :meth:`Codec.decode` returns either a
:class:`Received` or a :class:`Rejected` naming the reason, and
:class:`CounterMonitor` classifies the alive counter per frame ID.
"""

from __future__ import annotations

import enum
import hashlib
import math
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import can
import cantools
from e2e.crc import calculate_crc8

DBC_PATH = Path(__file__).resolve().parent.parent / "firmware_protocol" / "sea_rig.dbc"

CRC_SIGNAL = "CRC"
COUNTER_SIGNAL = "AliveCounter"
COUNTER_MODULO = 16


def crc8_sae_j1850(data: bytes) -> int:
    """CRC-8/SAE-J1850 of ``data`` (reveng catalogue; check("123456789") = 0x4B).

    AUTOSAR's ``Crc_CalculateCRC8`` (the CRC of E2E profile 1), from the autosar-e2e package's C
    implementation: it runs for every frame sent and received, ~0.1 us instead of ~15 us.
    """
    return calculate_crc8(data)


def e2e_crc(arbitration_id: int, data: bytes) -> int:
    """The frame's E2E CRC: over the ID (2 bytes, little endian) and data bytes 1..7."""
    return crc8_sae_j1850(arbitration_id.to_bytes(2, "little") + bytes(data[1:]))


# ------------------------------------------------------------------ enums (value tables)


class Node(enum.IntEnum):
    """Nodes on one axis (Emergency.NodeId)."""

    HOST = 0
    ENCODER = 1
    AMPLIFIER = 2


class NodeState(enum.IntEnum):
    """Heartbeat node state."""

    BOOT = 0
    PREOP = 1
    OPERATIONAL = 2
    FAULT = 3


class AmpState(enum.IntEnum):
    """Amplifier power-stage state (AmpStatus.State)."""

    DISABLED = 0
    ENABLED = 1
    FAULT = 2


class AmpFault(enum.IntFlag):
    """Latched amplifier fault bits (AmpStatus.Fault*, Emergency.FaultBits)."""

    NONE = 0
    COMMAND_TIMEOUT = 1 << 0
    BAD_E2E = 1 << 1
    OVERCURRENT = 1 << 2
    OVERVELOCITY = 1 << 3
    UNDERVOLTAGE = 1 << 4
    OVERTEMPERATURE = 1 << 5
    HOST_HEARTBEAT_LOST = 1 << 6
    INTERNAL = 1 << 7


class ErrorCode(enum.IntEnum):
    """Emergency.ErrorCode value table."""

    NO_ERROR = 0x00
    COMMAND_TIMEOUT = 0x10
    HOST_HEARTBEAT_LOST = 0x11
    BAD_E2E = 0x12
    OVERCURRENT = 0x20
    OVERVELOCITY = 0x21
    UNDERVOLTAGE = 0x22
    OVERTEMPERATURE = 0x23
    MOTOR_ENCODER_ERROR = 0x30
    LOAD_ENCODER_ERROR = 0x31
    INTERNAL = 0x40


class AckedMessage(enum.IntEnum):
    """Ack.AckedMessage."""

    CONFIGURE = 1
    FAULT_RESET = 2


class AckResult(enum.IntEnum):
    """Ack.Result."""

    ACCEPTED = 0
    OUT_OF_RANGE = 1
    WRONG_STATE = 2
    CAUSE_ACTIVE = 3
    BAD_E2E = 4


_FAULT_SIGNALS = {
    AmpFault.COMMAND_TIMEOUT: "FaultCommandTimeout",
    AmpFault.BAD_E2E: "FaultBadE2E",
    AmpFault.OVERCURRENT: "FaultOvercurrent",
    AmpFault.OVERVELOCITY: "FaultOvervelocity",
    AmpFault.UNDERVOLTAGE: "FaultUndervoltage",
    AmpFault.OVERTEMPERATURE: "FaultOvertemperature",
    AmpFault.HOST_HEARTBEAT_LOST: "FaultHostHeartbeatLost",
    AmpFault.INTERNAL: "FaultInternal",
}


# ------------------------------------------------------------------------ frame types


@dataclass(frozen=True, slots=True)
class Sync:
    """Host -> all: starts control cycle ``cycle`` (wraps at 2^32)."""

    DBC_NAME: ClassVar[str] = "Sync"
    cycle: int

    def signals(self) -> dict[str, Any]:
        return {"CycleCounter": self.cycle & 0xFFFFFFFF}

    @classmethod
    def from_signals(cls, s: dict[str, Any]) -> Sync:
        return cls(cycle=int(s["CycleCounter"]))


@dataclass(frozen=True, slots=True)
class EncoderFeedback:
    """Encoder -> host: raw positions in counts (modulo 2^20), sampled on Sync ``sync_echo``."""

    DBC_NAME: ClassVar[str] = "EncoderFeedback"
    sync_echo: int
    motor_counts: int
    load_counts: int
    motor_error: bool = False
    load_error: bool = False
    motor_index_seen: bool = False
    load_index_seen: bool = False

    def signals(self) -> dict[str, Any]:
        return {
            "SyncEcho": self.sync_echo & 0xFF,
            "MotorCounts": self.motor_counts,
            "LoadCounts": self.load_counts,
            "MotorEncoderError": int(self.motor_error),
            "LoadEncoderError": int(self.load_error),
            "MotorIndexSeen": int(self.motor_index_seen),
            "LoadIndexSeen": int(self.load_index_seen),
        }

    @classmethod
    def from_signals(cls, s: dict[str, Any]) -> EncoderFeedback:
        return cls(
            sync_echo=int(s["SyncEcho"]),
            motor_counts=int(s["MotorCounts"]),
            load_counts=int(s["LoadCounts"]),
            motor_error=bool(s["MotorEncoderError"]),
            load_error=bool(s["LoadEncoderError"]),
            motor_index_seen=bool(s["MotorIndexSeen"]),
            load_index_seen=bool(s["LoadIndexSeen"]),
        )


@dataclass(frozen=True, slots=True)
class AmpCommand:
    """Host -> amplifier: motor current setpoint in A, enable flag."""

    DBC_NAME: ClassVar[str] = "AmpCommand"
    current: float
    enable: bool
    sync_echo: int = 0

    def signals(self) -> dict[str, Any]:
        return {"CurrentSetpoint": self.current, "Enable": int(self.enable),
                "SyncEcho": self.sync_echo & 0xFF}

    @classmethod
    def from_signals(cls, s: dict[str, Any]) -> AmpCommand:
        return cls(current=float(s["CurrentSetpoint"]), enable=bool(s["Enable"]),
                   sync_echo=int(s["SyncEcho"]))


@dataclass(frozen=True, slots=True)
class AmpStatus:
    """Amplifier -> host: state, measured current (A), latched faults, bus voltage (V)."""

    DBC_NAME: ClassVar[str] = "AmpStatus"
    state: AmpState
    current: float
    faults: AmpFault = AmpFault.NONE
    rejected_commands: int = 0
    sync_echo: int = 0
    bus_voltage: float = 0.0

    def signals(self) -> dict[str, Any]:
        s: dict[str, Any] = {
            "State": int(self.state), "MeasuredCurrent": self.current,
            "RejectedCommands": self.rejected_commands & 0xFF,
            "SyncEcho": self.sync_echo & 0xFF, "BusVoltage": self.bus_voltage,
        }
        for bit, name in _FAULT_SIGNALS.items():
            s[name] = int(bool(self.faults & bit))
        return s

    @classmethod
    def from_signals(cls, s: dict[str, Any]) -> AmpStatus:
        faults = AmpFault.NONE
        for bit, name in _FAULT_SIGNALS.items():
            if s[name]:
                faults |= bit
        return cls(state=AmpState(int(s["State"])), current=float(s["MeasuredCurrent"]),
                   faults=faults, rejected_commands=int(s["RejectedCommands"]),
                   sync_echo=int(s["SyncEcho"]), bus_voltage=float(s["BusVoltage"]))


@dataclass(frozen=True, slots=True)
class Heartbeat:
    """Any node -> all at the DBC's cycle time: node state and protocol version."""

    node: Node
    state: NodeState
    version_major: int
    version_minor: int
    uptime: float = 0.0  # s

    def signals(self) -> dict[str, Any]:
        uptime_ms = round(max(self.uptime, 0.0) * 1000.0) % (1 << 32)  # wraps at 2^32 ms
        return {"NodeState": int(self.state), "VersionMajor": self.version_major,
                "VersionMinor": self.version_minor, "Uptime": uptime_ms / 1000.0}

    @property
    def dbc_name(self) -> str:
        return HEARTBEAT_NAMES[self.node]

    @classmethod
    def from_signals_for(cls, node: Node, s: dict[str, Any]) -> Heartbeat:
        return cls(node=node, state=NodeState(int(s["NodeState"])),
                   version_major=int(s["VersionMajor"]), version_minor=int(s["VersionMinor"]),
                   uptime=float(s["Uptime"]))


@dataclass(frozen=True, slots=True)
class Configure:
    """Host -> amplifier: command watchdog (s), current limit (A), host heartbeat timeout (s)."""

    DBC_NAME: ClassVar[str] = "Configure"
    command_timeout: float
    current_limit: float
    host_heartbeat_timeout: float

    def signals(self) -> dict[str, Any]:
        return {"CommandTimeout": self.command_timeout, "CurrentLimit": self.current_limit,
                "HostHeartbeatTimeout": self.host_heartbeat_timeout}

    @classmethod
    def from_signals(cls, s: dict[str, Any]) -> Configure:
        return cls(command_timeout=float(s["CommandTimeout"]),
                   current_limit=float(s["CurrentLimit"]),
                   host_heartbeat_timeout=float(s["HostHeartbeatTimeout"]))


@dataclass(frozen=True, slots=True)
class FaultReset:
    """Host -> amplifier: clear latched faults whose causes are gone."""

    DBC_NAME: ClassVar[str] = "FaultReset"

    def signals(self) -> dict[str, Any]:
        return {}

    @classmethod
    def from_signals(cls, s: dict[str, Any]) -> FaultReset:
        return cls()


@dataclass(frozen=True, slots=True)
class Ack:
    """Amplifier -> host: answer to Configure or FaultReset."""

    DBC_NAME: ClassVar[str] = "Ack"
    acked: AckedMessage
    result: AckResult
    acked_counter: int

    def signals(self) -> dict[str, Any]:
        return {"AckedMessage": int(self.acked), "Result": int(self.result),
                "AckedCounter": self.acked_counter & 0xF}

    @classmethod
    def from_signals(cls, s: dict[str, Any]) -> Ack:
        return cls(acked=AckedMessage(int(s["AckedMessage"])), result=AckResult(int(s["Result"])),
                   acked_counter=int(s["AckedCounter"]))


@dataclass(frozen=True, slots=True)
class Emergency:
    """Node -> host on a fault edge (active=True raised, False cleared); one frame per node."""

    node: Node
    error_code: ErrorCode
    faults: AmpFault = AmpFault.NONE
    active: bool = True

    def signals(self) -> dict[str, Any]:
        return {"NodeId": int(self.node), "ErrorCode": int(self.error_code),
                "FaultBits": int(self.faults), "Active": int(self.active)}

    @property
    def dbc_name(self) -> str:
        return EMERGENCY_NAMES[self.node]

    @classmethod
    def from_signals(cls, s: dict[str, Any]) -> Emergency:
        return cls(node=Node(int(s["NodeId"])), error_code=ErrorCode(int(s["ErrorCode"])),
                   faults=AmpFault(int(s["FaultBits"])), active=bool(s["Active"]))


Payload = (Sync | EncoderFeedback | AmpCommand | AmpStatus | Heartbeat | Configure
           | FaultReset | Ack | Emergency)

HEARTBEAT_NAMES = {Node.HOST: "HeartbeatHost", Node.ENCODER: "HeartbeatEncoder",
                   Node.AMPLIFIER: "HeartbeatAmplifier"}
#: Each node that raises emergencies has a frame of its own (one sender, one alive counter per ID).
EMERGENCY_NAMES = {Node.ENCODER: "EmergencyEncoder", Node.AMPLIFIER: "EmergencyAmplifier"}
_TYPES: dict[str, type] = {
    t.DBC_NAME: t
    for t in (Sync, EncoderFeedback, AmpCommand, AmpStatus, Configure, FaultReset, Ack)
}
_TYPES.update({name: Emergency for name in EMERGENCY_NAMES.values()})


def dbc_name(payload: Payload) -> str:
    """The DBC message that carries ``payload`` (per node for heartbeats and emergencies)."""
    return payload.dbc_name if isinstance(payload, (Heartbeat, Emergency)) else payload.DBC_NAME


# ------------------------------------------------------------------------- verdicts


class RejectReason(enum.Enum):
    """Why a received frame was not used."""

    UNKNOWN_ID = "unknown_id"
    WRONG_AXIS = "wrong_axis"
    WRONG_LENGTH = "wrong_length"
    NOT_CLASSIC_DATA = "not_classic_data"  # remote, error, extended or FD frame
    BAD_CRC = "bad_crc"
    UNDECODABLE = "undecodable"  # signal value outside its value table
    REPEATED_COUNTER = "repeated_counter"  # stale: same alive counter as the last frame
    WRONG_SEQUENCE = "wrong_sequence"  # counter jumped further than max_delta allows


class CounterVerdict(enum.Enum):
    """Alive-counter check of a frame with a good CRC (after AUTOSAR E2E naming)."""

    INITIAL = "initial"  # first frame of this ID seen
    OK = "ok"  # counter advanced by exactly 1
    OK_SOME_LOST = "ok_some_lost"  # advanced by 2..max_delta: frames lost in between
    REPEATED = "repeated"  # not advanced: stale
    WRONG_SEQUENCE = "wrong_sequence"  # advanced by more than max_delta


@dataclass(frozen=True, slots=True)
class Received:
    """A frame with good length and CRC, decoded to its typed payload."""

    frame_id: int
    name: str
    payload: Payload
    counter: int
    timestamp: float


@dataclass(frozen=True, slots=True)
class Rejected:
    """A frame that failed a check; ``detail`` says what was seen."""

    frame_id: int
    reason: RejectReason
    detail: str
    timestamp: float
    name: str | None = None


class ProtocolError(RuntimeError):
    """The DBC does not describe the protocol this module expects."""


# ------------------------------------------------------------------------------ codec


class Codec:
    """Encode typed payloads to ``can.Message`` and decode them back, for one axis.

    Frame IDs for axis ``n`` are the DBC's IDs + ``n`` (the DBC attribute
    ``AxisFieldBits`` says how many low ID bits the axis takes).
    """

    def __init__(self, axis: int = 0, dbc_path: Path | str = DBC_PATH) -> None:
        self.dbc_path = Path(dbc_path)
        self.db = cantools.database.load_file(str(self.dbc_path))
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
        for name in [*_TYPES, *HEARTBEAT_NAMES.values()]:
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

    def signal_bits(self, message: str, signal: str) -> int:
        """Bit length of a signal (e.g. the encoder counter width)."""
        return self._by_name[message].get_signal_by_name(signal).length

    # -- encode

    def encode(self, payload: Payload, counter: int, timestamp: float = 0.0) -> can.Message:
        """A classic 8-byte frame for ``payload`` with alive counter and CRC set."""
        name = dbc_name(payload)
        msg_def = self._by_name[name]
        sig = payload.signals()
        if name == EncoderFeedback.DBC_NAME:  # counts wrap modulo 2^bits (see PROTOCOL.md)
            sig["MotorCounts"] %= self.counts_modulo
            sig["LoadCounts"] %= self.counts_modulo
        sig[COUNTER_SIGNAL] = counter % COUNTER_MODULO
        sig[CRC_SIGNAL] = 0
        data = bytearray(msg_def.encode(sig, strict=False))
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
            sig = msg_def.decode(data, decode_choices=False, scaling=True)
            node = self._heartbeat_node.get(fid)
            if node is not None:
                payload: Payload = Heartbeat.from_signals_for(node, sig)
            else:
                payload = _TYPES[msg_def.name].from_signals(sig)
        except (ValueError, KeyError) as exc:
            return Rejected(fid, RejectReason.UNDECODABLE,
                            f"{msg_def.name} (0x{fid:03X}): {exc}", ts, msg_def.name)
        return Received(fid, msg_def.name, payload, int(sig[COUNTER_SIGNAL]), ts)

    def decode_signals(self, msg: can.Message) -> dict[str, Any]:
        """Raw cantools decode with choice labels (for logs); may raise."""
        return self._by_id[msg.arbitration_id].decode(bytes(msg.data), decode_choices=True)


# ------------------------------------------------------------------- alive counters


class CounterMonitor:
    """Per-frame-ID alive-counter check on the receiving side.

    ``max_delta`` is the largest accepted counter advance (AUTOSAR MaxDeltaCounter):
    1 means no frame may be lost, 2..15 tolerates lost frames in between.
    """

    def __init__(self, max_delta: int = 3) -> None:
        if not 1 <= max_delta < COUNTER_MODULO:
            raise ValueError(f"max_delta {max_delta} out of range [1, {COUNTER_MODULO - 1}]")
        self.max_delta = max_delta
        self._last: dict[int, int] = {}

    def check(self, frame_id: int, counter: int) -> CounterVerdict:
        """Classify ``counter``; only frames not REPEATED/WRONG_SEQUENCE update the state."""
        last = self._last.get(frame_id)
        if last is None:
            self._last[frame_id] = counter
            return CounterVerdict.INITIAL
        delta = (counter - last) % COUNTER_MODULO
        if delta == 0:
            return CounterVerdict.REPEATED
        if delta > self.max_delta:
            self._last[frame_id] = counter  # resynchronise on the next frame
            return CounterVerdict.WRONG_SEQUENCE
        self._last[frame_id] = counter
        return CounterVerdict.OK if delta == 1 else CounterVerdict.OK_SOME_LOST

    def reset(self, frame_id: int | None = None) -> None:
        """Forget the last counter of one frame ID (or of all)."""
        if frame_id is None:
            self._last.clear()
        else:
            self._last.pop(frame_id, None)


class CounterSource:
    """Per-frame alive counters on the sending side (thread-safe: two threads may send one ID)."""

    def __init__(self) -> None:
        self._next: dict[str, int] = {}
        self._lock = threading.Lock()

    def next(self, name: str) -> int:
        """The counter for the next frame of DBC message ``name``."""
        with self._lock:
            value = self._next.get(name, 0)
            self._next[name] = (value + 1) % COUNTER_MODULO
        return value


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


# ---------------------------------------------------------------- counts <-> radians


class EncoderScale:
    """Counts <-> radians for the rig's encoders (from ``configs/rig.yaml``).

    The motor encoder sits on the motor shaft, which turns ``belt_ratio`` times per
    flywheel turn, so theta [rad] = counts * 2 pi / (cpr_motor * belt_ratio);
    q [rad] = counts * 2 pi / cpr_load.  Sampling is ``floor`` (an incremental
    encoder reports the last edge passed).
    """

    def __init__(self, motor_counts_per_rev: int, load_counts_per_rev: int,
                 belt_ratio: float) -> None:
        self.rad_per_motor_count = 2.0 * math.pi / (motor_counts_per_rev * belt_ratio)
        self.rad_per_load_count = 2.0 * math.pi / load_counts_per_rev

    @classmethod
    def from_rig(cls, rig: Any) -> EncoderScale:
        """Build from a :class:`sea_hil.config.RigConfig`."""
        return cls(rig.encoders.motor_counts_per_rev, rig.encoders.load_counts_per_rev,
                   rig.plant.belt_ratio)

    def theta(self, counts: int) -> float:
        """Flywheel angle theta in rad from unwrapped motor counts."""
        return counts * self.rad_per_motor_count

    def q(self, counts: int) -> float:
        """Load angle q in rad from unwrapped load counts."""
        return counts * self.rad_per_load_count

    def motor_counts(self, theta: float) -> int:
        """Unwrapped motor counts for flywheel angle theta (rad): floor."""
        return _floor_counts(theta / self.rad_per_motor_count)

    def load_counts(self, q: float) -> int:
        """Unwrapped load counts for load angle q (rad): floor."""
        return _floor_counts(q / self.rad_per_load_count)


def _floor_counts(x: float) -> int:
    """floor(x), but an x within float rounding of a count edge is that edge (theta(n) -> n)."""
    n = round(x)
    return n if abs(x - n) < 1e-9 else math.floor(x)


class CountUnwrapper:
    """Turns counts modulo ``modulo`` (2^20, :attr:`Codec.counts_modulo`) into a continuous count.

    Correct while the true change between two accepted samples is below half the
    modulo (2^19 counts; at 2000 counts/rev 262 revolutions) -- far beyond any rig speed.
    """

    def __init__(self, modulo: int) -> None:
        self.modulo = modulo
        self._last_raw: int | None = None
        self.value = 0

    def update(self, raw: int) -> int:
        """Feed one raw sample, return the unwrapped count."""
        if self._last_raw is None:
            self.value = raw if raw < self.modulo // 2 else raw - self.modulo
        else:
            delta = (raw - self._last_raw) % self.modulo
            if delta >= self.modulo // 2:
                delta -= self.modulo
            self.value += delta
        self._last_raw = raw
        return self.value
