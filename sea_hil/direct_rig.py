"""The virtual rig without a bus: a :class:`~sea_hil.host.transport.Transport` that calls it directly.

:class:`DirectRig` runs the same plant (:class:`~sea_hil.rig.plant.Plant`, eqs. 3-4 with the rig's
non-idealities), world, encoder sampling and amplifier firmware (:class:`~sea_hil.rig.amplifier.Amplifier`:
enable on a command fresh for its Sync, the held setpoint, the current limit of Configure,
over-velocity and over-current faults, its Emergency) as the lockstep virtual rig, and answers the
host's control loop (:class:`~sea_hil.host.driver.Driver`) without encoding a frame: what a frame
would carry is passed as the payload the receiver would decode (the current setpoint quantised by
the DBC's scaling, encoder counts modulo the counter width).  So a lockstep run over it gives the
same states as over the in-process bus, at a fraction of the cost: the safety campaign
(``sea-hil experiment campaign``) runs its episodes on it and re-runs a failing one with the bus and
a full log.  Deterministic, lockstep only (the plant advances one control period per Sync).

What it leaves out: frames (no CRC, alive counters, heartbeats or bus errors to check; the
transport-level faults of a scenario are refused), the fault injection of ``sea_hil.rig.faults``.
The bring-up is the protocol's sequence as the lockstep rig sees it (its three Syncs: before and
after Configure, then the enable with zero current), so cycle numbers and sample times match.

``command_delay`` (s, lockstep): the command computed from a sample takes effect that long after
it (the previous command acts until then), as on a real bus; the virtual rig has the same option.
"""

from __future__ import annotations

from collections.abc import Callable

from sea_hil.config.model import Config
from sea_hil.config.scenario import Scenario
from sea_hil.errors import BringupError, ConfigError
from sea_hil.host.clock import LockstepClock
from sea_hil.host.cycle import ControlCycle
from sea_hil.host.transport import Event, Exchange, Health
from sea_hil.protocol.codec import Codec
from sea_hil.protocol.frames import AmpCommand, AmpState, Configure, Emergency, EncoderFeedback, Node
from sea_hil.rig.amplifier import Amplifier, Reaction
from sea_hil.rig.amplifier import Event as FirmwareEvent
from sea_hil.rig.encoder_board import EncoderBoard
from sea_hil.rig.plant import Plant, PlantState, Truth
from sea_hil.rig.virtual_rig import advance_period, configure_ranges
from sea_hil.rig.world import World

#: Syncs of the bring-up before the loop starts (before Configure, after it, the enable)
BRINGUP_SYNCS = 3


