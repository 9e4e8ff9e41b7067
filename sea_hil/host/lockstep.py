"""The lockstep transport: a bus wrapper that runs simulated time while the host waits.

With an in-process virtual rig in lockstep there is no second thread: the rig answers when it
is pumped.  :class:`LockstepBus` wraps the host's python-can bus (as python-can adds behaviour by
wrapping a bus, ``can/thread_safe_bus.py``) so that the host code is the same as on a real bus:

* ``send`` stamps the frame with the simulated time and pumps the rig, so its replies are on
  the bus when the host looks for them;
* ``recv(timeout)`` returns a pending frame at once, or advances the :class:`LockstepClock`
  (whose hooks pump the rig) in small steps until a frame arrives or the timeout has passed in
  simulated time;
* filters (``set_filters``) are applied here, frame by frame: every pending frame is looked at,
  so frames the host does not want never hide the ones it does.

The wrapped bus must be a bus whose ``recv(timeout=0)`` returns each pending frame (python-can's
``virtual`` interface).
"""

from __future__ import annotations

from collections.abc import Callable

import can

from sea_hil.host.clock import LockstepClock


class LockstepBus(can.BusABC):
    """A host bus in simulated time; see the module docstring."""

    def __init__(self, inner: can.BusABC, clock: LockstepClock, pump: Callable[[], object],
                 step: float) -> None:
        """``pump`` runs the in-process rig; ``step`` (s) is the simulated-time step of a wait."""
        self.inner = inner
        self.clock = clock
        self.pump = pump
        self.step = step
        self.channel_info = f"lockstep:{inner.channel_info}"
        super().__init__(channel="lockstep")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if not msg.timestamp:
            msg.timestamp = self.clock.now()
        self.inner.send(msg, timeout)
        self.pump()

    def recv(self, timeout: float | None = None) -> can.Message | None:
        deadline = self.clock.now() + (timeout or 0.0)
        while True:
            msg = self.inner.recv(timeout=0.0)
            if msg is not None:
                if self._matches_filters(msg):
                    return msg
                continue  # not for this host: look at the next pending frame
            now = self.clock.now()
            if now >= deadline:
                return None
            self.clock.sleep_until(min(deadline, now + self.step))

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return self.inner.recv(timeout=0.0), False  # not used: recv() is overridden

    def _apply_filters(self, filters: can.typechecking.CanFilters | None) -> None:
        pass  # filtered here, in recv(); the wrapped bus delivers everything

    @property
    def state(self) -> can.BusState:
        return self.inner.state

    @state.setter
    def state(self, new_state: can.BusState) -> None:
        self.inner.state = new_state

    def shutdown(self) -> None:
        super().shutdown()
        self.inner.shutdown()
