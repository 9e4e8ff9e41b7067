"""The log contract: every topic sea-hil logs, its JSON schema, and how records become JSON.

:data:`TOPICS` is the contract (``docs/foxglove.md`` documents it, a test checks the two agree).
Every schema stays within what the Foxglove/Lichtblick viewer parses
(:mod:`sea_hil.log.viewer_rules`).  :class:`Logger` is what the host needs from a log: the
writer (:mod:`sea_hil.log.writer`), its process variant and any test double implement it.
"""

from __future__ import annotations

import base64
import dataclasses
import enum
import math
import operator
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any, Protocol

import can
import cantools
import orjson

from sea_hil.protocol.dbc import axis_bits, load_dbc
from sea_hil.protocol.packing import MessagePacker
from sea_hil.resources import DBC_PATH

PART_SUFFIX = ".part"
LEVELS: dict[str, int] = {"DEBUG": 1, "INFO": 2, "WARNING": 3, "ERROR": 4, "FATAL": 5}
STATS_METADATA = "sea-hil.log_stats"
RUN_METADATA = "sea-hil"
RECOVERY_METADATA = "sea-hil.recovery"
LOG_TOPIC = "/log"
RX_TOPIC = "/can/rx"
TX_TOPIC = "/can/tx"
DECODED_PREFIX = "/can/decoded/"

# ------------------------------------------------------------------- schema helpers
#
# Every schema stays within what the Foxglove/Lichtblick viewer parses (sea_hil.log.viewer_rules):
# one scalar ``type`` per field, never a type list.  Non-finite numbers are written as null; the
# fields where that can happen say "May be null" in their description.

_NUM = {"type": "number"}
_INT = {"type": "integer"}
_BOOL = {"type": "boolean"}
_STR = {"type": "string"}


def _f(kind: dict[str, Any], description: str, null_when: str = "") -> dict[str, Any]:
    """A property of ``kind`` (one JSON type); ``null_when`` says when it is written as null."""
    text = f"{description}. May be null: {null_when}" if null_when else description
    return {**kind, "description": text}


def nullable(field: Mapping[str, Any]) -> bool:
    """Whether a property's description declares that it may be null (see :func:`_f`)."""
    return "May be null" in str(field.get("description", ""))


def value_schema(schema: Mapping[str, Any]) -> dict[str, Any]:
    """``schema`` as a JSON-Schema validator of message *values* should read it.

    The written schemas have one type per field (what the viewer parses); a field whose
    description says "May be null" also accepts null here.
    """
    out = dict(schema)
    props = schema.get("properties")
    if isinstance(props, Mapping):
        new_props = {}
        for name, field in props.items():
            field = value_schema(field) if field.get("type") == "object" else dict(field)
            if nullable(field) and isinstance(field.get("type"), str):
                field["type"] = [field["type"], "null"]
            new_props[name] = field
        out["properties"] = new_props
    return out


def _object_schema(title: str, description: str, props: dict[str, dict[str, Any]],
                   required: Iterable[str] = ()) -> dict[str, Any]:
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title,
            "description": description, "type": "object", "properties": props,
            "required": list(required), "additionalProperties": True}


_T = _f(_NUM, "controller time t in s")


@dataclasses.dataclass(frozen=True)
class TopicSpec:
    """One topic of the log contract: schema name, JSON schema and the declared fields.

    ``project`` is True for topics fed with (shared) dataclass records: the writer keeps only the
    declared fields.  Dict records always keep all their keys.
    """

    schema_name: str
    schema: dict[str, Any]
    project: bool = True

    @property
    def fields(self) -> tuple[str, ...]:
        return tuple(self.schema["properties"])


_FRAME_PROPS: dict[str, dict[str, Any]] = {
    "timestamp_ns": _f(_INT, "the frame's own timestamp (can.Message.timestamp) in ns",
                       "the interface gave the frame no timestamp"),
    "id": {"type": "integer", "minimum": 0, "description": "arbitration ID"},
    "id_hex": {"type": "string", "description": "arbitration ID as hex text, e.g. 0x180"},
    "name": _f(_STR, "DBC message name", "the ID is not in the DBC"),
    "is_extended": {"type": "boolean"},
    "is_fd": {"type": "boolean"},
    "is_error": {"type": "boolean"},
    "is_remote": {"type": "boolean"},
    "dlc": {"type": "integer", "minimum": 0},
    "data": {"type": "string", "contentEncoding": "base64", "description": "payload bytes, base64"},
    "data_hex": {"type": "string", "description": "payload bytes as hex, e.g. 4b0103..."},
    "channel": {"type": "string", "description": "python-can channel the frame was seen on"},
    "e2e": {"type": "string", "description": "host's E2E verdict for the frame ('' if not checked)"},
}


