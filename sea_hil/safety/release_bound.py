"""The physical bound on released power at an unexpected release (pure, deterministic).

Scenario: a hand holds the load still (``q_dot = theta_dot = 0``) at a deflection whose spring
torque is ``tau0 = k (theta - q) > 0``; the motor holds it with ``tau_m = tau0``.  At ``t = 0``
the hand lets go.  The controller notices only after a reaction ``delay`` d: on ``[0, d]`` the
applied motor torque stays ``tau0``; from ``d`` on any controller may command any torque with
``|tau_m| <= torque_max``, applied through the amplifier's first-order current lag ``T``.
:func:`release_bound` returns a lower bound on the peak of the actuation power
``P_act = tau q_dot`` (W) that holds for *every* admissible control: no control law releases a
hold ``tau0`` more gently.

Model: eqs. (3)-(4) of the paper without friction and without external torque after release,
``B theta_dd = a - tau``, ``M q_dd = tau``, ``T a_dot = u - a`` (``a`` the applied, ``u`` the
commanded motor torque at the flywheel).  With ``w^2 = k (1/B + 1/M)`` and ``alpha = M/(M + B)``:

    tau_dd + w^2 tau = w^2 alpha a,    M q_dot = int tau dt,    P_act = tau q_dot.

Full braking ``u* = -torque_max`` from ``d`` on is the comparison trajectory.  For any admissible
``u >= u*`` the differences ``a - a*``, ``tau - tau*`` and ``q_dot - q_dot*`` are responses to
``u - u* >= 0`` through the kernels ``exp(-s/T)/T`` (>= 0), ``w alpha sin(w s)`` (>= 0 for
``s <= pi/w``) and ``alpha (1 - cos(w s)) / M`` (>= 0 always).  So for about half a period
after ``d`` both factors of ``P_act`` are at least those under full braking, and where those are
positive (before the spring torque first reaches 0, the *null*) ``P_act >= P*``: at the peak of
``P*`` every control has at least that power.  ``ReleaseBound.proven``: the null falls inside
the window where the composite kernel from command to ``tau`` is >= 0 (``pi/w`` without lag,
longer with it; :func:`_comparison_window`), or within the delay.  Without lag that always holds
(from ``tau(d) >= 0`` full braking nulls ``tau`` within half a period); with a lag it held in every
case tried up to the configuration's 0.1 s and fails only for lags of seconds.  The same argument
makes ``null_time`` the earliest possible null and ``energy_to_load`` (the load's kinetic energy
``M q_dot^2 / 2`` at the null; ``P_act = d/dt (M q_dot^2 / 2)``) the least energy any control
lets into the load before the spring torque first vanishes.

The bound is the least achievable peak only if, after the peak, some control keeps
``P_act <= peak`` for ever.  Full braking *until the null* is not that control in general: the
flywheel then runs backwards fast, the spring overshoots to a large negative torque, and with a
short delay it reverses the load, whose power ``tau q_dot`` (both negative) is then positive again
(shipped rig, 0.219 Nm, d = 0: 0.35 W after the null against a 0.29 W peak, whatever follows).
Braking fully until the peak and then partly avoids it; tests/test_release_bound.py finds such a
continuation numerically (ending at rest torque-free) with the same peak for the shipped rig.

Friction is left out on purpose, and it does not only help: motor-side friction opposes the
flywheel while it is driven backwards and so lowers the braking authority (derate ``torque_max``
by the motor's Coulomb friction to cover it), load friction lowers ``q_dot`` but keeps the
deflection up.  With the shipped rig's friction, full braking peaks about 1 % lower than without.

Closed form per phase (cos, sin, exp), the peak and the null refined by Brent's method: a call
takes well under a millisecond.  docs/controller.md ("The physical bound on released power")
derives it.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import TypeVar

import numpy as np

from sea_hil.config.model import RigConfig
from sea_hil.numerics import brentq

Array = TypeVar("Array", float, np.ndarray)

_GRID = 1024  # grid points per phase before the peak and the null are refined


@dataclass(frozen=True)
class ReleaseModel:
    """The two-mass spring of eqs. (3)-(4), frictionless, with a bounded, lagged motor torque.

    SI: ``load_inertia`` M and ``motor_inertia`` B in kg m^2 (B at the flywheel), ``stiffness`` k
    in Nm/rad, ``torque_max`` (Nm) the largest motor torque at the flywheel, ``current_lag`` T (s)
    the first-order lag between commanded and applied torque (0 = none).
    """

    load_inertia: float
    motor_inertia: float
    stiffness: float
    torque_max: float
    current_lag: float = 0.0

    def __post_init__(self) -> None:
        for name in ("load_inertia", "motor_inertia", "stiffness", "torque_max"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"ReleaseModel.{name} must be finite and > 0, not {value!r}")
        if not (math.isfinite(self.current_lag) and self.current_lag >= 0.0):
            raise ValueError(f"ReleaseModel.current_lag must be finite and >= 0, not {self.current_lag!r}")

    @classmethod
    def from_rig(cls, rig: RigConfig, current_lag: bool = True) -> ReleaseModel:
        """The rig's plant; ``torque_max = current_limit * torque_constant * belt_ratio``.

        ``current_lag=False`` leaves the amplifier's current lag out (an instantaneous torque).
        """
        plant, amp = rig.plant, rig.amplifier
        return cls(load_inertia=plant.load_inertia, motor_inertia=plant.motor_inertia,
                   stiffness=plant.spring_stiffness,
                   torque_max=amp.current_limit * amp.torque_constant * plant.belt_ratio,
                   current_lag=amp.current_time_constant if current_lag else 0.0)

    @property
    def omega(self) -> float:
        """``w = sqrt(k (1/B + 1/M))`` (rad/s), the two-mass spring's natural frequency."""
        return math.sqrt(self.stiffness * (1.0 / self.motor_inertia + 1.0 / self.load_inertia))


