"""sea-hil's own protocol as a :class:`~sea_hil.host.transport.Transport`: the DBC frames on a bus.

:class:`NativeTransport` holds the E2E link (:class:`~sea_hil.host.link.RigLink`: every frame
sent and received, checked and logged once), the node monitor
(:class:`~sea_hil.host.nodes.NodeMonitor`: heartbeats, versions, emergencies) and the bring-up
sequence (:class:`~sea_hil.host.bringup.BringUp`), and answers the control loop's few questions
in their terms: this cycle's exchange, the nodes' health, the bus's state.
"""

from __future__ import annotations

from collections.abc import Callable

import can

from sea_hil.config.model import Config
from sea_hil.host.bringup import BringUp
from sea_hil.host.clock import Clock
from sea_hil.host.cycle import ControlCycle
from sea_hil.host.link import RigLink
from sea_hil.host.nodes import WATCHED_NODES, NodeMonitor
from sea_hil.host.transport import Event, Exchange, Health
from sea_hil.log.contract import Logger
from sea_hil.protocol.codec import Codec
from sea_hil.protocol.frames import AmpCommand, NodeState


class NativeTransport:
    """One axis of sea-hil's protocol on a python-can bus (encoder board + current amplifier)."""

    def __init__(self, bus: can.BusABC, config: Config, clock: Clock, *, logger: Logger | None = None,
                 channel: str = "") -> None:
        self.config = config
        self.clock = clock
        self.codec = Codec(axis=config.rig.bus.axis)
        self.nodes = NodeMonitor(clock.now, config.supervisor.max_clock_drift)
        self.link = RigLink(bus, self.codec, clock, config.rig.period, logger=logger, channel=channel,
                            on_received=self.nodes.update)
        self.counts_modulo = self.codec.counts_modulo
        self.rejected_modulo = self.codec.rejected_modulo
        # the watched nodes' heartbeat period sets the supervisor's heartbeat timeout
        period = max(self.codec.heartbeat_period(n) for n in WATCHED_NODES)
        self.heartbeat_timeout = config.supervisor.heartbeat_timeout_periods * period
        self._bus_passive = False
        self._error_frames_seen = 0  # link.error_frames already handed to the supervisor

    # -- what the loop reads

    @property
    def cycle(self) -> int:
        return self.link.cycle

    @property
    def t0(self) -> float:
        return self.link.t0

    @property
    def rejected_frames(self) -> dict[str, int]:
        return self.link.rejected_frames

    # -- bring-up

    def begin_bringup(self) -> None:
        link = self.link
        link.t0 = self.clock.now()
        self.nodes.start_bringup()
        link.forget_duplicates()
        link.host_state = NodeState.PREOP

    def bring_up(self, cycle: ControlCycle, event: Event, before_enable: Callable[[], None] | None) -> None:
        """The bring-up of :mod:`sea_hil.host.bringup` (heartbeats, versions, Configure, Sync, enable)."""
        BringUp(self.config, self.link, self.nodes, cycle, self.clock, event, before_enable).run()

    def running(self) -> None:
        self.link.host_state = NodeState.OPERATIONAL
        self.nodes.running = True  # from now on a heartbeat's BOOT, FAULT or new version ends the run
        self._error_frames_seen = self.link.error_frames  # bring-up's error frames are not the run's

    # -- the cycle

    def exchange(self, deadline: float, since: float) -> Exchange:
        return self.link.exchange(deadline, since)

    def command(self, command: AmpCommand) -> None:
        self.link.send(command)

    def disable(self) -> None:
        self.link.disable()

    def disable_from_watchdog(self) -> None:
        self.link.disable_from_watchdog()

    def heartbeat(self, force: bool = False) -> None:
        self.link.heartbeat(force)

    def health(self) -> Health:
        link = self.link
        node, age = self.nodes.oldest_heartbeat(since=link.t0)
        error_frames = link.error_frames - self._error_frames_seen
        self._error_frames_seen += error_frames
        return Health(heartbeat_node=node, heartbeat_age=age, node_problem=self.nodes.problem,
                      duplicate_node=link.duplicate, emergency=self.nodes.emergency, bus_error=link.bus_error,
                      error_frames=error_frames, bus_passive=self._bus_passive)

    def check_bus(self) -> None:
        """Bus-off (ERROR) is a bus error, error-passive too (where the interface reports them):
        the supervisor stops at category 0 on either."""
        error, passive = self.link.bus_state_problem()
        if error:
            self.link.bus_error = error
        elif passive:
            self._bus_passive = True

    def settle(self, deadline: float) -> None:
        self.link.receive_until(deadline)

    # -- the end

    def shut_down(self) -> None:
        link = self.link
        link.latch_off()
        link.disable()
        link.host_state = NodeState.PREOP
        link.heartbeat(force=True)

    def drain(self, timeout: float) -> None:
        self.link.drain(timeout=timeout)
