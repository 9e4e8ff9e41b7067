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

import collections
import contextlib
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
from typing import Any

import can

from sea_hil import __version__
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
    project,
    spec_for,
)
from sea_hil.log.live import LiveSettings, LiveView
from sea_hil.log.viewer_rules import check_schema
from sea_hil.resources import DBC_PATH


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
                 flush_interval: float = 1.0, dbc_path: Path | str = DBC_PATH,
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
