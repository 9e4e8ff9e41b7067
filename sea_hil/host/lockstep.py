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
  so frames the host does not want never hide the ones it does; error frames always pass (as
  SocketCAN delivers them apart from the ID filters).

The wrapped bus must be a bus whose ``recv(timeout=0)`` returns each pending frame (python-can's
``virtual`` interface).
"""

from __future__ import annotations

import collections
from collections.abc import Callable

import can

from sea_hil.host.clock import LockstepClock


class LockstepBus(can.BusABC):
    """A host bus in simulated time; see the module docstring."""

    #: ``recv(timeout=0)`` skips filtered frames to the next pending one (RigLink relies on it)
    filters_each_frame = True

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
                if msg.is_error_frame or self._matches_filters(msg):  # error frames pass, as on SocketCAN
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


class InProcessChannel:
    """A CAN channel between buses of one process, for lockstep runs: no threads, no deep copies.

    Each :meth:`endpoint` is a ``can.BusABC`` that receives what the other endpoints send, in
    order, as a fresh ``can.Message`` (timestamp, ID, flags and data bytes carried over; the
    sender keeps its own object).  python-can's ``virtual`` interface does the same with a
    thread-safe queue and a deep copy per receiver (a fifth of a lockstep cycle); lockstep needs
    neither, as everything runs on one thread.  Real-time in-process runs use ``virtual``.
    """

    def __init__(self, name: str = "in-process") -> None:
        self.name = name
        self._endpoints: list[_ChannelBus] = []

    def endpoint(self) -> can.BusABC:
        """A new bus on this channel."""
        bus = _ChannelBus(self)
        self._endpoints.append(bus)
        return bus

    def _deliver(self, sender: _ChannelBus, msg: can.Message) -> None:
        for bus in self._endpoints:
            if bus is not sender and not bus.closed:
                bus.pending.append(can.Message(
                    timestamp=msg.timestamp, arbitration_id=msg.arbitration_id,
                    is_extended_id=msg.is_extended_id, is_remote_frame=msg.is_remote_frame,
                    is_error_frame=msg.is_error_frame, is_fd=msg.is_fd, dlc=msg.dlc,
                    data=bytes(msg.data), channel=self.name, is_rx=True, check=False))


class _ChannelBus(can.BusABC):
    """One endpoint of an :class:`InProcessChannel`."""

    def __init__(self, channel: InProcessChannel) -> None:
        self._channel = channel
        self.pending: collections.deque[can.Message] = collections.deque()
        self.closed = False
        self.channel_info = f"in-process:{channel.name}"
        super().__init__(channel=channel.name)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self.closed:
            raise can.CanOperationError(f"{self.channel_info}: bus is shut down")
        self._channel._deliver(self, msg)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        # one thread: nothing can arrive while waiting, so never wait (LockstepBus advances time)
        return (self.pending.popleft() if self.pending else None), False

    def shutdown(self) -> None:
        self.closed = True
        super().shutdown()
