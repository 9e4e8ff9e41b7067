"""``sea-hil export LOG OUT.{asc,blf,log,csv}``: the raw frames in python-can's file formats.

Both directions (``/can/rx`` and ``/can/tx``) in log-time order (host receive/send time), with
``is_rx`` set, written by python-can's writer for the extension (``can.Logger``), so
Vector CANalyzer/CANoe (.asc, .blf), SavvyCAN, can-utils (.log) and ``cantools decode`` read them.
Timestamps are the host's log times in s; CSV carries no direction (python-can's CSV columns).
"""

from __future__ import annotations

import base64
from pathlib import Path

import can

from sea_hil.errors import LogError
from sea_hil.log.contract import RX_TOPIC, TX_TOPIC
from sea_hil.log.reader import LOG_TIME, Log

FORMATS = (".asc", ".blf", ".log", ".csv")


def frame_to_message(rec: dict, direction: str) -> can.Message:
    """A ``/can/rx`` / ``/can/tx`` record -> ``can.Message`` stamped with its log time (s)."""
    data = base64.b64decode(rec["data"])
    return can.Message(timestamp=rec[LOG_TIME] / 1e9, arbitration_id=int(rec["id"]),
                       is_extended_id=bool(rec.get("is_extended")),
                       is_remote_frame=bool(rec.get("is_remote")),
                       is_error_frame=bool(rec.get("is_error")), is_fd=bool(rec.get("is_fd")),
                       dlc=int(rec["dlc"]), data=data, is_rx=direction == "rx", check=False)


def load_frames(log: Log | Path | str, *, rx: bool = True, tx: bool = True) -> list[can.Message]:
    """The log's raw frames as ``can.Message`` in log-time order (rx before tx on equal times)."""
    log = log if isinstance(log, Log) else Log(log)
    tagged: list[tuple[int, int, int, can.Message]] = []
    for order, (on, direction, topic) in enumerate(((rx, "rx", RX_TOPIC), (tx, "tx", TX_TOPIC))):
        if not on:
            continue
        for i, rec in enumerate(log.messages(topic)):
            tagged.append((rec[LOG_TIME], order, i, frame_to_message(rec, direction)))
    tagged.sort(key=lambda x: x[:3])
    return [m for *_, m in tagged]


def export(src: Path | str, dst: Path | str) -> int:
    """Write ``src``'s frames to ``dst`` (format by extension); returns the frame count."""
    dst = Path(dst)
    if dst.suffix.lower() not in FORMATS:
        raise LogError(f"{dst}: unsupported extension {dst.suffix!r}; use one of {', '.join(FORMATS)}")
    frames = load_frames(src)
    dst.parent.mkdir(parents=True, exist_ok=True)
    with can.Logger(str(dst)) as writer:
        for m in frames:
            writer.on_message_received(m)
    return len(frames)
