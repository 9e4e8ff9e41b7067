"""Reading sea-hil MCAP logs, complete or truncated (``.mcap.part`` after a crash).

:func:`scan` reads a file record by record and stops cleanly at the first incomplete or corrupt
record, keeping every complete chunk before it; the other helpers are built on it:

* :func:`read_topic` -- the JSON messages of one topic as dicts (with ``_log_time_ns`` and
  ``_publish_time_ns`` added);
* :func:`read_arrays` -- the same as numpy arrays per numeric field (None -> NaN);
* :class:`Log` -- everything at once, decoded lazily per topic.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from mcap.exceptions import McapError
from mcap.records import Attachment, Channel, Chunk, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from sea_hil.errors import LogError
from sea_hil.log.contract import RECOVERY_METADATA, STATS_METADATA

LOG_TIME = "_log_time_ns"
PUBLISH_TIME = "_publish_time_ns"


@dataclass
class Scan:
    """What :func:`scan` found in a file."""

    path: Path
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    messages: list[Message] = field(default_factory=list)
    metadata: list[Metadata] = field(default_factory=list)
    attachments: list[Attachment] = field(default_factory=list)
    chunks: int = 0
    complete: bool = False  # the footer was read: the writer finished the file
    error: str | None = None  # why reading stopped before the footer

    def topic(self, channel_id: int) -> str:
        return self.channels[channel_id].topic


def scan(path: Path | str) -> Scan:
    """Read every complete record of ``path``; never raises for truncation or corruption.

    Raises :class:`LogError` only if the file cannot be opened or is not MCAP at all.
    """
    path = Path(path)
    result = Scan(path)
    try:
        stream = open(path, "rb")  # noqa: SIM115
    except OSError as exc:
        raise LogError(f"{path}: cannot open: {exc.strerror or exc}") from None
    with stream:
        reader = StreamReader(stream, emit_chunks=True, record_size_limit=None)
        records = reader.records
        first = True
        while True:
            try:
                record = next(records)
            except StopIteration:
                break
            except Exception as exc:  # EndOfFile, bad magic, bad lengths
                if first:
                    raise LogError(f"{path}: not an MCAP file ({type(exc).__name__}: {exc})") from None
                result.error = _describe(exc, "record")
                break
            first = False
            if isinstance(record, Chunk):
                try:
                    inner = breakup_chunk(record, validate_crc=True)
                except Exception as exc:
                    result.error = _describe(exc, f"chunk {result.chunks + 1}")
                    break
                result.chunks += 1
                for rec in inner:
                    _add(result, rec)
            else:
                _add(result, record)
                if isinstance(record, Footer):
                    result.complete = True
    return result


def _describe(exc: BaseException, where: str) -> str:
    kind = "truncated" if type(exc).__name__ == "EndOfFile" else "corrupt"
    text = (str(exc) or type(exc).__name__) if isinstance(exc, McapError | ValueError) else repr(exc)
    return f"{kind} {where}: {text}"


def _add(result: Scan, rec: Any) -> None:
    if isinstance(rec, Message):
        result.messages.append(rec)
    elif isinstance(rec, Schema):
        result.schemas.setdefault(rec.id, rec)
    elif isinstance(rec, Channel):
        result.channels.setdefault(rec.id, rec)
    elif isinstance(rec, Metadata):
        result.metadata.append(rec)
    elif isinstance(rec, Attachment):
        result.attachments.append(rec)


class Log:
    """A scanned log with per-topic decoded JSON messages (cached)."""

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        self.scan = scan(self.path)
        self.bad_messages: list[str] = []

    @property
    def complete(self) -> bool:
        return self.scan.complete

    @cached_property
    def by_topic(self) -> dict[str, list[Message]]:
        out: dict[str, list[Message]] = {}
        for m in self.scan.messages:
            ch = self.scan.channels.get(m.channel_id)
            topic = ch.topic if ch else f"<channel {m.channel_id}>"
            out.setdefault(topic, []).append(m)
        return out

    @property
    def topics(self) -> list[str]:
        return sorted(self.by_topic)

    @cached_property
    def metadata(self) -> dict[str, dict[str, str]]:
        """Metadata records by name (a later record of the same name wins)."""
        return {m.name: dict(m.metadata) for m in self.scan.metadata}

    @property
    def stats(self) -> dict[str, str] | None:
        """The logger's close record (written, dropped...), None if it never closed cleanly."""
        return self.metadata.get(STATS_METADATA)

    @property
    def recovery(self) -> dict[str, str] | None:
        return self.metadata.get(RECOVERY_METADATA)

    def messages(self, topic: str) -> list[dict[str, Any]]:
        """Decoded messages of ``topic`` in file order, with log/publish times added."""
        cache = self.__dict__.setdefault("_decoded", {})
        if topic not in cache:
            out = []
            for m in self.by_topic.get(topic, []):
                try:
                    obj = json.loads(m.data)
                except ValueError as exc:
                    self.bad_messages.append(f"{topic} at log time {m.log_time}: bad JSON ({exc})")
                    continue
                if not isinstance(obj, dict):
                    obj = {"value": obj}
                obj[LOG_TIME] = m.log_time
                obj[PUBLISH_TIME] = m.publish_time
                out.append(obj)
            cache[topic] = out
        return cache[topic]

    def arrays(self, topic: str) -> dict[str, np.ndarray]:
        """Numeric fields of ``topic`` as float arrays (None/missing -> NaN)."""
        return to_arrays(self.messages(topic))

    def time_range(self) -> tuple[int, int] | None:
        if not self.scan.messages:
            return None
        times = [m.log_time for m in self.scan.messages]
        return min(times), max(times)

    def iter_all(self) -> Iterator[tuple[str, Message]]:
        for m in self.scan.messages:
            ch = self.scan.channels.get(m.channel_id)
            yield (ch.topic if ch else f"<channel {m.channel_id}>"), m


def to_arrays(records: list[dict[str, Any]]) -> dict[str, np.ndarray]:
    """Field -> float array for fields whose values are numbers, bools or None."""
    keys: dict[str, None] = {}
    for r in records:
        for k, v in r.items():
            if v is None or isinstance(v, int | float):
                keys.setdefault(k, None)
    out: dict[str, np.ndarray] = {}
    for k in keys:
        vals = [r.get(k) for r in records]
        if any(v is not None and not isinstance(v, int | float) for v in vals):
            continue
        if k in (LOG_TIME, PUBLISH_TIME):
            out[k] = np.array(vals, dtype=np.int64)
        else:
            out[k] = np.array([np.nan if v is None else float(v) for v in vals], dtype=float)
    return out


def read_topic(path: Path | str, topic: str) -> list[dict[str, Any]]:
    """The messages of ``topic`` as dicts, with ``_log_time_ns`` and ``_publish_time_ns``."""
    return Log(path).messages(topic)


def read_arrays(path: Path | str, topic: str) -> dict[str, np.ndarray]:
    """The numeric fields of ``topic`` as numpy arrays (plus ``_log_time_ns`` as int64)."""
    return Log(path).arrays(topic)
