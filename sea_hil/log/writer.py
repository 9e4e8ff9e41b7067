"""MCAP logging: the caller enqueues, a writer owns the file.

Three parts, so that the same writing code runs in a thread or in a process of its own:

* :class:`RecordWriter` (synchronous, one thread): turns log items -- records, raw frames, events
  -- into JSON messages of the log contract (:mod:`sea_hil.log.contract`), decodes every frame
  over the DBC into ``/can/decoded/<name>``, writes them to ``<name>.mcap.part`` and, with a live
  view, serves them over the Foxglove WebSocket protocol (:mod:`sea_hil.log.live`);
* :class:`McapLogger`: a bounded queue drained by a writer thread (lockstep and tests; the
  process variant is :class:`sea_hil.log.process.ProcessMcapLogger`);
* :class:`LogSettings`: everything a writer needs, picklable, so a child process can build one.

Hot path.  :meth:`McapLogger.log`, :meth:`~McapLogger.log_frame` and :meth:`~McapLogger.event`
only append a tuple to a bounded :class:`collections.deque` -- no JSON, no string formatting,
no lock, no disk.  Records are projected, converted and serialised by the writer.

Queue policy.  The queue holds at most ``queue_size`` records.  When it is full the record is
dropped (the producer never blocks), the call returns False and the drop is counted per topic.
The writer reports drops as a WARNING on ``/log`` as soon as it sees them and the totals go into
the ``sea-hil.log_stats`` metadata record at close, so ``sea-hil inspect`` can tell a gap in the
log from a gap on the bus.  With ``backpressure`` (lockstep runs, which have no deadline to
miss) the producer waits for room instead, so nothing is ever dropped.

Crash safety.  The file is written as ``<name>.mcap.part``.  Every ``flush_interval`` seconds
-- of wall-clock time and of log time, whichever comes first, so that a lockstep run (faster
than real time) loses no more simulated time than a real-time one -- the writer closes the open
chunk (zstd), flushes and fsyncs, so a crash loses at most about one interval.  A clean close
drains the queue, writes the summary and renames the file to ``<name>.mcap``.
``sea-hil recover`` rebuilds a valid file from a ``.part``.

Time.  Log times are what the caller passes (ns since the Unix epoch; a lockstep run passes its
wall-clock start + simulated time).  A given ``start_time_ns`` makes the file reproducible: the
same records give the same bytes (no wall-clock reading in it, chunks closed on log time only).
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import datetime
import hashlib
import json
import math
import os
import platform
import subprocess
import threading
import time
from pathlib import Path
from typing import Any, NamedTuple

import can

from sea_hil import __version__
from sea_hil.errors import LogError
from sea_hil.log.contract import (
    DECODED_PREFIX,
    LEVELS,
    LOG_TOPIC,
    PART_SUFFIX,
    RUN_METADATA,
    RX_TOPIC,
    STATS_METADATA,
    TOPICS,
    TX_TOPIC,
    FrameDecoder,
    TopicSpec,
    decoded_topic_spec,
    frame_record,
    ns_to_time,
    plain_json,
    record_json,
    spec_for,
)
from sea_hil.log.live import LiveSettings, LiveView
from sea_hil.log.viewer_rules import check_schema
from sea_hil.resources import DBC_PATH

#: kinds of log items: (RECORD, topic, log_ns, publish_ns | None, record),
#: (FRAME, topic, log_ns, direction, frame, channel, e2e), (EVENT, topic, log_ns, level, text, name)
RECORD, FRAME, EVENT, TOPIC = 0, 1, 2, 3  # TOPIC: a topic's spec, before its records (e.g. /user/...)


class FrameData(NamedTuple):
    """A CAN frame as the writer needs it: ``can.Message``'s attribute names, picklable and small."""

    arbitration_id: int
    data: bytes
    timestamp: float
    dlc: int
    is_extended_id: bool = False
    is_fd: bool = False
    is_error_frame: bool = False
    is_remote_frame: bool = False
    channel: str | None = None

    @classmethod
    def of(cls, msg: can.Message) -> FrameData:
        return cls(msg.arbitration_id, bytes(msg.data), msg.timestamp, msg.dlc, msg.is_extended_id,
                   msg.is_fd, msg.is_error_frame, msg.is_remote_frame,
                   None if msg.channel is None else str(msg.channel))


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


