"""The host driver: bring-up, the control loop and shutdown over a :class:`~sea_hil.host.transport.Transport`.

This is the imperative shell around the pure core (controller, supervisor).  It talks to the rig
only through the transport's few calls, as libfranka's control loop talks to ``RobotControl``:
sea-hil's own protocol on any python-can bus (:class:`~sea_hil.host.native.NativeTransport`: the
in-process virtual rig in lockstep or real time, a virtual rig in another process, real hardware on
SocketCAN, PCAN, ...), or the virtual rig called directly (:class:`~sea_hil.direct_rig.DirectRig`).

One cycle (see docs/architecture.md)::

    sleep to t0 + k*period -> transport.exchange: Sync(k), feedback(k), status(k) until the
    feedback deadline -> cycle.step: controller, supervisor -> transport.command(AmpCommand(k))
    -> heartbeat if due, stall watchdog fed -> records to the log queue

Nothing on this path touches the disk, blocks beyond the feedback deadline or formats log
strings (only a supervisor transition, rare, formats its event text); frames and records go to
the logger's queue.
"""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Callable

from sea_hil.config.model import Config
from sea_hil.control.controller import ControlOutput, SafetyController
from sea_hil.control.reference import Reference
from sea_hil.errors import BringupError
from sea_hil.host.clock import Clock, RealtimeSettings
from sea_hil.host.cycle import ControlCycle
from sea_hil.host.policy import PolicyRunner
from sea_hil.host.stats import CycleTiming, RunStats, RunSummary
from sea_hil.host.transport import Health, Transport
from sea_hil.host.watchdog import StallWatchdog
from sea_hil.log.contract import Logger
from sea_hil.protocol.frames import AmpCommand
from sea_hil.safety.supervisor import NORMAL_REASONS, Decision, Reason, State, Supervisor

#: per-cycle records, each logged from the same ControlOutput (each topic keeps its own fields)
PER_CYCLE_TOPICS = ("/sea/state", "/safety/impedance", "/safety/energy")
#: s of silence that ends the drain of a real-time bus after shutdown
DRAIN_QUIET = 0.02


