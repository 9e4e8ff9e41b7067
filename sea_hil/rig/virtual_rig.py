"""The virtual rig: encoder and amplifier firmware on a ``can.BusABC``, around :class:`Plant`.

The two nodes speak only DBC frames through :class:`sea_hil.protocol.codec.Codec` and behave as
``firmware_protocol/PROTOCOL.md`` says. :class:`VirtualRig` wires the parts, each documented
where it is implemented:

* :mod:`.amplifier` -- the amplifier firmware: states, latched faults, watchdogs, Configure,
  FaultReset, rejected-command count, the held setpoint;
* :mod:`.encoder_board` -- the encoder node: counts sampled on Sync, its heartbeat state;
* :mod:`.faults` -- the fault injection schedule; :mod:`.faulty_bus` -- the transmit-side faults;
* :mod:`.plant`, :mod:`.world` -- the SEA dynamics and what the scenario does to the load.

Receiving. Every host frame is checked for length, E2E CRC and alive counter (``Endpoint``,
max counter advance 3). Only a valid, fresh frame is acted on; a rejected one is handed to the
amplifier, which counts a rejected AmpCommand in ``AmpStatus.RejectedCommands`` (it does NOT feed
the command watchdog) and answers a rejected Configure or FaultReset with Ack BAD_E2E.
An ``AmpCommand`` with Enable=1 must carry the SyncEcho of the latest valid Sync (once per Sync;
:meth:`Amplifier.command`). Frames of other nodes are ignored.

Scenario time. The scenario -- the world acting on the load, the plant from its initial state,
the fault schedule -- starts (t = 0) at the first valid Sync of a host; until then the plant
holds its initial state, however long the rig has been up.  A host's accepted Configure (its
bring-up, also after a host restart) starts it again from the beginning at the next Sync, so a
run always sees the scenario from t = 0.

Sync. On each valid Sync the plant advances (lockstep: exactly one control period, except on
the Sync that starts the scenario, which samples t = 0; real time: the plant runs continuously), the
injections and watchdogs are evaluated, then the encoder node answers ``EncoderFeedback``
(SyncEcho = CycleCounter mod 256) and the amplifier node ``AmpStatus`` (state, actual current,
latched faults, rejected-command count, SyncEcho, supply voltage). An invalid Sync is ignored:
no advance, no answer. Injections, watchdogs, heartbeats and held frames are also evaluated after
every batch of received frames (every :meth:`VirtualRig.pump`), in ``clock()`` time.

Heartbeats. Both nodes send their heartbeat at the DBC's GenMsgCycleTime (first one at power-on
with state BOOT). Encoder: PREOP until the first valid Sync, then OPERATIONAL. Amplifier: PREOP
when DISABLED, OPERATIONAL when ENABLED, FAULT in FAULT. Uptime = clock() since power-on.

Time. Lockstep (default): no thread; :meth:`VirtualRig.pump` handles every pending frame with
``recv(timeout=0)``, sends the replies and due heartbeats, and returns; the plant advances one
period per valid Sync, so runs are deterministic. Real time: :meth:`start` runs the same firmware
in a daemon thread against ``time.monotonic``; the plant advances in whole sub-steps to "now"
before each frame is handled, so commands take effect when they arrive.

Fault injection (:class:`sea_hil.config.scenario.FaultSpec`, from the scenario's schedule in plant time
or from :meth:`inject`): see ``docs/scenarios.md`` and :mod:`.faults`. Every start/end of an
injection and every firmware event is reported through ``on_event(t, level, text)``. The physical
kinds act here: ``motor_sign_flip`` and ``torque_constant`` integrate a plant whose torque
constant is -1 or ``factor`` times the rig's, ``broken_spring`` one whose stiffness is ``factor``
times it (the ground truth's tau uses that spring); ``current_offset`` makes the amplifier's
current loop settle at the setpoint minus the offset (its sensor reads ``offset`` A high, and
AmpStatus reports what the sensor reads); ``clock_drift`` runs the nodes' firmware clock (heartbeat
schedule and Uptime, the amplifier's watchdogs) ``rate`` fast; ``heartbeat`` overrides a node's
reported state or version; ``duplicate_node`` adds a second node answering each Sync with the
same frame ID (a rig at rest: counts 0, or a DISABLED amplifier) and its own alive counters.
"""

