"""Time on the rig's side: the tolerance of timer comparisons and the heartbeat schedule (pure).

Timers compare times in s from the rig's ``clock()`` (or plant time); in lockstep those are sums
of control periods, so every comparison allows :data:`TOLERANCE` for the rounding of such sums.
"""

from __future__ import annotations

#: s, slack of every timer comparison in simulated time
TOLERANCE = 1e-9


class HeartbeatTimer:
    """When a node's heartbeat is due: at power-on (the first call), then every ``period`` s.

    After a stall the schedule restarts from "now" instead of sending a burst to catch up.
    """

    def __init__(self, period: float) -> None:
        self.period = period
        self.boot: float | None = None  # clock at power-on (the first heartbeat), s
        self._next: float | None = None

    def due(self, now: float) -> bool:
        """Whether a heartbeat is due at ``now`` (s); if so, the next one is scheduled."""
        if self._next is None:
            self.boot = now
            self._next = now + self.period
            return True
        if now + TOLERANCE < self._next:
            return False
        self._next += self.period
        if self._next <= now:  # fell behind (stall): no catch-up burst
            self._next = now + self.period
        return True

    @property
    def next_due(self) -> float:
        """Clock time of the next heartbeat, s (-inf before the first)."""
        return -float("inf") if self._next is None else self._next

    def uptime(self, now: float) -> float:
        """Time since power-on at ``now``, s (0 before it)."""
        return now - (now if self.boot is None else self.boot)
