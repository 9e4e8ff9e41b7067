"""Wiring for one run: bus(es), virtual rig (if in-process), log, driver, threads.

Used by ``sea-hil run``, ``sea-hil experiment`` and the tests.  Everything here is
shell: it owns the resources and guarantees the shutdown order -- amplifier
disabled (also on exceptions and Ctrl-C), then threads stopped, then the log
closed, then the buses.
"""

from __future__ import annotations

import contextlib
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import can

from sea_hil.config.loading import dump_config
from sea_hil.config.model import Config
from sea_hil.config.scenario import Scenario
from sea_hil.control.controller import ControlOutput, resolve_held
from sea_hil.control.reference import ReferenceTrajectory
from sea_hil.errors import BringupError, ConfigError
from sea_hil.host.bus import BusSpec
from sea_hil.host.clock import LockstepClock, RealTimeClock, RealtimeSettings
from sea_hil.host.driver import Driver
from sea_hil.host.lockstep import InProcessChannel, LockstepBus
from sea_hil.host.native import NativeTransport
from sea_hil.host.policy import PolicyRunner
from sea_hil.host.signals import StopRequest
from sea_hil.host.stats import RunSummary
from sea_hil.host.transport import Transport
from sea_hil.log.live import LiveSettings
from sea_hil.log.process import ProcessMcapLogger
from sea_hil.resources import DBC_PATH
from sea_hil.rig.plant import Truth

if TYPE_CHECKING:
    from sea_hil.rig.virtual_rig import VirtualRig


@dataclass
class RunOptions:
    """How to run: in-process rig or an external bus, lockstep or real time, where to log."""

    duration: float | None = None  # s (simulated in lockstep); None = scenario duration
    lockstep: bool = True
    bus: BusSpec | None = None  # the bus of an external rig; None = the in-process virtual rig
    log_path: Path | None = None  # .mcap; None = no log
    realtime: RealtimeSettings = field(default_factory=RealtimeSettings)
    stop: StopRequest | None = None  # operator stop requests (e.g. from stop_on_signals)
    status: Callable[[Driver], None] | None = None  # called from a status thread at ~4 Hz
    #: lockstep only: the log's time line starts here (s since the Unix epoch). None = the
    #: wall-clock start of the run; a fixed value makes the log file reproducible byte for byte.
    log_epoch: float | None = None
    #: serve the log's topics live over the Foxglove WebSocket protocol
    live: LiveSettings | None = None
    #: called with the live view's ws:// URL once it serves
    on_live: Callable[[str], None] | None = None
    #: called with every cycle's ControlOutput, on the control thread (keep it cheap)
    on_output: Callable[[ControlOutput], None] | None = None
    #: in-process rig only: called with the rig's ground truth at every sample, on the rig's side
    on_truth: Callable[[Truth], None] | None = None
    #: lockstep in-process rig only: call the virtual rig directly, without a bus
    #: (:class:`~sea_hil.direct_rig.DirectRig`: the same states, no frames to log; campaigns)
    direct: bool = False
    #: lockstep in-process rig only: s after a sample at which its command takes effect (0: at once)
    command_delay: float = 0.0


@dataclass
class RunResult:
    """Outcome of a run."""

    summary: RunSummary
    log_path: Path | None
    expected_stop: bool  # the scenario injects faults on purpose
    bringup_error: str = ""
    dropped_log_records: int = 0
    lockstep: bool = True
    wall_s: float = 0.0  # wall-clock time of the whole session (bring-up to log closed)
    period: float = 0.0  # s, control period (simulated time = cycles * period)
    torque_per_amp: float = 0.0  # Nm of motor torque at the flywheel per A (belt_ratio x Kt)

    @property
    def simulated_s(self) -> float:
        """Run time in the run's clock: cycles x period (s)."""
        return self.summary.cycles * self.period

    @property
    def ok(self) -> bool:
        """True when the run ended normally or stopped because of a fault injected on purpose."""
        if self.bringup_error:
            return False
        return not self.summary.fault or self.expected_stop