@dataclass(frozen=True)
class ReleaseBound:
    """The lower bound on the released power, with the full-braking trajectory's landmarks."""

    peak_power: float  #: W, no admissible control has a lower peak of P_act = tau q_dot
    peak_time: float  #: s after release at which full braking (u = -torque_max from d) has it
    null_time: float  #: s after release at which tau first reaches 0 under full braking
    energy_to_load: float  #: J delivered to the load until null_time (its kinetic energy there)
    proven: bool  #: the comparison proof covers [d, null_time] (else: only the full-braking values)


class _Trajectory:
    """Hold ``tau0`` on [0, d], then command ``-torque_max``: tau, tau_dot, q_dot in closed form.

    ``start`` (tau, tau_dot, q_dot, applied motor torque at t = d) replaces the held release's state
    at the end of the delay (:func:`push_peak`: a spring that kept pushing a moving load)."""

    def __init__(self, model: ReleaseModel, tau0: float, delay: float,
                 start: tuple[float, float, float, float] | None = None) -> None:
        M, T = model.load_inertia, model.current_lag
        w = model.omega
        alpha = M / (M + model.motor_inertia)
        self.w, self.alpha, self.beta, self.M, self.T = w, alpha, 1.0 - alpha, M, T
        self.tau0, self.d, self.tm = tau0, delay, model.torque_max
        # state at t = d, from the free phase
        if start is None:
            self.tau_d, self.taud_d, self.qd_d = (float(v) for v in self.free(delay))
            a_d = tau0
        else:
            self.tau_d, self.taud_d, self.qd_d, a_d = start
        # bang-bang phase, s = t - d: a(s) = -tm + (a_d + tm) exp(-s/T);
        # tau(s) = -alpha tm + A exp(-s/T) + C cos(ws) + D sin(ws)
        wt2 = (w * T) ** 2
        self.A = alpha * (a_d + self.tm) * wt2 / (1.0 + wt2)
        a_over_t = alpha * (a_d + self.tm) * w * w * T / (1.0 + wt2)  # A / T, finite at T = 0
        self.C = self.tau_d + alpha * self.tm - self.A
        self.D = (self.taud_d + a_over_t) / w
        self.a_over_t = a_over_t

    def free(self, t: Array) -> tuple[Array, Array, Array]:
        """tau (Nm), tau_dot (Nm/s), q_dot (rad/s) on [0, d] (motor torque held at tau0)."""
        w, a, b, tau0 = self.w, self.alpha, self.beta, self.tau0
        wt = w * t
        return (tau0 * (a + b * np.cos(wt)), -tau0 * b * w * np.sin(wt),
                tau0 / self.M * (a * t + b * np.sin(wt) / w))

    def braked(self, s: Array) -> tuple[Array, Array, Array]:
        """tau, tau_dot, q_dot at s = t - d >= 0 under the command -torque_max."""
        w, T = self.w, self.T
        ws = w * s
        c, sn = np.cos(ws), np.sin(ws)
        e = np.exp(-s / T) if T > 0.0 else 0.0 * s
        lag_int = self.A * T * (1.0 - e)  # int_0^s A exp(-r/T) dr
        tau = -self.alpha * self.tm + self.A * e + self.C * c + self.D * sn
        tau_dot = -self.a_over_t * e - self.C * w * sn + self.D * w * c
        q_dot = self.qd_d + (-self.alpha * self.tm * s + lag_int + self.C * sn / w
                             + self.D * (1.0 - c) / w) / self.M
        return tau, tau_dot, q_dot

    def at(self, t: float) -> tuple[float, float, float]:
        """tau, tau_dot, q_dot at time t (s after release)."""
        x = self.free(t) if t <= self.d else self.braked(t - self.d)
        return float(x[0]), float(x[1]), float(x[2])

    def power(self, t: float) -> float:
        tau, _, q_dot = self.at(t)
        return tau * q_dot

    def power_rate(self, t: float) -> float:
        """dP/dt = tau_dot q_dot + tau^2 / M."""
        tau, tau_dot, q_dot = self.at(t)
        return tau_dot * q_dot + tau * tau / self.M


