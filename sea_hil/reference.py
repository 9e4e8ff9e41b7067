"""Reference trajectory q*(t) and its derivatives, as used by eqs. (8), (11), (14)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Reference:
    """q* and its first four time derivatives: rad, rad/s, rad/s^2, rad/s^3, rad/s^4."""

    q: float = 0.0
    q_dot: float = 0.0
    q_ddot: float = 0.0
    q_dddot: float = 0.0
    q_ddddot: float = 0.0


#: The regulation case of the paper, q* = 0 and all derivatives 0.
REGULATION = Reference()
