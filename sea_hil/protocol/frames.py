"""The rig protocol's frames as typed values: one frozen dataclass per DBC message, SI fields.

The DBC (``firmware_protocol/sea_rig.dbc``) is the only place that knows IDs, layouts and
scaling; :mod:`sea_hil.protocol.codec` maps each message to the dataclass here.  The enums
mirror the DBC's value tables (a test checks that they agree).  Building a frame (this module)
is apart from sending it (a bus): the bytes are tested without a transport.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Any, ClassVar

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
_FAULT_BITS = tuple((int(bit), name) for bit, name in _FAULT_SIGNALS.items())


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
        bits = int(self.faults)  # plain int operations: IntFlag arithmetic is slow on the hot path
        for bit, name in _FAULT_BITS:
            s[name] = 1 if bits & bit else 0
        return s

    @classmethod
    def from_signals(cls, s: dict[str, Any]) -> AmpStatus:
        bits = 0
        for bit, name in _FAULT_BITS:
            if s[name]:
                bits |= bit
        return cls(state=AmpState(int(s["State"])), current=float(s["MeasuredCurrent"]),
                   faults=AmpFault(bits), rejected_commands=int(s["RejectedCommands"]),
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
PAYLOAD_TYPES: dict[str, Any] = {  # DBC name -> payload class (has from_signals)
    t.DBC_NAME: t
    for t in (Sync, EncoderFeedback, AmpCommand, AmpStatus, Configure, FaultReset, Ack)
}
PAYLOAD_TYPES.update({name: Emergency for name in EMERGENCY_NAMES.values()})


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
