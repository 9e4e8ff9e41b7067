"""The MCAP logger with its writer in a process of its own: the log on the other core.

A :class:`~sea_hil.log.writer.RecordWriter` turns every record into JSON, decodes every CAN frame
and compresses chunks: in the host process that would take the interpreter lock from the control
thread (and from an in-process virtual rig).  :class:`ProcessMcapLogger` has
:class:`~sea_hil.log.writer.McapLogger`'s API, but its writer runs in a child process
(``python -m sea_hil.log.process``, its own session, so the terminal's Ctrl-C never reaches it):

* the caller only appends a tuple to a bounded deque (a raw frame becomes a small
  :class:`~sea_hil.log.writer.FrameData`);
* the queued items go to the child's stdin in batches (one pickle per batch, so a record
  logged on several topics is pickled once): in real time a shipper thread sends them every
  ``ship_interval``, so the caller never waits; with ``backpressure`` (lockstep) the caller
  itself sends each full batch and waits when the child is behind (no thread to hand the
  interpreter lock back and forth, which costs a lockstep run more than the pickling);
* the child writes them in order with the same writer code as the thread variant and answers
  on its stdout.

Policies, as for :class:`McapLogger`: never block (a full queue drops the record, counts it per
topic, and the counts go into the log's ``sea-hil.log_stats`` metadata at close) unless
``backpressure`` (lockstep) asks to wait; the file is ``<name>.mcap.part`` until a clean close
renames it.  If the host process dies (even kill -9), the child sees its stdin close, writes what
it already received and finishes the file, so the log ends where the host stopped (the items
queued in the host are lost with it: at most ``ship_interval`` of wall time of them in real time,
at most :data:`SHIP_LOG_INTERVAL_NS` of log time in lockstep, which ships from the control
thread when a batch is full or that much log time has passed).
"""

from __future__ import annotations

import collections
import contextlib
import os
import pickle
import queue
import selectors
import struct
import subprocess
import sys
import threading
from pathlib import Path
from typing import IO, Any

import can

from sea_hil.errors import LogError
from sea_hil.log.contract import LOG_TOPIC, RX_TOPIC, TX_TOPIC
from sea_hil.log.writer import EVENT, FRAME, FrameData, LogSettings, QueueFront, RecordWriter

_STOP = -1  # item kind: (STOP, drops by topic, extra stats) ends the child
_NICENESS = 10  # lower scheduling priority of the writer process
_HEADER = struct.Struct("<I")  # length prefix of every pickled message on the pipes
BATCH = 4096  # items per batch at most
#: lockstep: ship at least every this much log time (ns), so a host killed with kill -9 loses at
#: most this much simulated time besides the child's flush interval (a full batch can hold ~2 s)
SHIP_LOG_INTERVAL_NS = 200_000_000
PIPE_SIZE = 1 << 20  # bytes of the pipe to the writer process (where the system allows)
#: s between the writer process's looks at whether a live viewer subscribes
VIEWER_POLL = 0.05


def _widen_pipe(stream: IO[bytes]) -> None:
    """A deeper pipe to the child (Linux; 1 MiB, or what the system allows): bursts need not wait."""
    with contextlib.suppress(AttributeError, OSError):
        import fcntl

        fcntl.fcntl(stream.fileno(), fcntl.F_SETPIPE_SZ, PIPE_SIZE)


def _pack(obj: Any) -> bytes:
    return pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)


def _write(stream: IO[bytes], data: bytes) -> None:
    stream.write(_HEADER.pack(len(data)) + data)
    stream.flush()


_SEND_LOCK = threading.Lock()  # the child's main thread and its viewer watch share stdout


def _send(stream: IO[bytes], obj: Any) -> None:
    data = _pack(obj)
    with _SEND_LOCK:
        _write(stream, data)