def _frame_spec(direction: str) -> TopicSpec:
    what = "received by the host" if direction == "rx" else "sent by the host"
    return TopicSpec("sea_hil.CanFrame", _object_schema(
        "sea_hil.CanFrame", f"raw CAN frame {what}; log time = host {direction} time",
        _FRAME_PROPS, ["id", "dlc", "data"]), project=False)


TOPICS: dict[str, TopicSpec] = {
    RX_TOPIC: _frame_spec("rx"),
    TX_TOPIC: _frame_spec("tx"),
    "/sea/state": TopicSpec("sea_hil.SeaState", _object_schema(
        "sea_hil.SeaState", "estimated actuator state, one per control cycle (SI units)", {
            "t": _T,
            "q": _f(_NUM, "load angle, rad"),
            "q_dot": _f(_NUM, "load velocity, rad/s"),
            "theta": _f(_NUM, "flywheel angle, rad"),
            "theta_dot": _f(_NUM, "flywheel velocity, rad/s"),
            "tau": _f(_NUM, "spring torque k(theta - q), Nm"),
            "tau_ref": _f(_NUM, "impedance torque reference tau*, Nm"),
            "tau_m": _f(_NUM, "motor torque command, Nm"),
            "current": _f(_NUM, "motor current command, A"),
            "q_ref": _f(_NUM, "reference position q*, rad"),
            "bridged": _f(_BOOL, "no valid feedback this cycle: the state was extrapolated"),
            "saturated": _f(_BOOL, "the current command was clamped to the amplifier limit"),
        })),
    "/safety/impedance": TopicSpec("sea_hil.Impedance", _object_schema(
        "sea_hil.Impedance", "rendered impedance and its modulation (eqs. 16-19), one per cycle", {
            "t": _T,
            "K": _f(_NUM, "rendered stiffness, Nm/rad"),
            "D": _f(_NUM, "rendered damping, Nm s/rad"),
            "K_nominal": _f(_NUM, "nominal stiffness, Nm/rad"),
            "D_bar": _f(_NUM, "damping for the power limit (eq. 19), Nm s/rad"),
            "energy_limited": _f(_BOOL, "K reduced by the energy limit"),
            "power_limited": _f(_BOOL, "D raised by the power limit"),
            "mode": _f(_STR, "impedance modulation mode"),
        })),
    "/safety/energy": TopicSpec("sea_hil.Energy", _object_schema(
        "sea_hil.Energy", "energy and power monitor (eqs. 2, 5), one per cycle", {
            "t": _T,
            "E_p": _f(_NUM, "virtual spring energy 1/2 K (q - q*)^2, J"),
            "V": _f(_NUM, "actuator storage function (eq. 5), J"),
            "P_act": _f(_NUM, "power into the load tau q_dot, W"),
            "P_con": _f(_NUM, "power at the control port tau_m theta_dot, W"),
            "E_act": _f(_NUM, "integral of P_act, J"),
            "E_con": _f(_NUM, "integral of P_con, J"),
            "behaviour": _f(_STR, "observed behaviour after eq. (2)"),
            "balance": _f(_NUM, "V(t1) - V(t0) - supplied energy over the monitor window, J (> 0: active)"),
            "active": _f(_BOOL, "the monitor observes active behaviour"),
            "energy_max": _f(_NUM, "E_p^max in force, J", "no energy limit in force (modulation off)"),
            "power_max": _f(_NUM, "P_act^max in force, W", "no power limit in force (modulation off)"),
            "E_avail": _f(_NUM, "energy the load could still receive: spring tau^2/2k + the rendered "
                                "field's work back to 0, J"),
            "delivered": _f(_NUM, "energy delivered to the load in the current excursion of P_act > 0, J"),
            "available": _f(_NUM, "E_avail when that excursion began, J (the energy check: delivered <= "
                                  "available (1 + margin))"),
            "power_excess": _f(_NUM, "int (P_act - P_max)+ dt over supervisor.power_excess_window, J",
                               "no power limit in force (modulation off)"),
        })),
    "/safety/supervisor": TopicSpec("sea_hil.Supervisor", _object_schema(
        "sea_hil.Supervisor", "supervisor state, on every change and at 1 Hz", {
            "t": _T,
            "state": _f(_STR, "supervisor state (INIT..SAFE)"),
            "reason_code": _f(_INT, "reason code (sea_hil.safety.supervisor.Reason)"),
            "reason": _f(_STR, "reason name, e.g. END_OF_RUN"),
            "reason_text": _f(_STR, "why the supervisor is in this state"),
            "stop_category": _f(_INT, "IEC 60204-1 stop category (0 or 1) of the stop in progress",
                                "no stop is in progress"),
            "changed": _f(_BOOL, "this record is a state change (else the 1 Hz repeat)"),
        }), project=False),
    "/loop/timing": TopicSpec("sea_hil.LoopTiming", _object_schema(
        "sea_hil.LoopTiming", "control loop timing, one per cycle; times in s (float), "
        "scheduled on the run's clock, the others relative to scheduled", {
            "cycle": _f(_INT, "cycle counter"),
            "scheduled": _f(_NUM, "scheduled start of the cycle on the run's clock, s"),
            "lateness": _f(_NUM, "actual start - scheduled start, s"),
            "feedback_arrival": _f(_NUM, "feedback arrival - scheduled, s", "feedback was missed"),
            "compute": _f(_NUM, "feedback-to-command compute time (CPU), s"),
            "send": _f(_NUM, "AmpCommand send - scheduled, s"),
            "overrun": _f(_BOOL, "the command went out after the next cycle was due"),
            "missed_feedback": _f(_BOOL, "feedback did not arrive before the deadline"),
        }), project=False),
    "/sim/truth": TopicSpec("sea_hil.SimTruth", _object_schema(
        "sea_hil.SimTruth", "virtual rig ground truth (in-process runs only), SI units", {
            "t": _f(_NUM, "simulated time, s"),
            "q": _f(_NUM, "load angle, rad"),
            "q_dot": _f(_NUM, "load velocity, rad/s"),
            "theta": _f(_NUM, "flywheel angle, rad"),
            "theta_dot": _f(_NUM, "flywheel velocity, rad/s"),
            "tau": _f(_NUM, "spring torque, Nm"),
            "tau_m": _f(_NUM, "motor torque, Nm"),
            "tau_ext": _f(_NUM, "external torque, Nm"),
            "P_act": _f(_NUM, "true power into the load, W"),
            "current": _f(_NUM, "actual amplifier current, A"),
        }), project=False),
    LOG_TOPIC: TopicSpec("foxglove.Log", {
        "title": "foxglove.Log", "description": "A log message", "type": "object",
        "properties": {
            "timestamp": {"type": "object", "title": "time", "properties": {
                "sec": {"type": "integer", "minimum": 0},
                "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}},
                "description": "Timestamp of log message"},
            "level": {"title": "foxglove.LogLevel", "description": "Log level", "oneOf": [
                {"title": name, "const": value} for name, value in
                [("UNKNOWN", 0), *LEVELS.items()]]},
            "message": {"type": "string", "description": "Log message"},
            "name": {"type": "string", "description": "Process or node name"},
            "file": {"type": "string", "description": "Filename"},
            "line": {"type": "integer", "minimum": 0, "description": "Line number in the file"},
        },
        "required": ["timestamp", "level", "message", "name", "file", "line"]}, project=False),
}

#: schema for topics outside :data:`TOPICS`: any object.
PERMISSIVE = TopicSpec("sea_hil.Record", _object_schema(
    "sea_hil.Record", "record on a topic outside the sea-hil log contract", {}), project=False)


def decoded_topic_spec(message: cantools.database.Message) -> TopicSpec:
    """Schema of ``/can/decoded/<name>``: one property per signal (+ ``<signal>_value`` for choices).

    A value-table signal is a string (its label, or the number as text for a value outside the
    table) and ``<signal>_value`` its number, for plots; ``units`` names the unit of each signal
    that has one.
    """
    props: dict[str, dict[str, Any]] = {
        "id": _f(_INT, "arbitration ID"),
        "axis": _f(_INT, "axis (low ID bits)"),
        "e2e": _f(_STR, "host's E2E verdict ('' if not checked)"),
        "direction": {"type": "string", "enum": ["rx", "tx"], "description": "rx or tx, seen from the host"},
    }
    units = {sig.name: _f(_STR, f"unit of {sig.name}") for sig in message.signals if sig.unit}
    if units:
        props["units"] = {"type": "object", "properties": units,
                          "description": "unit of each signal that has one"}
    for sig in message.signals:
        desc = f"{sig.comment or sig.name}" + (f"; unit: {sig.unit}" if sig.unit else "")
        if sig.choices:
            props[sig.name] = _f(_STR, desc + "; value-table label (the number as text outside the table)")
            props[f"{sig.name}_value"] = _f(_NUM, f"raw value of {sig.name}")
        else:
            props[sig.name] = _f(_NUM, desc)
    return TopicSpec(f"sea_hil.can.{message.name}", _object_schema(
        f"sea_hil.can.{message.name}", message.comment or message.name, props,
        ["id", "e2e"]), project=False)


def spec_for(topic: str) -> TopicSpec:
    """The registered spec of ``topic`` (``PERMISSIVE`` for unknown ones)."""
    return TOPICS.get(topic, PERMISSIVE)


# ------------------------------------------------------------------------ conversion


def to_jsonable(value: Any) -> Any:
    """Plain JSON value: NaN/inf -> None, enums -> str value or name, dataclasses -> dicts."""
    if value is None or isinstance(value, bool | str):
        return value
    if isinstance(value, enum.Enum):
        return value.value if isinstance(value.value, str) else value.name
    if isinstance(value, int):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if _is_record(value):
        return {name: to_jsonable(getattr(value, name)) for name in _field_names(type(value))}
    if isinstance(value, bytes | bytearray | memoryview):
        return base64.b64encode(bytes(value)).decode("ascii")
    if isinstance(value, list | tuple | set | frozenset):
        return [to_jsonable(v) for v in value]
    if hasattr(value, "item") and callable(value.item):  # numpy scalar
        return to_jsonable(value.item())
    if hasattr(value, "tolist"):  # numpy array
        return to_jsonable(value.tolist())
    return str(value)


def _is_record(value: Any) -> bool:
    """A record instance: a dataclass or a named tuple (the per-cycle records are named tuples)."""
    return (dataclasses.is_dataclass(value) and not isinstance(value, type)) or (
        isinstance(value, tuple) and hasattr(type(value), "_fields"))


def _field_names(kind: type) -> tuple[str, ...]:
    """The fields of a record type, in order."""
    fields = getattr(kind, "_fields", None)
    return tuple(fields) if fields is not None else tuple(f.name for f in dataclasses.fields(kind))


def project(spec: TopicSpec, record: Any) -> dict[str, Any]:
    """The JSON object written for ``record`` on a topic with ``spec`` (plain values)."""
    if isinstance(record, Mapping):
        return to_jsonable(record)
    if _is_record(record):
        names, getter = _getter(spec, type(record))
        return to_jsonable(dict(zip(names, getter(record), strict=True)))
    raise TypeError(f"record of type {type(record).__name__} is neither a dict, a dataclass nor a "
                    "named tuple")


#: values orjson writes as sea-hil means them (NaN and inf as null); anything else goes through
#: :func:`to_jsonable` first (enums, bytes, numpy, nested dataclasses)
_PLAIN = frozenset({float, int, bool, str, type(None)})
_GETTERS: dict[tuple[str, type], tuple[tuple[str, ...], Callable[[Any], tuple[Any, ...]]]] = {}


def _getter(spec: TopicSpec, kind: type) -> tuple[tuple[str, ...], Callable[[Any], tuple[Any, ...]]]:
    """(field names, getter of their values as a tuple) a ``kind`` record is projected to."""
    key = (spec.schema_name, kind)
    found = _GETTERS.get(key)
    if found is None:
        have = list(_field_names(kind))
        names = tuple(n for n in spec.fields if n in have) if spec.project and spec.fields else tuple(have)
        get = operator.attrgetter(*names) if names else (lambda r: ())
        getter = get if len(names) != 1 else (lambda r: (get(r),))
        found = _GETTERS[key] = (names, getter)
    return found


def record_json(spec: TopicSpec, record: Any) -> bytes:
    """The JSON bytes of ``record`` on a topic with ``spec``: :func:`project`, serialised (fast path).

    A dataclass of plain values (the per-cycle records) is serialised straight from its
    attributes by orjson, which writes NaN and inf as null as :func:`to_jsonable` does.
    """
    if _is_record(record):
        names, getter = _getter(spec, type(record))
        values = getter(record)
        obj = dict(zip(names, values, strict=True))
        plain = _PLAIN
        if all(type(v) in plain for v in values):
            return orjson.dumps(obj)
        return orjson.dumps(to_jsonable(obj))
    return orjson.dumps(project(spec, record))


def plain_json(obj: Mapping[str, Any]) -> bytes:
    """JSON bytes of a record sea-hil built from plain values (frames, decoded signals, events)."""
    return orjson.dumps(obj)


def ns_to_time(ns: int) -> dict[str, int]:
    """ns -> Foxglove time {sec, nsec}."""
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return {"sec": max(sec, 0), "nsec": nsec if sec >= 0 else 0}


class FrameDecoder:
    """Decodes raw frames over the DBC into ``/can/decoded/<name>`` records (writer side)."""

    def __init__(self, dbc_path: Path | str = DBC_PATH) -> None:
        self.db = load_dbc(dbc_path)
        self.axis_bits = axis_bits(self.db, dbc_path)
        self._by_base = {m.frame_id: m for m in self.db.messages}
        self._packers = {m.name: MessagePacker(m) for m in self.db.messages}
        self._units = {m.name: {s.name: s.unit for s in m.signals if s.unit} for m in self.db.messages}

    def message_for(self, frame_id: int) -> cantools.database.Message | None:
        """DBC message for an (axis) frame ID, or None."""
        return self._by_base.get(frame_id & ~((1 << self.axis_bits) - 1))

    def decode(self, frame_id: int, data: bytes, e2e: str = "") -> tuple[str, dict[str, Any]] | None:
        """(DBC name, decoded record) or None if the frame is not decodable."""
        message = self.message_for(frame_id)
        if message is None or len(data) != message.length:
            return None
        packer = self._packers[message.name]
        out: dict[str, Any] = {"id": frame_id, "axis": frame_id & ((1 << self.axis_bits) - 1),
                               "e2e": e2e}
        units = self._units[message.name]
        if units:
            out["units"] = units
        choices = packer.choices
        for name, value in packer.decode(data).items():
            table = choices.get(name)
            if table is None:
                out[name] = value
            else:  # the label, or the number as text outside the table; the number for plots
                label = table.get(int(value))
                out[name] = label if label is not None else str(value)
                out[f"{name}_value"] = value
        return message.name, out


def frame_record(msg: can.Message, channel: str, e2e: str, name: str | None) -> dict[str, Any]:
    """The raw ``/can/rx`` / ``/can/tx`` record of one frame."""
    data = bytes(msg.data)
    return {
        "timestamp_ns": round(msg.timestamp * 1e9) if msg.timestamp else None,
        "id": msg.arbitration_id, "id_hex": f"0x{msg.arbitration_id:03X}", "name": name,
        "is_extended": bool(msg.is_extended_id), "is_fd": bool(msg.is_fd),
        "is_error": bool(msg.is_error_frame), "is_remote": bool(msg.is_remote_frame),
        "dlc": int(msg.dlc), "data": base64.b64encode(data).decode("ascii"), "data_hex": data.hex(),
        "channel": channel or (str(msg.channel) if msg.channel is not None else ""), "e2e": e2e,
    }


class Logger(Protocol):
    """What the host hands records to (:class:`sea_hil.log.writer.McapLogger` and friends).

    Every call only enqueues and never blocks the control thread; False means the record was
    dropped (queue full).
    """

    def log(self, topic: str, log_time_ns: int, record: Any, publish_time_ns: int | None = None) -> bool: ...
    def log_frame(self, direction: str, msg: can.Message, log_time_ns: int, *,
                  channel: str = "", e2e: str = "") -> bool: ...
    def event(self, log_time_ns: int, level: str, text: str, name: str = "sea-hil") -> bool: ...
