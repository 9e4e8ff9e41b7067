"""``sea-hil export LOG OUT.{asc,blf,log,csv}``: the raw frames for CAN tools.

Both directions (``/can/rx`` and ``/can/tx``), each frame with its direction, stamped with its
log time (s since the Unix epoch; a lockstep log's time line is its wall-clock start plus the
simulated time).

Formats.  ``.asc`` (Vector CANalyzer/CANoe), ``.blf`` (Vector binary) and ``.log`` (can-utils)
are written by python-can's writers, so python-can's readers (``can.LogReader``), Vector's tools,
SavvyCAN and ``cantools decode`` read them; the direction is their Rx/Tx field.  The ASC header
date, its trigger block and the BLF measurement start are the log's start (its first message; ASC
dates in local time, as CANalyzer writes them), not the time of the export, and the frames'
times count from it.  ``.csv`` is sea-hil's own table (python-can's CSV has no direction and
base64 payloads), one frame a row: :data:`CSV_COLUMNS` -- ``timestamp`` (s, exact to the ns),
``direction`` (rx/tx, seen from the host), ``id`` (hex, ``0x180``), ``extended``, ``remote``,
``error`` (0/1), ``dlc``, ``data`` (payload hex, ``d40001...``), ``name`` (DBC message name) and
``e2e`` (the host's E2E verdict for a received frame).

Order: the order of the bus as the host saw it.  The host logs every frame once, when it has
sent it or when it handles it on receipt, and the writer keeps that order in the file (one queue
and one writer for every topic; rx and tx are two channels of it).  Frames are sorted by log
time and, on equal log times, kept in file order.  In a lockstep log a Sync and the replies it
causes share one log time (simulated time does not pass between them), and file order puts the
Sync first: the host sends it, then receives EncoderFeedback and AmpStatus, then sends
AmpCommand.  In a real-time log the log times already differ and agree with file order; sorting
by time first keeps the output monotonic in time, which the formats expect (only a step of the
host's wall clock during a run would make the two disagree; time wins then).  Neither the
per-channel sequence numbers (rx and tx count separately) nor "rx before tx" can order the two
directions.

No export writes over its input, and an output path that is a directory is refused
(:class:`~sea_hil.errors.LogError`).
"""

from __future__ import annotations

import base64
import csv
import json
import os
from dataclasses import dataclass
from datetime import datetime, timedelta
from pathlib import Path
from typing import Any

import can

from sea_hil.errors import LogError
from sea_hil.log.contract import RX_TOPIC, TX_TOPIC
from sea_hil.log.reader import Log

FORMATS = (".asc", ".blf", ".log", ".csv")
CSV_COLUMNS = ("timestamp", "direction", "id", "extended", "remote", "error", "dlc", "data", "name", "e2e")


@dataclass(frozen=True)
class Frame:
    """One logged frame: the ``can.Message`` (timestamp = log time in s) and what the log adds."""

    message: can.Message
    direction: str  # "rx" or "tx", seen from the host
    log_time_ns: int
    name: str  # DBC message name, "" if unknown
    e2e: str  # the host's E2E verdict, "" if not checked


def frame_to_message(rec: dict[str, Any], direction: str, log_time_ns: int) -> can.Message:
    """A ``/can/rx`` / ``/can/tx`` record -> ``can.Message`` stamped with its log time (s)."""
    return can.Message(timestamp=log_time_ns / 1e9, arbitration_id=int(rec["id"]),
                       is_extended_id=bool(rec.get("is_extended")),
                       is_remote_frame=bool(rec.get("is_remote")),
                       is_error_frame=bool(rec.get("is_error")), is_fd=bool(rec.get("is_fd")),
                       dlc=int(rec["dlc"]), data=base64.b64decode(rec["data"]), is_rx=direction == "rx",
                       check=False)


def load_records(log: Log | Path | str, *, rx: bool = True, tx: bool = True) -> list[Frame]:
    """The log's raw frames in bus order: log time, then file order (see the module docstring)."""
    log = log if isinstance(log, Log) else Log(log)
    wanted = {RX_TOPIC: "rx"} if rx else {}
    if tx:
        wanted[TX_TOPIC] = "tx"
    frames: list[Frame] = []
    for topic, m in log.iter_all():  # file order
        direction = wanted.get(topic)
        if direction is None:
            continue
        try:
            rec = json.loads(m.data)
            msg = frame_to_message(rec, direction, m.log_time)
        except (ValueError, KeyError, TypeError) as exc:
            raise LogError(f"{log.path}: bad frame record on {topic} at log time {m.log_time}: "
                           f"{exc}") from None
        frames.append(Frame(msg, direction, m.log_time, str(rec.get("name") or ""),
                            str(rec.get("e2e") or "")))
    frames.sort(key=lambda f: f.log_time_ns)  # stable: equal log times keep file order
    return frames


