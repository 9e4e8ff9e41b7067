"""The rig's bus as its nodes send on it: each frame gets its alive counter, then the injected
transmit-side faults (the way python-can adds behaviour by wrapping a bus, ``can.ThreadSafeBus``).

For the node that sends (:meth:`FaultyBus.send`), in this order:

* ``freeze_counter``: the frame repeats the last alive counter of its DBC message;
* ``silent``: the frame is not sent;
* ``drop``: not sent, with the injection's probability (seeded draw);
* ``corrupt_crc``: byte 0 (the E2E CRC) inverted, with the injection's probability;
* ``delay``: held until the clock passes ``delay`` s later;
* lost arbitration: while a babbler with a lower (winning) frame ID floods the bus, the frame
  waits until the flood ends (late, not lost), as on a real bus.

Held frames go out, in the order they were held, from :meth:`FaultyBus.flush`. A failed
``bus.send`` is reported as an event, never raised. :meth:`FaultyBus.send_duplicate` is the
``duplicate_node`` injection's second node: same frame IDs, its own alive counters (started half
a cycle of the counter away), no other faults.
"""

from __future__ import annotations

import collections
from collections.abc import Callable

import can

from sea_hil.config.scenario import FaultKind
from sea_hil.protocol.codec import Codec
from sea_hil.protocol.e2e import CounterSource
from sea_hil.protocol.frames import Node, Payload, dbc_name
from sea_hil.rig.faults import FaultInjector
from sea_hil.rig.timing import TOLERANCE

#: where a duplicate node's alive counters start (the real node's start at 0)
DUPLICATE_COUNTER_START = 8


class FaultyBus:
    """Sending side of the rig's nodes on ``bus``, with the faults ``injector`` has in force.

    ``clock()`` (s) stamps frames and times delays; ``on_event(level, text)`` reports send errors.
    """

    def __init__(self, bus: can.BusABC, codec: Codec, injector: FaultInjector,
                 clock: Callable[[], float], on_event: Callable[[str, str], None]) -> None:
        self.bus = bus
        self.codec = codec
        self.injector = injector
        self.clock = clock
        self.on_event = on_event
        self._counters = {Node.ENCODER: CounterSource(), Node.AMPLIFIER: CounterSource()}
        self._duplicate_counters = {Node.ENCODER: CounterSource(), Node.AMPLIFIER: CounterSource()}
        for source in self._duplicate_counters.values():
            source.start_at(DUPLICATE_COUNTER_START)
        self._last_counter: dict[tuple[Node, str], int] = {}
        self._held: collections.deque[tuple[float, can.Message]] = collections.deque()  # (due, frame)

    def send(self, node: Node, payload: Payload) -> None:
        """Encode ``payload`` as rig node ``node`` sends it and put it on the bus, faults applied."""
        faults = self.injector
        name = dbc_name(payload)
        now = self.clock()
        key = (node, name)
        if faults.active(FaultKind.FREEZE_COUNTER, node) is not None and key in self._last_counter:
            counter = self._last_counter[key]
        else:
            counter = self._counters[node].next(name)
            self._last_counter[key] = counter
        msg = self.codec.encode(payload, counter, now)
        if faults.active(FaultKind.SILENT, node) is not None:
            return
        drop = faults.active(FaultKind.DROP, node)
        if drop is not None and drop.hits():
            return
        corrupt = faults.active(FaultKind.CORRUPT_CRC, node)
        if corrupt is not None and corrupt.hits():
            msg.data[0] ^= 0xFF
        delay = faults.active(FaultKind.DELAY, node)
        if delay is not None:
            self._held.append((now + delay.spec.delay, msg))
            return
        free = faults.bus_free_at(msg.arbitration_id)
        if free is not None:  # a higher-priority babbler holds the bus: lose arbitration until it stops
            self._held.append((free, msg))
            return
        self.transmit(msg)

    def send_duplicate(self, node: Node, payload: Payload) -> None:
        """``payload`` from a second node that answers as ``node`` (same IDs, its own counters)."""
        name = dbc_name(payload)
        self.transmit(self.codec.encode(payload, self._duplicate_counters[node].next(name), self.clock()))

    @property
    def next_held(self) -> float:
        """Clock time (s) the oldest held frame is due (inf: none held)."""
        return self._held[0][0] if self._held else float("inf")

    def flush(self, now: float) -> None:
        """Send the held frames that are due at clock ``now`` (s), oldest first."""
        while self._held and self._held[0][0] <= now + TOLERANCE:
            self.transmit(self._held.popleft()[1])

    def transmit(self, msg: can.Message) -> None:
        """Put ``msg`` on the bus as it is (no counter, no faults); a send error becomes an event."""
        try:
            self.bus.send(msg)
        except can.CanError as exc:
            self.on_event("warning", f"bus send failed: {exc}")
