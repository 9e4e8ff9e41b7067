"""SI <-> object-dictionary units of the virtual CiA 402 drive (pure).

Inside sea-hil everything is SI (rad, rad/s, Nm, A, s); counts and per mille exist only at the
object dictionary's edge, here:

* 0x6064 position actual value: motor encoder increments, ``floor(theta * belt_ratio * cpr_motor /
  2 pi)`` (theta = flywheel angle; the encoder is on the motor shaft, which turns ``belt_ratio``
  times per flywheel turn: the convention of :class:`sea_hil.protocol.units.EncoderScale` and
  :class:`sea_hil.rig.plant.EncoderModel`), wrapped to INTEGER32;
* 0x606C velocity actual value: motor encoder increments per second, ``round(theta_dot *
  belt_ratio * cpr_motor / 2 pi)``;
* 0x2100:01 load position (vendor object): load encoder counts, ``floor(q * cpr_load / 2 pi)``;
* 0x6071 target torque, 0x6072 max torque, 0x6077 torque actual value: per mille of the motor
  rated torque 0x6076 (mNm), at the motor shaft (the flywheel sees ``belt_ratio`` times it);
* 0x6073 max current, 0x6078 current actual value: per mille of the motor rated current 0x6075 (mA);
* 0x6087 torque slope, 0x2101 quick-stop torque slope: per mille of rated torque per second;
* 0x1006, 0x1007: microseconds; 0x1016, 0x1017: milliseconds; 0x60C2: value x 10^index s.

The current command for a torque at the motor shaft is ``tau / Kt`` (``amplifier.torque_constant``).
"""

from __future__ import annotations

import math

INT16_MIN, INT16_MAX = -(1 << 15), (1 << 15) - 1
UINT32_MAX = (1 << 32) - 1


def wrap_int32(value: int) -> int:
    """An unbounded count wrapped to INTEGER32 (two's complement)."""
    return ((value + (1 << 31)) & UINT32_MAX) - (1 << 31)


def saturate_int16(value: float) -> int:
    """A value rounded to the nearest integer and clamped to INTEGER16."""
    if value != value:  # NaN
        return 0
    return max(INT16_MIN, min(INT16_MAX, round(value)))


def per_mille_to_si(per_mille: float, rated_milli: int) -> float:
    """SI value (Nm or A) of ``per_mille`` of a rated value given in mNm or mA."""
    return per_mille * rated_milli * 1e-6


def si_to_per_mille(value: float, rated_milli: int) -> int:
    """INTEGER16 per mille of a rated value (mNm or mA) for an SI value (Nm or A), rounded."""
    return saturate_int16(value * 1e6 / rated_milli)


def slope_to_si(per_mille_per_s: int, rated_milli: int) -> float:
    """Nm/s (or A/s) of a slope in per mille of the rated value per second."""
    return per_mille_per_s * rated_milli * 1e-6


def velocity_counts(theta_dot: float, counts_per_rad: float) -> int:
    """0x606C: increments/s of a flywheel speed (rad/s), rounded, INTEGER32."""
    return wrap_int32(round(theta_dot * counts_per_rad))


def interpolation_period(period: float) -> tuple[int, int]:
    """0x60C2 (value 1..255, index -6..0) whose value x 10^index s is nearest to ``period`` (s)."""
    best: tuple[float, int, int] | None = None
    for index in range(0, -7, -1):
        value = round(period / 10.0 ** index)
        if not 1 <= value <= 255:
            continue
        error = abs(value * 10.0 ** index - period) / period
        if best is None or error < best[0] - 1e-12:
            best = (error, value, index)
    if best is None:
        raise ValueError(f"control period {period!r} s has no 0x60C2 representation")
    return best[1], best[2]


def counts_per_rad(counts_per_rev: int, ratio: float = 1.0) -> float:
    """Encoder increments per rad of the shaft ``ratio`` times slower than the encoder's."""
    return counts_per_rev * ratio / (2.0 * math.pi)