@dataclasses.dataclass(frozen=True)
class LogSettings:
    """What a log writer needs (picklable: a writer process builds its writer from it).

    ``path`` None writes no file (a live view only).  ``metadata`` maps metadata record names to
    string dicts; the writer adds the ``sea-hil`` record (version, git revision, DBC sha256,
    python).  ``attachments`` are (name, data, media_type); the DBC is attached unless an
    attachment of the same name is given.  ``start_time_ns`` given makes the file reproducible;
    ``frame_time_offset_ns`` is added to a frame's own timestamp for its publish time (lockstep:
    the run's epoch).
    """

    path: Path | None
    metadata: dict[str, dict[str, str]] = dataclasses.field(default_factory=dict)
    attachments: tuple[tuple[str, bytes, str], ...] = ()
    queue_size: int = 1 << 16
    flush_interval: float = 1.0
    dbc_path: Path = DBC_PATH
    chunk_size: int = 1 << 20
    start_time_ns: int | None = None
    frame_time_offset_ns: int = 0
    live: LiveSettings | None = None

    def __post_init__(self) -> None:
        if self.queue_size < 1:
            raise ValueError(f"queue_size must be >= 1, got {self.queue_size}")
        if not self.flush_interval > 0:
            raise ValueError(f"flush_interval must be > 0 s, got {self.flush_interval}")

    @classmethod
    def of(cls, path: Path | str | None, settings: dict[str, Any]) -> LogSettings:
        """A logger's keyword arguments as settings (``attachments`` any iterable, ``metadata`` None
        for none)."""
        settings = dict(settings)
        if "attachments" in settings:
            settings["attachments"] = tuple(settings["attachments"] or ())
        if settings.get("metadata") is None:
            settings.pop("metadata", None)
        return cls(path=None if path is None else Path(path), **settings)


def rename_no_overwrite(src: Path, dst: Path) -> None:
    """Rename ``src`` to ``dst`` unless ``dst`` exists (:class:`LogError`; ``src`` stays).

    A hard link then an unlink: atomic, and it fails instead of replacing a file that appeared
    meanwhile (``os.replace`` would overwrite it).  Where hard links are not supported, a check
    and ``os.rename``.
    """
    try:
        os.link(src, dst)
    except FileExistsError:
        raise LogError(f"{dst}: appeared while this log was written; nothing overwrites a log, so this "
                       f"one stays as {src}") from None
    except OSError:  # no hard links on this file system
        if dst.exists():
            raise LogError(f"{dst}: exists; nothing overwrites a log, so this one stays as {src}") from None
        os.rename(src, dst)
        return
    os.unlink(src)


class _McapFile:
    """The file side of a :class:`RecordWriter`: ``<name>.mcap.part``, chunks, summary, rename.

    Registers each schema and channel on first use and numbers each channel's messages.
    """

    def __init__(self, path: Path, settings: LogSettings, start_time_ns: int,
                 metadata: list[tuple[str, dict[str, str]]],
                 attachments: list[tuple[str, bytes, str]]) -> None:
        from mcap.writer import CompressionType, Writer

        self.path = path
        self.part_path = part_path(path)
        if path.exists():
            raise LogError(f"{path}: a log of that name exists; nothing overwrites a log (choose another)")
        try:
            self._file = open(self.part_path, "xb")  # noqa: SIM115 -- closed by finish()/abort()
        except FileExistsError:
            raise LogError(f"{self.part_path}: exists (another run is writing it, or crashed: "
                           "'sea-hil recover' it); nothing overwrites a log") from None
        except IsADirectoryError:
            raise LogError(f"{self.part_path}: is a folder") from None
        self._writer = Writer(self._file, chunk_size=settings.chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library=f"sea-hil {__version__}")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._sequence: dict[int, int] = {}
        for name, data in metadata:
            self._writer.add_metadata(name, data)
        for name, payload, media_type in attachments:
            self._writer.add_attachment(create_time=start_time_ns, log_time=start_time_ns, name=name,
                                        media_type=media_type, data=payload)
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
        rename_no_overwrite(self.part_path, self.path)

    def abort(self) -> None:
        """After a writer failure: keep what is on disk for ``sea-hil recover``."""
        with contextlib.suppress(Exception):
            self._file.flush()
            os.fsync(self._file.fileno())


