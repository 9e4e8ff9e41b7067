"""End-to-end protection of every frame: CRC-8/SAE-J1850 over ID and payload, 4-bit alive counter.

* byte 0: CRC-8/SAE-J1850 (poly 0x1D, init 0xFF, xorout 0xFF, check 0x4B; AUTOSAR
  ``Crc_CalculateCRC8``) over the 11-bit CAN ID as two bytes (little endian) followed by payload
  bytes 1..7;
* bits 8..11: a 4-bit alive counter, incremented by the sender per frame ID.

Pure functions and two small stateful helpers (receiving and sending side), as cantools keeps
its AUTOSAR end-to-end helpers (``autosar/end_to_end.py``).
"""

from __future__ import annotations

import threading

from e2e.crc import calculate_crc8

from sea_hil.protocol.frames import CounterVerdict

CRC_SIGNAL = "CRC"
COUNTER_SIGNAL = "AliveCounter"
COUNTER_MODULO = 16


def crc8_sae_j1850(data: bytes) -> int:
    """CRC-8/SAE-J1850 of ``data`` (reveng catalogue; check("123456789") = 0x4B).

    AUTOSAR's ``Crc_CalculateCRC8`` (the CRC of E2E profile 1), from the autosar-e2e package's C
    implementation: it runs for every frame sent and received, ~0.1 us instead of ~15 us.
    """
    return calculate_crc8(data)


def e2e_crc(arbitration_id: int, data: bytes | bytearray) -> int:
    """The frame's E2E CRC: over the ID (2 bytes, little endian) and data bytes 1..7."""
    return crc8_sae_j1850(arbitration_id.to_bytes(2, "little") + bytes(data[1:]))


# ------------------------------------------------------------------- alive counters


def counter_advance(last: int, counter: int) -> int:
    """How far an alive counter advanced from ``last`` (0: repeated, 1: next, n: n - 1 frames lost)."""
    return (counter - last) % COUNTER_MODULO


class CounterMonitor:
    """Per-frame-ID alive-counter check on the receiving side.

    ``max_delta`` is the largest accepted counter advance (AUTOSAR MaxDeltaCounter):
    1 means no frame may be lost, 2..15 tolerates lost frames in between.

    A rejected frame (REPEATED, WRONG_SEQUENCE) never moves the accepted counter: a replayed or
    stray frame cannot make the sender's next genuine frame look out of sequence.  A sender that
    really restarted its counters (a host reconnecting) is followed after two frames in a row of
    its new sequence (AUTOSAR's resynchronisation with SyncCounter 1): the first is rejected and
    remembered as a candidate, the second, one step on from it and not in sequence with the
    accepted counter, is accepted as OK_SOME_LOST.
    """

    def __init__(self, max_delta: int = 3) -> None:
        if not 1 <= max_delta < COUNTER_MODULO:
            raise ValueError(f"max_delta {max_delta} out of range [1, {COUNTER_MODULO - 1}]")
        self.max_delta = max_delta
        self._last: dict[int, int] = {}
        self._candidate: dict[int, int] = {}  # the last WRONG_SEQUENCE counter per frame ID

    def check(self, frame_id: int, counter: int) -> CounterVerdict:
        """Classify ``counter``; only accepted frames (INITIAL, OK, OK_SOME_LOST) move the state."""
        last = self._last.get(frame_id)
        if last is None:
            self._last[frame_id] = counter
            return CounterVerdict.INITIAL
        delta = counter_advance(last, counter)
        if delta == 0:
            return CounterVerdict.REPEATED
        candidate = self._candidate.pop(frame_id, None)
        if delta > self.max_delta:
            if candidate is not None and counter_advance(candidate, counter) == 1:
                self._last[frame_id] = counter  # two in a row of a new sequence: the sender restarted
                return CounterVerdict.OK_SOME_LOST
            self._candidate[frame_id] = counter
            return CounterVerdict.WRONG_SEQUENCE
        self._last[frame_id] = counter
        return CounterVerdict.OK if delta == 1 else CounterVerdict.OK_SOME_LOST

    def reset(self, frame_id: int | None = None) -> None:
        """Forget the last counter of one frame ID (or of all)."""
        if frame_id is None:
            self._last.clear()
            self._candidate.clear()
        else:
            self._last.pop(frame_id, None)
            self._candidate.pop(frame_id, None)


class CounterSource:
    """Per-frame alive counters on the sending side (thread-safe: two threads may send one ID)."""

    def __init__(self) -> None:
        self._next: dict[str, int] = {}
        self._start = 0
        self._lock = threading.Lock()

    def start_at(self, value: int) -> None:
        """Every message's first counter is ``value`` (mod 16) instead of 0."""
        with self._lock:
            self._start = value % COUNTER_MODULO

    def next(self, name: str) -> int:
        """The counter for the next frame of DBC message ``name``."""
        with self._lock:
            value = self._next.get(name, self._start)
            self._next[name] = (value + 1) % COUNTER_MODULO
        return value

