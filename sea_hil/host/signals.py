"""Operator stops: Ctrl-C (SIGINT) and SIGTERM become a stop request, never a traceback.

The first signal asks for an operator stop: the supervisor stops with reason USER_STOP and
``supervisor.user_stop_category``, the amplifier is disabled, the summary is printed and the log
is finished.  A second signal asks to hurry: torque off at once from the thread that got the
signal (whatever the control thread is doing), no post-stop observation, a fast exit.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from types import FrameType

#: the signals that stop a run
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@dataclass
class StopRequest:
    """What the operator asked for: ``stop`` (first request), ``hurry`` (a second one)."""

    stop: threading.Event = field(default_factory=threading.Event)
    hurry: threading.Event = field(default_factory=threading.Event)
    #: the signal that asked first (None: asked from code)
    signal: int | None = None

    def request(self, signum: int | None = None) -> None:
        """One more stop request: the first stops, the next one hurries."""
        if self.stop.is_set():
            self.hurry.set()
        else:
            self.signal = signum
            self.stop.set()


@contextmanager
def stop_on_signals(request: StopRequest | None = None) -> Iterator[StopRequest]:
    """SIGINT and SIGTERM call ``request.request`` while the block runs (main thread only)."""
    request = request or StopRequest()
    if threading.current_thread() is not threading.main_thread():
        yield request
        return

    def handler(signum: int, frame: FrameType | None) -> None:
        request.request(signum)

    previous = {s: signal.signal(s, handler) for s in STOP_SIGNALS}
    try:
        yield request
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
