"""One control cycle of the safety controller: estimator -> impedance -> torque loop -> monitor.

Pure and deterministic: :meth:`SafetyController.step` maps one :class:`Sample` (encoder counts,
validity, reference) to one :class:`ControlOutput` with every quantity a user needs to see why
the current is what it is.  No bus, clock, I/O, logging or numpy in the hot path; plain floats.

Timing: the command computed from cycle n's sample is applied by the amplifier during the next
period (transport delay of one period); the monitor accounts the control-port work with the
torque that was actually acting (the previous command).  Construction runs the discrete-time
stability check (:mod:`sea_hil.control.stability`) and refuses an unstable configuration.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from sea_hil.config.model import Config, LoadAcceleration, SafetyMode
from sea_hil.config.scenario import Scenario
from sea_hil.control.command import Impedance, Request, Torque, limit_reference
from sea_hil.control.energy_filter import EnergyFilter, load_energy, power_limited_torque
from sea_hil.control.estimator import make_estimator
from sea_hil.control.impedance import MODE_REFLEX, MODE_TORQUE, ImpedanceLaw, virtual_energy
from sea_hil.control.reference import REGULATION, Reference, ReferenceTrajectory
from sea_hil.control.release import ReleaseReflex, detectable_hold, hold_torque_cap
from sea_hil.control.stability import check_stability
from sea_hil.control.torque_loop import TorqueController
from sea_hil.protocol.units import EncoderScale
from sea_hil.safety.energy_monitor import ACTIVE, EnergyMonitor, LimitMonitor, storage
from sea_hil.safety.release_bound import (
    ReleaseModel,
    push_horizon,
    torque_off_within,
)


class Sample(NamedTuple):
    """One cycle's feedback."""

    t: float  # s, when the sample was taken (the nodes sample on Sync: the Sync's send time)
    motor_counts: int  # unwrapped (continuous) motor encoder counts
    load_counts: int  # unwrapped load encoder counts
    valid: bool = True  # False: feedback missing/stale/corrupt -> bridged (extrapolated)
    reference: Reference = REGULATION
    #: s after the previous sample at which the previous command took effect at the amplifier
    #: (0 with the lockstep virtual rig; the bus and compute latency on a real rig). The monitor
    #: accounts the period just ended with the command before it for that long.
    latency: float = 0.0
    #: s from the Sync to its feedback's arrival: the nodes sampled somewhere in between.  Its
    #: change from one sample to the next bounds how far the true sampling moments moved against
    #: ``t`` (0 in lockstep); the energy monitor allows for it.
    round_trip: float = 0.0


class ControlOutput(NamedTuple):
    """Everything one cycle computed (SI: s, rad, rad/s, Nm, A, Nm/rad, Nm s/rad, J, W)."""

    t: float
    q: float
    q_dot: float
    theta: float
    theta_dot: float
    tau: float  # measured spring torque k(theta-q), Nm
    tau_ref: float  # tau* of eq. (8), Nm
    tau_m: float  # commanded motor torque at the flywheel (after clamping), Nm
    current: float  # amplifier current command, A (clamped)
    q_ref: float
    K: float
    D: float
    K_nominal: float
    D_bar: float
    energy_limited: bool
    power_limited: bool
    mode: str  # "off" | "passive" | "dissipative" | "stop"
    E_p: float
    V: float
    P_act: float
    P_con: float
    E_act: float
    E_con: float
    behaviour: str  # "passive" | "conservative" | "dissipative" | "strictly_dissipative" | "active"
    active: bool
    saturated: bool
    bridged: bool
    q_ddot: float = 0.0  # estimated load acceleration (0 without higher derivatives), rad/s^2
    tau_ff: float = 0.0  # feed-forward of (11)/(14) before feedforward_scale, Nm
    balance: float = 0.0  # monitor: V(t1) - V(t0) - supplied energy over the window, J
    tau_m_applied: float = 0.0  # mean motor torque over the period just ended, Nm (monitor, supervisor)
    energy_max: float = math.nan  # E_p^max in force, J (NaN without modulation)
    power_max: float = math.nan  # P_act^max in force, W (NaN without modulation)
    E_avail: float = 0.0  # energy the load could still receive: spring + the field's work, J
    delivered: float = 0.0  # energy delivered to the load in the current P_act > 0 excursion, J
    available: float = 0.0  # E_avail when that excursion began, J
    power_excess: float = math.nan  # int (P_act - P_max)+ dt over the check's window, J (NaN: no limit)
    tau_request: float = math.nan  # a policy's torque request before the filter, Nm (NaN: no torque request)
    load_energy: float = 0.0  # J in the load and the spring, M q_dot^2 / 2 + tau^2 / 2k (measured)
    guarded: bool = False  # a policy's request through the energy/power filter (control/energy_filter.py)
    #: controlled stop only: the load is at rest and a torque-off now releases at most the stop's share
    #: of P_max (safety.release_bound.torque_off_peak): the stop is complete
    unloaded: bool = False