from __future__ import annotations

import contextlib
import dataclasses
import threading
import time
from collections.abc import Callable

import can

from sea_hil.config.model import Config
from sea_hil.config.scenario import FaultKind, FaultSpec, HeartbeatState, Scenario
from sea_hil.protocol.codec import Codec, Endpoint
from sea_hil.protocol.e2e import COUNTER_SIGNAL
from sea_hil.protocol.frames import (
    AmpCommand,
    AmpFault,
    AmpState,
    AmpStatus,
    Configure,
    EncoderFeedback,
    FaultReset,
    Heartbeat,
    Node,
    NodeState,
    Rejected,
    Sync,
)
from sea_hil.rig.amplifier import ACKED_REQUESTS, Amplifier, ConfigureRanges, Event, Range, Reaction
from sea_hil.rig.encoder_board import EncoderBoard
from sea_hil.rig.faults import FaultInjector
from sea_hil.rig.faulty_bus import FaultyBus
from sea_hil.rig.plant import EncoderModel, Plant, PlantState, Truth
from sea_hil.rig.timing import HeartbeatTimer
from sea_hil.rig.world import World

#: s of scenario time a host's bring-up Syncs before its Configure: a restart within it is the same
#: host's bring-up, not a new session (no "starts again" event)
BRINGUP_SYNC_TIME = 0.1
#: s, longest idle wait of the real-time firmware thread (injection starts are in plant time)
MAX_IDLE = 0.005
#: s, idle wait while a babble floods the bus (at the bus's frame rate)
BABBLE_IDLE = 0.0005
#: s past a due time the thread wakes, so the timer comparison is past it
IDLE_SLACK = 1e-4