class RecordWriter:
    """Log items -> MCAP messages (and live messages), synchronously; see the module docstring."""

    def __init__(self, settings: LogSettings) -> None:
        self.settings = settings
        self.path = settings.path
        #: a given start time makes the file reproducible: no wall-clock reading goes into it and
        #: chunks close on log time only (the same records give the same bytes)
        self.reproducible = settings.start_time_ns is not None
        self.start_time_ns = time.time_ns() if settings.start_time_ns is None else int(settings.start_time_ns)
        self.live_url = ""
        self.written = 0
        self.flushed = 0  #: messages on disk (flushed + fsynced) as of the last flush
        self.dropped = 0
        self.dropped_by_topic: dict[str, int] = {}
        #: records that reached the writer but could not be written (counted per topic; inspect
        #: reports the log INCOMPLETE)
        self.unwritable_by_topic: dict[str, int] = {}
        #: more entries for the close record (sea-hil.log_stats), e.g. the cycles the host ran
        self.extra_stats: dict[str, str] = {}
        self.last_time = 0
        self._reported_drops = 0
        self._file: _McapFile | None = None
        self._live: LiveView | None = None
        self._checked: set[str] = set()  # schema names checked against the viewer's rules
        self._decoded_specs: dict[str, TopicSpec] = {}
        self._topic_specs: dict[str, TopicSpec] = {}  # registered at run time (TOPIC items)
        self._bad_topics: set[str] = set()
        self._wall_flush = math.inf
        self._log_flush: float | None = None

    # -- lifecycle

    def open(self) -> None:
        """Open ``<path>.part`` (header, metadata, attachments) and the live view.

        The file is created exclusively: an existing ``.part`` (another run writing it) is an error.
        """
        s = self.settings
        self._decoder = FrameDecoder(s.dbc_path)
        dbc_bytes = Path(s.dbc_path).read_bytes()
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = _McapFile(self.path, s, self.start_time_ns, self._metadata_records(dbc_bytes),
                                   self._attachment_records(dbc_bytes))
        if s.live is not None:
            try:
                self._live = LiveView(s.live)
            except Exception:
                if self._file is not None:
                    self._file.abort()
                raise
            self.live_url = self._live.url
        if not self.reproducible:
            self._wall_flush = time.monotonic() + s.flush_interval

    @property
    def live_watched(self) -> threading.Event | None:
        """Set while a live viewer subscribes (None without a live view)."""
        return self._live.watched if self._live is not None else None

    def finish(self) -> Path | None:
        """Write the stats and the summary, rename ``.part`` -> ``.mcap``, stop the live view."""
        self.report_drops()
        if self._file is not None:
            self._file.finish({
                **{str(k): str(v) for k, v in self.extra_stats.items()},
                "written": str(self.written), "dropped": str(self.dropped),
                "dropped_by_topic": json.dumps(self.dropped_by_topic, sort_keys=True),
                "unwritable": str(sum(self.unwritable_by_topic.values())),
                "unwritable_by_topic": json.dumps(self.unwritable_by_topic, sort_keys=True),
                "queue_size": str(self.settings.queue_size),
                "closed_utc": _utc(max(self.last_time, self.start_time_ns) if self.reproducible
                                   else time.time_ns())})
        self.flushed = self.written
        if self._live is not None:
            self._live.close()
        return self.path

    def abort(self) -> None:
        """After a failure: keep what is on disk, stop the live view."""
        if self._file is not None:
            self._file.abort()
        if self._live is not None:
            with contextlib.suppress(Exception):
                self._live.close()

    # -- items

    def handle(self, item: tuple[Any, ...]) -> None:
        """Write one log item; a bad record is counted, reported on /log once per topic, never raises."""
        try:
            self._handle(item)
        except Exception as exc:  # a bad record must not stop the log
            self.unwritable_by_topic[item[1]] = self.unwritable_by_topic.get(item[1], 0) + 1
            if item[1] not in self._bad_topics:
                self._bad_topics.add(item[1])
                self.event(item[2], "ERROR", f"record on {item[1]} not logged: {exc!r}", "sea-hil.log")

    def _handle(self, item: tuple[Any, ...]) -> None:
        kind, topic, log_time = item[0], item[1], item[2]
        if kind == RECORD:
            spec = self._topic_specs.get(topic) or spec_for(topic)
            publish = item[3] if item[3] is not None else log_time
            self._write(topic, spec, log_time, publish, record_json(spec, item[4]))
        elif kind == FRAME:
            _, _, _, direction, msg, channel, e2e = item
            decoded = None
            if not (msg.is_error_frame or msg.is_remote_frame):
                decoded = self._decoder.decode(msg.arbitration_id, bytes(msg.data), e2e)
            rec = frame_record(msg, channel, e2e, decoded[0] if decoded else None)
            stamp = rec["timestamp_ns"]
            publish = stamp + self.settings.frame_time_offset_ns if stamp is not None else log_time
            self._write(topic, TOPICS[topic], log_time, publish, plain_json(rec))
            if decoded is not None:
                name, obj = decoded
                obj["direction"] = direction
                dtopic = DECODED_PREFIX + name
                dspec = self._decoded_specs.get(dtopic)
                if dspec is None:
                    message = self._decoder.message_for(msg.arbitration_id)
                    assert message is not None
                    dspec = self._decoded_specs[dtopic] = decoded_topic_spec(message)
                self._write(dtopic, dspec, log_time, publish, plain_json(obj))
        elif kind == TOPIC:
            check_schema(item[3].schema, item[3].schema_name)
            self._topic_specs[topic] = item[3]
        else:
            _, _, _, level, text, name = item
            self.event(log_time, level, text, name)

    def event(self, log_time: int, level: str, text: str, name: str) -> None:
        """A ``/log`` entry (foxglove.Log)."""
        obj = {"timestamp": ns_to_time(log_time), "level": LEVELS.get(str(level).upper(), 0),
               "message": str(text), "name": str(name), "file": "", "line": 0}
        self._write(LOG_TOPIC, TOPICS[LOG_TOPIC], log_time, log_time, plain_json(obj))

    def _write(self, topic: str, spec: TopicSpec, log_time: int, publish_time: int, data: bytes) -> None:
        if spec.schema_name not in self._checked:
            check_schema(spec.schema, spec.schema_name)  # the viewer would drop the channel
            self._checked.add(spec.schema_name)
        log_time, publish_time = int(log_time), int(publish_time)
        if self._file is not None:
            self._file.write(topic, spec, log_time, publish_time, data)
        if self._live is not None:
            self._live.publish(topic, spec.schema_name, spec.schema, data, log_time)
        self.written += 1
        if log_time > self.last_time:
            self.last_time = log_time

    # -- drops and flushes

    def add_drops(self, by_topic: dict[str, int]) -> None:
        """Count records dropped before they reached the writer (queue full)."""
        for topic, n in by_topic.items():
            self.dropped += n
            self.dropped_by_topic[topic] = self.dropped_by_topic.get(topic, 0) + n

    def report_drops(self) -> None:
        """A WARNING on /log when records were dropped since the last report."""
        if self.dropped > self._reported_drops:
            self.event(self.last_time, "WARNING",
                       f"log queue full (queue_size={self.settings.queue_size}): "
                       f"{self.dropped - self._reported_drops} records dropped, {self.dropped} in total; "
                       "by topic: " + json.dumps(self.dropped_by_topic, sort_keys=True), "sea-hil.log")
            self._reported_drops = self.dropped

    def flush_due(self) -> bool:
        """Whether a flush interval has passed, in log time or (unless reproducible) wall time."""
        if self._log_flush is None:
            self._log_flush = self.last_time + self.settings.flush_interval * 1e9
        return self.last_time >= self._log_flush or time.monotonic() >= self._wall_flush

    def flush(self) -> None:
        """Make everything written so far survive a crash; restart both flush intervals."""
        if self._file is not None:
            self._file.flush()
        self.flushed = self.written
        interval = self.settings.flush_interval
        if not self.reproducible:
            self._wall_flush = time.monotonic() + interval
        self._log_flush = self.last_time + interval * 1e9

    # -- what goes into the file besides messages

    def _metadata_records(self, dbc_bytes: bytes) -> list[tuple[str, dict[str, str]]]:
        """The ``sea-hil`` record (version, revision, DBC, python, start) and the caller's records."""
        s = self.settings
        meta = {k: {str(a): str(b) for a, b in v.items()} for k, v in s.metadata.items()}
        run = {"version": __version__, "git_revision": "",
               "dbc_sha256": hashlib.sha256(dbc_bytes).hexdigest(), "dbc_file": Path(s.dbc_path).name,
               "python": platform.python_version(), "started_utc": _utc(self.start_time_ns),
               "queue_size": str(s.queue_size), "flush_interval_s": str(s.flush_interval)}
        run.update(meta.get(RUN_METADATA, {}))  # the caller's keys win, ours stay
        if not run.get("git_revision"):
            run["git_revision"] = git_revision()
        return [(RUN_METADATA, run)] + [(k, v) for k, v in meta.items() if k != RUN_METADATA]

    def _attachment_records(self, dbc_bytes: bytes) -> list[tuple[str, bytes, str]]:
        """The caller's attachments, with the DBC first unless the caller attached one of that name."""
        attachments = [(n, d.encode() if isinstance(d, str) else bytes(d), m)
                       for n, d, m in self.settings.attachments]
        dbc_name = Path(self.settings.dbc_path).name
        if dbc_name not in {a[0] for a in attachments}:
            attachments.insert(0, (dbc_name, dbc_bytes, "text/plain"))
        return attachments


