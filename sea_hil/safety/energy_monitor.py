"""Energy monitor of the actuator (eqs. 1, 2, 5) and a classifier of its behaviour.

Storage (5) ``V = B theta_dot^2 / 2 + k (theta - q)^2 / 2`` (J); port powers (W)
``P_act = tau q_dot`` (out of the actuator into the load) and ``P_con = tau_m theta_dot`` (into
the actuator through the control port), with ``dV/dt = P_con - P_act``.

Energies are integrated as work over each control period from the measured *positions*, not
from velocity estimates, so the integrals carry no filter delay:

* ``dE_con = tau_m,applied * (theta[n] - theta[n-1])``: the motor torque actually acting during
  that period is the command of the previous cycle (one-period transport delay);
* ``dE_act = (tau[n] + tau[n-1]) / 2 * (q[n] - q[n-1])`` (trapezoid).

Classifier (eq. 2) over a sliding window of ``monitor.window`` seconds, tolerance
``tol = monitor.tolerance + monitor.relative_tolerance * exchanged`` (J), where ``exchanged`` is
the energy that passed through both ports in the window: the work sums are exact for the
zero-order-held torque but the current loop's lag and the encoders' quantisation make an error
that grows with the energy exchanged (about 2 % of it on this rig in a hard braking transient),
plus two timing terms.  Let ``m = |r[n] - r[n-1]|``, where ``r`` is the measured round trip from
a Sync to its feedback: the nodes sample somewhere inside it, so its change between two samples
bounds how far the true sampling moments moved against the Sync times (a rig delayed by a
scheduling hiccup samples late; 0 in lockstep).  Per period the work of a command step is off by
up to ``|torque step| |theta_dot| (rig.bus.timing_uncertainty + m)`` (the moment it took effect is
known only that well), and the storage of the slots at the window's two ends by up to
``B theta_dot^2 m / span`` (the velocity is a difference quotient over ``span``): timing jitter,
not active behaviour.
The balance ``b = V(t1) - V(t0) - int (P_con - P_act) dt`` uses a
storage consistent with the work increments: V at the period midpoints (velocity
``(theta[n] - theta[n-1]) / h``, mean deflection), and the work sum shifted by half a period at
both ends (second order in h).  Names, first match wins:

* ``active``: ``b > tol`` (more energy left or is stored than came in plus initial storage),
  once the window holds at least a quarter of ``monitor.window`` (no verdict on a few samples);
* ``strictly_dissipative``: energy released through the actuation port in the window
  ``<= tol`` while more than ``tol`` was absorbed (``P_act <= 0`` up to the tolerance);
* ``dissipative``: ``b < -tol``;
* ``conservative``: ``|b| <= tol`` while more than ``tol`` was exchanged through the ports;
* ``passive``: ``|b| <= tol`` with negligible exchange (nothing to tell it apart).

The ring buffer is preallocated (window / period + 1 slots); no per-cycle allocation.
"""

from __future__ import annotations

from sea_hil.config.model import MonitorConfig, RigConfig

PASSIVE = "passive"
CONSERVATIVE = "conservative"
DISSIPATIVE = "dissipative"
STRICTLY_DISSIPATIVE = "strictly_dissipative"
ACTIVE = "active"


def storage(B: float, k: float, theta_dot: float, deflection: float) -> float:
    """V of eq. (5) in J."""
    return 0.5 * B * theta_dot * theta_dot + 0.5 * k * deflection * deflection


