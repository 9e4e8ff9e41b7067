"""Signal packing compiled from the DBC: the hot-path codec, with cantools as its oracle.

cantools encodes and decodes every frame correctly but generically (bitstruct formats, per-call
conversions): about 15 us a frame, a quarter of a lockstep cycle.  :class:`MessagePacker` is
compiled once per DBC message from cantools' own signal definitions (start bit, length,
signedness, and the signal's ``conversion`` object for the scaling) and packs the 8 bytes as one
64-bit little-endian integer.  The raw <-> scaled conversion is cantools' own code, so the two
agree bit for bit; the tests check that over random values of every signal of every message.

Only what the rig protocol uses is compiled: little-endian integer signals.  Anything else in a
DBC (big-endian or float signals) is refused by name when the packer is built.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from cantools.database.can import Message

from sea_hil.errors import ProtocolError


def _to_raw(conversion: Any) -> Any:
    """cantools' scaled -> raw conversion of a signal, as a function (its own, or the same formula
    without the method-call layers for the two kinds the protocol uses)."""
    inner = getattr(conversion, "_conversion", conversion)  # a value table wraps the numeric one
    kind = type(inner).__name__
    if kind == "IdentityConversion" and not inner.is_float:
        return round
    if kind == "LinearConversion" and not inner.is_float:
        scale, offset = inner.scale, inner.offset
        return lambda value: round((value - offset) / scale)
    return conversion.numeric_scaled_to_raw


class MessagePacker:
    """Encode/decode one DBC message's signals to/from its bytes."""

    __slots__ = ("_decoders", "_encoders", "choices", "length", "name")

    def __init__(self, message: Message) -> None:
        self.name = message.name
        self.length = message.length
        self._encoders: list[tuple[str, Any, int, int, int, int]] = []
        self._decoders: list[tuple[str, int, int, int, bool, float, float, bool]] = []
        #: value tables: signal -> {raw value: label}
        self.choices: dict[str, dict[int, str]] = {
            sig.name: {int(k): str(v) for k, v in sig.choices.items()}
            for sig in message.signals if sig.choices}
        for sig in message.signals:
            if sig.byte_order != "little_endian" or sig.conversion.is_float:
                raise ProtocolError(f"{message.name}.{sig.name}: only little-endian integer signals are "
                                    "supported by sea-hil's packer")
            mask = (1 << sig.length) - 1
            lo = -(1 << (sig.length - 1)) if sig.is_signed else 0
            hi = (1 << (sig.length - 1)) - 1 if sig.is_signed else mask
            conv = sig.conversion
            self._encoders.append((sig.name, _to_raw(conv), sig.start, mask, lo, hi))
            scale, offset = conv.scale, conv.offset
            identity = scale == 1 and offset == 0
            sign = 1 << (sig.length - 1) if sig.is_signed else 0
            self._decoders.append((sig.name, sig.start, mask, sign, sig.is_signed, scale, offset, identity))

    def encode(self, values: Mapping[str, float]) -> bytes:
        """The message's bytes for the scaled ``values`` of every signal (OverflowError out of range)."""
        word = 0
        for name, to_raw, start, mask, lo, hi in self._encoders:
            raw = to_raw(values[name])
            if not lo <= raw <= hi:
                raise OverflowError(f"{self.name}.{name}: value {values[name]!r} (raw {raw}) outside the "
                                 f"signal's raw range [{lo}, {hi}]")
            word |= (raw & mask) << start
        return word.to_bytes(self.length, "little")

    def decode(self, data: bytes) -> dict[str, int | float]:
        """Scaled values of every signal (numbers; value tables are the caller's business).

        Bytes missing from a short ``data`` read as zeros (the codec checks lengths first).
        """
        word = int.from_bytes(data, "little")
        out: dict[str, int | float] = {}
        for name, start, mask, sign, signed, scale, offset, identity in self._decoders:
            raw = (word >> start) & mask
            if signed and raw & sign:
                raw -= sign << 1
            out[name] = raw if identity else raw * scale + offset
        return out