def _first_zero(traj: _Trajectory, t: np.ndarray, tau: np.ndarray) -> float | None:
    """The first time on the grid t where tau crosses 0 (refined), or None."""
    idx = np.flatnonzero(tau <= 0.0)
    if idx.size == 0:
        return None
    i = int(idx[0])
    if i == 0 or tau[i] == 0.0:
        return float(t[i])
    return float(brentq(lambda x: traj.at(x)[0], float(t[i - 1]), float(t[i]), xtol=1e-15, rtol=1e-13))


def _comparison_window(w: float, lag: float) -> float:
    """How long (s) the response of tau to a command increase stays >= 0: pi/w without lag.

    The kernel from command to spring torque is ``w alpha int_0^s exp(-r/T)/T sin(w (s - r)) dr``,
    of the sign of ``sin(w s) / (w T) - cos(w s) + exp(-s/T)``: its first zero lies in
    ``(pi/w, 2 pi/w)``.
    """
    if lag == 0.0:
        return math.pi / w
    wt = w * lag

    def sign(s: float) -> float:
        return math.sin(w * s) / wt - math.cos(w * s) + math.exp(-s / lag)

    return float(brentq(sign, math.pi / w, 2.0 * math.pi / w, xtol=1e-12))


def release_bound(model: ReleaseModel, hold_torque: float, delay: float) -> ReleaseBound:
    """The least peak of ``P_act = tau q_dot`` (W) any control can have after releasing a hold.

    ``hold_torque`` (Nm): the spring torque tau0 held at release (its sign does not matter, the
    problem is symmetric); ``|hold_torque| <= model.torque_max`` (the motor holds it).
    ``delay`` (s, >= 0): reaction delay during which the applied motor torque stays tau0.
    """
    tau0 = abs(float(hold_torque))
    delay = float(delay)
    if not math.isfinite(tau0) or tau0 > model.torque_max * (1.0 + 1e-12):
        raise ValueError(f"hold torque {hold_torque!r} Nm exceeds what the motor can hold "
                         f"({model.torque_max:g} Nm)")
    if not (math.isfinite(delay) and delay >= 0.0):
        raise ValueError(f"delay must be finite and >= 0, not {delay!r}")
    if tau0 == 0.0:
        return ReleaseBound(0.0, 0.0, 0.0, 0.0, True)
    traj = _Trajectory(model, tau0, delay)
    w = traj.w
    period = 2.0 * math.pi / w

    # grid of the free phase [0, d] and of the braked phase up to its first null
    ts: list[np.ndarray] = []
    taus: list[np.ndarray] = []
    qds: list[np.ndarray] = []
    null: float | None = None
    if delay > 0.0:
        n = max(_GRID, int(128 * delay / period))
        t1 = np.linspace(0.0, delay, n)
        tau1, _, qd1 = traj.free(t1)
        null = _first_zero(traj, t1, tau1)
        ts.append(t1)
        taus.append(tau1)
        qds.append(qd1)
    if null is None:
        horizon = period + 40.0 * model.current_lag  # the braked tau crosses 0 within this
        s = np.linspace(0.0, horizon, 2 * _GRID)
        null = _first_zero(traj, s + delay, traj.braked(s)[0])
        if null is None:  # pragma: no cover - the braked equilibrium is negative, tau must cross
            raise RuntimeError("the spring torque did not reach 0 under full braking")
        s = np.linspace(0.0, null - delay, _GRID)  # the peak lies between d and the null
        tau2, _, qd2 = traj.braked(s)
        ts.append(s + delay)
        taus.append(tau2)
        qds.append(qd2)
    t = np.concatenate(ts)
    p = np.concatenate(taus) * np.concatenate(qds)
    keep = t <= null
    t, p = t[keep], p[keep]

    # refine the three largest local maxima of the grid: the root of dP/dt between the neighbours
    best_p, best_t = 0.0, 0.0
    padded = np.concatenate(([-np.inf], p, [-np.inf]))
    local = np.flatnonzero((p >= padded[:-2]) & (p >= padded[2:]))
    for i in (int(j) for j in local[np.argsort(p[local])[::-1][:3]]):
        lo, hi = float(t[max(i - 1, 0)]), float(t[min(i + 1, len(t) - 1)])
        candidates = [float(t[i])]
        if delay > 0.0 and lo < delay < hi:  # the phase boundary may be the maximum
            candidates.append(delay)
            segments = [(lo, delay), (delay, hi)]
        else:
            segments = [(lo, hi)]
        for a, b in segments:
            if b > a and traj.power_rate(a) > 0.0 > traj.power_rate(b):
                candidates.append(float(brentq(traj.power_rate, a, b, xtol=1e-15, rtol=1e-13)))
        for c in candidates:
            pc = traj.power(c)
            if pc > best_p:
                best_p, best_t = pc, c

    q_dot_null = traj.at(null)[2]
    proven = null <= delay or null - delay <= _comparison_window(w, model.current_lag)
    return ReleaseBound(peak_power=best_p, peak_time=best_t, null_time=null,
                        energy_to_load=0.5 * model.load_inertia * q_dot_null * q_dot_null, proven=proven)


