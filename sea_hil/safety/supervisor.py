"""Safety supervisor: host-side watchdog verdicts and the run's state machine (pure).

States (IEC 60204-1 stop categories)::

    INIT -> BRINGUP -> RUNNING -> STOPPING (category 1: K = 0, damping only) -> SAFE
                          \\______________ category 0: torque off at once ______/

Every normal end (the duration, a policy's End) is a controlled stop, as category 1: the spring is
unloaded within P_max before torque off.  A controlled stop is complete when the controller says
the load is at rest and a torque-off would release little (``Observation.unloaded``), at the
latest after ``category1_duration``.

SAFE is latched with the reason that caused it; :meth:`Supervisor.reset` leaves it
only on an explicit request and only when the cause is gone.  Every transition
carries a :class:`Reason` code and a text.

The supervisor is fed one :class:`Observation` per control cycle by the driver
and answers with the current :class:`Decision`.  It holds only small counters and
timers, never touches the bus or the clock, and is tested on its own.
"""

from __future__ import annotations

import collections
import enum
from typing import NamedTuple

from sea_hil.config.model import Config, LimitAction, SafetyMode
from sea_hil.protocol.units import EncoderScale
from sea_hil.safety.plausibility import MomentumCheck


class State(enum.Enum):
    """Supervisor states."""

    INIT = "INIT"
    BRINGUP = "BRINGUP"
    RUNNING = "RUNNING"
    STOPPING = "STOPPING"
    SAFE = "SAFE"


class Reason(enum.IntEnum):
    """Why the supervisor is where it is (logged as reason_code)."""

    NONE = 0
    BRINGUP_STARTED = 1
    BRINGUP_COMPLETE = 2
    END_OF_RUN = 3
    USER_STOP = 4
    RESET = 5
    BRINGUP_FAILED = 6
    FEEDBACK_LOST = 20
    ENCODER_ERROR = 21
    IMPLAUSIBLE_ENCODER_STEP = 22
    IMPLAUSIBLE_TORQUE = 23
    MOMENTUM_MISMATCH = 24
    HEARTBEAT_LOST = 30
    NODE_STATE = 31
    DUPLICATE_NODE = 32
    AMPLIFIER_FAULT = 40
    AMPLIFIER_REJECTED_COMMANDS = 41
    AMPLIFIER_NOT_ENABLED = 42
    EMERGENCY = 43
    BUS_ERROR = 50
    STALL = 51
    LOOP_OVERRUN = 60
    HOST_TIMING = 61
    ENERGY_LIMIT = 70
    POWER_LIMIT = 71
    ACTIVE_BEHAVIOUR = 72
    EXCEPTION = 90


#: Reasons that end a run without a fault.
NORMAL_REASONS = frozenset({Reason.END_OF_RUN, Reason.USER_STOP})

#: Stop category each stop reason leads to (0: torque off at once; 1: controlled stop).  The end
#: of a run is a controlled stop (the spring unloaded within P_max, then torque off); an operator
#: stop (USER_STOP) takes ``supervisor.user_stop_category``.
STOP_CATEGORY: dict[Reason, int] = {
    Reason.END_OF_RUN: 1,
    Reason.FEEDBACK_LOST: 0,
    Reason.ENCODER_ERROR: 0,
    Reason.IMPLAUSIBLE_ENCODER_STEP: 0,
    Reason.IMPLAUSIBLE_TORQUE: 0,
    Reason.MOMENTUM_MISMATCH: 0,
    Reason.HEARTBEAT_LOST: 0,
    Reason.NODE_STATE: 0,
    Reason.DUPLICATE_NODE: 0,
    Reason.AMPLIFIER_FAULT: 0,
    Reason.AMPLIFIER_REJECTED_COMMANDS: 0,
    Reason.AMPLIFIER_NOT_ENABLED: 0,
    Reason.EMERGENCY: 0,
    Reason.BUS_ERROR: 0,
    Reason.STALL: 0,
    Reason.EXCEPTION: 0,
    Reason.USER_STOP: 1,
    Reason.LOOP_OVERRUN: 1,
    Reason.HOST_TIMING: 1,
    Reason.ENERGY_LIMIT: 1,
    Reason.POWER_LIMIT: 1,
    Reason.ACTIVE_BEHAVIOUR: 1,
}


