"""MCAP logging: the control thread enqueues, a writer thread owns the file.

The log contract (topics, fields, units) is :data:`TOPICS`; ``docs/foxglove.md`` documents it.

Hot path.  :meth:`McapLogger.log`, :meth:`~McapLogger.log_frame` and :meth:`~McapLogger.event`
only append a tuple to a bounded :class:`collections.deque` -- no JSON, no string formatting,
no lock, no disk.  Records are projected, converted and serialised in the writer thread.

Queue policy.  The queue holds at most ``queue_size`` records.  When it is full the record is
dropped (the producer never blocks), the call returns False and the drop is counted per topic.
The writer thread reports drops as a WARNING on ``/log`` as soon as it sees them and the totals
go into the ``sea-hil.log_stats`` metadata record at close, so ``sea-hil inspect`` can tell a
gap in the log from a gap on the bus.  With ``backpressure`` (lockstep runs, which have no
deadline to miss) the producer waits for room instead, so nothing is ever dropped.

Crash safety.  The file is written as ``<name>.mcap.part``.  Every ``flush_interval`` seconds
-- of wall-clock time and of log time, whichever comes first, so that a lockstep run (faster
than real time) loses no more simulated time than a real-time one -- the writer thread closes
the open chunk (zstd), flushes and fsyncs, so a crash loses at most about one interval.
:meth:`McapLogger.close` drains the queue, writes the summary and renames the file to
``<name>.mcap``.  ``sea-hil recover`` rebuilds a valid file from a ``.part``.

Time.  Log times are what the caller passes (ns since the Unix epoch; a lockstep run passes its
wall-clock start + simulated time).  A given ``start_time_ns`` makes the file reproducible: the
same records give the same bytes (no wall-clock reading in it, chunks closed on log time only).
"""

from __future__ import annotations

import base64
import collections
import contextlib
import dataclasses
import datetime
import enum
import hashlib
import json
import math
import os
import platform
import subprocess
import threading
import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import can
import cantools