class Driver:
    """Host side of one axis, over any :class:`~sea_hil.host.transport.Transport`.

    ``clock`` is a :class:`~sea_hil.host.clock.RealTimeClock` or a
    :class:`~sea_hil.host.clock.LockstepClock`; ``realtime`` (real-time runs only) are the
    scheduling settings to apply, and with them the stall watchdog runs.  ``reference`` is
    q*(t) of the scenario.  Callers use the methods below, never the parts.
    """

    def __init__(self, transport: Transport, config: Config, *, clock: Clock, logger: Logger | None = None,
                 reference: Callable[[float], Reference] | None = None,
                 realtime: RealtimeSettings | None = None) -> None:
        self.transport = transport
        self.config = config
        self.clock = clock
        self.logger = logger
        self.realtime = realtime
        self.period = config.rig.period
        self.supervisor = Supervisor(config, transport.heartbeat_timeout)
        self.cycle = ControlCycle(config, self.supervisor, transport.counts_modulo, transport.rejected_modulo,
                                  reference)
        self.stall: StallWatchdog | None = None
        self.last_output: ControlOutput | None = None
        self.realtime_report: list[str] = []  # what the real-time settings did (real time only)
        #: called with every cycle's output on the control thread (keep it cheap: no I/O)
        self.on_output: Callable[[ControlOutput], None] | None = None
        #: cycles whose per-cycle records went to the logger, over every run (the log's close
        #: record says it, so `sea-hil inspect` finds a topic with fewer records)
        self.cycles_logged = 0
        self._stats: RunStats | None = None
        self._timing_base = 0  # the supervisor's out-of-range cycles before this run

    # ------------------------------------------------------------------ what callers read and set

    @property
    def controller(self) -> SafetyController:
        """The safety controller (its limits: ``controller.filter``, ``controller.impedance``)."""
        return self.cycle.controller

    @property
    def state(self) -> State:
        """The supervisor's state."""
        return self.supervisor.state

    def use_policy(self, runner: PolicyRunner | None) -> None:
        """The user's policy for the next run (None: the scenario's reference)."""
        self.cycle.policy = runner

    def prepare_next_run(self) -> None:
        """After a run: SAFE -> BRINGUP (an explicit reset, the cause gone), a fresh controller, no policy."""
        self.supervisor.reset(self._since_bringup(), cause_gone=True)
        self.cycle.controller.reset()
        self.cycle.policy = None

    def torque_off_now(self) -> None:
        """From the shell's thread: torque off at once (latched), whatever the control thread does."""
        self.transport.disable_from_watchdog()

    # ------------------------------------------------------------------ bring-up

    def bring_up(self) -> None:
        """Bring the rig up (the transport's sequence); BRINGUP -> RUNNING on success."""
        self.transport.begin_bringup()  # the supervisor's time base starts here
        self._event("INFO", self.supervisor.start_bringup(0.0).text)
        self._log_supervisor(True)
        # Process-wide real-time settings while the amplifier is still disabled: a full garbage
        # collection (~15-30 ms) between enabling and the first cycle is longer than the
        # amplifier's command timeout (20 ms), which would then fault before cycle 1.
        prepare = self._prepare_realtime if self.realtime is not None else None
        try:
            self.transport.bring_up(self.cycle, self._event, prepare)
        except BringupError as exc:  # the log ends with the supervisor SAFE and why
            self.supervisor.bringup_failed(self._since_bringup(), f"bring-up failed: {exc}")
            self._log_supervisor(True)
            raise
        self.transport.running()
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
        self._timing_base = self.supervisor.timing_out_total
        transport = self.transport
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
                    # a controlled stop: the next cycles unload the spring, then torque off
                    decision = self._stop(Reason.END_OF_RUN, "end of run")
                    if decision.state is State.SAFE:
                        break
                scheduled = t_start + k * period
                self.clock.sleep_until(scheduled)
                woke = self.clock.now()
                exchange = transport.exchange(scheduled + deadline_frac * period, since=scheduled)
                if hurry is not None and hurry.is_set():
                    # after the exchange: the shell disables the amplifier as it asks, so the
                    # status just read may already say DISABLED; that is this stop, not a fault
                    self._stop(Reason.USER_STOP, "stop requested twice: torque off at once", at_once=True)
                    break
                stopping = decision.state is State.STOPPING  # the policy rests this cycle
                t_compute = self.clock.perf()
                output, decision = self.cycle.step(
                    exchange.t_sync - t_start, exchange.t_sync - transport.t0, exchange, self._health(),
                    decision, overrun, latency)
                transport.command(self.cycle.command(decision, output, exchange.cycle))
                compute = self.clock.perf() - t_compute
                t_sent = self.clock.now()
                latency = self.clock.command_delay(exchange.t_sync, t_sent)
                transport.heartbeat()
                if self.stall is not None:
                    self.stall.feed()
                overrun = (t_sent - scheduled) > period
                timing = CycleTiming(exchange.cycle, scheduled, woke - scheduled, exchange.arrival, compute,
                                     t_sent - scheduled, overrun, exchange.feedback is None)
                stats.add(timing, output)
                if stopping:
                    stats.stop_cycles += 1
                self.last_output = output
                if self.on_output is not None:
                    self.on_output(output)
                if self.logger is not None:
                    now_ns = self.clock.wall_ns()
                    for topic in PER_CYCLE_TOPICS:
                        self.logger.log(topic, now_ns, output)
                    self.logger.log("/loop/timing", now_ns, timing)
                    self.cycles_logged += 1
                    if decision.changed or woke - last_sup_log >= 1.0:
                        self._log_supervisor(decision.changed)
                        last_sup_log = woke
                if woke - last_bus_check >= 1.0:
                    transport.check_bus()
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
                                   self.transport.disable_from_watchdog, self._on_stall)
        self.stall.start()
        # Hold (zero current, enabled) so the amplifier's command watchdog restarts here: the
        # first cycle's command follows within ~1.5 periods, not bring-up + set-up + a period.
        self.transport.command(AmpCommand(current=0.0, enable=True, sync_echo=self.transport.cycle))

    def _health(self) -> Health:
        health = self.transport.health()
        if self.stall is not None and self.stall.tripped.is_set():
            return dataclasses.replace(health, stalled=True)
        return health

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
            self.transport.disable()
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
            host_timing_out=sup.timing_out_total - self._timing_base,
            rejected_frames=dict(self.transport.rejected_frames), realtime_report=list(self.realtime_report),
            transitions=[(t, s.value, r.name, txt) for t, s, r, txt in sup.transitions]))
        return summary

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
            self.transport.exchange(deadline, since=scheduled)
            self.transport.settle(deadline)
            self.transport.disable()
            self.transport.heartbeat()
            if self.stall is not None:
                self.stall.feed()
        # the state once more at the observation's end: a viewer draws the final state (SAFE) over
        # the observation, not as a point at the log's edge
        self._log_supervisor(False)

    def _on_stall(self, age: float) -> None:
        if self.logger is not None:
            self.logger.event(self.clock.wall_ns(), "ERROR",
                              f"stall watchdog: control thread not fed for {age * 1e3:.1f} ms; "
                              "amplifier disabled by the watchdog thread")

    # --------------------------------------------------------------------- shutdown

    def shutdown(self) -> None:
        """Disable the amplifier for good (a control thread still running cannot re-enable it),
        stop the watchdog thread, undo the real-time settings. The caller closes the bus."""
        try:
            self.transport.shut_down()
        finally:
            if self.stall is not None:
                self.stall.stop()
            if self.realtime is not None:
                self.realtime.restore()

    def drain_pending(self) -> None:
        """Log the frames still queued on the bus (after shutdown: the log has every frame)."""
        self.transport.drain(DRAIN_QUIET if self.realtime is not None else 0.0)

    # ---------------------------------------------------------------------- logging

    def _since_bringup(self) -> float:
        """The supervisor's time base: s since bring-up started (its transitions are in it)."""
        return self.clock.now() - self.transport.t0

    def _event(self, level: str, text: str) -> None:
        if self.logger is not None:
            self.logger.event(self.clock.wall_ns(), level, text)

    def _log_supervisor(self, changed: bool) -> None:
        if self.logger is not None:
            self.logger.log("/safety/supervisor", self.clock.wall_ns(),
                            self.cycle.record(self._since_bringup(), changed))