def _open_logger(path: Path | None, config: Config, scenario: Scenario, interface: str, channel: str,
                 clock: LockstepClock | RealTimeClock, reproducible: bool,
                 live: LiveSettings | None) -> ProcessMcapLogger:
    """The run's logger, started (its file opens in the writer process; wait_ready() before use)."""
    meta = {  # the logger adds sea-hil version, git revision and the DBC's sha256
        "sea-hil": {
            "interface": interface,
            "channel": channel, "rate_hz": str(config.rig.control_rate),
            "time_mode": "lockstep" if clock.lockstep else "realtime", "scenario": scenario.name,
            "log_epoch_ns": str(clock.epoch_ns),
            "modulation": config.controller.safety.modulation.value,
            "energy_max_J": str(config.controller.safety.energy_max),
            "power_max_W": str(config.controller.safety.power_max),
        },
    }
    attachments = [("config.yaml", dump_config(config).encode(), "application/yaml")]
    # The writer runs in a process of its own (the log on the other core) in both time bases; a
    # lockstep run waits for it instead of dropping (backpressure) and may be made reproducible.
    logger = ProcessMcapLogger(path, metadata=meta, attachments=attachments, dbc_path=DBC_PATH, live=live,
                               backpressure=clock.lockstep,
                               start_time_ns=clock.epoch_ns if reproducible else None,
                               frame_time_offset_ns=clock.epoch_ns)
    logger.start(wait=False)  # the writer starts up while the rig and the driver are built
    return logger


def _no_stopwatch() -> float:
    return 0.0


def run_session(config: Config, scenario: Scenario, options: RunOptions) -> RunResult:
    """Bring up, run and shut down one session; never leaves the amplifier enabled.

    ``sea-hil run``: open a :class:`Session`, run the scenario's reference for ``options.duration``
    (None: the scenario's), close it.
    """
    session = Session(config, scenario, options)
    with session:
        session.run(options.duration)
    assert session.result is not None
    return session.result