def _watch_viewers(writer: RecordWriter, out: IO[bytes], stop: threading.Event) -> None:
    """The child's thread that tells the parent when viewers come and go (("watching", bool))."""
    watched = writer.live_watched
    if watched is None:
        return
    state = False
    while not stop.wait(VIEWER_POLL):
        now = watched.is_set()
        if now != state:
            state = now
            with contextlib.suppress(OSError, ValueError):
                _send(out, ("watching", now))


def _recv(stream: IO[bytes]) -> Any:
    """One message, or raise EOFError when the other side has gone."""
    head = stream.read(_HEADER.size)
    if len(head) < _HEADER.size:
        raise EOFError
    size = _HEADER.unpack(head)[0]
    data = stream.read(size)
    if len(data) < size:
        raise EOFError
    return pickle.loads(data)


def child_main() -> int:
    """The writer process: settings, then batches on stdin until STOP or EOF; answers on stdout."""
    with contextlib.suppress(OSError):
        os.nice(_NICENESS)  # the control loop's wake-ups must win the CPU over the log writer
    inp, out = sys.stdin.buffer, sys.stdout.buffer
    settings: LogSettings = _recv(inp)
    writer = RecordWriter(settings)
    try:
        writer.open()
    except Exception as exc:
        _send(out, ("failed", repr(exc)))
        return 1
    _send(out, ("ready", writer.live_url))
    watch_stop = threading.Event()
    threading.Thread(target=_watch_viewers, args=(writer, out, watch_stop), name="viewer-watch",
                     daemon=True).start()
    orphaned = False
    try:
        while True:
            try:
                batch = _recv(inp)
            except EOFError:
                orphaned = True
                break
            if batch and batch[-1][0] == _STOP:
                for item in batch[:-1]:
                    writer.handle(item)
                writer.add_drops(batch[-1][1])
                writer.extra_stats.update(batch[-1][2])
                break
            for item in batch:
                writer.handle(item)
                if writer.flush_due():
                    writer.flush()
            if writer.flush_due():
                writer.flush()
        if orphaned:
            writer.event(writer.last_time, "ERROR", "host process died; log closed by the writer process",
                         "sea-hil.log")
        watch_stop.set()
        final = writer.finish()
        _send(out, ("done", final, writer.written, writer.dropped, writer.flushed))
        return 0
    except Exception as exc:  # reported to the parent; the .part file stays for `sea-hil recover`
        writer.abort()
        with contextlib.suppress(Exception):
            _send(out, ("failed", repr(exc)))
        return 1


