"""Deadline supervision of the drive's inputs: heartbeat consumer, SYNC and RPDO watches (pure).

A :class:`Watch` is armed by the first event it sees (CiA 301: a heartbeat consumer starts
monitoring with the first heartbeat received), fed by each later one, and reports "lost" exactly
once when no event came for longer than its timeout; the next event re-arms it and reports the
recovery.  Times are in s of the drive's clock (lockstep: simulated; real time: monotonic).
:class:`HeartbeatConsumer` is object 0x1016: one watch per monitored node.
"""

from __future__ import annotations

from sea_hil.rig.timing import TOLERANCE


class Watch:
    """One deadline: lost when no event for ``timeout`` s (0 = not supervised)."""

    def __init__(self, timeout: float = 0.0) -> None:
        self.timeout = timeout
        self.last: float | None = None  # time of the last event, s (None: not armed)
        self.lost = False

    @property
    def armed(self) -> bool:
        """Whether the watch is supervising (timeout > 0, an event seen, not yet lost)."""
        return self.timeout > 0.0 and self.last is not None and not self.lost

    @property
    def deadline(self) -> float:
        """When it will be lost if nothing comes, s (inf when not armed)."""
        if not self.armed:
            return float("inf")
        assert self.last is not None
        return self.last + self.timeout

    def feed(self, now: float) -> bool:
        """An event at ``now``; True if it ends a loss (the input is back)."""
        back = self.lost
        self.last = now
        self.lost = False
        return back

    def check(self, now: float) -> bool:
        """True once, when the deadline has passed at ``now``."""
        if not self.armed:
            return False
        assert self.last is not None
        if now > self.last + self.timeout + TOLERANCE:
            self.lost = True
            return True
        return False

    def disarm(self) -> None:
        """Stop supervising until the next event (and forget a loss)."""
        self.last = None
        self.lost = False


def decode_consumer_entry(value: int) -> tuple[int, float]:
    """A 0x1016 entry (node ID << 16 | time in ms) as (node ID, timeout in s)."""
    return (value >> 16) & 0xFF, (value & 0xFFFF) / 1000.0


class HeartbeatConsumer:
    """0x1016: the nodes whose heartbeat the drive monitors, each with its consumer time."""

    def __init__(self) -> None:
        self.watches: dict[int, Watch] = {}

    def configure(self, entries: list[int]) -> None:
        """Set the monitored nodes from the 0x1016 entries (node 0 or time 0: unused entry).

        A node kept with the same time keeps its monitoring; a changed or new one waits for its
        next heartbeat.
        """
        watches: dict[int, Watch] = {}
        for value in entries:
            node, timeout = decode_consumer_entry(value)
            if node == 0 or node > 127 or timeout <= 0.0:
                continue
            old = self.watches.get(node)
            watches[node] = old if old is not None and old.timeout == timeout else Watch(timeout)
        self.watches = watches

    def heartbeat(self, node: int, now: float) -> bool:
        """A heartbeat (or boot-up) of ``node`` at ``now``; True if it ends a loss."""
        watch = self.watches.get(node)
        return watch.feed(now) if watch is not None else False

    def expired(self, now: float) -> list[int]:
        """The nodes whose heartbeat has just been lost at ``now`` (each reported once)."""
        return [node for node, watch in self.watches.items() if watch.check(now)]

    @property
    def next_deadline(self) -> float:
        """The earliest deadline, s (inf when none is armed)."""
        return min((w.deadline for w in self.watches.values()), default=float("inf"))

    def disarm(self) -> None:
        """Every node waits for its next heartbeat again."""
        for watch in self.watches.values():
            watch.disarm()
