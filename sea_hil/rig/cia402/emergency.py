"""The drive's errors: EMCY error codes, the error register 0x1001 and the error history 0x1003 (pure).

Two kinds of error exist in the drive:

* the **fault** (at most one latched code, 0x603F): it took the state machine to FAULT and stays
  until a fault reset (controlword bit 7 rising edge) clears it;
* **conditions**: errors that did not fault the drive (a heartbeat, SYNC or RPDO lost while the
  0x6007 reaction is not "fault", a SYNC or RPDO of the wrong length): each is active while its
  cause lasts and shows as the statusword's warning bit.

Every new fault or condition is an EMCY (:class:`Emcy`) with its code, the error register after
it and 5 bytes of detail, and goes to the front of 0x1003 (newest at sub-index 1, at most
:data:`HISTORY_LENGTH` entries).  When the last error is gone (fault reset, or the last condition
cleared) the drive sends the error-reset EMCY (code 0x0000).  Error register bits (CiA 301): 0
generic (any error), 1 current (0x2xxx), 2 voltage (0x3xxx), 3 temperature (0x4xxx), 4
communication (0x81xx, 0x82xx), 5 device profile (other 0x8xxx: the CiA 402 monitoring codes),
7 manufacturer specific (0xFFxx).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass


class ErrorCode(enum.IntEnum):
    """The EMCY / 0x603F error codes the virtual drive uses (CiA 301, CiA 402 / IEC 61800-7-201)."""

    NO_ERROR = 0x0000
    GENERIC = 0x1000
    CONTINUOUS_OVER_CURRENT = 0x2310     # injected (the amplifier saturates the current)
    DC_LINK_UNDER_VOLTAGE = 0x3220       # injected
    DRIVE_TEMPERATURE = 0x4310           # injected
    DEVICE_HARDWARE = 0x5000             # injected ("internal")
    COMMUNICATION = 0x8100               # NMT stop or reset communication while the power stage is on
    HEARTBEAT = 0x8130                   # heartbeat consumer: a monitored node went silent
    PDO_LENGTH = 0x8210                  # an RPDO shorter than its mapping (not processed)
    PDO_LENGTH_EXCEEDED = 0x8220         # an RPDO longer than its mapping (its first bytes used)
    SYNC_LENGTH = 0x8240                 # a SYNC whose length does not match 0x1019
    RPDO_TIMEOUT = 0x8250                # RPDO deadline monitoring (its event timer, sub-index 5)
    OVER_VELOCITY = 0x8400               # |theta_dot| > amplifier.max_velocity
    SYNC_LOST = 0x8700                   # no SYNC for 3 communication cycle periods (0x1006)


#: 0x1003 keeps this many codes
HISTORY_LENGTH = 8


def register_bits(code: int) -> int:
    """The error register (0x1001) bits one error code sets."""
    bits = 0x01
    group = code >> 12
    if group == 0x2:
        bits |= 0x02
    elif group == 0x3:
        bits |= 0x04
    elif group == 0x4:
        bits |= 0x08
    elif code >> 8 in (0x81, 0x82):
        bits |= 0x10
    elif group == 0x8:
        bits |= 0x20
    elif code >> 8 == 0xFF:
        bits |= 0x80
    return bits


@dataclass(frozen=True, slots=True)
class Emcy:
    """One EMCY to send: error code, error register after the event, 5 bytes of detail."""

    code: int
    register: int
    data: bytes = bytes(5)


class ErrorLog:
    """The latched fault, the active conditions, the register and the history (0x1003)."""

    def __init__(self) -> None:
        self.fault_code = 0  # 0x603F; 0 = no fault
        self.conditions: dict[int, int] = {}  # code -> register bits, in order of occurrence
        self.history: list[int] = []  # newest first

    @property
    def register(self) -> int:
        """0x1001: the bits of the fault and of every active condition."""
        bits = register_bits(self.fault_code) if self.fault_code else 0
        for b in self.conditions.values():
            bits |= b
        return bits

    @property
    def warning(self) -> bool:
        """Whether a condition is active (statusword bit 7)."""
        return bool(self.conditions)

    def _record(self, code: int) -> None:
        self.history.insert(0, code)
        del self.history[HISTORY_LENGTH:]

    def set_fault(self, code: int, data: bytes = bytes(5)) -> Emcy:
        """A fault with ``code``; it replaces an earlier one in 0x603F (the newest is reported)."""
        self.fault_code = code
        self._record(code)
        return Emcy(code, self.register, data)

    def set_condition(self, code: int, data: bytes = bytes(5)) -> Emcy | None:
        """A condition became active (None if it already was: one EMCY per occurrence)."""
        if code in self.conditions:
            return None
        self.conditions[code] = register_bits(code)
        self._record(code)
        return Emcy(code, self.register, data)

    def clear_condition(self, code: int) -> Emcy | None:
        """A condition's cause is gone: the error-reset EMCY when no error is left, else None."""
        if self.conditions.pop(code, None) is None:
            return None
        return self._reset_if_clear()

    def clear_fault(self) -> Emcy | None:
        """Fault reset: the fault is cleared; the error-reset EMCY when no error is left."""
        if not self.fault_code:
            return None
        self.fault_code = 0
        return self._reset_if_clear()

    def _reset_if_clear(self) -> Emcy | None:
        if self.fault_code or self.conditions:
            return None
        return Emcy(ErrorCode.NO_ERROR, 0)

    def clear_history(self) -> None:
        """0x1003 sub-index 0 written with 0."""
        self.history.clear()

    def reset(self) -> None:
        """Reset application: no fault, no condition, no history."""
        self.fault_code = 0
        self.conditions.clear()
        self.history.clear()