def load_frames(log: Log | Path | str, *, rx: bool = True, tx: bool = True) -> list[can.Message]:
    """The log's raw frames as ``can.Message`` in bus order (:func:`load_records`)."""
    return [f.message for f in load_records(log, rx=rx, tx=tx)]


def check_output(src: Path, dst: Path) -> None:
    """Refuse an output that is the input (also through a link) or an existing directory."""
    if dst.is_dir():
        raise LogError(f"{dst}: output is a directory; give a file name, e.g. {dst / (src.stem + '.asc')}")
    same = dst.resolve() == src.resolve()
    if not same and dst.exists():
        try:
            same = os.path.samefile(src, dst)
        except OSError:
            same = False
    if same:
        raise LogError(f"output {dst} is the input log {src}: refusing to write over it")


def _csv_time(ns: int) -> str:
    """ns since the epoch -> s as text, exact (no float rounding)."""
    sign = "-" if ns < 0 else ""
    ns = abs(ns)
    return f"{sign}{ns // 1_000_000_000}.{ns % 1_000_000_000:09d}"


def write_csv(frames: list[Frame], dst: Path) -> None:
    """sea-hil's CSV (:data:`CSV_COLUMNS`)."""
    with open(dst, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(CSV_COLUMNS)
        for fr in frames:
            m = fr.message
            w.writerow([_csv_time(fr.log_time_ns), fr.direction, f"0x{m.arbitration_id:X}",
                        int(m.is_extended_id), int(m.is_remote_frame), int(m.is_error_frame), m.dlc,
                        bytes(m.data).hex(), fr.name, fr.e2e])


def _start_ms(start_ns: int) -> int:
    """The measurement start in whole ms (what the ASC and BLF headers carry)."""
    return start_ns // 1_000_000


class _AscWriter(can.ASCWriter):
    """python-can's ASC writer with the measurement -- header date, trigger block and the zero of
    the frames' times -- at the log's start (ns since the epoch), not at the export's time and the
    first frame."""

    def __init__(self, file: str, start_ns: int) -> None:
        ms = _start_ms(start_ns)
        self._start = ms / 1000  # frames count from the header's ms: their sub-ms part is kept
        self._start_dt = datetime.fromtimestamp(ms // 1000) + timedelta(milliseconds=ms % 1000)
        super().__init__(file)

    def _format_header_datetime(self, dt: datetime) -> str:
        # three digits of ms, zero-padded: python-can 4.6 writes 11 ms as ".11", which its own
        # reader (and CANoe) reads as 110 ms
        start = self._start_dt
        return start.strftime(self.FORMAT_DATE.format(f"{start.microsecond // 1000:03d}"))

    def log_event(self, message: str, timestamp: float | None = None) -> None:
        if message and not self.header_written:
            self.started = self.last_timestamp = self._start
            self.file.write(f"Begin Triggerblock {self._format_header_datetime(datetime.now())}\n")
            self.header_written = True
            super().log_event("Start of measurement")
        super().log_event(message, timestamp)


def _python_can_writer(dst: Path, start_ns: int) -> can.io.generic.MessageWriter:
    ext = dst.suffix.lower()
    if ext == ".asc":
        return _AscWriter(str(dst), start_ns)
    writer = can.Logger(str(dst))
    if isinstance(writer, can.BLFWriter):
        writer.start_timestamp = _start_ms(start_ns) / 1000  # the header's SYSTEMTIME has ms
    return writer


def export(src: Path | str, dst: Path | str) -> int:
    """Write ``src``'s frames to ``dst`` (format by extension); returns the frame count."""
    src, dst = Path(src), Path(dst)
    check_output(src, dst)
    if dst.suffix.lower() not in FORMATS:
        raise LogError(f"{dst}: unsupported extension {dst.suffix!r}; use one of {', '.join(FORMATS)}")
    log = Log(src)
    rng = log.time_range()
    frames = load_records(log)
    dst.parent.mkdir(parents=True, exist_ok=True)
    if dst.suffix.lower() == ".csv":
        write_csv(frames, dst)
        return len(frames)
    with _python_can_writer(dst, rng[0] if rng is not None else 0) as writer:
        for fr in frames:
            writer.on_message_received(fr.message)
    return len(frames)
