"""``sea-hil recover LOG.mcap.part [-o OUT.mcap]``: rebuild a valid MCAP after a crash.

Reads every record up to the last complete chunk (CRC-checked) and writes them -- schemas,
channels, messages, metadata and attachments -- to a new, finished file with a
``sea-hil.recovery`` metadata record saying what was recovered and where reading stopped.
The input is never modified; an existing output is not overwritten without ``--force``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from mcap.writer import CompressionType, Writer

from sea_hil.errors import LogError
from sea_hil.log.contract import PART_SUFFIX, RECOVERY_METADATA
from sea_hil.log.reader import scan


@dataclass(frozen=True)
class Recovered:
    """Outcome of :func:`recover`."""

    output: Path
    messages: int
    chunks: int
    source_complete: bool
    stopped_at: str | None


def default_output(src: Path) -> Path:
    """``run.mcap.part`` -> ``run.mcap``; anything else -> ``<stem>.recovered.mcap``."""
    if src.name.endswith(PART_SUFFIX):
        return src.with_name(src.name[: -len(PART_SUFFIX)])
    return src.with_name(src.stem + ".recovered.mcap")


def recover(src: Path | str, out: Path | str | None = None, *, force: bool = False) -> Recovered:
    """Rebuild ``src`` into ``out`` (see the module docstring); returns what was recovered."""
    src = Path(src)
    dst = Path(out) if out is not None else default_output(src)
    if dst.resolve() == src.resolve():
        raise LogError(f"{dst}: output would overwrite the input")
    if dst.exists() and not force:
        raise LogError(f"{dst}: exists; pass --force to overwrite it or -o to choose another name")
    found = scan(src)
    tmp = dst.with_name(dst.name + ".tmp")
    with open(tmp, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile="", library="sea-hil recover")
        for m in found.metadata:
            w.add_metadata(m.name, dict(m.metadata))
        w.add_metadata(RECOVERY_METADATA, {
            "source": src.name, "messages": str(len(found.messages)), "chunks": str(found.chunks),
            "source_complete": str(found.complete).lower(), "stopped_at": found.error or ""})
        for a in found.attachments:
            w.add_attachment(create_time=a.create_time, log_time=a.log_time, name=a.name,
                             media_type=a.media_type, data=a.data)
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        for sid, s in sorted(found.schemas.items()):
            schema_ids[sid] = w.register_schema(s.name, s.encoding, s.data)
        for cid, c in sorted(found.channels.items()):
            channel_ids[cid] = w.register_channel(c.topic, c.message_encoding,
                                                  schema_ids.get(c.schema_id, 0), dict(c.metadata))
        kept = 0
        for msg in found.messages:
            new_cid = channel_ids.get(msg.channel_id)
            if new_cid is None:  # channel record lost with a broken chunk: cannot be decoded
                continue
            w.add_message(new_cid, log_time=msg.log_time, data=msg.data, publish_time=msg.publish_time,
                          sequence=msg.sequence)
            kept += 1
        w.finish()
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, dst)
    return Recovered(dst, kept, found.chunks, found.complete, found.error)