class EnergyMonitor:
    """V, P_act, P_con, E_act, E_con and the eq. (2) behaviour over a sliding window."""

    __slots__ = (
        "B", "E_act", "E_con", "_absorbed", "_count", "_err", "_exchanged", "_gap", "_h", "_head", "_n",
        "_q", "_released", "_ring_act", "_ring_err", "_ring_s", "_ring_v", "_ring_verr", "_round_trip",
        "_started", "_sum_s", "_tau", "_tau_m_sum", "_theta", "k", "rel_tol", "timing", "tol",
    )

    def __init__(self, rig: RigConfig, monitor: MonitorConfig) -> None:
        self.B = rig.plant.motor_inertia
        self.k = rig.plant.spring_stiffness
        self._h = rig.period
        self.tol = monitor.tolerance
        self.rel_tol = monitor.relative_tolerance
        self.timing = rig.bus.timing_uncertainty
        self._n = max(1, round(monitor.window / self._h))
        size = self._n + 1
        self._ring_v = [0.0] * size  # midpoint storage per period
        self._ring_s = [0.0] * size  # supplied energy dE_con - dE_act per period
        self._ring_act = [0.0] * size  # dE_act per period
        self._ring_err = [0.0] * size  # timing-uncertainty error bound of the work per period
        self._ring_verr = [0.0] * size  # timing-uncertainty error bound of the storage per slot
        self.reset()

    def reset(self) -> None:
        """Forget all history and integrals."""
        self.E_act = self.E_con = 0.0
        self._started = False
        self._theta = self._q = self._tau = 0.0
        self._round_trip = 0.0
        self._gap = 0
        self._tau_m_sum = 0.0
        self._head = 0
        self._count = 0
        self._sum_s = self._released = self._absorbed = self._exchanged = self._err = 0.0
        for ring in (self._ring_v, self._ring_s, self._ring_act, self._ring_err, self._ring_verr):
            for i in range(len(ring)):
                ring[i] = 0.0

    def update(self, theta: float, q: float, tau: float, tau_m_applied: float, valid: bool,
               dt: float | None = None, torque_step: float = 0.0, round_trip: float = 0.0) -> str:
        """Account one period; ``tau_m_applied`` (Nm) acted during it.  Returns the behaviour.

        Invalid (bridged) cycles are not accounted; the next valid sample closes the gap with the
        mean applied torque over it.  ``dt`` (s): time since the previous valid sample (default:
        the periods elapsed times the control period).  ``torque_step`` (Nm): the change of the
        command that took effect during the period.  ``round_trip`` (s): Sync to feedback of this
        sample, as measured (0 = exactly known sampling moments).
        """
        self._tau_m_sum += tau_m_applied
        self._gap += 1
        if not valid:
            return self._classify()
        if not self._started:
            self._started = True
            self._theta, self._q, self._tau = theta, q, tau
            self._round_trip = round_trip
            self._gap = 0
            self._tau_m_sum = 0.0
            return PASSIVE
        periods = self._gap
        d_theta = theta - self._theta
        d_q = q - self._q
        d_con = self._tau_m_sum / periods * d_theta
        d_act = 0.5 * (tau + self._tau) * d_q
        span = dt if dt is not None and dt > 0.0 else periods * self._h
        v_mid = d_theta / span
        defl_mid = 0.5 * (tau + self._tau) / self.k
        moved = abs(round_trip - self._round_trip)  # s the sampling moments may have moved
        timing = self.timing + moved  # s, see the module docstring
        self._theta, self._q, self._tau = theta, q, tau
        self._round_trip = round_trip
        self._gap = 0
        self._tau_m_sum = 0.0
        self.E_con += d_con
        self.E_act += d_act
        self._push(storage(self.B, self.k, v_mid, defl_mid), d_con - d_act, d_act,
                   abs(torque_step * v_mid) * timing, self.B * v_mid * v_mid * moved / span)
        return self._classify()

    def _push(self, v: float, s: float, d_act: float, err: float, v_err: float) -> None:
        size = self._n + 1
        head = self._head
        if self._count == size:  # drop the oldest slot
            old_s = self._ring_s[head]
            old_a = self._ring_act[head]
            self._sum_s -= old_s
            self._released -= old_a if old_a > 0.0 else 0.0
            self._absorbed -= -old_a if old_a < 0.0 else 0.0
            self._exchanged -= abs(old_s) + abs(old_a)
            self._err -= self._ring_err[head]
        else:
            self._count += 1
        self._ring_v[head] = v
        self._ring_s[head] = s
        self._ring_act[head] = d_act
        self._ring_err[head] = err
        self._ring_verr[head] = v_err
        self._err += err
        self._sum_s += s
        self._released += d_act if d_act > 0.0 else 0.0
        self._absorbed += -d_act if d_act < 0.0 else 0.0
        self._exchanged += abs(s) + abs(d_act)
        self._head = (head + 1) % size

    def balance(self) -> float:
        """``V(t1) - V(t0) - supplied energy`` over the current window (J); 0 before 2 periods."""
        count = self._count
        if count < 2:
            return 0.0
        size = self._n + 1
        newest = (self._head - 1) % size
        oldest = (self._head - count) % size
        # midpoint storages span [t_old - h/2, t_new - h/2]; the supplied work of the slots
        # after the oldest spans [t_old, t_new]: shift by half a period at both ends.
        supplied = self._sum_s - 0.5 * (self._ring_s[oldest] + self._ring_s[newest])
        return self._ring_v[newest] - self._ring_v[oldest] - supplied

    def _storage_error(self) -> float:
        """Timing error bound of the two end storages the balance uses (J)."""
        count = self._count
        if count < 2:
            return 0.0
        size = self._n + 1
        return self._ring_verr[(self._head - 1) % size] + self._ring_verr[(self._head - count) % size]

    def tolerance(self) -> float:
        """J: the balance the classifier allows over the current window (beyond it: ACTIVE)."""
        return self.tol + self.rel_tol * self._exchanged + self._err + self._storage_error()

    def _classify(self) -> str:
        tol = self.tolerance()
        b = self.balance()
        if b > tol and 4 * self._count >= self._n:  # judge only on a quarter window or more
            return ACTIVE
        if self._released <= tol and self._absorbed > tol:
            return STRICTLY_DISSIPATIVE
        if b < -tol:
            return DISSIPATIVE
        if self._exchanged > tol:
            return CONSERVATIVE
        return PASSIVE