class Estimate(NamedTuple):
    """The state estimate of one sample (:meth:`SafetyController.estimate`), SI units."""

    q: float
    q_dot: float
    q_ddot: float  # the load acceleration estimate torque_loop.load_acceleration names
    q_dddot: float  # 0 without torque_loop.higher_derivatives
    theta: float
    theta_dot: float
    tau: float
    tau_dot: float
    dt: float | None  # s since the previous valid sample (None: none, or this one is not valid)
    tau_ext: float = 0.0  # the momentum observer's external torque on the load (hand, wall), Nm


class SafetyController:
    """The controller of Sec. III for one axis; see the module docstring."""

    def __init__(self, config: Config) -> None:
        check_stability(config)  # raises ConfigError for an unstable gain set
        rig = config.rig
        ctrl = config.controller
        self._higher = ctrl.torque_loop.higher_derivatives
        self._load_acceleration = ctrl.torque_loop.load_acceleration
        self._M = rig.plant.load_inertia
        self._B = rig.plant.motor_inertia
        self._k = rig.plant.spring_stiffness
        self.estimator = make_estimator(
            rig, ctrl.estimator, self._higher or self._load_acceleration is LoadAcceleration.DIFFERENCE,
            self._load_acceleration)
        self.hold_cap = hold_torque_cap(config)  # inf unless release_aware (ConfigError if infeasible)
        self.impedance = ImpedanceLaw(rig, ctrl, config.supervisor.category1_damping, self.hold_cap.torque)
        self.reflex = ReleaseReflex(config) if ctrl.safety.modulation is SafetyMode.RELEASE_AWARE else None
        self.torque = TorqueController(rig, ctrl)
        self.monitor = EnergyMonitor(rig, ctrl.monitor)
        self._period = rig.period
        self._lag = rig.amplifier.current_time_constant
        modulated = ctrl.safety.modulation is not SafetyMode.OFF
        self._energy_max = ctrl.safety.energy_max if modulated else math.nan
        self._power_max = ctrl.safety.power_max if modulated else math.nan
        self.limits = LimitMonitor(rig.period, config.supervisor.power_excess_window,
                                   self._power_max if modulated else math.inf)
        # a policy's requests (control/energy_filter.py): horizon, hold cap, unloading gains.  The
        # horizon: a command acts until the next one takes effect (2 h + latency) and a release is
        # seen only after a count of motion, and a push cannot end sooner than the motor nulls the
        # spring (the physical bound at the cap)
        self.release_model = ReleaseModel.from_rig(rig)
        cap, detection = policy_hold_cap(config)
        reaction = max(2.0 * rig.period + rig.bus.command_latency,
                       detection if math.isfinite(detection) else 0.0)
        horizon = push_horizon(self.release_model, cap, reaction) if 0.0 < cap < math.inf else reaction
        scale = EncoderScale.from_rig(rig)
        torque_bandwidth = math.sqrt(self._k * (1.0 + ctrl.torque_loop.kp) / self._B)  # rad/s
        # the filter aims below P_max by the supervisor's margin: the torque loop's tracking error
        # then stays inside the power check's budget (energy_margin P_max window)
        self.filter = EnergyFilter(
            self._k, self._M, horizon, ctrl.safety.energy_max,
            ctrl.safety.power_max * (1.0 - config.supervisor.energy_margin), cap, on=modulated,
            resolution=self._k * (scale.rad_per_load_count + scale.rad_per_motor_count),
            loop_lag=1.0 / torque_bandwidth)
        sup = config.supervisor
        self._stop_speed = sup.stop_speed
        #: W a torque-off may release for a controlled stop to be complete (0: none; then the spring
        #: must be within release.min_torque)
        self._stop_power = sup.stop_release_power * ctrl.safety.power_max
        self._min_torque = ctrl.safety.release.min_torque
        self._unload_kp = ctrl.safety.release.reflex_kp
        self._unload_kd = ctrl.safety.release.reflex_kd
        #: a policy's reference: its speed and feed-forward bounds (command.limit_reference)
        self.reference_speed_max = (math.sqrt(2.0 * ctrl.safety.energy_max / self._M) if modulated
                                    else math.inf)
        self._reference_speed = 0.0  # rad/s, the last policy reference's q*_dot (as limited)
        self._horizon = horizon
        #: cycles an urgent unloading, once begun, goes on while the spring still has something to
        #: unload (the unloading horizon): switching between (9)'s gains and the unloading gains
        #: every cycle, at speed, makes a limit cycle of the motor torque
        self._unload_hold = max(1, math.ceil(self.filter.unloading_horizon / rig.period))
        self._unloading = 0  # cycles of the current unloading still held

        self._last_valid_t: float | None = None  # s, time of the last valid sample
        #: valid samples the momentum observer needs before its external torque is worth anything
        #: (a few of its time constants).  A run that starts with a loaded spring at rest (whatever
        #: held it before the first sample is unseen) judges the reflex's hold on speed alone
        #: until then; one that starts unloaded knows there is no hand (the estimate starts at 0)
        self._observer_settle = self.estimator.settle_samples()
        self._valid_samples = 0
        self._started_loaded = False
        self._unloading = 0
        self._tau_m_applied = 0.0  # command of the previous cycle (Nm)
        self._tau_m_before = 0.0  # command of the cycle before that (Nm)

    def _limit_reference(self, ref: Reference, q_dot: float) -> Reference:
        """A policy's reference within :func:`~sea_hil.control.command.limit_reference`, its
        feed-forward ``M q*_dd`` also held to the torque filter's power rule at load speed ``q_dot``
        (rad/s) while it pushes the load (modulated only)."""
        tf = self.filter
        if not tf.on:
            return ref
        M = self._M
        ref = limit_reference(ref, M, self.reference_speed_max, tf.tau_max)
        # q*_dot no faster than the feed-forward's cap lets the load follow: |change| <= tau_max / M h
        step = tf.tau_max / M * self._period
        last = self._reference_speed
        if ref.q_dot > last + step or ref.q_dot < last - step:
            ref = Reference(ref.q, last + math.copysign(step, ref.q_dot - last), ref.q_ddot, ref.q_dddot,
                            ref.q_ddddot)
        self._reference_speed = ref.q_dot
        push = M * ref.q_ddot
        if push * q_dot >= 0.0 and push != 0.0:
            most = power_limited_torque(q_dot, tf.power_max, self._horizon, M)
            if abs(push) > most:
                ref = Reference(ref.q, ref.q_dot, math.copysign(most, push) / M, ref.q_dddot, ref.q_ddddot)
        return ref

    def _old_share(self, latency: float) -> float:
        """Share of the period just ended during which the older command still acted.

        The mean flywheel torque over the period is ``u_prev + share (u_before - u_prev)``: the
        command before the previous one acts until the previous one arrives ``latency`` s into the
        period, then the torque follows the current loop's first-order lag (time constant T) to
        the previous command: ``share = (latency + T (1 - exp(-(h - latency) / T))) / h``.
        """
        h = self._period
        d = min(max(latency, 0.0), h)
        lag = self._lag
        return (d + (lag * (1.0 - math.exp(-(h - d) / lag)) if lag > 0.0 else 0.0)) / h

    def reset(self) -> None:
        """Back to the state after construction (no history, no energy integrals)."""
        self.estimator.reset()
        self.monitor.reset()
        if self.reflex is not None:
            self.reflex.reset()
        self.limits.reset()
        self._reference_speed = 0.0
        self._tau_m_applied = self._tau_m_before = 0.0
        self._last_valid_t = None
        self._valid_samples = 0
        self._started_loaded = False

    def step(self, sample: Sample, *, stop: bool = False) -> ControlOutput:
        """One cycle on the sample's reference; ``stop=True`` is the category-1 stop: K = 0,
        D = category1_damping."""
        return self.control(sample, self.estimate(sample), None, stop=stop)

    def estimate(self, sample: Sample) -> Estimate:
        """The first half of a cycle: the state estimate of ``sample`` (call once per sample,
        then :meth:`control`)."""
        est = self.estimator
        dt = None  # time since the previous valid sample: one period in lockstep, jitters in real time
        if sample.valid:
            self._valid_samples += 1
            if self._last_valid_t is not None and sample.t > self._last_valid_t:
                dt = sample.t - self._last_valid_t
            self._last_valid_t = sample.t
        est.update_counts(sample.motor_counts, sample.load_counts, sample.valid, dt, self._tau_m_applied)
        if sample.valid and self._valid_samples == 1:
            self._started_loaded = abs(est.tau) > self._min_torque
        return Estimate(q=est.q, q_dot=est.q_dot, q_ddot=est.load_acceleration(self._load_acceleration),
                        q_dddot=est.q_dddot if self._higher else 0.0, theta=est.theta,
                        theta_dot=est.theta_dot, tau=est.tau, tau_dot=est.tau_dot, dt=dt,
                        tau_ext=est.tau_ext)

    def control(self, sample: Sample, estimate: Estimate, request: Request | None = None, *,
                stop: bool = False, guarded: bool = False) -> ControlOutput:
        """The second half of a cycle: the command for ``estimate`` (of ``sample``).

        ``request`` (a policy's, :mod:`sea_hil.control.command`): None = the sample's reference
        with the configured impedance; a Reference in its place; an Impedance (K, D limited by
        :meth:`ImpedanceLaw.requested_gains`); a Torque.  ``guarded`` (a policy is in charge; every
        cycle of it, None included): the spring-torque target of whatever request passes the
        energy/power filter (:mod:`sea_hil.control.energy_filter`) before the torque loop.  The
        category-1 stop (``stop``: K = 0, damping only, the spring unloaded within P_max) and the
        release reflex override any request.
        """
        q, theta, q_dot, theta_dot = estimate.q, estimate.theta, estimate.q_dot, estimate.theta_dot
        tau, tau_dot, dt = estimate.tau, estimate.tau_dot, estimate.dt
        filt = self.filter
        guard = guarded and filt.on and not stop
        torque_request: Torque | None = None
        impedance_request: Impedance | None = None
        K_field: float | None = None  # an impedance request's K in the field's potential
        if stop or request is None:
            ref = REGULATION if stop else sample.reference
        elif isinstance(request, Reference):
            ref = self._limit_reference(request, q_dot)
        elif isinstance(request, Impedance):
            impedance_request, ref = request, self._limit_reference(request.reference, q_dot)
        else:
            torque_request, ref = request, Reference(q=q)  # no set point: e = 0
        q_ddot = estimate.q_ddot
        q_dddot = estimate.q_dddot
        e = ref.q - q
        e_dot = ref.q_dot - q_dot
        e_ddot = ref.q_ddot - q_ddot
        e_dddot = ref.q_dddot - q_dddot
        torque = self.torque

        reflex = self.reflex
        unload = False  # the spring is driven to tau_ref with the reflex's gains (filter rule 4)
        if reflex is not None and not stop and (
                reflex.update(sample.t, q, q_dot, tau, tau_dot, math.nan if self._started_loaded
                              and self._valid_samples <= self._observer_settle else estimate.tau_ext)
                if sample.valid
                else reflex.active):
            # released: render a free load (K = D = 0) and null the spring (control/release.py)
            K = D = D_bar = 0.0
            e_lim, p_lim, mode = True, True, MODE_REFLEX
            tau_ref, tau_ff, tau_m_req = 0.0, 0.0, reflex.torque(tau, tau_dot)
        else:
            if torque_request is not None:
                # no rendered impedance (K = D = 0): tau* through (9), tau*_dot = 0
                K = D = D_bar = 0.0
                e_lim = p_lim = False
                mode = MODE_TORQUE
                tau_ref = torque_request.tau
                tau_ff = torque.feedforward(0.0, 0.0, tau_ref, 0.0, 0.0, q_ddot, 0.0, 0.0)
                tau_m_req = torque.motor_torque(tau_ref, tau, 0.0, tau_dot, tau_ff)
            else:
                if impedance_request is None:
                    K, D, D_bar, e_lim, p_lim, mode = self.impedance.gains(e, e_dot, stop)
                else:
                    K, D, D_bar, e_lim, p_lim, mode, K_field = self.impedance.requested_gains(
                        impedance_request.K, impedance_request.D, e, e_dot, stop)
                tau_ref, tau_ff, tau_m_req = torque.command(
                    K, D, e, e_dot, e_ddot, e_dddot, q_ddot, tau, tau_dot,
                    ref.q_ddot, ref.q_dddot, ref.q_ddddot, self._M)
            if guard:
                # the filter acts on the spring torque this command settles to (below); where it
                # limits, the target is the limited torque and the law's derivatives are dropped
                settled = tau_ref if torque_request is not None else torque.settled(
                    K, D, tau_ref, e_dot, ref.q_ddot, ref.q_dddot, ref.q_ddddot, self._M)
                limited, f_e, f_p = filt.limit(settled, q_dot)
                target = limited  # what an unloading aims at (never the law's unsettled tau*)
                if limited != settled:
                    ratio = min(1.0, max(0.0, limited / settled))
                    K, D = K * ratio, D * ratio
                    tau_ref = limited
                    e_lim, p_lim = e_lim or f_e, p_lim or f_p
                    tau_ff = torque.feedforward(0.0, 0.0, tau_ref, 0.0, 0.0, q_ddot, 0.0, 0.0)
                    tau_m_req = torque.motor_torque(tau_ref, tau, 0.0, tau_dot, tau_ff)
                unload = f_p or filt.urgent(tau, q_dot)
            elif stop and filt.on:  # a controlled stop unloads the spring within P_max as well
                target = tau_ref
                unload = filt.urgent(tau, q_dot)
            if guard or stop:
                if unload:
                    self._unloading = self._unload_hold
                elif self._unloading > 0:
                    unload = True  # an unloading goes on for its horizon (see _unload_hold)
                    self._unloading -= 1
            if unload and tau * target >= 0.0 and abs(tau) <= abs(target):
                unload = False  # nothing to unload: the spring is below its target (the loop loads it)
                self._unloading = 0
            if unload:
                tau_ref = filt.unloading_target(target, tau, q_dot)
                tau_ff = torque.feedforward(0.0, 0.0, tau_ref, 0.0, 0.0, q_ddot, 0.0, 0.0)
                tau_m_req = tau_ff + self._unload_kp * (tau_ref - tau) - self._unload_kd * tau_dot
        current, tau_m, saturated = torque.current(tau_m_req)

        applied = self._tau_m_applied + self._old_share(sample.latency) * (
            self._tau_m_before - self._tau_m_applied)
        behaviour = self.monitor.update(theta, q, tau, applied, sample.valid, dt,
                                        self._tau_m_applied - self._tau_m_before, sample.round_trip)
        self._tau_m_before, self._tau_m_applied = self._tau_m_applied, tau_m
        mon = self.monitor
        P_act = tau * q_dot
        spring = 0.5 * tau * tau / self._k
        energy = load_energy(q_dot, tau, self._M, self._k)
        if guarded:  # what the load could receive: its budget (filter rule 2)
            E_avail = max(self.filter.energy_max - (energy - spring), spring)
        elif impedance_request is not None:
            E_avail = spring + self.impedance.potential(e, K_field)
        else:
            E_avail = spring + self.impedance.potential(e)
        limits = self.limits
        limits.update(P_act, E_avail, tau * ref.q_dot)
        return ControlOutput(
            t=sample.t, q=q, q_dot=q_dot, theta=theta, theta_dot=theta_dot,
            tau=tau, tau_ref=tau_ref, tau_m=tau_m, current=current, q_ref=ref.q,
            K=K, D=D, K_nominal=self.impedance.K_nominal if K_field is None else K_field, D_bar=D_bar,
            energy_limited=e_lim, power_limited=p_lim, mode=mode,
            E_p=virtual_energy(K, e),
            V=storage(self._B, self._k, theta_dot, theta - q),
            P_act=P_act, P_con=applied * theta_dot,
            E_act=mon.E_act, E_con=mon.E_con,
            behaviour=behaviour, active=behaviour is ACTIVE,
            saturated=saturated, bridged=not sample.valid,
            q_ddot=q_ddot, tau_ff=tau_ff, balance=mon.balance(),
            tau_m_applied=applied, energy_max=self._energy_max, power_max=self._power_max,
            E_avail=E_avail, delivered=limits.delivered, available=limits.available,
            power_excess=limits.power_excess if math.isfinite(self._power_max) else math.nan,
            tau_request=math.nan if torque_request is None else torque_request.tau,
            load_energy=energy, guarded=guarded and filt.on,
            unloaded=stop and sample.valid and self._unloaded(tau, q_dot, theta_dot, tau_m),
        )

    def torque_off(self) -> None:
        """The command of this cycle was not sent (torque off): the estimator and the energy
        monitor take the flywheel torque as zero from here."""
        self._tau_m_applied = 0.0

    def _unloaded(self, tau: float, q_dot: float, theta_dot: float, tau_m: float) -> bool:
        """A controlled stop is complete: the load slower than ``supervisor.stop_speed`` and a
        torque-off now releasing at most ``stop_release_power`` of P_max (with P_max = 0: the
        spring within ``release.min_torque``)."""
        if abs(q_dot) >= self._stop_speed:
            return False
        if self._stop_power <= 0.0:
            return abs(tau) <= self._min_torque
        return torque_off_within(self.release_model, tau, q_dot, theta_dot, tau_m, self._stop_power)