class QueueFront:
    """The enqueue calls both loggers share: each builds one item tuple and hands it to ``_put``.

    Subclasses provide ``_put(item, topic) -> bool`` (False: dropped) and ``log_frame`` (the
    thread logger queues the ``can.Message`` itself, the process logger a picklable copy).
    """

    def _put(self, item: tuple[Any, ...], topic: str) -> bool:
        raise NotImplementedError

    def log(self, topic: str, log_time_ns: int, record: Any, publish_time_ns: int | None = None) -> bool:
        """Enqueue ``record`` (dict or dataclass) on ``topic``; False if dropped. Never blocks."""
        return self._put((RECORD, topic, log_time_ns, publish_time_ns, record), topic)

    def event(self, log_time_ns: int, level: str, text: str, name: str = "sea-hil") -> bool:
        """Enqueue a ``/log`` entry (level DEBUG/INFO/WARNING/ERROR/FATAL)."""
        return self._put((EVENT, LOG_TOPIC, log_time_ns, level, text, name), LOG_TOPIC)

    def register_topic(self, topic: str, spec: TopicSpec) -> bool:
        """Enqueue ``spec`` for ``topic``'s later records (a topic outside the contract)."""
        return self._put((TOPIC, topic, 0, spec), topic)


class McapLogger(QueueFront):
    """Bounded-queue MCAP logger with a writer thread; see the module docstring for the policies.

    Keyword arguments are those of :class:`LogSettings`; ``backpressure`` makes a full queue
    wait instead of drop.  ``live_url`` says where the live view serves once started.
    """

    def __init__(self, path: Path | str | None, *, backpressure: bool = False, **settings: Any) -> None:
        self.settings = LogSettings.of(path, settings)
        self.path = self.settings.path
        self.part_path = None if self.path is None else part_path(self.path)
        self.queue_size = self.settings.queue_size
        self.backpressure = backpressure
        self.live_url = ""
        self.error: BaseException | None = None
        self._writer = RecordWriter(self.settings)
        self._queue: collections.deque[tuple[Any, ...]] = collections.deque()
        self._drop_lock = threading.Lock()
        self._drops: dict[str, int] = {}  # dropped here, not yet handed to the writer
        self._dropped = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._closed = False

    # -- hot path (any thread): append a tuple, nothing else

    def _put(self, item: tuple[Any, ...], topic: str) -> bool:
        if len(self._queue) >= self.queue_size:
            if self.backpressure and self.error is None and self._thread is not None:
                while len(self._queue) >= self.queue_size and self._thread.is_alive():
                    time.sleep(1e-4)  # lockstep: no deadline to miss, so wait for the writer
                self._queue.append(item)
                return True
            with self._drop_lock:
                self._dropped += 1
                self._drops[topic] = self._drops.get(topic, 0) + 1
            return False
        self._queue.append(item)
        return True

    def log_frame(self, direction: str, msg: can.Message, log_time_ns: int, *, channel: str = "",
                  e2e: str = "") -> bool:
        """Enqueue a raw frame (``direction`` 'rx' or 'tx'); do not mutate ``msg`` afterwards."""
        topic = RX_TOPIC if direction == "rx" else TX_TOPIC
        return self._put((FRAME, topic, log_time_ns, direction, msg, channel, e2e), topic)

    # -- counters

    @property
    def dropped(self) -> int:
        """Records dropped so far (queue full)."""
        return self._dropped

    @property
    def written(self) -> int:
        return self._writer.written

    @property
    def flushed(self) -> int:
        return self._writer.flushed

    @property
    def last_time_ns(self) -> int:
        """Latest log time written so far (ns)."""
        return self._writer.last_time

    # -- lifecycle

    def start(self) -> None:
        """Open ``<path>.part`` and the live view (errors surface here), start the writer thread."""
        if self._thread is not None:
            return
        self._writer.open()
        self.live_url = self._writer.live_url
        name = self.path.name if self.path is not None else "live"
        self._thread = threading.Thread(target=self._run, name=f"mcap-writer:{name}", daemon=True)
        self._thread.start()

    def close(self, stats: dict[str, str] | None = None) -> Path | None:
        """Drain the queue, finish the file, rename ``.part`` -> ``.mcap``; idempotent.

        ``stats``: more entries for the log's ``sea-hil.log_stats`` record (e.g. the cycles run).
        Returns the log's path (None without a file); :class:`LogError` if the writer failed.
        """
        if self._closed:
            return self.path
        if self._thread is None:
            self.start()
        assert self._thread is not None
        self._writer.extra_stats.update(stats or {})
        self._stop.set()
        self._thread.join()
        self._closed = True
        if self.error is not None:
            raise LogError(f"{self.part_path}: MCAP writer failed: {self.error!r}; "
                           "data up to the last flush can be rebuilt with 'sea-hil recover'")
        return self.path

    def __enter__(self) -> McapLogger:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- writer thread

    def _hand_over_drops(self) -> None:
        with self._drop_lock:
            drops, self._drops = self._drops, {}
        if drops:
            self._writer.add_drops(drops)
            self._writer.report_drops()

    def _run(self) -> None:
        queue, writer = self._queue, self._writer
        interval = self.settings.flush_interval
        try:
            while True:
                stopping = self._stop.is_set()
                due = False
                while queue and not due:
                    writer.handle(queue.popleft())
                    due = writer.flush_due()
                self._hand_over_drops()
                if due or writer.flush_due():
                    writer.flush()
                if stopping and not queue:
                    break
                if not queue:
                    self._stop.wait(min(0.005, interval))
            writer.finish()
        except BaseException as exc:
            self.error = exc
            writer.abort()