class Observation(NamedTuple):
    """What the driver saw in one cycle (SI units, host time t in s).

    ``feedback_ok`` is True only for a valid, fresh EncoderFeedback of this cycle
    (good CRC, new counter, SyncEcho of this Sync).  ``q``/``theta`` are the
    positions decoded from it (rad), ``tau`` the spring torque estimate (Nm).
    ``tau_m_applied`` is the mean motor torque over the period just ended (Nm), for the
    momentum check of :mod:`sea_hil.safety.plausibility`.  ``heartbeat_age`` is the longest time since
    a valid heartbeat over the watched nodes (s), with ``heartbeat_node`` naming it;
    ``node_problem`` what a node's heartbeat reported since bring-up that ends a run (BOOT, FAULT,
    another protocol version, a restart or a drifting clock; "" while none), ``duplicate_node``
    a second node answering with a rig node's frame ID.  ``error_frames`` counts the CAN error frames
    received this cycle, ``bus_passive`` says the host's CAN controller is error-passive.
    """

    t: float
    feedback_ok: bool = True
    encoder_error: bool = False
    q: float = 0.0
    theta: float = 0.0
    tau: float = 0.0
    tau_m_applied: float = 0.0
    heartbeat_age: float = 0.0
    heartbeat_node: str = ""
    node_problem: str = ""
    duplicate_node: str = ""
    amp_fault: bool = False
    amp_enabled: bool = True
    amp_status_ok: bool = True
    rejected_commands_delta: int = 0
    emergency: str = ""
    bus_error: str = ""
    error_frames: int = 0
    bus_passive: bool = False
    overrun: bool = False
    E_p: float = 0.0
    P_act: float = 0.0
    delivered: float = 0.0  # J delivered to the load in the current excursion (LimitMonitor)
    available: float = 0.0  # J the load could receive when that excursion began
    power_excess: float = 0.0  # J above P_max over the power check's window
    active: bool = False
    stalled: bool = False
    load_energy: float = 0.0  # J in the load and the spring (measured)
    guarded: bool = False  # a policy's requests pass the energy filter: its load-energy bound is checked
    unloaded: bool = False  # controlled stop: load at rest, a torque-off would release little
    latency: float = 0.0  # s after its sample at which the previous cycle's command took effect
    interval: float = 0.0  # s since the previous sample (0: none yet)
    amp_detail: str = ""  # what the AmpStatus said when it was not ENABLED (state, faults, current)
    encoder_detail: str = ""  # which encoder the board flagged
    balance: float = 0.0  # J, the passivity monitor's E_act - E_con over its window ...
    balance_tolerance: float = 0.0  # J, ... and what it allows (ACTIVE_BEHAVIOUR above it)


class Decision(NamedTuple):
    """The supervisor's answer for a cycle."""

    state: State
    reason: Reason
    text: str
    stop_category: int | None  # None while no stop is in progress
    torque_enabled: bool  # False: the command this cycle must disable the amplifier
    dissipative_stop: bool  # True: run the controller in category-1 stop mode
    changed: bool  # a transition happened in this step
    #: a limit violation that only logs (limit_action log) and began this cycle: the text to log
    notice: str = ""