class Session:
    """A rig's resources for one or more runs and the guaranteed shutdown order, as a context manager.

    ``__enter__`` builds the buses, the log, the virtual rig (in-process runs) and the driver and
    brings the rig up (or :meth:`run` does; a failed bring-up is kept in :attr:`bringup_error`,
    not raised);
    :meth:`run` runs the control loop on a dedicated thread (the scenario's reference, or a
    user's policy: :mod:`sea_hil.host.policy`); ``__exit__`` -- also on any exception -- disables
    the amplifier, then stops the threads, then closes the log, then the buses, and leaves the
    outcome in :attr:`result`.  Used by :func:`run_session` (``sea-hil run``) and
    :func:`sea_hil.api.open_rig`.
    """

    def __init__(self, config: Config, scenario: Scenario, options: RunOptions,
                 bring_up_on_open: bool = True, guarded: bool = False) -> None:
        """``bring_up_on_open`` False: the bring-up runs at the start of :meth:`run` (a real-time
        rig then never sits enabled without commands while the caller does something else);
        ``guarded``: a policy will run (a scenario's "held" start holds no more than its filter)."""
        self.config = config
        self.bring_up_on_open = bring_up_on_open
        self.brought_up = False
        self.options = options
        # a "held" start: the hold torque of the law in force (and of the policy's filter)
        self.scenario = resolve_held(scenario, config, guarded)
        self.in_process = options.bus is None
        self.lockstep = options.lockstep and self.in_process
        self.logger: ProcessMcapLogger | None = None
        self.driver: Driver | None = None
        self.clock: LockstepClock | RealTimeClock | None = None
        self.bringup_error = ""
        self.summary = RunSummary()
        self.result: RunResult | None = None
        self.runs = 0
        self._rig: VirtualRig | None = None
        self._host_bus: can.BusABC | None = None
        self._rig_bus: can.BusABC | None = None
        self._status_stop = threading.Event()
        self._status_thread: threading.Thread | None = None
        self._wall_start = 0.0
        self._closed = False

    def __enter__(self) -> Session:
        try:
            self._open()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _open(self) -> None:
        from sea_hil.direct_rig import DirectRig
        from sea_hil.rig.virtual_rig import VirtualRig

        config, options, scenario = self.config, self.options, self.scenario
        self._wall_start = time.monotonic()
        lockstep = self.lockstep
        direct = options.direct
        if (direct or options.command_delay) and not lockstep:
            raise ConfigError("RunOptions", "direct" if direct else "command_delay",
                              "needs the in-process virtual rig in lockstep")
        rig_bus: can.BusABC | None = None
        if direct:
            interface, channel = "direct", "in-process"
        elif self.in_process:
            # a private channel per session (parallel runs never share a bus); logged as "in-process"
            interface, channel = "virtual", "in-process"
            if lockstep:
                wire = InProcessChannel(channel)
                host_bus, rig_bus = wire.endpoint(), wire.endpoint()
            else:  # two threads: python-can's thread-safe virtual interface
                private = f"sea-hil-{uuid.uuid4().hex[:8]}"
                host_bus = can.Bus(interface=interface, channel=private)
                rig_bus = can.Bus(interface=interface, channel=private)
            self._host_bus, self._rig_bus = host_bus, rig_bus
        else:
            assert options.bus is not None
            interface, channel = options.bus.interface, options.bus.channel
            host_bus = self._host_bus = options.bus.open(config.rig.bus.bitrate)
        clock: LockstepClock | RealTimeClock
        if lockstep:
            epoch_ns = time.time_ns() if options.log_epoch is None else round(options.log_epoch * 1e9)
            # a reproducible log holds no machine-dependent number: compute times are not measured
            clock = LockstepClock(epoch_ns=epoch_ns,
                                  perf=time.perf_counter if options.log_epoch is None else _no_stopwatch,
                                  delay=options.command_delay)
        else:
            clock = RealTimeClock()
        self.clock = clock
        if options.log_path is not None or options.live is not None:
            self.logger = _open_logger(options.log_path, config, scenario, interface, channel, clock,
                                       reproducible=options.log_epoch is not None, live=options.live)
        logger = self.logger
        lg = logger
        observe_truth = options.on_truth

        def on_truth(truth: Truth) -> None:
            if lg is not None:
                lg.log("/sim/truth", clock.wall_ns(), truth)
            if observe_truth is not None:
                observe_truth(truth)

        def on_event(t: float, level: str, text: str) -> None:
            if lg is not None:
                lg.event(clock.wall_ns(), level, text, name="virtual-rig")

        transport: Transport
        if direct:
            assert isinstance(clock, LockstepClock)
            transport = DirectRig(config, scenario, clock, on_truth=on_truth, on_event=on_event,
                                  command_delay=options.command_delay)
        else:
            if self.in_process:
                assert rig_bus is not None
                rig = self._rig = VirtualRig(rig_bus, config, scenario, lockstep=lockstep,
                                             clock=clock.now if lockstep else time.monotonic,
                                             on_truth=on_truth, on_event=on_event,
                                             command_delay=options.command_delay)
                if isinstance(clock, LockstepClock):
                    # simulated time: the rig runs when the host sends or waits (no thread)
                    clock.on_advance.append(rig.pump)
                    host_bus = self._host_bus = LockstepBus(host_bus, clock, rig.pump,
                                                            step=config.rig.period / 5)
                else:
                    rig.start()
            transport = NativeTransport(host_bus, config, clock, logger=logger,
                                        channel=f"{interface}:{channel}")
        driver = self.driver = Driver(transport, config, clock=clock, logger=logger,
                                      reference=ReferenceTrajectory(scenario.config.reference),
                                      realtime=None if lockstep else options.realtime)
        driver.on_output = options.on_output
        if logger is not None:
            logger.wait_ready()
            if options.on_live is not None and logger.live_url:
                options.on_live(logger.live_url)
            live = options.live
            if live is not None:
                if live.wait > 0.0:  # before bring-up: the viewer sees the run from its start
                    logger.event(clock.wall_ns(), "INFO", f"live view: waiting up to {live.wait:g} s for a "
                                 f"viewer at {logger.live_url}")
                    seen = logger.wait_for_viewer(live.wait)
                    logger.event(clock.wall_ns(), "INFO", "live view: a viewer subscribed" if seen else
                                 f"live view: no viewer within {live.wait:g} s; running without one")
                if live.pace and isinstance(clock, LockstepClock):
                    clock.pace_while = logger.viewer_watching.is_set
        if options.status is not None:
            self._status_thread = threading.Thread(target=_status_loop,
                                                   args=(options.status, driver, self._status_stop),
                                                   name="sea-hil-status", daemon=True)
            self._status_thread.start()
        if self.bring_up_on_open:
            self.bring_up()

    def bring_up(self) -> bool:
        """Bring the rig up (once); False, with :attr:`bringup_error` set, when it failed."""
        if self.brought_up or self.bringup_error:
            return not self.bringup_error
        assert self.driver is not None and self.clock is not None
        try:
            self.driver.bring_up()
        except BringupError as exc:
            self.bringup_error = str(exc)
            if self.logger is not None:
                self.logger.event(self.clock.wall_ns(), "ERROR", f"bring-up failed: {exc}")
            return False
        self.brought_up = True
        return True

    def run(self, duration: float | None = None, policy: PolicyRunner | None = None) -> RunSummary:
        """Run the control loop for ``duration`` s (None: the scenario's), with ``policy`` if given,
        until it ends, the operator stops it or the supervisor does; the run's summary.

        A later run brings the rig up again first (the supervisor reset from SAFE, the controller
        reset; the virtual rig starts its world again at the bring-up's Configure); after a failed
        bring-up nothing runs and the (empty) summary is returned.
        """
        if self._closed or self.driver is None:
            raise RuntimeError("the session is closed")
        if self.runs and not self.bringup_error:
            self._prepare_next_run()
        self.runs += 1
        if not self.bring_up():
            return self.summary
        self.driver.use_policy(policy)
        self.summary = _run_in_thread(self.driver, self.scenario.duration if duration is None else duration,
                                      self.options.stop or StopRequest())
        return self.summary

    def _prepare_next_run(self) -> None:
        """After a run: SAFE -> BRINGUP (explicit reset), a fresh controller, bring-up on next."""
        assert self.driver is not None
        self.driver.prepare_next_run()
        self.brought_up = False
        self.summary = RunSummary()

    def close(self) -> RunResult:
        """Shut down in the guaranteed order (idempotent); the session's :class:`RunResult`."""
        if self._closed:
            assert self.result is not None
            return self.result
        self._closed = True
        dropped = 0
        log_path = None
        try:
            if self.driver is not None:
                try:
                    self.driver.shutdown()
                finally:
                    self.driver.drain_pending()
        finally:
            self._status_stop.set()
            if self._status_thread is not None:
                self._status_thread.join(timeout=1.0)
            if self._rig is not None and not self.lockstep:
                self._rig.stop()
            try:
                if self.logger is not None:
                    cycles = self.driver.cycles_logged if self.driver is not None else 0
                    log_path = self.logger.close(stats={"cycles": str(cycles)})
                    dropped = self.logger.dropped  # after close: a writer process reports its drops then
            finally:
                if self._host_bus is not None:
                    with contextlib.suppress(Exception):
                        self._host_bus.shutdown()
                if self._rig_bus is not None:
                    with contextlib.suppress(Exception):
                        self._rig_bus.shutdown()
                rig = self.config.rig
                self.result = RunResult(
                    summary=self.summary, log_path=log_path,
                    expected_stop=_stopped_by_an_injected_fault(self.summary, self.scenario),
                    bringup_error=self.bringup_error, dropped_log_records=dropped, lockstep=self.lockstep,
                    wall_s=time.monotonic() - self._wall_start, period=self.config.rig.period,
                    torque_per_amp=rig.plant.belt_ratio * rig.amplifier.torque_constant)
        return self.result


