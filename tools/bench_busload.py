"""CAN bus load of one sea-hil axis, from the DBC: frames and worst-case bits per control cycle.

Worst-case bit stuffing for a classic CAN frame with an 11-bit identifier (K. Tindell, A. Burns,
A. Wellings, "Calculating Controller Area Network (CAN) message response times", 1995; R. Davis,
A. Burns, R. Bril, J. Lukkien, "Controller Area Network (CAN) schedulability analysis: refuted,
revisited and revised", Real-Time Systems 35, 2007, eq. 1): of a frame with ``n`` data bytes,
the 34 + 8n bits from SOF to the end of the CRC are subject to stuffing, and at worst one stuff
bit is inserted every 4 bits after the first 5, i.e. floor((34 + 8n - 1) / 4) stuff bits.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

from sea_hil.protocol.codec import Codec

#: bits of a classic base-format frame outside the data field: SOF 1, ID 11, RTR 1, IDE 1, r0 1,
#: DLC 4, CRC 15, CRC delimiter 1, ACK slot 1, ACK delimiter 1, EOF 7, interframe space 3
OVERHEAD_BITS = 1 + 11 + 1 + 1 + 1 + 4 + 15 + 1 + 1 + 1 + 7 + 3
#: bits from SOF to the end of the CRC sequence, without the data field (the stuffed region)
STUFFED_OVERHEAD_BITS = 1 + 11 + 1 + 1 + 1 + 4 + 15

#: frames one axis exchanges on every control cycle (host sends Sync and AmpCommand,
#: the encoder and the amplifier answer every valid Sync)
PER_CYCLE_FRAMES = ("Sync", "EncoderFeedback", "AmpStatus", "AmpCommand")
HEARTBEAT_FRAMES = ("HeartbeatHost", "HeartbeatEncoder", "HeartbeatAmplifier")
#: utilisation ceilings: the theoretical limit and a practical one (error frames, retransmissions,
#: jitter; 70-80 % is the usual engineering rule for a deterministic CAN schedule)
CEILINGS = (1.0, 0.8, 0.7)


def nominal_bits(n_bytes: int) -> int:
    """Bits of a classic 11-bit-ID frame with ``n_bytes`` data bytes, no stuff bits, incl. IFS."""
    return OVERHEAD_BITS + 8 * n_bytes


def worst_stuff_bits(n_bytes: int) -> int:
    """Worst-case stuff bits: floor((34 + 8n - 1) / 4) (Tindell/Davis)."""
    return (STUFFED_OVERHEAD_BITS + 8 * n_bytes - 1) // 4


def worst_case_bits(n_bytes: int) -> int:
    return nominal_bits(n_bytes) + worst_stuff_bits(n_bytes)


@dataclass(frozen=True)
class RateLoad:
    """Bus load of one axis at one control rate."""

    rate_hz: float
    frames_per_cycle: float
    bits_per_cycle_nominal: float
    bits_per_cycle_worst: float
    utilisation_nominal: float  # one axis, fraction of the bit rate
    utilisation_worst: float
    max_axes_bandwidth: dict[str, int]  # ceiling ("100%", "80%", "70%") -> axes (worst-case stuffing)
    max_axes: dict[str, int]  # min(bandwidth limit, addressing limit)


def _frame_bits(codec: Codec, names: tuple[str, ...]) -> tuple[int, int]:
    """(nominal, worst-case) bits of one of each of ``names``."""
    lengths = [codec.message(name).length for name in names]
    return sum(nominal_bits(n) for n in lengths), sum(worst_case_bits(n) for n in lengths)


def _heartbeat_rate(codec: Codec) -> float:
    """Heartbeat frames per second of one axis (all nodes, at their DBC GenMsgCycleTime)."""
    return sum(1.0 / (codec.cycle_time(name) or 0.1) for name in HEARTBEAT_FRAMES)


def rate_load(codec: Codec, rate_hz: float, bitrate: float) -> RateLoad:
    cyc_nom, cyc_worst = _frame_bits(codec, PER_CYCLE_FRAMES)
    hb_nom, hb_worst = _frame_bits(codec, HEARTBEAT_FRAMES)
    hb_per_cycle = _heartbeat_rate(codec) / rate_hz  # heartbeat frames amortised per cycle
    per_hb = hb_per_cycle / len(HEARTBEAT_FRAMES)
    bits_nom = cyc_nom + hb_nom * per_hb
    bits_worst = cyc_worst + hb_worst * per_hb
    util_nom = bits_nom * rate_hz / bitrate
    util_worst = bits_worst * rate_hz / bitrate
    addressing = 1 << codec.axis_bits
    bandwidth = {f"{c:.0%}": int(c / util_worst) for c in CEILINGS}
    return RateLoad(rate_hz=rate_hz, frames_per_cycle=len(PER_CYCLE_FRAMES) + hb_per_cycle,
                    bits_per_cycle_nominal=bits_nom, bits_per_cycle_worst=bits_worst,
                    utilisation_nominal=util_nom, utilisation_worst=util_worst,
                    max_axes_bandwidth=bandwidth,
                    max_axes={k: min(v, addressing) for k, v in bandwidth.items()})


def bus_load(rates: tuple[float, ...], bitrate: float) -> dict[str, Any]:
    """The bus-load section of the benchmark results."""
    codec = Codec()
    return {
        "bitrate": bitrate,
        "per_cycle_frames": list(PER_CYCLE_FRAMES),
        "heartbeat_frames": list(HEARTBEAT_FRAMES),
        "heartbeat_frames_per_s": _heartbeat_rate(codec),
        "frame_bits_8_bytes": {"nominal": nominal_bits(8), "stuff_worst": worst_stuff_bits(8),
                               "worst": worst_case_bits(8)},
        "axis_field_bits": codec.axis_bits,
        "addressing_limit_axes": 1 << codec.axis_bits,
        "rates": [asdict(rate_load(codec, r, bitrate)) for r in rates],
    }