from sea_hil import __version__, protocol
from sea_hil.foxglove_live import LiveSettings, LiveView
from sea_hil.foxglove_rules import check_schema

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
# Every schema stays within what the Foxglove/Lichtblick viewer parses (sea_hil.foxglove_rules):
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
        })),
    "/safety/supervisor": TopicSpec("sea_hil.Supervisor", _object_schema(
        "sea_hil.Supervisor", "supervisor state, on every change and at 1 Hz", {
            "t": _T,
            "state": _f(_STR, "supervisor state (INIT..SAFE)"),
            "reason_code": _f(_INT, "reason code (sea_hil.supervisor.Reason)"),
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
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: to_jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, bytes | bytearray | memoryview):
        return base64.b64encode(bytes(value)).decode("ascii")
    if isinstance(value, list | tuple | set | frozenset):
        return [to_jsonable(v) for v in value]
    if hasattr(value, "item") and callable(value.item):  # numpy scalar
        return to_jsonable(value.item())
    if hasattr(value, "tolist"):  # numpy array
        return to_jsonable(value.tolist())
    return str(value)


def project(spec: TopicSpec, record: Any) -> dict[str, Any]:
    """The JSON object written for ``record`` on a topic with ``spec``."""
    if isinstance(record, Mapping):
        return to_jsonable(record)
    if dataclasses.is_dataclass(record) and not isinstance(record, type):
        if spec.project and spec.fields:
            return {name: to_jsonable(getattr(record, name)) for name in spec.fields
                    if hasattr(record, name)}
        return to_jsonable(record)
    raise TypeError(f"record of type {type(record).__name__} is neither a dict nor a dataclass")


def ns_to_time(ns: int) -> dict[str, int]:
    """ns -> Foxglove time {sec, nsec}."""
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return {"sec": max(sec, 0), "nsec": nsec if sec >= 0 else 0}


def git_revision(cwd: Path | None = None) -> str:
    """``git rev-parse HEAD`` of the sea-hil checkout, or '' when there is none."""
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=cwd or Path(__file__).parent,
                             capture_output=True, text=True, timeout=5, check=False)
    except (OSError, subprocess.SubprocessError):
        return ""
    return out.stdout.strip() if out.returncode == 0 else ""


def _utc(ns: int) -> str:
    """ISO 8601 UTC text of ``ns`` since the Unix epoch."""
    return datetime.datetime.fromtimestamp(ns / 1e9, datetime.UTC).isoformat()


def part_path(path: Path) -> Path:
    """``run.mcap`` -> ``run.mcap.part``."""
    return path.with_name(path.name + PART_SUFFIX)


class FrameDecoder:
    """Decodes raw frames over the DBC into ``/can/decoded/<name>`` records (writer side)."""

    def __init__(self, dbc_path: Path | str = protocol.DBC_PATH) -> None:
        self.db = cantools.database.load_file(str(dbc_path))
        attrs = self.db.dbc.attributes if self.db.dbc else {}
        self.axis_bits = int(attrs["AxisFieldBits"].value) if "AxisFieldBits" in attrs else 0
        self._by_base = {m.frame_id: m for m in self.db.messages}
        self._units = {m.name: {s.name: s.unit for s in m.signals if s.unit} for m in self.db.messages}

    def message_for(self, frame_id: int) -> cantools.database.Message | None:
        """DBC message for an (axis) frame ID, or None."""
        return self._by_base.get(frame_id & ~((1 << self.axis_bits) - 1))

    def decode(self, frame_id: int, data: bytes, e2e: str = "") -> tuple[str, dict[str, Any]] | None:
        """(DBC name, decoded record) or None if the frame is not decodable."""
        message = self.message_for(frame_id)
        if message is None or len(data) != message.length:
            return None
        try:
            signals = message.decode(data, decode_choices=True, scaling=True)
        except Exception:
            return None
        out: dict[str, Any] = {"id": frame_id, "axis": frame_id & ((1 << self.axis_bits) - 1),
                               "e2e": e2e}
        units = self._units[message.name]
        if units:
            out["units"] = units
        for name, value in signals.items():
            if isinstance(value, cantools.database.namedsignalvalue.NamedSignalValue):
                out[name] = value.name
                out[f"{name}_value"] = value.value
            elif message.get_signal_by_name(name).choices:  # a value outside the value table
                out[name] = str(to_jsonable(value))
                out[f"{name}_value"] = to_jsonable(value)
            else:
                out[name] = to_jsonable(value)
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


# ---------------------------------------------------------------------------- logger

_RECORD, _FRAME, _EVENT = 0, 1, 2


class _McapFile:
    """The file side of :class:`McapLogger`: ``<name>.mcap.part``, chunks, summary, rename.

    Used by the writer thread only.  Registers each schema and channel on first use (refusing a
    schema the viewer would drop) and numbers each channel's messages.
    """

    def __init__(self, logger: McapLogger, path: Path, dbc_bytes: bytes) -> None:
        from mcap.writer import CompressionType, Writer

        self.path = path
        self.part_path = part_path(path)
        self._file = open(self.part_path, "wb")  # noqa: SIM115 -- closed by finish()/abort()
        self._writer = Writer(self._file, chunk_size=logger.chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library=f"sea-hil {__version__}")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._sequence: dict[int, int] = {}
        for name, data in logger.metadata_records(dbc_bytes):
            self._writer.add_metadata(name, data)
        t = logger.start_time_ns
        for name, payload, media_type in logger.attachment_records(dbc_bytes):
            self._writer.add_attachment(create_time=t, log_time=t, name=name, media_type=media_type,
                                        data=payload)
        self.flush()

    def write(self, topic: str, spec: TopicSpec, log_time: int, publish_time: int, data: bytes) -> None:
        cid = self._channels.get(topic)
        if cid is None:
            sid = self._schemas.get(spec.schema_name)
            if sid is None:
                sid = self._writer.register_schema(spec.schema_name, "jsonschema",
                                                   json.dumps(spec.schema).encode())
                self._schemas[spec.schema_name] = sid
            cid = self._channels[topic] = self._writer.register_channel(topic, "json", sid)
        seq = self._sequence.get(cid, 0)
        self._sequence[cid] = seq + 1
        self._writer.add_message(cid, log_time=log_time, data=data, publish_time=publish_time, sequence=seq)

    def flush(self) -> None:
        """Close the open chunk, flush and fsync: everything so far survives a crash."""
        self._writer.flush()
        self._file.flush()
        os.fsync(self._file.fileno())

    def finish(self, stats: dict[str, str]) -> None:
        """Write the stats record and the summary, close, rename ``.part`` -> ``.mcap``."""
        self._writer.add_metadata(STATS_METADATA, stats)
        self._writer.finish()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()
        os.replace(self.part_path, self.path)

    def abort(self) -> None:
        """After a writer failure: keep what is on disk for ``sea-hil recover``."""
        with contextlib.suppress(Exception):
            self._file.flush()
            os.fsync(self._file.fileno())


class McapLogger:
    """Bounded-queue MCAP logger; see the module docstring for the policies.

    ``path`` None writes no file (a live view only).  ``metadata`` maps metadata record names to
    string dicts (e.g. ``{"bus": {"interface": "socketcan", "channel": "can0"}}``); the logger
    adds the ``sea-hil`` record (version, git revision, DBC sha256, python).  ``attachments`` are
    (name, data, media_type); the DBC is attached unless an attachment of the same name is given.
    ``live`` serves every record over the Foxglove WebSocket protocol as well
    (:mod:`sea_hil.foxglove_live`); ``live_url`` says where once started.
    """

    def __init__(self, path: Path | str | None, *, metadata: dict[str, dict[str, str]] | None = None,
                 attachments: list[tuple[str, bytes, str]] | None = None, queue_size: int = 1 << 16,
                 flush_interval: float = 1.0, dbc_path: Path | str = protocol.DBC_PATH,
                 chunk_size: int = 1 << 20, start_time_ns: int | None = None,
                 frame_time_offset_ns: int = 0, backpressure: bool = False,
                 live: LiveSettings | None = None) -> None:
        if queue_size < 1:
            raise ValueError(f"queue_size must be >= 1, got {queue_size}")
        if not flush_interval > 0:
            raise ValueError(f"flush_interval must be > 0 s, got {flush_interval}")
        self.path = None if path is None else Path(path)
        self.part_path = None if self.path is None else part_path(self.path)
        self.metadata = {k: {str(a): str(b) for a, b in v.items()} for k, v in (metadata or {}).items()}
        self.attachments = list(attachments or [])
        self.queue_size = queue_size
        self.flush_interval = flush_interval
        self.dbc_path = Path(dbc_path)
        self.chunk_size = chunk_size
        #: a given start time makes the file reproducible: no wall-clock reading goes into it and
        #: chunks close on log time only (the same records give the same bytes)
        self.reproducible = start_time_ns is not None
        self.start_time_ns = time.time_ns() if start_time_ns is None else int(start_time_ns)
        #: added to a frame's own timestamp for its publish time (lockstep: the run's epoch)
        self.frame_time_offset_ns = int(frame_time_offset_ns)
        #: wait for room instead of dropping when the queue is full (lockstep runs: no deadlines)
        self.backpressure = backpressure
        self.live_settings = live
        self.live_url = ""
        self._queue: collections.deque[tuple[Any, ...]] = collections.deque()
        self._drop_lock = threading.Lock()
        self._dropped_by_topic: dict[str, int] = {}
        self.dropped = 0
        self.written = 0
        #: messages on disk (flushed + fsynced) as of the last flush
        self.flushed = 0
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._closed = False
        self._last_time = 0
        self._file: _McapFile | None = None
        self._live: LiveView | None = None
        self._checked: set[str] = set()  # schema names checked against the viewer's rules
        self._decoded_specs: dict[str, TopicSpec] = {}

    # -- hot path (any thread): append a tuple, nothing else

    def _put(self, item: tuple[Any, ...], topic: str) -> bool:
        if len(self._queue) >= self.queue_size:
            if self.backpressure and self.error is None and self._thread is not None:
                while len(self._queue) >= self.queue_size and self._thread.is_alive():
                    time.sleep(1e-4)  # lockstep: no deadline to miss, so wait for the writer
                self._queue.append(item)
                return True
            with self._drop_lock:
                self.dropped += 1
                self._dropped_by_topic[topic] = self._dropped_by_topic.get(topic, 0) + 1
            return False
        self._queue.append(item)
        return True

    def log(self, topic: str, log_time_ns: int, record: Any, publish_time_ns: int | None = None) -> bool:
        """Enqueue ``record`` (dict or dataclass) on ``topic``; False if dropped. Never blocks."""
        return self._put((_RECORD, topic, log_time_ns, publish_time_ns, record), topic)

    def log_frame(self, direction: str, msg: can.Message, log_time_ns: int, *, channel: str = "",
                  e2e: str = "") -> bool:
        """Enqueue a raw frame (``direction`` 'rx' or 'tx'); do not mutate ``msg`` afterwards."""
        topic = RX_TOPIC if direction == "rx" else TX_TOPIC
        return self._put((_FRAME, topic, log_time_ns, direction, msg, channel, e2e), topic)

    def event(self, log_time_ns: int, level: str, text: str, name: str = "sea-hil") -> bool:
        """Enqueue a ``/log`` entry (level DEBUG/INFO/WARNING/ERROR/FATAL)."""
        return self._put((_EVENT, LOG_TOPIC, log_time_ns, level, text, name), LOG_TOPIC)

    def add_drops(self, by_topic: dict[str, int]) -> None:
        """Count records dropped before they reached this logger (:mod:`sea_hil.mcap_process`)."""
        with self._drop_lock:
            for topic, n in by_topic.items():
                self.dropped += n
                self._dropped_by_topic[topic] = self._dropped_by_topic.get(topic, 0) + n

    @property
    def last_time_ns(self) -> int:
        """Latest log time written so far (ns)."""
        return self._last_time

    # -- lifecycle

    def start(self) -> None:
        """Open ``<path>.part`` (header, metadata, attachments), start the live view and the writer."""
        if self._thread is not None:
            return
        # in the caller's thread: errors (bad path, bad DBC, port in use) surface here
        self._decoder = FrameDecoder(self.dbc_path)
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = _McapFile(self, self.path, self.dbc_path.read_bytes())
        if self.live_settings is not None:
            try:
                self._live = LiveView(self.live_settings)
            except Exception:
                if self._file is not None:
                    self._file.abort()
                raise
            self.live_url = self._live.url
        name = self.path.name if self.path is not None else "live"
        self._thread = threading.Thread(target=self._run, name=f"mcap-writer:{name}", daemon=True)
        self._thread.start()

    def close(self) -> Path | None:
        """Drain the queue, finish the file, rename ``.part`` -> ``.mcap``; idempotent.

        Returns the log's path (None without a file).
        """
        if self._closed:
            return self.path
        if self._thread is None:
            self.start()
        assert self._thread is not None
        self._stop.set()
        self._thread.join()
        if self._live is not None:
            self._live.close()
        self._closed = True
        if self.error is not None:
            raise RuntimeError(f"{self.part_path}: MCAP writer failed: {self.error!r}; "
                               f"data up to the last flush can be rebuilt with 'sea-hil recover'")
        return self.path

    def __enter__(self) -> McapLogger:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- what goes into the file besides messages

    def metadata_records(self, dbc_bytes: bytes) -> list[tuple[str, dict[str, str]]]:
        """The ``sea-hil`` record (version, revision, DBC, python, start) and the caller's records."""
        run = {"version": __version__, "git_revision": "",
               "dbc_sha256": hashlib.sha256(dbc_bytes).hexdigest(), "dbc_file": self.dbc_path.name,
               "python": platform.python_version(), "started_utc": _utc(self.start_time_ns),
               "queue_size": str(self.queue_size), "flush_interval_s": str(self.flush_interval)}
        run.update(self.metadata.get(RUN_METADATA, {}))  # the caller's keys win, ours stay
        if not run.get("git_revision"):
            run["git_revision"] = git_revision()
        return [(RUN_METADATA, run)] + [(k, v) for k, v in self.metadata.items() if k != RUN_METADATA]

    def attachment_records(self, dbc_bytes: bytes) -> list[tuple[str, bytes, str]]:
        """The caller's attachments, with the DBC first unless the caller attached one of that name."""
        attachments = [(n, d.encode() if isinstance(d, str) else bytes(d), m) for n, d, m in self.attachments]
        if self.dbc_path.name not in {a[0] for a in attachments}:
            attachments.insert(0, (self.dbc_path.name, dbc_bytes, "text/plain"))
        return attachments

    # -- writer thread

    def _write(self, topic: str, spec: TopicSpec, log_time: int, publish_time: int,
               obj: dict[str, Any]) -> None:
        if spec.schema_name not in self._checked:
            check_schema(spec.schema, spec.schema_name)  # the viewer would drop the channel
            self._checked.add(spec.schema_name)
        data = json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()
        log_time, publish_time = int(log_time), int(publish_time)
        if self._file is not None:
            self._file.write(topic, spec, log_time, publish_time, data)
        if self._live is not None:
            self._live.publish(topic, spec.schema_name, spec.schema, data, log_time)
        self.written += 1
        if log_time > self._last_time:
            self._last_time = log_time

    def _handle(self, item: tuple[Any, ...]) -> None:
        kind, topic, log_time = item[0], item[1], item[2]
        if kind == _RECORD:
            spec = spec_for(topic)
            publish = item[3] if item[3] is not None else log_time
            self._write(topic, spec, log_time, publish, project(spec, item[4]))
        elif kind == _FRAME:
            _, _, _, direction, msg, channel, e2e = item
            decoded = None
            if not (msg.is_error_frame or msg.is_remote_frame):
                decoded = self._decoder.decode(msg.arbitration_id, bytes(msg.data), e2e)
            rec = frame_record(msg, channel, e2e, decoded[0] if decoded else None)
            publish = (rec["timestamp_ns"] + self.frame_time_offset_ns if rec["timestamp_ns"] is not None
                       else log_time)
            self._write(topic, TOPICS[topic], log_time, publish, rec)
            if decoded is not None:
                name, obj = decoded
                obj["direction"] = direction
                dtopic = DECODED_PREFIX + name
                spec = self._decoded_specs.get(dtopic)
                if spec is None:
                    message = self._decoder.message_for(msg.arbitration_id)
                    assert message is not None
                    spec = self._decoded_specs[dtopic] = decoded_topic_spec(message)
                self._write(dtopic, spec, log_time, publish, obj)
        else:
            _, _, _, level, text, name = item
            self._write_event(log_time, level, text, name)

    def _write_event(self, log_time: int, level: str, text: str, name: str) -> None:
        obj = {"timestamp": ns_to_time(log_time), "level": LEVELS.get(str(level).upper(), 0),
               "message": str(text), "name": str(name), "file": "", "line": 0}
        self._write(LOG_TOPIC, TOPICS[LOG_TOPIC], log_time, log_time, obj)

    def _report_drops(self, reported: int) -> int:
        dropped = self.dropped
        if dropped > reported:
            with self._drop_lock:
                by_topic = dict(self._dropped_by_topic)
            self._write_event(self._last_time, "WARNING",
                              f"log queue full (queue_size={self.queue_size}): {dropped - reported} "
                              f"records dropped, {dropped} in total; by topic: "
                              + json.dumps(by_topic, sort_keys=True), "sea-hil.mcap_log")
        return dropped

    def _flush(self) -> None:
        if self._file is not None:
            self._file.flush()
        self.flushed = self.written

    def _run(self) -> None:
        queue = self._queue
        reported = 0
        interval = self.flush_interval
        wall_flush = math.inf if self.reproducible else time.monotonic() + interval
        log_flush: float | None = None  # next flush in log time (ns), set by the first record
        bad_topics: set[str] = set()
        try:
            while True:
                stopping = self._stop.is_set()
                due = False
                while queue and not due:
                    item = queue.popleft()
                    try:
                        self._handle(item)
                    except Exception as exc:  # a bad record must not stop the log
                        if item[1] not in bad_topics:
                            bad_topics.add(item[1])
                            self._write_event(item[2], "ERROR",
                                              f"record on {item[1]} not logged: {exc!r}", "sea-hil.mcap_log")
                    if log_flush is None:
                        log_flush = self._last_time + interval * 1e9
                    due = self._last_time >= log_flush or time.monotonic() >= wall_flush
                reported = self._report_drops(reported)
                if due or time.monotonic() >= wall_flush:
                    self._flush()
                    if not self.reproducible:
                        wall_flush = time.monotonic() + interval
                    log_flush = self._last_time + interval * 1e9
                if stopping and not queue:
                    break
                if not queue:
                    self._stop.wait(min(0.005, interval))
            self._finish()
        except BaseException as exc:
            self.error = exc
            if self._file is not None:
                self._file.abort()

    def _finish(self) -> None:
        with self._drop_lock:
            by_topic = dict(self._dropped_by_topic)
        if self._file is not None:
            self._file.finish({
                "written": str(self.written), "dropped": str(self.dropped),
                "dropped_by_topic": json.dumps(by_topic, sort_keys=True),
                "queue_size": str(self.queue_size),
                "closed_utc": _utc(max(self._last_time, self.start_time_ns) if self.reproducible
                                   else time.time_ns())})
        self.flushed = self.written