class Supervisor:
    """The run's state machine with the host-side watchdogs."""

    def __init__(self, config: Config, heartbeat_period: float) -> None:
        """``heartbeat_period`` (s) is the nodes' heartbeat period (DBC GenMsgCycleTime)."""
        sup = config.supervisor
        self.period = config.rig.period
        self.max_missed = sup.max_missed_samples
        self.heartbeat_timeout = sup.heartbeat_timeout_periods * heartbeat_period
        self.max_overruns = sup.max_consecutive_overruns
        #: s, the longest sample-to-command latency the stability check verified (check-config)
        self.verified_latency = config.rig.bus.command_latency
        self.timing_cycles = sup.host_timing_cycles
        self.timing_stops = sup.host_timing_action is not LimitAction.LOG
        self.stall_timeout = sup.stall_timeout_periods * self.period
        self.max_velocity = sup.max_velocity
        self.max_torque = sup.max_torque
        self.stop_duration = sup.category1_duration
        self.user_stop_category = sup.user_stop_category
        self.stop_on_active = sup.stop_active_behaviour
        self.max_error_frames = sup.max_error_frames
        self.error_frame_window = sup.error_frame_window
        safety = config.controller.safety
        self.limits_on = safety.modulation is not SafetyMode.OFF and safety.power_max > 0
        self.energy_margin = sup.energy_margin
        self.energy_max = safety.energy_max
        #: the energy check's allowance beyond the margin: the monitor's quantisation (J)
        self.energy_tolerance = config.controller.monitor.tolerance
        #: J above P_max in the window that trips the power check
        self.power_budget = sup.energy_margin * safety.power_max * sup.power_excess_window
        action = sup.limit_action
        if action is LimitAction.AUTO:
            action = LimitAction.STOP if safety.modulation is SafetyMode.RELEASE_AWARE else LimitAction.LOG
        self.limits_stop = action is LimitAction.STOP
        friction = config.rig.plant.friction
        self.momentum = MomentumCheck(
            config.rig.plant.motor_inertia, self.period, sup.model_check_window, sup.model_check_tolerance,
            sup.model_check_relative, friction.motor_coulomb, friction.motor_viscous,
            EncoderScale.from_rig(config.rig).rad_per_motor_count, config.rig.bus.timing_uncertainty)
        self.state = State.INIT
        self.reason = Reason.NONE
        self.text = ""
        self.stop_category: int | None = None
        self.transitions: list[tuple[float, State, Reason, str]] = []
        #: cycles whose latency left the verified range, since construction
        self.timing_out_total = 0
        self._reset_counters()

    def _reset_counters(self) -> None:
        self.missed = 0
        self.status_missed = 0
        self._error_frames: collections.deque[tuple[float, int]] = collections.deque()
        self._error_frames_in_window = 0
        self.overruns = 0
        #: the last 2 x host_timing_cycles cycles: the effective latency (s) of those out of range, else 0
        self._timing: collections.deque[float] = collections.deque(maxlen=2 * self.timing_cycles)
        self._timing_out = 0  # of them, out of range
        self._timing_recent: collections.deque[tuple[float, float]] = collections.deque()  # (t, s) in 1 s
        self._violating: set[Reason] = set()  # log-only violations in progress (one notice each)
        self._notice = ""
        self._last_q: float | None = None
        self._last_sample_t = 0.0
        self._last_theta: float | None = None
        self._gap = 1
        self._stop_started: float | None = None
        self.momentum.reset()

    # -- transitions

    def _go(self, t: float, state: State, reason: Reason, text: str) -> None:
        self.state = state
        self.reason = reason
        self.text = text
        self.transitions.append((t, state, reason, text))

    def _decision(self, changed: bool) -> Decision:
        notice, self._notice = self._notice, ""
        return Decision(
            state=self.state, reason=self.reason, text=self.text, stop_category=self.stop_category,
            torque_enabled=self.state in (State.RUNNING, State.STOPPING),
            dissipative_stop=self.state is State.STOPPING, changed=changed, notice=notice)

    def start_bringup(self, t: float) -> Decision:
        """INIT -> BRINGUP."""
        self._go(t, State.BRINGUP, Reason.BRINGUP_STARTED, "bring-up started")
        return self._decision(True)

    def bringup_complete(self, t: float) -> Decision:
        """BRINGUP -> RUNNING."""
        self._reset_counters()
        self._go(t, State.RUNNING, Reason.BRINGUP_COMPLETE, "bring-up complete, running")
        return self._decision(True)

    def bringup_failed(self, t: float, text: str) -> Decision:
        """BRINGUP -> SAFE: the rig did not come up (the amplifier was never enabled)."""
        self.stop_category = None
        self._go(t, State.SAFE, Reason.BRINGUP_FAILED, text)
        return self._decision(True)

    def trip(self, t: float, reason: Reason, text: str) -> Decision:
        """Request a stop for ``reason``; category from :data:`STOP_CATEGORY` (END_OF_RUN: none).

        A category-0 request always wins; a category-1 request during a stop
        already in progress is ignored (the first cause is kept); the end of the run during a
        controlled stop turns torque off at once and keeps the stop's reason.
        """
        if self.state is State.SAFE:
            return self._decision(False)
        if reason is Reason.END_OF_RUN and self.state is State.STOPPING:
            # the run's end cuts a controlled stop short; the stop's reason and category stay
            return self.torque_off_now(t, text)
        category = self.user_stop_category if reason is Reason.USER_STOP else STOP_CATEGORY.get(reason, 0)
        if self.state is State.STOPPING and category == 1:
            return self._decision(False)
        if reason is not Reason.HOST_TIMING and reason not in NORMAL_REASONS:
            text += self.timing_note(t)
        self.stop_category = category
        if category == 1 and self.state is State.RUNNING:
            self._stop_started = t
            self._go(t, State.STOPPING, reason, text)
        else:
            self._go(t, State.SAFE, reason, text)
        return self._decision(True)

    def torque_off_now(self, t: float, text: str) -> Decision:
        """End a stop in progress at once (STOPPING -> SAFE, reason and category kept)."""
        if self.state is State.STOPPING:
            self._go(t, State.SAFE, self.reason, f"{self.text}; {text}")
            return self._decision(True)
        return self._decision(False)

    def reset(self, t: float, cause_gone: bool) -> Decision:
        """Explicit reset request: SAFE -> BRINGUP only when the cause is gone."""
        if self.state is State.SAFE and cause_gone:
            self.stop_category = None
            self._reset_counters()
            self._go(t, State.BRINGUP, Reason.RESET, f"reset after {self.reason.name}")
            return self._decision(True)
        return self._decision(False)

    # -- per cycle

    def step(self, obs: Observation) -> Decision:
        """Evaluate every watchdog on one cycle's observation."""
        t = obs.t
        if self.state is State.STOPPING:
            fault = self._category0(obs)
            if fault is not None:
                return self.trip(t, *fault)
            assert self._stop_started is not None
            if obs.unloaded:
                self._go(t, State.SAFE, self.reason, f"{self.text}; controlled stop complete after "
                                                     f"{t - self._stop_started:.3f} s (load at rest, spring "
                                                     "unloaded), torque off")
                return self._decision(True)
            if t - self._stop_started >= self.stop_duration - 1e-9:
                self._go(t, State.SAFE, self.reason,
                         f"{self.text}; controlled stop ended after category1_duration "
                         f"{self.stop_duration:g} s, torque off")
                return self._decision(True)
            return self._decision(False)
        if self.state is not State.RUNNING:
            return self._decision(False)
        fault = self._category0(obs) or self._category1(obs)
        if fault is not None:
            return self.trip(t, *fault)
        return self._decision(False)

    def _category0(self, obs: Observation) -> tuple[Reason, str] | None:
        if obs.stalled:
            return Reason.STALL, (f"control thread stalled: not fed for {self.stall_timeout * 1e3:.1f} ms "
                                  "(stall_timeout_periods); the stall watchdog disabled the amplifier")
        if obs.bus_error:
            return Reason.BUS_ERROR, obs.bus_error
        if obs.bus_passive:
            return Reason.BUS_ERROR, "CAN controller is error-passive (many bus errors)"
        if self._count_error_frames(obs.t, obs.error_frames) > self.max_error_frames:
            return Reason.BUS_ERROR, (
                f"{self._error_frames_in_window} CAN error frames within {self.error_frame_window:g} s "
                f"(max_error_frames {self.max_error_frames})")
        if obs.emergency:
            return Reason.EMERGENCY, obs.emergency
        if obs.heartbeat_age > self.heartbeat_timeout:
            return Reason.HEARTBEAT_LOST, (
                f"no valid heartbeat from {obs.heartbeat_node} for {obs.heartbeat_age:.3f} s "
                f"(timeout {self.heartbeat_timeout:.3f} s)")
        if obs.amp_fault:
            return Reason.AMPLIFIER_FAULT, f"amplifier reports FAULT ({obs.amp_detail})" if obs.amp_detail \
                else "amplifier reports FAULT"
        if obs.node_problem:
            return Reason.NODE_STATE, obs.node_problem
        if obs.duplicate_node:
            return Reason.DUPLICATE_NODE, obs.duplicate_node
        if obs.rejected_commands_delta > 0:
            return Reason.AMPLIFIER_REJECTED_COMMANDS, (
                f"amplifier rejected {obs.rejected_commands_delta} command(s)")
        self.status_missed = 0 if obs.amp_status_ok else self.status_missed + 1
        if self.status_missed > self.max_missed:
            return Reason.FEEDBACK_LOST, (
                f"{self.status_missed} consecutive cycles without a valid, fresh AmpStatus "
                f"(max_missed_samples {self.max_missed}): the amplifier's state is unknown")
        if not obs.feedback_ok:
            self.missed += 1
            self._gap += 1
            self.momentum.reset()
            if self.missed > self.max_missed:
                return Reason.FEEDBACK_LOST, (
                    f"{self.missed} consecutive cycles without valid, fresh encoder feedback "
                    f"(max_missed_samples {self.max_missed})")
            return None
        self.missed = 0
        if obs.amp_status_ok and not obs.amp_enabled:
            return Reason.AMPLIFIER_NOT_ENABLED, (f"amplifier reports {obs.amp_detail or 'DISABLED'} while "
                                                  "running")
        if obs.encoder_error:
            return Reason.ENCODER_ERROR, (f"encoder board reports an encoder error ({obs.encoder_detail})"
                                          if obs.encoder_detail else "encoder board reports an encoder error")
        if abs(obs.tau) > self.max_torque:
            return Reason.IMPLAUSIBLE_TORQUE, (
                f"spring torque estimate {obs.tau:.3f} Nm beyond max_torque {self.max_torque} Nm")
        if self._last_q is not None and self._last_theta is not None:
            # over the measured interval when it is longer (a real-time host that overran)
            elapsed = max(self._gap * self.period, obs.t - self._last_sample_t)
            limit = self.max_velocity * elapsed
            dq = abs(obs.q - self._last_q)
            dth = abs(obs.theta - self._last_theta)
            if dq > limit or dth > limit:
                which, step = ("load", dq) if dq > limit else ("motor", dth)
                return Reason.IMPLAUSIBLE_ENCODER_STEP, (
                    f"{which} encoder moved {step:.4f} rad in {elapsed * 1e3:.1f} ms "
                    f"({self._gap} period(s)), physically at most {limit:.4f} rad")
        self._last_q, self._last_theta, self._gap = obs.q, obs.theta, 1
        self._last_sample_t = obs.t
        if self.momentum.update(obs.t, obs.theta, obs.tau, obs.tau_m_applied):
            m = self.momentum
            return Reason.MOMENTUM_MISMATCH, (
                f"flywheel momentum balance (eq. 3) off by {m.residual:+.4f} Nm s over "
                f"{m.count - 1} periods, allowed {m.bound:.4f}: the flywheel did not move as the commanded "
                "torque and the spring should move it (an encoder stuck or wrong, the amplifier not "
                "applying the command, or the command taking effect later than the host assumes)")
        return None

    def _host_timing(self, obs: Observation) -> tuple[Reason, str] | None:
        """The loop's timing against the range the stability check verified: the previous command's
        latency, plus the lateness of this sample beyond one period, within ``rig.bus.command_latency``."""
        late = max(0.0, obs.interval - self.period) if obs.interval > 0.0 else 0.0
        effective = obs.latency + late
        window = self._timing
        if len(window) == window.maxlen and window[0] > 0.0:
            self._timing_out -= 1
        out = effective > self.verified_latency * (1.0 + 1e-9) + 1e-9
        window.append(effective if out else 0.0)
        recent = self._timing_recent
        if out:
            self._timing_out += 1
            self.timing_out_total += 1
            recent.append((obs.t, effective))
        while recent and recent[0][0] <= obs.t - 1.0:
            recent.popleft()
        if self._timing_out >= self.timing_cycles:
            worst = max(window)
            return Reason.HOST_TIMING, (
                f"host timing out of the range the stability check verified: sample-to-command latency "
                f"up to {worst * 1e3:.2f} ms (this cycle: {obs.latency * 1e3:.2f} ms + a sample "
                f"{late * 1e3:.2f} ms late) > rig.bus.command_latency {self.verified_latency * 1e3:.2f} ms "
                f"in {self._timing_out} of the last {len(window)} cycles (host_timing_cycles "
                f"{self.timing_cycles}); a quieter host or a slower control_rate keeps it in range, "
                "and on a virtual rig supervisor.host_timing_action: log only reports it (profile "
                "development-bus)")
        return None

    def timing_note(self, t: float) -> str:
        """``"; host timing out of range for N cycles before this stop (...)"`` when the last second
        had cycles out of the verified range, else ``""``."""
        recent = [e for tt, e in self._timing_recent if tt > t - 1.0]
        if not recent:
            return ""
        return (f"; host timing out of range for {len(recent)} cycle(s) in the second before this stop "
                f"(sample-to-command latency up to {max(recent) * 1e3:.2f} ms > verified "
                f"{self.verified_latency * 1e3:.2f} ms)")

    def _count_error_frames(self, t: float, n: int) -> int:
        """Error frames within the window ending at ``t`` (s), this cycle's ``n`` included."""
        window = self._error_frames
        if n:
            window.append((t, n))
            self._error_frames_in_window += n
        while window and window[0][0] <= t - self.error_frame_window:
            self._error_frames_in_window -= window.popleft()[1]
        return self._error_frames_in_window

    def _category1(self, obs: Observation) -> tuple[Reason, str] | None:
        self.overruns = self.overruns + 1 if obs.overrun else 0
        if self.overruns >= self.max_overruns:
            return Reason.LOOP_OVERRUN, (
                f"{self.overruns} consecutive loop overruns (cycles longer than the period "
                f"{self.period * 1e3:.2f} ms; max_consecutive_overruns {self.max_overruns})")
        timing = self._host_timing(obs)
        if timing is not None:
            if self.timing_stops:
                return timing
            if Reason.HOST_TIMING not in self._violating:  # log-only: one notice per run
                self._violating.add(Reason.HOST_TIMING)
                self._notice = f"HOST_TIMING (host_timing_action log, the run goes on): {timing[1]}"
        if self.stop_on_active and obs.active:
            return Reason.ACTIVE_BEHAVIOUR, (
                f"passivity monitor observed active behaviour (eq. 2): E_act - E_con = "
                f"{obs.balance * 1e3:.2f} mJ over its window, above the "
                f"{obs.balance_tolerance * 1e3:.2f} mJ it allows")
        if self.limits_on:
            for reason, text in self._limit_violations(obs):
                if self.limits_stop:
                    return reason, text
                if reason not in self._violating:  # log-only: one notice per violation
                    self._violating.add(reason)
                    self._notice = f"{reason.name} (limit_action log, the run goes on): {text}"
        return None

    def _limit_violations(self, obs: Observation) -> list[tuple[Reason, str]]:
        """The energy and power checks on the physical quantities of ``LimitMonitor``."""
        found = []
        allowed = obs.available * (1.0 + self.energy_margin) + self.energy_tolerance
        if obs.guarded:  # a policy: the filter's bound on the load's energy while the actuator pushes
            limit = self.energy_max * (1.0 + self.energy_margin) + self.energy_tolerance
            if obs.P_act > 0.0 and obs.load_energy > limit:
                found.append((Reason.ENERGY_LIMIT, (
                    f"the load and the spring hold {obs.load_energy:.3f} J while the actuator pushes, more "
                    f"than E_max = {self.energy_max:g} J (+{self.energy_margin:.0%}): the energy filter's "
                    "bound failed")))
            else:
                self._violating.discard(Reason.ENERGY_LIMIT)
        elif obs.delivered > allowed:
            found.append((Reason.ENERGY_LIMIT, (
                f"the load received {obs.delivered:.3f} J in this excursion, more than the "
                f"{obs.available:.3f} J the spring and the rendered field held when it began "
                f"(+{self.energy_margin:.0%}): energy came from the actuator")))
        else:
            self._violating.discard(Reason.ENERGY_LIMIT)
        if obs.power_excess > self.power_budget:
            found.append((Reason.POWER_LIMIT, (
                f"P_act above P_max delivered {obs.power_excess * 1e3:.2f} mJ too much within the power "
                f"check's window, budget {self.power_budget * 1e3:.2f} mJ (energy_margin x P_max x window)")))
        else:
            self._violating.discard(Reason.POWER_LIMIT)
        return found