class LimitMonitor:
    """The physical quantities the supervisor's energy and power checks judge (J, W, s).

    * ``power_excess``: ``int (P_act - P_max)+ dt`` over the last ``window`` s -- what a power
      excursion above the limit delivered too much; a release lasts ~0.1 s, so a check on the
      time above the limit alone could never trip.
    * ``delivered``: the energy the load has received in the current excursion of ``P_act > 0``
      (from the first cycle of positive power to the next cycle without), and ``available``: the
      energy it could still receive when that excursion began, the spring's ``tau^2 / 2k`` plus
      the work the rendered field does on the way back (``ImpedanceLaw.potential``), plus what a
      moving reference puts in during it (``tau q*_dot``, where positive: tracking is work by
      design).  More delivered than was available means energy came from elsewhere: the actuator
      drove the load.

    Ring buffer preallocated; no per-cycle allocation.
    """

    __slots__ = ("_head", "_period", "_ring", "_sum", "available", "delivered", "power_max")

    def __init__(self, period: float, window: float, power_max: float) -> None:
        self._period = period
        self.power_max = power_max
        self._ring = [0.0] * max(1, round(window / period))
        self.reset()

    def reset(self) -> None:
        """No excursion in progress, an empty window."""
        self._head = 0
        self._sum = 0.0
        for i in range(len(self._ring)):
            self._ring[i] = 0.0
        self.delivered = 0.0
        self.available = 0.0

    @property
    def power_excess(self) -> float:
        """J above P_max over the window."""
        return self._sum

    def update(self, P_act: float, available_now: float, reference_power: float = 0.0) -> None:
        """One cycle: actuation power (W), the energy the load could receive now (J) and the
        power the reference's motion puts into the rendered spring (W, ``tau q*_dot``)."""
        h = self._period
        excess = (P_act - self.power_max) * h if P_act > self.power_max else 0.0
        ring, head = self._ring, self._head
        self._sum += excess - ring[head]
        ring[head] = excess
        self._head = (head + 1) % len(ring)
        if self._sum < 0.0:  # round-off
            self._sum = 0.0
        if P_act > 0.0:
            if self.delivered == 0.0:
                self.available = available_now
            self.delivered += P_act * h
            if reference_power > 0.0:
                self.available += reference_power * h
        else:
            self.delivered = 0.0