def policy_hold_cap(config: Config) -> tuple[float, float]:
    """(Nm, s): the energy/power filter's hold cap for a policy's requests and the reaction delay
    it was derived for: the release-aware law's cap; with the paper's law the same derivation
    (:func:`~sea_hil.control.release.detectable_hold`: a release is seen only after the load moved
    a count, whatever the law); (inf, NaN) with modulation off."""
    safety = config.controller.safety
    if safety.modulation is SafetyMode.OFF:
        return math.inf, math.nan
    cap = hold_torque_cap(config)
    if math.isfinite(cap.torque):
        return cap.torque, cap.delay
    return detectable_hold(config)


def held_spring_torque(config: Config, scenario: Scenario, guarded: bool = False) -> float:
    """Spring torque (Nm) the law in force renders with the load held still at the scenario's
    initial q: ``tau* = K e`` with ``e = q*(0) - q`` (cap and energy limit included); ``guarded``
    (a policy is in charge): within the energy filter's hold cap as well."""
    q = scenario.config.initial_state.q
    e = ReferenceTrajectory(scenario.config.reference)(0.0).q - q
    law = ImpedanceLaw(config.rig, config.controller, config.supervisor.category1_damping,
                       hold_torque_cap(config).torque)
    held = law.gains(e, 0.0, False)[0] * e
    if guarded:
        cap = policy_hold_cap(config)[0]
        held = max(-cap, min(cap, held))
    return held


def resolve_held(scenario: Scenario, config: Config, guarded: bool = False) -> Scenario:
    """A scenario whose ``initial_state.held`` is replaced by the spring torque the law in force
    holds there (:func:`held_spring_torque`); other scenarios unchanged."""
    if not scenario.config.initial_state.held:
        return scenario
    return scenario.with_spring_torque(held_spring_torque(config, scenario, guarded))
