"""The drive's PDOs as configured in its object dictionary, and when each one goes out (pure).

python-canopen's ``LocalNode`` keeps the PDO parameters (0x1400-0x1BFF) in its object dictionary
but neither transmits TPDOs on SYNC nor applies RPDOs (canopen issues 555, 558); this module is
that part.  :func:`read_config` turns the communication and mapping parameters into a
:class:`PdoConfig` (rebuilt whenever the master writes them); :class:`Tpdo` decides when a TPDO is
sent and :class:`Rpdo` holds what a synchronous RPDO brought until the next SYNC.

Transmission types (CiA 301), TPDO: 0 synchronous acyclic (at a SYNC, when a mapped value changed
since it was last sent), 1-240 every n-th SYNC (the first at the n-th SYNC after the start, or, with
the SYNC counter on (0x1019 > 0) and a SYNC start value s > 0 (sub-index 6), at the SYNC whose
counter is s, then every n-th), 254/255 event-driven (when a mapped value changes, no sooner than
the inhibit time (sub-index 3, 100 us) after the previous one, and at least every event timer
(sub-index 5, ms) when that is > 0).  RPDO: 0-240 synchronous (the last one received before a
SYNC is applied at that SYNC), 254/255 applied on reception; the RPDO event timer is its deadline
(no RPDO for that long: EMCY 0x8250).  RTR types (252, 253) are refused (RTR is not supported).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from sea_hil.rig.cia402.dictionary import (
    CAN_ID_MASK,
    EVENT_DRIVEN,
    PDO_INVALID,
    RPDO_COMM,
    RPDO_MAP,
    SYNCHRONOUS_MAX,
    TPDO_COMM,
    TPDO_MAP,
    decode_mapping_entry,
    is_dummy,
)
from sea_hil.rig.timing import TOLERANCE


@dataclass(frozen=True, slots=True)
class Mapped:
    """One mapped object: where its bytes are in the PDO."""

    index: int
    subindex: int
    offset: int  # bytes
    size: int  # bytes

    @property
    def dummy(self) -> bool:
        """A dummy entry (RPDO only): its bytes are skipped."""
        return is_dummy(self.index)


@dataclass(frozen=True, slots=True)
class PdoConfig:
    """One PDO's parameters as the object dictionary holds them."""

    number: int  # 1-based
    transmit: bool
    cob_id: int  # 11-bit CAN-ID
    valid: bool
    transmission_type: int
    inhibit_time: int  # 100 us
    event_timer: int  # ms
    sync_start: int
    mapping: tuple[Mapped, ...]
    length: int  # bytes

    @property
    def synchronous(self) -> bool:
        """Transmission types 0-240."""
        return self.transmission_type <= SYNCHRONOUS_MAX

    @property
    def event_driven(self) -> bool:
        """Transmission types 254/255."""
        return self.transmission_type in EVENT_DRIVEN


def read_config(read: Callable[[int, int], int], number: int, *, transmit: bool) -> PdoConfig:
    """PDO ``number`` (1-based) from its communication and mapping parameters; ``read(index, sub)``."""
    comm = (TPDO_COMM if transmit else RPDO_COMM) + number - 1
    mapping_index = (TPDO_MAP if transmit else RPDO_MAP) + number - 1
    cob = read(comm, 1)
    mapped: list[Mapped] = []
    offset = 0
    for sub in range(1, read(mapping_index, 0) + 1):
        index, subindex, bits = decode_mapping_entry(read(mapping_index, sub))
        size = bits // 8
        mapped.append(Mapped(index, subindex, offset, size))
        offset += size
    return PdoConfig(number=number, transmit=transmit, cob_id=cob & CAN_ID_MASK, valid=not cob & PDO_INVALID,
                     transmission_type=read(comm, 2), inhibit_time=read(comm, 3), event_timer=read(comm, 5),
                     sync_start=read(comm, 6) if transmit else 0, mapping=tuple(mapped), length=offset)


def pack(config: PdoConfig, read_bytes: Callable[[int, int], bytes]) -> bytes:
    """A TPDO's data: the mapped objects' bytes in order."""
    return b"".join([read_bytes(m.index, m.subindex) for m in config.mapping])


def unpack(config: PdoConfig, data: bytes) -> list[tuple[int, int, bytes]]:
    """An RPDO's (index, sub-index, bytes) per mapped object, dummies left out."""
    return [(m.index, m.subindex, bytes(data[m.offset:m.offset + m.size]))
            for m in config.mapping if not m.dummy]


class Tpdo:
    """One TPDO's transmission state: SYNC count, the last data sent and when."""

    def __init__(self, config: PdoConfig) -> None:
        self.config = config
        self.count = 0
        self.started = False  # the SYNC start value was seen (or there is none)
        self.last_data: bytes | None = None
        self.last_sent = -float("inf")

    def start(self) -> None:
        """Entering OPERATIONAL (or a new configuration): counting starts afresh."""
        self.count = 0
        self.started = False
        self.last_data = None
        self.last_sent = -float("inf")

    def due_on_sync(self, counter: int | None, data: bytes) -> bool:
        """Whether this synchronous TPDO goes out at this SYNC (``counter``: its counter, if on)."""
        cfg = self.config
        if not cfg.valid or not cfg.synchronous:
            return False
        if cfg.transmission_type == 0:
            return data != self.last_data
        if not self.started:
            if counter is not None and cfg.sync_start > 0:
                if counter != cfg.sync_start:
                    return False
                self.started = True
                self.count = 0
                return True
            self.started = True
            self.count = 0
        self.count += 1
        if self.count >= cfg.transmission_type:
            self.count = 0
            return True
        return False

    def due_on_event(self, now: float, data: bytes) -> bool:
        """Whether this event-driven TPDO goes out at ``now`` (s) with ``data``."""
        cfg = self.config
        if not cfg.valid or not cfg.event_driven:
            return False
        since = now - self.last_sent
        if since + TOLERANCE < cfg.inhibit_time * 1e-4:
            return False
        if data != self.last_data:
            return True
        return cfg.event_timer > 0 and since + TOLERANCE >= cfg.event_timer * 1e-3

    def sent(self, now: float, data: bytes) -> None:
        """It was sent at ``now`` with ``data``."""
        self.last_data = data
        self.last_sent = now

    def next_event(self) -> float:
        """When an event-driven TPDO's event timer next fires, s (inf if none)."""
        cfg = self.config
        if not cfg.valid or not cfg.event_driven or cfg.event_timer <= 0:
            return float("inf")
        return self.last_sent + cfg.event_timer * 1e-3


class Rpdo:
    """One RPDO: its configuration and the data of a synchronous one waiting for the SYNC."""

    def __init__(self, config: PdoConfig) -> None:
        self.config = config
        self.pending: bytes | None = None
        self.length_error = False  # an EMCY for a wrong length was sent (once until a good one)

    def take(self) -> bytes | None:
        """The data to apply at this SYNC (None if none came since the last one)."""
        data, self.pending = self.pending, None
        return data
