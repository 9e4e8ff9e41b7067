"""What the control loop needs from the rig, whatever carries it: the :class:`Transport` protocol.

:class:`~sea_hil.host.driver.Driver` runs bring-up, the control loop and shutdown over this
interface only, as libfranka's control loop runs over its ``RobotControl``: it never sees a frame.
Implementations:

* :class:`~sea_hil.host.native.NativeTransport` -- sea-hil's own DBC protocol on any python-can bus
  (the encoder board and the current amplifier, E2E-protected frames, heartbeats);
* :class:`~sea_hil.direct_rig.DirectRig` -- the virtual rig's plant and amplifier firmware called
  directly, no bus (lockstep campaigns: the same loop, a fraction of the cost);
* a fake in the tests (tests/test_driver_loop.py), to test the loop's shape on its own.

One cycle through it: :meth:`Transport.exchange` (Sync k out, this cycle's feedback and amplifier
status back, or None for what did not come by the deadline), the pure cycle computes, then
:meth:`Transport.command` (AmpCommand k), :meth:`Transport.heartbeat`.  Times are the driver's
clock (s); SI units in the payloads (:class:`~sea_hil.protocol.frames.EncoderFeedback` carries
counts, the protocol's own unit, unwrapped by the cycle with :attr:`Transport.counts_modulo`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple, Protocol

from sea_hil.protocol.frames import AmpCommand, AmpStatus, EncoderFeedback

if TYPE_CHECKING:
    from sea_hil.host.cycle import ControlCycle

#: (level, text) of a bring-up or transport event for the log
Event = Callable[[str, str], None]


class Exchange(NamedTuple):
    """What one Sync brought back: this cycle's feedback and status (None when missing)."""

    cycle: int
    t_sync: float  # clock time the Sync went out: the nodes sample on it (s)
    feedback: EncoderFeedback | None
    status: AmpStatus | None
    arrival: float  # s from ``since`` to the feedback's arrival; NaN when it did not arrive
    #: s from the Sync going out to its feedback's arrival (the round trip); NaN when missing
    round_trip: float = math.nan


@dataclass(frozen=True, slots=True)
class Health:
    """What the host shell knows of the rig's health this cycle (times in s)."""

    heartbeat_node: str = ""  # the watched node heard from longest ago
    heartbeat_age: float = 0.0
    node_problem: str = ""  # a heartbeat reported BOOT, FAULT or a new protocol version
    duplicate_node: str = ""  # a second node answers with a rig node's frame ID
    emergency: str = ""
    bus_error: str = ""
    error_frames: int = 0  # CAN error frames received since the last cycle
    bus_passive: bool = False  # the host's CAN controller is error-passive
    stalled: bool = False


class Transport(Protocol):
    """The rig as the control loop sees it (see the module docstring)."""

    @property
    def cycle(self) -> int:
        """Counter of the last Sync sent."""
        ...

    @property
    def t0(self) -> float:
        """Clock time (s) the last bring-up started: the supervisor's time base."""
        ...

    @property
    def counts_modulo(self) -> int:
        """Encoder counts wrap modulo this (the cycle unwraps them)."""
        ...

    @property
    def rejected_modulo(self) -> int:
        """AmpStatus.RejectedCommands wraps modulo this."""
        ...

    @property
    def heartbeat_timeout(self) -> float:
        """s without a valid heartbeat of a watched node before the supervisor's HEARTBEAT_LOST."""
        ...

    @property
    def rejected_frames(self) -> dict[str, int]:
        """Rejected received frames so far, by reason (the run summary shows them)."""
        ...

    def begin_bringup(self) -> None:
        """A bring-up starts now: :attr:`t0` is now, what the last run learnt of the nodes is forgotten."""
        ...

    def bring_up(self, cycle: ControlCycle, event: Event, before_enable: Callable[[], None] | None) -> None:
        """From a silent bus to an enabled amplifier at zero current; :class:`~sea_hil.errors.BringupError`
        naming the node, what was expected and the time waited.  ``before_enable`` runs while the
        amplifier is still disabled."""
        ...

    def running(self) -> None:
        """The bring-up is complete and the loop runs: from now on a node's restart or fault ends it."""
        ...

    def exchange(self, deadline: float, since: float) -> Exchange:
        """Sync (the next cycle), then this cycle's feedback and status until clock time ``deadline``;
        ``arrival`` is measured from ``since`` (the cycle's scheduled start)."""
        ...

    def command(self, command: AmpCommand) -> None:
        """Send the cycle's AmpCommand (an enabling one goes out as a disable once latched off)."""
        ...

    def disable(self) -> None:
        """An AmpCommand with Enable = 0 for the current cycle."""
        ...

    def disable_from_watchdog(self) -> None:
        """The stall watchdog's (or the shell's) disable from another thread: latched, at once."""
        ...

    def heartbeat(self, force: bool = False) -> None:
        """The host's heartbeat when due (``force``: now)."""
        ...

    def health(self) -> Health:
        """This cycle's view of the nodes and the bus (error frames counted since the last call)."""
        ...

    def check_bus(self) -> None:
        """Ask the bus for its controller state (about once a second): bus-off or error-passive
        show in the next :meth:`health`."""
        ...

    def settle(self, deadline: float) -> None:
        """After a stop: handle (log) what arrives until clock time ``deadline``."""
        ...

    def shut_down(self) -> None:
        """Torque off for good (latched), the host's last heartbeat; the caller closes the bus."""
        ...

    def drain(self, timeout: float) -> None:
        """Handle (log) every frame still queued, until ``timeout`` s of quiet."""
        ...