class DirectRig:
    """The lockstep virtual rig as a transport (see the module docstring)."""

    def __init__(self, config: Config, scenario: Scenario, clock: LockstepClock, *,
                 on_truth: Callable[[Truth], None] | None = None,
                 on_event: Callable[[float, str, str], None] | None = None,
                 command_delay: float = 0.0) -> None:
        if scenario.faults:
            kinds = sorted({f.kind.value for f in scenario.faults})
            raise ConfigError(scenario.source, "faults", (
                f"{', '.join(kinds)}: the direct rig injects no faults (run it on the virtual rig's bus)"))
        rig = config.rig
        self.config = config
        self.clock = clock
        self.codec = Codec(axis=rig.bus.axis)
        self.world = World(scenario.config, scenario.source)
        self.world.check(rig)
        self.plant = Plant(rig, rig.period)
        self.encoder = EncoderBoard(rig)
        self.amplifier = Amplifier(rig.amplifier, configure_ranges(self.codec))
        self.on_truth = on_truth
        self.on_event = on_event
        if not 0.0 <= command_delay < rig.period:
            raise ConfigError("DirectRig", "command_delay",
                              f"{command_delay!r} s: allowed [0, {rig.period}) s")
        self.command_delay = command_delay
        self.dt = rig.period
        self.state: PlantState = self.world.initial_state(rig)
        self.t = 0.0  # plant time, s
        self.truth: Truth | None = None
        self._held_drive = 0.0  # A, the drive before the latest command (command_delay)
        self._quantize_current = self.codec.quantizer(AmpCommand.DBC_NAME, "CurrentSetpoint")
        self._modulo = self.codec.counts_modulo
        self._emergency = ""
        # the Transport's attributes
        self.cycle = 0
        self.t0 = clock.now()
        self.counts_modulo = self.codec.counts_modulo
        self.rejected_modulo = self.codec.rejected_modulo
        self.heartbeat_timeout = config.supervisor.heartbeat_timeout_periods * max(
            self.codec.heartbeat_period(Node.ENCODER), self.codec.heartbeat_period(Node.AMPLIFIER))
        self.rejected_frames: dict[str, int] = {}
        self._latched_off = False

    # -- bring-up

    def begin_bringup(self) -> None:
        self.t0 = self.clock.now()
        self._emergency = ""

    def bring_up(self, cycle: ControlCycle, event: Event, before_enable: Callable[[], None] | None) -> None:
        """The lockstep rig's bring-up as the host sees it: Configure accepted, the scenario from
        t = 0 at the Sync after it, the enable with zero current answered at the next one."""
        amp = self.config.rig.amplifier
        self._apply(self.amplifier.configure(Configure(command_timeout=amp.command_timeout,
                                                       current_limit=amp.current_limit,
                                                       host_heartbeat_timeout=amp.host_heartbeat_timeout), 0))
        for i in range(BRINGUP_SYNCS):
            if i == BRINGUP_SYNCS - 1:
                if before_enable is not None:
                    before_enable()
                self.command(AmpCommand(current=0.0, enable=True, sync_echo=self.codec.sync_echo(self.cycle)))
            exchange = self.exchange(self.clock.now(), self.clock.now(), advance=i == BRINGUP_SYNCS - 1)
            assert exchange.feedback is not None and exchange.status is not None
            cycle.take_counts(exchange.feedback)
            self.clock.sleep_until(self.clock.now() + self.dt)
        status = exchange.status
        assert status is not None  # the direct rig always answers
        if status.state is not AmpState.ENABLED:
            raise BringupError(
                f"AMPLIFIER did not enable: state {status.state.name}, faults {status.faults!r}")
        cycle.set_rejected_baseline(status.rejected_commands)
        event("INFO", "direct rig: configured, encoders answer Sync, amplifier enabled")

    def running(self) -> None:
        """Nothing to arm: the direct rig has no heartbeats."""

    # -- the cycle

    def exchange(self, deadline: float, since: float, advance: bool = True) -> Exchange:
        """Sync: the plant advances one period (``advance``; the bring-up's first Syncs sample the
        initial state), the amplifier's watchdogs run, the encoders sample; feedback and status."""
        self.cycle += 1
        t_sync = self.clock.now()
        if advance:
            self._advance()
        else:
            self.t = 0.0
            self.state = self.world.initial_state(self.config.rig)
        s = self.state
        self._apply(self.amplifier.check(t_sync, theta_dot=s.theta_dot, current=s.current))
        s = self.state
        echo = self.codec.sync_echo(self.cycle)
        self.encoder.on_sync()
        self.amplifier.sync(echo)
        motor, load = self.encoder.model.sample(s.theta, s.q)
        modulo = self._modulo
        fb = EncoderFeedback(sync_echo=echo, motor_counts=motor % modulo, load_counts=load % modulo)
        status = self.amplifier.status(s.current, echo)
        self.truth = truth = self.plant.truth(s, self.world, self.t)
        if self.on_truth is not None:
            self.on_truth(truth)
        return Exchange(self.cycle, t_sync, fb, status, 0.0, 0.0)

    def _advance(self) -> None:
        amp = self.amplifier
        drive = amp.applied_current
        self.state = advance_period(self.plant, self.state, self._held_drive, drive, self.world, self.t,
                                    self.dt, self.command_delay, amp.current_limit)
        self._held_drive = drive
        self.t += self.dt

    def command(self, command: AmpCommand) -> None:
        if self._latched_off and command.enable:
            command = AmpCommand(current=0.0, enable=False, sync_echo=command.sync_echo)
        received = AmpCommand(current=self._quantize_current(command.current), enable=command.enable,
                              sync_echo=self.codec.sync_echo(command.sync_echo))
        self._apply(self.amplifier.command(received, self.clock.now()))

    def disable(self) -> None:
        self.command(AmpCommand(current=0.0, enable=False, sync_echo=self.codec.sync_echo(self.cycle)))

    def disable_from_watchdog(self) -> None:
        self._latched_off = True
        self.disable()

    def heartbeat(self, force: bool = False) -> None:
        """No heartbeats: the amplifier's host-heartbeat watchdog is never armed."""

    def health(self) -> Health:
        return Health(emergency=self._emergency)

    def check_bus(self) -> None:
        """No bus."""

    def settle(self, deadline: float) -> None:
        """Nothing arrives late."""

    def shut_down(self) -> None:
        self._latched_off = True
        self.disable()

    def drain(self, timeout: float) -> None:
        """Nothing is queued."""

    # -- the amplifier's reactions

    def _apply(self, reaction: Reaction) -> None:
        if reaction.current_off and self.state.current != 0.0:
            s = self.state
            self.state = PlantState(s.theta, s.theta_dot, s.q, s.q_dot, 0.0)
        for item in reaction.outputs:
            if isinstance(item, FirmwareEvent):
                if self.on_event is not None:
                    self.on_event(self.t, item.level, item.text)
            elif isinstance(item, Emergency) and item.active:  # the node monitor's words
                self._emergency = (f"emergency from {item.node.name}: {item.error_code.name} "
                                   f"(faults {item.faults!r})")