class VirtualRig:
    """Encoder + amplifier firmware emulation around the plant, on a python-can bus."""

    def __init__(self, bus: can.BusABC, config: Config, scenario: Scenario, *, lockstep: bool = True,
                 clock: Callable[[], float] | None = None,
                 on_truth: Callable[[Truth], None] | None = None,
                 on_event: Callable[[float, str, str], None] | None = None,
                 codec: Codec | None = None, command_delay: float = 0.0) -> None:
        rig = config.rig
        if not 0.0 <= command_delay < rig.period:
            raise ValueError(f"command_delay {command_delay!r} s: allowed [0, {rig.period}) s")
        #: lockstep: s after a sample at which its command takes effect (the previous one acts until
        #: then), as on a real bus; 0 = at once
        self.command_delay = command_delay
        self._held_drive = 0.0  # A, the drive before the latest command (command_delay)
        self.world = World(scenario.config, scenario.source)
        self.world.check(rig)
        self.bus = bus
        self.config = config
        self.scenario = scenario
        self.lockstep = lockstep
        self.codec = codec or Codec(axis=rig.bus.axis)
        self.plant = Plant(rig, rig.period)
        self._fault_plants: dict[tuple[float, float], Plant] = {}  # (Kt, k factors) -> plant
        self.on_truth = on_truth
        self.on_event = on_event
        self.dt = rig.period
        self.state: PlantState = self.world.initial_state(rig)
        self.t = 0.0  # plant (scenario) time, s
        if clock is None:
            clock = (lambda: self.t) if lockstep else time.monotonic
        self.clock = clock
        self.truth: Truth | None = None
        # the nodes and the bus as they send on it
        self.encoder = EncoderBoard(rig)
        self.amplifier = Amplifier(rig.amplifier, configure_ranges(self.codec))
        self.injector = FaultInjector(scenario.faults, rig.bus.bitrate, on_event=self._event,
                                      on_amplifier_fault=self._inject_amplifier_fault)
        self.faulty_bus = FaultyBus(bus, self.codec, self.injector, clock, self._event)
        self._rx = Endpoint(self.codec)
        # both nodes share the DBC's heartbeat period
        self._heartbeat = HeartbeatTimer(self.codec.heartbeat_period(Node.ENCODER))
        #: the scenario (world time, plant, fault schedule) runs from a host's first Sync; a
        #: host's accepted Configure (its bring-up) starts it again at the next Sync
        self.scenario_running = False
        self._armed = True  # the next Sync starts the scenario
        self._enabled_since_start = False  # a host enabled the amplifier since the scenario started
        # real time
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._rt_plant_clock = 0.0
        #: why the real-time firmware thread died (None while it runs or never failed)
        self.failure: BaseException | None = None

    # ------------------------------------------------------------------ public API

    def pump(self, timeout: float = 0.0) -> int:
        """Lockstep: handle every pending frame, send replies and due heartbeats; frames handled.

        ``timeout`` (s) is how long to wait for the first frame (0 = do not wait).
        """
        n = 0
        msg = self.bus.recv(timeout=timeout)
        while msg is not None:
            self._handle(msg, self.clock())
            n += 1
            msg = self.bus.recv(timeout=0)
        self._housekeeping(self.clock())
        return n

    def start(self) -> None:
        """Real time: run the firmware in a daemon thread against ``clock`` (time.monotonic)."""
        if self._thread is not None:
            raise RuntimeError("virtual rig already running")
        self._stop.clear()
        self._rt_plant_clock = self.clock()
        self._thread = threading.Thread(target=self._run, name="sea-hil-virtual-rig", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the real-time thread (joins it) and switch the amplifier off."""
        if self._thread is not None:
            self._stop.set()
            self._thread.join()
            self._thread = None
        self.shutdown()

    def shutdown(self) -> None:
        """Amplifier off: power stage disabled, current 0."""
        self._apply(self.amplifier.shutdown())

    def inject(self, fault: FaultSpec) -> None:
        """Inject a fault from Python; it starts at ``max(fault.at, now)`` (plant time)."""
        self.injector.inject(fault)

    # ------------------------------------------------------------------ the nodes' state (read-only)

    @property
    def amp_state(self) -> AmpState:
        """The amplifier's state."""
        return self.amplifier.state

    @property
    def faults(self) -> AmpFault:
        """The amplifier's latched fault bits."""
        return self.amplifier.faults

    @property
    def rejected_commands(self) -> int:
        """AmpCommands rejected so far (not wrapped)."""
        return self.amplifier.rejected_commands

    @property
    def command_timeout(self) -> float:
        """The amplifier's command watchdog, s (power-on default or configured)."""
        return self.amplifier.command_timeout

    @property
    def current_limit(self) -> float:
        """The amplifier's current limit, A (power-on default or configured)."""
        return self.amplifier.current_limit

    @property
    def host_heartbeat_timeout(self) -> float:
        """The amplifier's host-heartbeat watchdog, s (power-on default or configured)."""
        return self.amplifier.host_heartbeat_timeout

    @property
    def setpoint(self) -> float:
        """The amplifier's held current setpoint, A."""
        return self.amplifier.setpoint

    @property
    def encoders(self) -> EncoderModel:
        """The encoder board's sampling model."""
        return self.encoder.model

    # ------------------------------------------------------------------ plant and amplifier outputs

    def _event(self, level: str, text: str) -> None:
        if self.on_event is not None:
            self.on_event(self.t, level, text)

    def _active_plant(self) -> Plant:
        """The plant the injected physical faults leave (the rig's own when none is active)."""
        inj = self.injector
        kt = 1.0
        if inj.first_active(FaultKind.MOTOR_SIGN_FLIP) is not None:
            kt = -kt
        torque = inj.first_active(FaultKind.TORQUE_CONSTANT)
        if torque is not None:
            kt *= torque.spec.factor
        spring = inj.first_active(FaultKind.BROKEN_SPRING)
        k = spring.spec.factor if spring is not None else 1.0
        if kt == 1.0 and k == 1.0:
            return self.plant
        plant = self._fault_plants.get((kt, k))
        if plant is None:
            rig = self.config.rig
            faulty = dataclasses.replace(rig, plant=dataclasses.replace(
                rig.plant, spring_stiffness=rig.plant.spring_stiffness * k), amplifier=dataclasses.replace(
                rig.amplifier, torque_constant=rig.amplifier.torque_constant * kt))
            plant = self._fault_plants[(kt, k)] = Plant(faulty, self.dt, self.plant.substeps)
        return plant

    def _sensor_offset(self) -> float:
        """A, what the amplifier's current sensor reads above the actual current."""
        inj = self.injector.first_active(FaultKind.CURRENT_OFFSET)
        return inj.spec.offset if inj is not None else 0.0

    def _drive_current(self) -> float:
        """The current the power stage drives, A: the setpoint as its sensor sees it."""
        amp = self.amplifier
        if amp.state is not AmpState.ENABLED:
            return 0.0
        return amp.applied_current - self._sensor_offset()

    def _firmware_time(self, now: float) -> float:
        """The nodes' own clock at host clock ``now`` (s): ``clock_drift`` makes it run fast."""
        inj = self.injector.first_active(FaultKind.CLOCK_DRIFT)
        if inj is None:
            return now
        return now + inj.spec.rate * (now - inj.babble_t0)

    def _apply(self, reaction: Reaction) -> None:
        """Carry out what the amplifier decided: current off, then its events and frames in order."""
        if reaction.current_off and self.state.current != 0.0:
            self.state = dataclasses.replace(self.state, current=0.0)
        for item in reaction.outputs:
            if isinstance(item, Event):
                self._event(item.level, item.text)
            else:
                self.faulty_bus.send(Node.AMPLIFIER, item)

    def _start_scenario(self) -> None:
        """t = 0: the world, the plant's initial state and the fault schedule start now."""
        again = self.scenario_running
        ran = self.t  # s of scenario time before this start
        if again:  # a new session: the fault schedule from its start again
            self.injector = FaultInjector(self.scenario.faults, self.config.rig.bus.bitrate,
                                          on_event=self._event,
                                          on_amplifier_fault=self._inject_amplifier_fault)
            self.faulty_bus.injector = self.injector
        self._armed = False
        self.t = 0.0
        self.state = self.world.initial_state(self.config.rig)
        self._held_drive = 0.0
        self._rt_plant_clock = self.clock()
        self.scenario_running = True
        if again and not self._enabled_since_start and ran <= BRINGUP_SYNC_TIME:
            return  # the same host's bring-up (its first Syncs came before its Configure): no news
        self._enabled_since_start = False
        self._event("info", f"scenario {self.scenario.name!r} " + (
            "starts again: a host configured the rig" if again else "starts: a host is syncing"))

    def _advance_period(self) -> None:
        if not self.scenario_running:
            return
        drive = self._drive_current()
        self.state = advance_period(self._active_plant(), self.state, self._held_drive, drive, self.world,
                                    self.t, self.dt, self.command_delay, self.amplifier.current_limit)
        self._held_drive = drive
        self.t += self.dt

    def _advance_realtime(self, now: float) -> None:
        """Whole sub-steps up to ``now`` (no matrix exponential in the loop)."""
        if not self.scenario_running:
            self._rt_plant_clock = now
            return
        h = self.plant.h
        n = int((now - self._rt_plant_clock) / h)
        if n <= 0:
            return
        n = min(n, round(1.0 / h))  # never integrate more than 1 s in one go (stalled thread)
        amp = self.amplifier
        self.state = self._active_plant().advance(self.state, self._drive_current(), self.world, self.t,
                                                  n * h, amp.current_limit)
        self.t += n * h
        self._rt_plant_clock += n * h
        if now - self._rt_plant_clock > 1.0:
            self._rt_plant_clock = now

    # ------------------------------------------------------------------ receive

    def _handle(self, msg: can.Message, now: float) -> None:
        if not self.lockstep:
            self._advance_realtime(now)
        result = self._rx.receive(msg)
        if isinstance(result, Rejected):
            counter = self._request_counter(msg) if result.name in ACKED_REQUESTS else 0
            self._apply(self.amplifier.reject(result, counter))
            return
        match result.payload:
            case Sync() as sync:
                self._on_sync(sync, now)
            case AmpCommand() as cmd:
                self._apply(self.amplifier.command(cmd, self._firmware_time(now)))
                if self.amplifier.state is AmpState.ENABLED:
                    self._enabled_since_start = True
            case Heartbeat(node=Node.HOST):
                self.amplifier.host_heartbeat(self._firmware_time(now))
            case Configure() as c:
                self._apply(self.amplifier.configure(c, result.counter))
                if self.amplifier.state is AmpState.DISABLED:  # accepted: a host's bring-up
                    self._armed = True
            case FaultReset():
                self._apply(self.amplifier.fault_reset(result.counter, self._firmware_time(now), t=self.t,
                                                       theta_dot=self.state.theta_dot))
            # frames of other nodes are ignored

    def _request_counter(self, msg: can.Message) -> int:
        """The alive counter of a rejected request as received (0 if unreadable)."""
        try:
            return int(self.codec.decode_signals(msg)[COUNTER_SIGNAL])
        except (ValueError, KeyError):
            return 0

    def _on_sync(self, sync: Sync, now: float) -> None:
        if self._armed:
            self._start_scenario()  # this Sync samples t = 0
        elif self.lockstep:
            self._advance_period()
        self.encoder.on_sync()
        self._housekeeping(now)
        echo = self.codec.sync_echo(sync.cycle)
        self.amplifier.sync(echo)
        s = self.state
        self.faulty_bus.send(Node.ENCODER, self.encoder.feedback(
            s.theta, s.q, echo, offsets=self.injector.encoder_offsets(),
            stuck=self.injector.stuck_encoders()))
        measured = s.current + self._sensor_offset()
        self.faulty_bus.send(Node.AMPLIFIER, self.amplifier.status(measured, echo))
        self._duplicates(echo)
        self.truth = self._active_plant().truth(s, self.world, self.t)
        if self.on_truth is not None:
            self.on_truth(self.truth)

    # ------------------------------------------------------------------ housekeeping

    def _housekeeping(self, now: float) -> None:
        """Injections, watchdogs, heartbeats and held frames at clock ``now`` (s)."""
        self.injector.update(self.t, now, self.faulty_bus.transmit)
        s = self.state
        fw_now = self._firmware_time(now)
        host_was_there = not self.amplifier.faults & AmpFault.HOST_HEARTBEAT_LOST
        self._apply(self.amplifier.check(fw_now, theta_dot=s.theta_dot,
                                         current=s.current + self._sensor_offset()))
        if host_was_there and self.amplifier.faults & AmpFault.HOST_HEARTBEAT_LOST:
            # the host is gone: its frames' alive counters with it (the next host starts afresh)
            self._rx.monitor.reset()
        self._heartbeats(fw_now)
        self.faulty_bus.flush(now)

    def _duplicates(self, echo: int) -> None:
        """``duplicate_node``: a second node answers this Sync with the same frame ID."""
        for node in (Node.ENCODER, Node.AMPLIFIER):
            if self.injector.active(FaultKind.DUPLICATE_NODE, node) is None:
                continue
            if node is Node.ENCODER:
                self.faulty_bus.send_duplicate(node, EncoderFeedback(sync_echo=echo, motor_counts=0,
                                                                     load_counts=0))
            else:
                self.faulty_bus.send_duplicate(node, AmpStatus(
                    state=AmpState.DISABLED, current=0.0, faults=AmpFault.NONE, rejected_commands=0,
                    sync_echo=echo, bus_voltage=self.config.rig.amplifier.supply_voltage))

    def _inject_amplifier_fault(self, spec: FaultSpec) -> None:
        self._apply(self.amplifier.inject(spec))

    def _heartbeats(self, now: float) -> None:
        boot = self._heartbeat.boot is None
        if not self._heartbeat.due(now):
            return
        if boot:
            enc = amp = NodeState.BOOT
        else:
            enc, amp = self.encoder.node_state, self.amplifier.node_state
        major, minor = self.codec.version
        up = self._heartbeat.uptime(now)
        for node, state in ((Node.ENCODER, enc), (Node.AMPLIFIER, amp)):
            node_major = major
            override = self.injector.active(FaultKind.HEARTBEAT, node)
            if override is not None:
                if override.spec.state is not HeartbeatState.UNCHANGED:
                    state = NodeState[override.spec.state.name]
                if override.spec.version_major >= 0:
                    node_major = override.spec.version_major
            self.faulty_bus.send(node, Heartbeat(node, state, node_major, minor, up))

    # ------------------------------------------------------------------ real time

    def _run(self) -> None:
        try:
            self._serve()
        except BaseException as exc:  # a dead firmware must be seen, not hang its users
            self.failure = exc
            self._event("error", f"virtual rig firmware stopped: {exc!r}")
            with contextlib.suppress(Exception):
                self.shutdown()

    def _serve(self) -> None:
        # Event-driven: a frame is handled the moment it arrives (``recv`` returns then; the plant
        # is first advanced to "now"), so a Sync is answered without waiting for a poll.  Between
        # frames the thread sleeps until the next heartbeat, watchdog expiry or held frame is due
        # (at most MAX_IDLE, for injections starting in plant time), so an in-process rig leaves
        # the host's control thread the CPU (and the GIL).
        while not self._stop.is_set():
            try:
                msg = self.bus.recv(timeout=self._idle_timeout(self.clock()))
            except can.CanError as exc:
                self._event("error", f"bus receive failed: {exc}")
                self._stop.wait(0.1)
                continue
            now = self.clock()
            self._advance_realtime(now)
            while msg is not None:
                self._handle(msg, self.clock())
                msg = self.bus.recv(timeout=0)
            self._housekeeping(self.clock())


    def _idle_timeout(self, now: float) -> float:
        """s to wait for a frame before housekeeping is due (heartbeat, watchdog, held frame)."""
        fw_now = self._firmware_time(now)
        due = min(self._heartbeat.next_due - fw_now, self.amplifier.next_deadline() - fw_now,
                  self.faulty_bus.next_held - now)
        if self.injector.first_active(FaultKind.BABBLE) is not None:
            due = min(due, BABBLE_IDLE)
        return min(MAX_IDLE, max(0.0, due + IDLE_SLACK))


def advance_period(plant: Plant, state: PlantState, before: float, drive: float, world: World, t: float,
                   period: float, delay: float, current_limit: float) -> PlantState:
    """One lockstep period from plant time ``t`` (s): the current ``before`` (A) for ``delay`` s, the
    latest command's ``drive`` (A) for the rest (``delay`` 0: the whole period at ``drive``)."""
    if delay <= 0.0 or before == drive:
        return plant.step(state, drive, world, t, current_limit)
    state = plant.advance(state, before, world, t, delay, current_limit)
    return plant.advance(state, drive, world, t + delay, period - delay, current_limit)


def configure_ranges(codec: Codec) -> ConfigureRanges:
    """What Configure may set: the DBC ranges of its timeout signals."""
    message = codec.message(Configure.DBC_NAME)

    def signal_range(name: str) -> Range:
        sig = message.get_signal_by_name(name)
        return Range(sig.minimum, sig.maximum)

    return ConfigureRanges(command_timeout=signal_range("CommandTimeout"),
                           host_heartbeat_timeout=signal_range("HostHeartbeatTimeout"))