@functools.lru_cache(maxsize=1024)
def largest_feasible_hold(model: ReleaseModel, power_max: float, delay: float) -> float:
    """The largest hold torque (Nm) whose :func:`release_bound` peak is ``<= power_max`` (W).

    Any larger hold cannot be released within ``power_max`` by any controller with this reaction
    ``delay`` (s).  ``model.torque_max`` if even that hold stays within it.  Brent's method on the
    hold (the bound increases with it).
    """
    if not (math.isfinite(power_max) and power_max >= 0.0):
        raise ValueError(f"power_max must be finite and >= 0, not {power_max!r}")
    if power_max == 0.0:
        return 0.0
    top = model.torque_max
    if release_bound(model, top, delay).peak_power <= power_max:
        return top
    return float(brentq(lambda h: release_bound(model, h, delay).peak_power - power_max, 0.0, top,
                        xtol=1e-12, rtol=1e-12))


#: samples per natural period of the two-mass spring when the torque-off peak is searched
_TORQUE_OFF_SAMPLES = 96


def torque_off_power(model: ReleaseModel, tau: float, q_dot: float, theta_dot: float, tau_m: float,
                     t: Array) -> Array:
    """``P_act = tau q_dot`` (W) at times ``t`` (s) after the amplifier is disabled (category 0).

    From the state ``tau`` (Nm, spring torque), ``q_dot``, ``theta_dot`` (rad/s) and the motor
    torque ``tau_m`` (Nm at the flywheel) acting at that moment, the applied torque decays through
    the current lag, ``a = tau_m exp(-t / T)`` (at once without a lag), and the two-mass spring of
    eqs. (3)-(4) runs free, frictionless, with no external torque: ``tau_dd + w^2 tau = (k / B) a``,
    ``M q_dd = tau``.  Closed form (cos, sin, exp).
    """
    k, B, M, T = model.stiffness, model.motor_inertia, model.load_inertia, model.current_lag
    w = model.omega
    rate0 = k * (theta_dot - q_dot)  # tau_dot at t = 0
    if T > 0.0:
        C = k / B * tau_m / (w * w + 1.0 / (T * T))  # particular solution C exp(-t / T)
        decay = np.exp(-t / T) if isinstance(t, np.ndarray) else math.exp(-t / T)
        lag_integral = C * T * (1.0 - decay)
    else:
        C, decay, lag_integral = 0.0, 0.0, 0.0
    A = tau - C
    S = (rate0 + (C / T if T > 0.0 else 0.0)) / w
    wt = w * t
    cos, sin = (np.cos(wt), np.sin(wt)) if isinstance(t, np.ndarray) else (math.cos(wt), math.sin(wt))
    spring = A * cos + S * sin + C * decay
    load_speed = q_dot + (lag_integral + A / w * sin + S / w * (1.0 - cos)) / M
    return spring * load_speed


