"""The MCAP logger in a process of its own, for real-time runs.

:class:`McapLogger`'s writer thread turns every record into JSON, decodes every CAN frame and
compresses chunks: about 80 % of a core at 1 kHz, all of it under the interpreter lock that the
control thread (and an in-process virtual rig) need too.  :class:`ProcessMcapLogger` has the same
API, but its writer is a child process: the control thread only puts a small tuple on a bounded
``multiprocessing`` queue (the pickling happens in the queue's feeder thread), so logging costs
the control loop a few microseconds per record at any rate.

Policies, as for :class:`McapLogger`: never block (``put_nowait``; a full queue drops the record,
counts it per topic, and the counts go into the log's ``sea-hil.log_stats`` metadata at close);
the file is ``<name>.mcap.part`` until a clean close renames it.  If the host process dies (kill
-9), the child notices within 0.1 s, writes what it already received and finishes the file, so
the log ends where the host stopped.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import queue as queue_module
import signal
import threading
from pathlib import Path
from typing import Any

import can

from sea_hil.log.contract import LOG_TOPIC, RX_TOPIC, TX_TOPIC
from sea_hil.log.live import LiveSettings
from sea_hil.log.writer import McapLogger
from sea_hil.resources import DBC_PATH

_STOP = "__stop__"
_PARENT_POLL = 0.1  # s
_NICENESS = 10  # lower scheduling priority of the writer process


def _child(path: str | None, kwargs: dict[str, Any], items: multiprocessing.Queue, results: Any,
           parent: int) -> None:
    """Writer process: move queued records into a thread-mode McapLogger until told to stop."""
    # The terminal's Ctrl-C goes to the whole process group; the parent decides when the writer
    # stops (it sends _STOP after the amplifier is disabled), so the writer ignores SIGINT.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    with contextlib.suppress(OSError):
        os.nice(_NICENESS)  # the control loop's wake-ups must win the CPU over the log writer
    logger = McapLogger(None if path is None else Path(path), **kwargs)
    try:
        logger.start()
    except Exception as exc:
        results.send(("failed", repr(exc)))
        return
    results.send(("ready", logger.live_url))
    orphaned = False
    while True:
        try:
            item = items.get(timeout=_PARENT_POLL)
        except queue_module.Empty:
            if os.getppid() != parent:
                orphaned = True
                break
            continue
        if item[0] == _STOP:
            logger.add_drops(item[1])
            break
        kind, topic, *rest = item
        if kind == "log":
            logger.log(topic, *rest)
        elif kind == "frame":
            direction, msg, log_time_ns, channel, e2e = rest
            logger.log_frame(direction, msg, log_time_ns, channel=channel, e2e=e2e)
        else:
            logger.event(*rest)
    if orphaned:
        logger.event(logger.last_time_ns, "ERROR", "host process died; log closed by the writer process")
    try:
        final = logger.close()
        results.send((final, logger.written, logger.dropped, logger.flushed, ""))
    except Exception as exc:  # reported to the parent; the .part file stays for `sea-hil recover`
        results.send((None, logger.written, logger.dropped, logger.flushed, repr(exc)))


class ProcessMcapLogger:
    """:class:`McapLogger`'s API with the writer in a child process (see the module docstring)."""

    def __init__(self, path: Path | str | None, *, metadata: dict[str, dict[str, str]] | None = None,
                 attachments: list[tuple[str, bytes, str]] | None = None, queue_size: int = 1 << 16,
                 flush_interval: float = 1.0, dbc_path: Path | str = DBC_PATH,
                 live: LiveSettings | None = None) -> None:
        self.path = None if path is None else Path(path)
        self.live_url = ""
        self._kwargs = {"metadata": metadata, "attachments": attachments, "queue_size": queue_size,
                        "flush_interval": flush_interval, "dbc_path": Path(dbc_path), "live": live}
        ctx = multiprocessing.get_context("spawn")  # never fork a process that runs threads
        self._items: multiprocessing.Queue = ctx.Queue(maxsize=queue_size)
        self._results, child_end = ctx.Pipe(duplex=False)
        name = self.path.name if self.path is not None else "live"
        self._process = ctx.Process(target=_child, name=f"mcap-writer:{name}", daemon=False,
                                    args=(None if self.path is None else str(self.path), self._kwargs,
                                          self._items, child_end, os.getpid()))
        self._drop_lock = threading.Lock()
        self._dropped_by_topic: dict[str, int] = {}
        self.dropped = 0
        self.written = 0
        self.flushed = 0
        self._closed = False

    # -- hot path

    def _put(self, item: tuple[Any, ...], topic: str) -> bool:
        try:
            self._items.put_nowait(item)
            return True
        except queue_module.Full:
            with self._drop_lock:
                self.dropped += 1
                self._dropped_by_topic[topic] = self._dropped_by_topic.get(topic, 0) + 1
            return False

    def log(self, topic: str, log_time_ns: int, record: Any, publish_time_ns: int | None = None) -> bool:
        """Enqueue ``record`` (dict or dataclass) on ``topic``; False if dropped. Never blocks."""
        return self._put(("log", topic, log_time_ns, record, publish_time_ns), topic)

    def log_frame(self, direction: str, msg: can.Message, log_time_ns: int, *, channel: str = "",
                  e2e: str = "") -> bool:
        """Enqueue a raw frame (``direction`` 'rx' or 'tx')."""
        topic = RX_TOPIC if direction == "rx" else TX_TOPIC
        return self._put(("frame", topic, direction, msg, log_time_ns, channel, e2e), topic)

    def event(self, log_time_ns: int, level: str, text: str, name: str = "sea-hil") -> bool:
        """Enqueue a ``/log`` entry."""
        return self._put(("event", LOG_TOPIC, log_time_ns, level, text, name), LOG_TOPIC)

    # -- lifecycle

    def start(self, timeout: float = 60.0) -> None:
        """Start the writer process and wait until it has opened ``<path>.part``.

        Waiting keeps the child's start-up (imports, file header) out of the first control cycles.
        """
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        self._process.start()
        state, detail = "no answer", f"no answer within {timeout:g} s"
        with contextlib.suppress(EOFError, OSError):
            if self._results.poll(timeout):
                state, detail = self._results.recv()
        if state != "ready":
            self._process.join(timeout=5.0)
            raise RuntimeError(f"{self.path or 'live view'}: MCAP writer process did not start: {detail}")
        self.live_url = detail

    def close(self, timeout: float = 60.0) -> Path | None:
        """Send the drop counts and stop; the child drains, finishes and renames the file.

        Returns the log's path (None without a file).
        """
        if self._closed:
            return self.path
        with self._drop_lock:
            drops = dict(self._dropped_by_topic)
        self._items.put((_STOP, drops), timeout=timeout)
        final: Path | None = None
        error = "the writer process ended without an answer"
        with contextlib.suppress(EOFError, OSError):
            if self._results.poll(timeout):
                # the child's count includes the drops sent to it above
                final, self.written, self.dropped, self.flushed, error = self._results.recv()
        self._process.join(timeout=5.0)
        if self._process.is_alive():
            with contextlib.suppress(Exception):
                self._process.kill()
        self._closed = True
        if error:
            raise RuntimeError(f"{self.path}.part: MCAP writer process failed: {error}; "
                               "data up to the last flush can be rebuilt with 'sea-hil recover'")
        return final