class ProcessMcapLogger(QueueFront):
    """:class:`~sea_hil.log.writer.McapLogger`'s API with the writer in a child process."""

    def __init__(self, path: Path | str | None, *, backpressure: bool = False, ship_interval: float = 0.005,
                 **settings: Any) -> None:
        self.settings = LogSettings.of(path, settings)
        self.path = self.settings.path
        self.queue_size = self.settings.queue_size
        self.backpressure = backpressure
        self.ship_interval = ship_interval
        self.live_url = ""
        self.dropped = 0
        self.written = 0
        self.flushed = 0
        self._queue: collections.deque[tuple[Any, ...]] = collections.deque()
        self._ship_at: int | None = None  # lockstep: log time (ns) by which the queue is shipped
        self._drop_lock = threading.Lock()
        self._drops: dict[str, int] = {}
        self._unpicklable: set[str] = set()  # topics with a record that did not pickle
        self._ship_stop = threading.Event()
        self._shipper: threading.Thread | None = None
        self._ship_error: BaseException | None = None
        self._process: subprocess.Popen[bytes] | None = None
        self._ready = False
        self._closed = False
        #: set while a live viewer subscribes to a channel (the writer process says so)
        self.viewer_watching = threading.Event()
        self._answers: queue.Queue[tuple[Any, ...] | None] = queue.Queue()
        self._reader: threading.Thread | None = None

    # -- hot path: append a tuple, nothing else

    def _put(self, item: tuple[Any, ...], topic: str) -> bool:
        if self.backpressure:  # lockstep: no deadline to miss, the caller ships (and may wait)
            queue = self._queue
            queue.append(item)
            log_time = item[2]
            if self._ship_at is None:
                self._ship_at = log_time + SHIP_LOG_INTERVAL_NS
            if (len(queue) >= BATCH or log_time >= self._ship_at) and self._ship_error is None:
                self._ship_queued()
                self._ship_at = log_time + SHIP_LOG_INTERVAL_NS
            return True
        if len(self._queue) >= self.queue_size:
            with self._drop_lock:
                self.dropped += 1
                self._drops[topic] = self._drops.get(topic, 0) + 1
            return False
        self._queue.append(item)
        return True

    def log_frame(self, direction: str, msg: can.Message, log_time_ns: int, *, channel: str = "",
                  e2e: str = "") -> bool:
        """Enqueue a raw frame (``direction`` 'rx' or 'tx')."""
        topic = RX_TOPIC if direction == "rx" else TX_TOPIC
        return self._put((FRAME, topic, log_time_ns, direction, FrameData.of(msg), channel, e2e), topic)

    # -- lifecycle

    def start(self, timeout: float = 60.0, wait: bool = True) -> None:
        """Start the writer process (and, with ``wait``, wait until it has opened ``<path>.part``).

        ``wait=False`` lets the caller prepare meanwhile and :meth:`wait_ready` later.
        """
        if self._process is not None:
            return
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        self._process = subprocess.Popen(
            [sys.executable, "-m", "sea_hil.log.process"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            start_new_session=True)  # its own session: the terminal's Ctrl-C is the host's to handle
        assert self._process.stdin is not None
        _widen_pipe(self._process.stdin)
        _send(self._process.stdin, self.settings)
        if not self.backpressure:  # real time: the caller never waits, a thread ships
            self._shipper = threading.Thread(target=self._ship, name="mcap-shipper", daemon=True)
            self._shipper.start()
        if wait:
            self.wait_ready(timeout)

    def _answer(self, timeout: float) -> tuple[Any, ...] | None:
        """The child's next answer, or None after ``timeout`` s or when it has gone."""
        assert self._process is not None and self._process.stdout is not None
        if self._reader is not None:  # after "ready" the reader thread takes every message
            try:
                return self._answers.get(timeout=timeout)
            except queue.Empty:
                return None
        with selectors.DefaultSelector() as sel:
            sel.register(self._process.stdout, selectors.EVENT_READ)
            if not sel.select(timeout):
                return None
        try:
            answer: tuple[Any, ...] = _recv(self._process.stdout)
        except EOFError:
            return None
        return answer

    def wait_ready(self, timeout: float = 60.0) -> None:
        """Wait for the writer process to have opened its file; :class:`LogError` if it could not."""
        if self._ready or self._closed:
            return
        answer = self._answer(timeout) or ("failed", f"no answer within {timeout:g} s")
        if answer[0] != "ready":
            self._closed = True
            self._stop_shipper()
            self._kill()
            raise LogError(f"{self.path or 'live view'}: MCAP writer process did not start: {answer[1]}")
        self._ready = True
        self.live_url = answer[1]
        self._reader = threading.Thread(target=self._read_answers, name="mcap-answers", daemon=True)
        self._reader.start()

    def _read_answers(self) -> None:
        """Reader thread: viewer news sets :attr:`viewer_watching`, the rest queues as answers."""
        assert self._process is not None and self._process.stdout is not None
        while True:
            try:
                answer: tuple[Any, ...] = _recv(self._process.stdout)
            except (EOFError, OSError, ValueError):
                self._answers.put(None)
                return
            if answer[0] == "watching":
                if answer[1]:
                    self.viewer_watching.set()
                else:
                    self.viewer_watching.clear()
            else:
                self._answers.put(answer)

    def wait_for_viewer(self, timeout: float) -> bool:
        """Wait up to ``timeout`` s for a live viewer to subscribe; whether one does.  What is queued
        goes to the writer first: a viewer subscribes to the channels it has been told of."""
        self.wait_ready()
        if self.backpressure and self._ship_error is None:
            self._ship_queued()
        return self.viewer_watching.wait(timeout)

    def _ship_queued(self) -> None:
        """Send the queued items to the child in batches (a failure is reported at close)."""
        assert self._process is not None and self._process.stdin is not None
        queue, stream = self._queue, self._process.stdin
        try:
            while queue:
                n = min(len(queue), BATCH)
                batch = [queue.popleft() for _ in range(n)]
                try:
                    data = _pack(batch)
                except Exception:  # an item the child could not rebuild: ship the others
                    data = _pack(self._picklable(batch))
                _write(stream, data)
        except BaseException as exc:  # the child went away: stop shipping, report at close
            self._ship_error = exc
            queue.clear()

    def _picklable(self, batch: list[tuple[Any, ...]]) -> list[tuple[Any, ...]]:
        """``batch`` without the items that do not pickle (counted as dropped on their topic, and
        said on /log once per topic): one bad record never costs the others or the writer."""
        kept: list[tuple[Any, ...]] = []
        for item in batch:
            try:
                pickle.dumps(item, protocol=pickle.HIGHEST_PROTOCOL)
            except Exception as exc:
                topic = item[1]
                with self._drop_lock:
                    first = topic not in self._unpicklable
                    self._unpicklable.add(topic)
                    self.dropped += 1
                    self._drops[topic] = self._drops.get(topic, 0) + 1
                if first:
                    kept.append((EVENT, LOG_TOPIC, item[2], "ERROR",
                                 f"record on {topic} not logged: it cannot be sent to the writer process "
                                 f"({type(exc).__name__}: {str(exc)[:120]})", "sea-hil.log"))
                continue
            kept.append(item)
        return kept

    def _ship(self) -> None:
        """Shipper thread (real time): every ``ship_interval``, send what is queued."""
        while self._ship_error is None:
            stopping = self._ship_stop.is_set()
            self._ship_queued()
            if stopping:
                return
            self._ship_stop.wait(self.ship_interval)

    def _stop_shipper(self) -> None:
        self._ship_stop.set()
        if self._shipper is not None:
            self._shipper.join()
        self._ship_queued()  # what is left

    def _kill(self) -> None:
        if self._process is not None and self._process.poll() is None:
            with contextlib.suppress(Exception):
                self._process.kill()
            with contextlib.suppress(Exception):
                self._process.wait(timeout=5.0)

    def close(self, timeout: float = 60.0, stats: dict[str, str] | None = None) -> Path | None:
        """Ship what is queued and the drop counts; the child drains, finishes and renames the file.

        ``stats``: more entries for the log's ``sea-hil.log_stats`` record (e.g. the cycles run).
        Returns the log's path (None without a file); :class:`LogError` if the writer failed.
        """
        if self._closed:
            return self.path
        if self._process is None:
            self.start(timeout)
        assert self._process is not None and self._process.stdin is not None
        self.wait_ready(timeout)
        self._stop_shipper()
        with self._drop_lock:
            drops = dict(self._drops)
        error = repr(self._ship_error) if self._ship_error is not None else ""
        final: Path | None = None
        with contextlib.suppress(OSError):
            _send(self._process.stdin, [(_STOP, drops, dict(stats or {}))])
        answer = self._answer(timeout)
        if answer is None:
            error = error or f"the writer process gave no answer within {timeout:g} s"
        elif answer[0] == "failed":
            error = answer[1]
        else:  # the child's count includes the drops sent to it above
            _done, final, self.written, self.dropped, self.flushed = answer
        with contextlib.suppress(Exception):
            self._process.stdin.close()
        try:
            self._process.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            self._kill()
        self._closed = True
        if error:
            raise LogError(f"{self.path}.part: MCAP writer process failed: {error}; "
                           "data up to the last flush can be rebuilt with 'sea-hil recover'")
        return final


if __name__ == "__main__":
    sys.exit(child_main())