def torque_off_peak(model: ReleaseModel, tau: float, q_dot: float, theta_dot: float, tau_m: float) -> float:
    """The largest ``P_act`` (W) a category-0 stop (torque off at once) releases from this state.

    :func:`torque_off_power` over one natural period after the current has decayed (the free
    motion is then periodic: its peak repeats), sampled at :data:`_TORQUE_OFF_SAMPLES` points per
    period; friction, left out, only lowers it.  Cheap enough for every cycle of a controlled stop
    (plain floats, no array).
    """
    period = 2.0 * math.pi / model.omega
    span = period + 5.0 * model.current_lag
    n = max(_TORQUE_OFF_SAMPLES, math.ceil(_TORQUE_OFF_SAMPLES * span / period))
    peak = 0.0
    for i in range(n + 1):
        p = torque_off_power(model, tau, q_dot, theta_dot, tau_m, span * i / n)
        if p > peak:
            peak = p
    return peak


def torque_off_within(model: ReleaseModel, tau: float, q_dot: float, theta_dot: float, tau_m: float,
                      power: float) -> bool:
    """Whether a torque-off from this state releases at most ``power`` (W): :func:`torque_off_peak`,
    decided first by a closed-form upper bound (the spring's and the load speed's amplitudes) and
    the power right now, so the sampled search runs only near the limit."""
    k, B, M, T = model.stiffness, model.motor_inertia, model.load_inertia, model.current_lag
    w = model.omega
    if tau * q_dot > power:
        return False
    C = k / B * tau_m / (w * w + 1.0 / (T * T)) if T > 0.0 else 0.0
    A = tau - C
    S = (k * (theta_dot - q_dot) + (C / T if T > 0.0 else 0.0)) / w
    amplitude = math.hypot(A, S)
    spring_max = amplitude + abs(C)
    speed_max = abs(q_dot) + (abs(C) * T + 2.0 * amplitude / w) / M
    if spring_max * speed_max <= power:
        return True
    return torque_off_peak(model, tau, q_dot, theta_dot, tau_m) <= power


def push_peak(model: ReleaseModel, tau0: float, speed: float, delay: float) -> float:
    """The least peak of ``P_act`` (W) with which any control can end a push (pure, closed form).

    A spring torque ``tau0 > 0`` (Nm) pushes a free load moving at ``speed >= 0`` (rad/s) the same
    way, and keeps pushing for the reaction ``delay`` (s: the controller holds tau0, so the load
    gains ``tau0 d / M``), after which full braking (``-torque_max`` through the current lag) nulls
    the spring as fast as the motor can: the peak of ``tau q_dot`` until the null, sampled finely.
    The comparison argument of :func:`release_bound` makes it a bound on any control from ``d`` on.
    """
    tau0, v = abs(tau0), abs(speed)
    if tau0 == 0.0:
        return 0.0
    M, B = model.load_inertia, model.motor_inertia
    start = (tau0, 0.0, v + tau0 * delay / M, tau0 * (1.0 + B / M))
    traj = _Trajectory(model, tau0, delay, start)
    horizon = 2.0 * math.pi / traj.w + 40.0 * model.current_lag
    s = np.linspace(0.0, horizon, 4 * _GRID)
    tau, _, q_dot = traj.braked(s)
    null = np.flatnonzero(tau <= 0.0)
    end = int(null[0]) if null.size else len(s)
    return float(max(start[0] * start[2], float(np.max(tau[:end] * q_dot[:end])) if end else 0.0))


def push_horizon(model: ReleaseModel, tau0: float, delay: float) -> float:
    """s such that ``tau0 (v + tau0 H / M)`` is :func:`push_peak` from rest (v = 0): the horizon of the
    energy filter's power rule that makes it the physical bound at the hold ``tau0`` (longer than
    ``delay`` by what the spring takes to be nulled).  It shrinks as the load moves faster and the
    spring torque is smaller, so the hold cap's value covers every push below it."""
    if tau0 <= 0.0:
        return delay
    return push_peak(model, tau0, 0.0, delay) * model.load_inertia / (tau0 * tau0)
