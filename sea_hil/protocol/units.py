"""Counts <-> SI at the protocol edge: the encoders' scale and the unwrapping of 20-bit counts."""

from __future__ import annotations

import math
from typing import Any


class EncoderScale:
    """Counts <-> radians for the rig's encoders (from ``configs/rig.yaml``).

    The motor encoder sits on the motor shaft, which turns ``belt_ratio`` times per
    flywheel turn, so theta [rad] = counts * 2 pi / (cpr_motor * belt_ratio);
    q [rad] = counts * 2 pi / cpr_load.  Sampling is ``floor`` (an incremental
    encoder reports the last edge passed).
    """

    def __init__(self, motor_counts_per_rev: int, load_counts_per_rev: int,
                 belt_ratio: float) -> None:
        self.rad_per_motor_count = 2.0 * math.pi / (motor_counts_per_rev * belt_ratio)
        self.rad_per_load_count = 2.0 * math.pi / load_counts_per_rev

    @classmethod
    def from_rig(cls, rig: Any) -> EncoderScale:
        """Build from a :class:`sea_hil.config.model.RigConfig`."""
        return cls(rig.encoders.motor_counts_per_rev, rig.encoders.load_counts_per_rev,
                   rig.plant.belt_ratio)

    def theta(self, counts: int) -> float:
        """Flywheel angle theta in rad from unwrapped motor counts."""
        return counts * self.rad_per_motor_count

    def q(self, counts: int) -> float:
        """Load angle q in rad from unwrapped load counts."""
        return counts * self.rad_per_load_count

    def motor_counts(self, theta: float) -> int:
        """Unwrapped motor counts for flywheel angle theta (rad): floor."""
        return _floor_counts(theta / self.rad_per_motor_count)

    def load_counts(self, q: float) -> int:
        """Unwrapped load counts for load angle q (rad): floor."""
        return _floor_counts(q / self.rad_per_load_count)


def _floor_counts(x: float) -> int:
    """floor(x), but an x within float rounding of a count edge is that edge (theta(n) -> n)."""
    n = round(x)
    return n if abs(x - n) < 1e-9 else math.floor(x)


class CountUnwrapper:
    """Turns counts modulo ``modulo`` (2^20, :attr:`Codec.counts_modulo`) into a continuous count.

    Correct while the true change between two accepted samples is below half the
    modulo (2^19 counts; at 2000 counts/rev 262 revolutions) -- far beyond any rig speed.
    """

    def __init__(self, modulo: int) -> None:
        self.modulo = modulo
        self._last_raw: int | None = None
        self.value = 0

    def update(self, raw: int) -> int:
        """Feed one raw sample, return the unwrapped count."""
        if self._last_raw is None:
            self.value = raw if raw < self.modulo // 2 else raw - self.modulo
        else:
            delta = (raw - self._last_raw) % self.modulo
            if delta >= self.modulo // 2:
                delta -= self.modulo
            self.value += delta
        self._last_raw = raw
        return self.value
