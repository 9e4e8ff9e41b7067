"""The stall watchdog: a thread of its own that disables the amplifier when the control thread stops.

Behind the control thread (a stall of the interpreter, a blocked call) and in front of the
amplifier's own command watchdog: fed once per cycle, it sends the disable itself when not fed
for ``timeout`` s.  Wall-clock time only: a lockstep run has none to stall in.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable


class StallWatchdog:
    """Independent thread: disables the amplifier itself when the control thread stops feeding it."""

    def __init__(self, timeout: float, disable: Callable[[], None],
                 on_trip: Callable[[float], None] | None = None) -> None:
        self.timeout = timeout
        self._disable = disable
        self._on_trip = on_trip
        self._last = time.monotonic()
        self._armed = False
        self._stop = threading.Event()
        self.tripped = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="sea-hil-stall-watchdog", daemon=True)

    def start(self) -> None:
        self._last = time.monotonic()
        self._armed = True
        self._thread.start()

    def feed(self) -> None:
        """Called by the control thread once per cycle."""
        self._last = time.monotonic()

    def disarm(self) -> None:
        self._armed = False

    def stop(self) -> None:
        self._armed = False
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=1.0)

    def _loop(self) -> None:
        poll = self.timeout / 5.0
        while not self._stop.wait(poll):
            age = time.monotonic() - self._last
            if self._armed and age > self.timeout and not self.tripped.is_set():
                self.tripped.set()
                self._disable()
                if self._on_trip is not None:
                    self._on_trip(age)
