"""The host driver: a thin facade over the link, the node monitor, bring-up, the cycle and the watchdog.

This is the imperative shell around the pure core (controller, supervisor).  It talks to the rig
only through a ``can.BusABC`` and the typed protocol, so the same code drives the in-process
virtual rig (lockstep through :class:`~sea_hil.host.lockstep.LockstepBus`, or real time), a
virtual rig in another process, or real hardware on SocketCAN, PCAN, ....

One cycle (see docs/architecture.md)::

    sleep to t0 + k*period -> link.exchange: Sync(k), EncoderFeedback(k), AmpStatus(k) until the
    feedback deadline -> cycle.step: controller, supervisor -> link.send(AmpCommand(k))
    -> heartbeat if due, stall watchdog fed -> records to the log queue

Nothing on this path touches the disk, blocks beyond the feedback deadline or formats log
strings (only a supervisor transition, rare, formats its event text); frames and records go to
the logger's queue.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import can

from sea_hil.config.model import Config
from sea_hil.control.controller import ControlOutput
from sea_hil.control.reference import Reference
from sea_hil.errors import BringupError
from sea_hil.host.bringup import BringUp
from sea_hil.host.clock import Clock, RealtimeSettings
from sea_hil.host.cycle import ControlCycle, Health
from sea_hil.host.link import RigLink
from sea_hil.host.nodes import WATCHED_NODES, NodeMonitor
from sea_hil.host.stats import CycleTiming, RunStats, RunSummary
from sea_hil.host.watchdog import StallWatchdog
from sea_hil.log.contract import Logger
from sea_hil.protocol.codec import Codec
from sea_hil.protocol.frames import AmpCommand, NodeState
from sea_hil.safety.supervisor import NORMAL_REASONS, Decision, Reason, State, Supervisor

#: per-cycle records, each logged from the same ControlOutput (each topic keeps its own fields)
PER_CYCLE_TOPICS = ("/sea/state", "/safety/impedance", "/safety/energy")
#: s of silence that ends the drain of a real-time bus after shutdown
DRAIN_QUIET = 0.02


class Driver:
    """Host side of one axis on any python-can bus.

    ``clock`` is a :class:`~sea_hil.host.clock.RealTimeClock` or a
    :class:`~sea_hil.host.clock.LockstepClock`; ``realtime`` (real-time runs only) are the
    scheduling settings to apply, and with them the stall watchdog runs.  ``reference`` is
    q*(t) of the scenario.
    """

    def __init__(self, bus: can.BusABC, config: Config, *, clock: Clock, logger: Logger | None = None,
                 reference: Callable[[float], Reference] | None = None, channel: str = "",
                 realtime: RealtimeSettings | None = None) -> None:
        self.bus = bus
        self.config = config
        self.clock = clock
        self.logger = logger
        self.realtime = realtime
        self.period = config.rig.period
        self.codec = Codec(axis=config.rig.bus.axis)
        self.nodes = NodeMonitor(clock.now, config.supervisor.max_clock_drift)
        self.link = RigLink(bus, self.codec, clock, self.period, logger=logger, channel=channel,
                            on_received=self.nodes.update)
        # the watched nodes' heartbeat period sets the supervisor's heartbeat timeout
        self.supervisor = Supervisor(config, max(self.codec.heartbeat_period(n) for n in WATCHED_NODES))
        self.cycle = ControlCycle(config, self.supervisor, self.codec.counts_modulo,
                                  self.codec.rejected_modulo, reference)
        self.stall: StallWatchdog | None = None
        self.last_output: ControlOutput | None = None
        self.realtime_report: list[str] = []  # what the real-time settings did (real time only)
        #: called with every cycle's output on the control thread (keep it cheap: no I/O)
        self.on_output: Callable[[ControlOutput], None] | None = None
        self._bus_passive = False
        self._error_frames_seen = 0  # link.error_frames already handed to the supervisor
        self._stats: RunStats | None = None

    # ------------------------------------------------------------------ bring-up

    def bring_up(self) -> None:
        """Bring the rig up (:mod:`sea_hil.host.bringup`); BRINGUP -> RUNNING on success."""
        self.link.t0 = self.clock.now()
        self.nodes.start_bringup()
        self.link.forget_duplicates()
        self._event("INFO", self.supervisor.start_bringup(0.0).text)
        self._log_supervisor(True)
        self.link.host_state = NodeState.PREOP
        # Process-wide real-time settings while the amplifier is still disabled: a full garbage
        # collection (~15-30 ms) between enabling and the first cycle is longer than the
        # amplifier's command timeout (20 ms), which would then fault before cycle 1.
        prepare = self._prepare_realtime if self.realtime is not None else None
        try:
            BringUp(self.config, self.link, self.nodes, self.cycle, self.clock, self._event, prepare).run()
        except BringupError as exc:  # the log ends with the supervisor SAFE and why
            self.supervisor.bringup_failed(self._since_bringup(), f"bring-up failed: {exc}")
            self._log_supervisor(True)
            raise
        self.link.host_state = NodeState.OPERATIONAL
        self.nodes.running = True  # from now on a heartbeat's BOOT, FAULT or new version ends the run
        self._error_frames_seen = self.link.error_frames  # bring-up's error frames are not the run's
        self._event("INFO", self.supervisor.bringup_complete(self._since_bringup()).text)
        self._log_supervisor(True)

    def _prepare_realtime(self) -> None:
        assert self.realtime is not None
        self.realtime_report = self.realtime.prepare()

    # ------------------------------------------------------------------- the loop

    def run(self, duration: float | None = None, stop: threading.Event | None = None,
            hurry: threading.Event | None = None) -> RunSummary:
        """Run the control loop until ``duration`` (s of clock time), ``stop``, or a safety stop.

        ``stop`` is an operator stop (reason USER_STOP, ``supervisor.user_stop_category``: torque
        off at once, or the controlled stop first); ``hurry`` skips what is left after the stop
        (the controlled stop's damping phase and the post-stop observation): torque off now.
        """
        period = self.period
        deadline_frac = self.config.supervisor.feedback_deadline
        n_max = None if duration is None else max(1, round(duration / period))
        stats = self._stats = RunStats()
        if self.realtime is not None:
            self._start_realtime()
        sup = self.supervisor
        decision = Decision(sup.state, sup.reason, sup.text, None, True, False, False)
        t_start = self.clock.now() + period
        k = 0
        last_sup_log = last_bus_check = -1.0
        overrun = False
        latency = 0.0  # s after its sample at which the previous command took effect
        try:
            while sup.state is not State.SAFE:
                if stop is not None and stop.is_set() and sup.state is State.RUNNING:
                    decision = self._stop(Reason.USER_STOP, "stop requested by the operator")
                    if decision.state is State.SAFE:
                        break
                if n_max is not None and k >= n_max and sup.state is State.RUNNING:
                    self._stop(Reason.END_OF_RUN, "end of run")
                    break
                scheduled = t_start + k * period
                self.clock.sleep_until(scheduled)
                woke = self.clock.now()
                exchange = self.link.exchange(scheduled + deadline_frac * period, since=scheduled)
                if hurry is not None and hurry.is_set():
                    # after the exchange: the shell disables the amplifier as it asks, so the
                    # status just read may already say DISABLED; that is this stop, not a fault
                    self._stop(Reason.USER_STOP, "stop requested twice: torque off at once", at_once=True)
                    break
                t_compute = self.clock.perf()
                output, decision = self.cycle.step(
                    exchange.t_sync - t_start, exchange.t_sync - self.link.t0, exchange, self._health(),
                    decision, overrun, latency)
                self.link.send(self.cycle.command(decision, output, exchange.cycle))
                compute = self.clock.perf() - t_compute
                t_sent = self.clock.now()
                latency = self.clock.command_delay(exchange.t_sync, t_sent)
                self.link.heartbeat()
                if self.stall is not None:
                    self.stall.feed()
                overrun = (t_sent - scheduled) > period
                timing = CycleTiming(exchange.cycle, scheduled, woke - scheduled, exchange.arrival, compute,
                                     t_sent - scheduled, overrun, exchange.feedback is None)
                stats.add(timing, output)
                self.last_output = output
                if self.on_output is not None:
                    self.on_output(output)
                if self.logger is not None:
                    now_ns = self.clock.wall_ns()
                    for topic in PER_CYCLE_TOPICS:
                        self.logger.log(topic, now_ns, output)
                    self.logger.log("/loop/timing", now_ns, timing)
                    if decision.changed or woke - last_sup_log >= 1.0:
                        self._log_supervisor(decision.changed)
                        last_sup_log = woke
                if woke - last_bus_check >= 1.0:
                    self._check_bus_state()
                    last_bus_check = woke
                if decision.notice:  # a limit violated with limit_action log: the run goes on
                    self._event("WARNING", decision.notice)
                if decision.changed:
                    level = "INFO" if sup.reason in NORMAL_REASONS else "WARNING"
                    self._event(level, f"supervisor -> {decision.state.value}: "
                                       f"{decision.reason.name}: {decision.text}")
                k += 1
            self._observe_after_stop(t_start + k * period, hurry)
        except BaseException as exc:
            # Torque off from the control thread itself, at once, and say why in the log.
            self._stop(Reason.EXCEPTION, f"control loop failed: {exc!r}")
            self._event("FATAL", f"control loop failed: {exc!r}")
            raise
        finally:
            if self.stall is not None:
                self.stall.disarm()
        return self._summary(stats)

    def _start_realtime(self) -> None:
        """Thread settings, the stall watchdog, and a hold command that restarts the amplifier's watchdog."""
        assert self.realtime is not None
        self.realtime_report = self.realtime_report + self.realtime.apply_to_thread()
        for line in self.realtime_report:
            self._event("INFO", f"real-time: {line}")
        if self.stall is not None:
            self.stall.stop()  # a watchdog of an earlier run() of this driver
        self.stall = StallWatchdog(self.config.supervisor.stall_timeout_periods * self.period,
                                   self.link.disable_from_watchdog, self._on_stall)
        self.stall.start()
        # Hold (zero current, enabled) so the amplifier's command watchdog restarts here: the
        # first cycle's command follows within ~1.5 periods, not bring-up + set-up + a period.
        self.link.send(AmpCommand(current=0.0, enable=True, sync_echo=self.link.cycle))

    def _health(self) -> Health:
        node, age = self.nodes.oldest_heartbeat(since=self.link.t0)
        error_frames = self.link.error_frames - self._error_frames_seen
        self._error_frames_seen += error_frames
        return Health(heartbeat_node=node, heartbeat_age=age,
                      node_problem=self.nodes.problem, duplicate_node=self.link.duplicate,
                      emergency=self.nodes.emergency, bus_error=self.link.bus_error,
                      error_frames=error_frames, bus_passive=self._bus_passive,
                      stalled=self.stall is not None and self.stall.tripped.is_set())

    def _stop(self, reason: Reason, text: str, at_once: bool = False) -> Decision:
        """A stop requested by the host itself: the supervisor's decision, logged; torque off in the
        same cycle unless it is a controlled stop (the next cycles run its damping-only control).
        ``at_once`` cuts a controlled stop short."""
        t = self._since_bringup()
        decision = self.supervisor.trip(t, reason, text)
        if at_once:
            decision = self.supervisor.torque_off_now(t, text)
        self._log_supervisor(True)
        if not decision.torque_enabled:
            self.link.disable()
        if decision.changed:
            self._event("INFO" if reason in NORMAL_REASONS else "WARNING",
                        f"supervisor -> {decision.state.value}: {decision.reason.name}: {decision.text}")
        return decision

    def summary_so_far(self) -> RunSummary:
        """The supervisor's view when the loop could not hand over its own summary."""
        return self._summary(self._stats if self._stats is not None else RunStats())

    def _summary(self, stats: RunStats) -> RunSummary:
        sup = self.supervisor
        summary = stats.fill(RunSummary(
            final_state=sup.state.value, reason=sup.reason.name, reason_text=sup.text,
            stop_category=sup.stop_category, fault=sup.reason not in NORMAL_REASONS,
            rejected_frames=dict(self.link.rejected_frames), realtime_report=list(self.realtime_report),
            transitions=[(t, s.value, r.name, txt) for t, s, r, txt in sup.transitions]))
        return summary

    def _check_bus_state(self) -> None:
        """Bus-off (ERROR) is a bus error, error-passive too (where the interface reports them):
        the supervisor stops at category 0 on either."""
        error, passive = self.link.bus_state_problem()
        if error:
            self.link.bus_error = error
        elif passive and not self._bus_passive:
            self._bus_passive = True

    def _observe_after_stop(self, t_next: float, hurry: threading.Event | None = None) -> None:
        """Keep the cycle going with torque off for ``post_stop_observation`` s (frames logged)."""
        period = self.period
        deadline_frac = self.config.supervisor.feedback_deadline
        for i in range(round(self.config.supervisor.post_stop_observation / period)):
            if hurry is not None and hurry.is_set():
                return
            scheduled = t_next + i * period
            self.clock.sleep_until(scheduled)
            deadline = scheduled + deadline_frac * period
            self.link.exchange(deadline, since=scheduled)
            self.link.receive_until(deadline)
            self.link.disable()
            self.link.heartbeat()
            if self.stall is not None:
                self.stall.feed()

    def _on_stall(self, age: float) -> None:
        if self.logger is not None:
            self.logger.event(self.clock.wall_ns(), "ERROR",
                              f"stall watchdog: control thread not fed for {age * 1e3:.1f} ms; "
                              "amplifier disabled by the watchdog thread")

    # --------------------------------------------------------------------- shutdown

    def shutdown(self) -> None:
        """Disable the amplifier for good (a control thread still running cannot re-enable it),
        stop the watchdog thread, undo the real-time settings. The caller closes the bus."""
        self.link.latch_off()
        try:
            self.link.disable()
            self.link.host_state = NodeState.PREOP
            self.link.heartbeat(force=True)
        finally:
            if self.stall is not None:
                self.stall.stop()
            if self.realtime is not None:
                self.realtime.restore()

    def drain_pending(self) -> None:
        """Log the frames still queued on the bus (after shutdown: the log has every frame)."""
        self.link.drain(timeout=DRAIN_QUIET if self.realtime is not None else 0.0)

    # ---------------------------------------------------------------------- logging

    def _since_bringup(self) -> float:
        """The supervisor's time base: s since bring-up started (its transitions are in it)."""
        return self.clock.now() - self.link.t0

    def _event(self, level: str, text: str) -> None:
        if self.logger is not None:
            self.logger.event(self.clock.wall_ns(), level, text)

    def _log_supervisor(self, changed: bool) -> None:
        if self.logger is not None:
            self.logger.log("/safety/supervisor", self.clock.wall_ns(),
                            self.cycle.record(self._since_bringup(), changed))
