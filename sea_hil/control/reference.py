"""Reference trajectory q*(t) and its derivatives, as used by eqs. (8), (11), (14) (pure)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from sea_hil.config.scenario import ReferenceConfig, step_polynomial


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


class ReferenceTrajectory:
    """q*(t) of a scenario's ``reference``: a sum of C^4 moves plus an optional sine.

    Called once per cycle with the sample time t (s since the loop started); the regulation case
    (:data:`REGULATION`) when the scenario has no reference.
    """

    def __init__(self, config: ReferenceConfig | None) -> None:
        self.config = config
        moves, level = [], 0.0
        for m in config.moves if config is not None else ():
            moves.append((m.start, m.duration, level, m.to - level))
            level = m.to
        self._moves = tuple(moves)

    def __call__(self, t: float) -> Reference:
        ref = self.config
        if ref is None:
            return REGULATION
        q = qd = qdd = qddd = qdddd = 0.0
        for start, dur, level, delta in self._moves:
            if t < start:
                break
            x = (t - start) / dur
            if x >= 1.0:
                q = level + delta
                qd = qdd = qddd = qdddd = 0.0
                continue
            s, d1, d2, d3, d4 = step_polynomial(x)
            q = level + delta * s
            qd, qdd = delta * d1 / dur, delta * d2 / dur ** 2
            qddd, qdddd = delta * d3 / dur ** 3, delta * d4 / dur ** 4
        if ref.sine_amplitude > 0.0 and ref.sine_frequency > 0.0 and t >= ref.sine_start:
            w = 2.0 * math.pi * ref.sine_frequency
            a, ph = ref.sine_amplitude, w * (t - ref.sine_start)
            sn, cs = math.sin(ph), math.cos(ph)
            q += a * sn
            qd += a * w * cs
            qdd -= a * w * w * sn
            qddd -= a * w ** 3 * cs
            qdddd += a * w ** 4 * sn
        return Reference(q=q, q_dot=qd, q_ddot=qdd, q_dddot=qddd, q_ddddot=qdddd)