def _stopped_by_an_injected_fault(summary: RunSummary, scenario: Scenario) -> bool:
    """A fault stop that came at or after the first fault the scenario injects on purpose."""
    if not scenario.faults or not summary.fault:
        return False
    first = min(f.at for f in scenario.faults)
    stops = [t for t, state, _reason, _text in summary.transitions if state in ("STOPPING", "SAFE")]
    return bool(stops) and stops[0] >= first - 1e-9


#: s the control thread gets to stop after a hurried stop request, before the shutdown goes on
HURRY_GRACE = 0.5


def _run_in_thread(driver: Driver, duration: float, request: StopRequest) -> RunSummary:
    """Run the loop on a dedicated control thread until it ends or the operator stops it.

    A KeyboardInterrupt in this thread (no signal handler installed by the caller) counts as a
    stop request, as SIGINT does under :func:`sea_hil.host.signals.stop_on_signals`.  A hurried
    request (the second one) disables the amplifier from this thread at once; the control thread
    then has :data:`HURRY_GRACE` s to end before the shutdown goes on without it.
    """
    box: dict[str, object] = {}

    def target() -> None:
        try:
            box["summary"] = driver.run(duration, request.stop, request.hurry)
        except BaseException as exc:  # the shell must report it, and shutdown still runs
            box["error"] = exc

    thread = threading.Thread(target=target, name="sea-hil-control", daemon=True)
    thread.start()
    give_up: float | None = None
    while thread.is_alive():
        try:
            thread.join(timeout=0.05)
        except KeyboardInterrupt:
            request.request()
        if request.hurry.is_set() and give_up is None:
            driver.torque_off_now()  # whatever the control thread does
            give_up = time.monotonic() + HURRY_GRACE
        if give_up is not None and time.monotonic() > give_up:
            break
    if "error" in box:
        raise box["error"]  # type: ignore[misc]
    summary = box.get("summary")
    if not isinstance(summary, RunSummary):  # a hurried stop outran the control thread
        summary = driver.summary_so_far()
    return summary


def _status_loop(callback: Callable[[Driver], None], driver: Driver, stop: threading.Event) -> None:
    while not stop.wait(0.25):
        callback(driver)
