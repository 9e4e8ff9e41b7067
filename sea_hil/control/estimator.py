"""State estimation from encoder counts: q, theta, tau = k (theta - q) and their rates.

Two estimators, ``estimator.kind``: ``kalman`` (the default, :mod:`sea_hil.control.kalman`: a
Kalman filter on the SEA model from both encoders and the commanded current) and ``difference``
(this module, :class:`DifferenceEstimator`, described below).  :func:`make_estimator` builds the
configured one; both give the same attributes and the memory the stability check perturbs.

Positions come straight from the unwrapped counts (``protocol.EncoderScale``: belt ratio and
resolution).  The spring torque is the paper's torque "sensor", ``tau = k (theta - q)``.

Velocities: a backward difference followed by a discrete first-order low-pass with cut-off
``estimator.velocity_cutoff`` (f_c, Hz), over the time ``dt`` between the two samples (the
control period ``h`` in lockstep; the measured interval in real time, where samples jitter)::

    v_raw[n] = (x[n] - x[n-1]) / dt
    v[n]     = v[n-1] + a (v_raw[n] - v[n-1]),      a = 1 - exp(-2 pi f_c dt)

Delay at low frequency (group delay): ``h/2`` from the backward difference plus
``h (1 - a) / a`` from the low-pass (:func:`velocity_delay`); at 200 Hz and the default cut-off
this is stated by ``sea-hil check-config``.

Higher derivatives (only with ``torque_loop.higher_derivatives``): the load acceleration and jerk
are the same difference + low-pass applied to the filtered velocity and acceleration. Each stage
adds ``h/2 + h (1 - a)/a`` of delay and multiplies the encoder quantisation noise by ~``a/h``.

Load acceleration for the torque loop's rate term (:attr:`StateEstimator.q_ddot_observed`): a
momentum observer of the torque acting on the load from outside (hand, contact, friction),
``M q_ddot = tau + tau_ext``, with bandwidth ``estimator.observer_bandwidth`` (K_O, 1/s)::

    S[n] = S[n-1] + dt (tau[n-1] + r[n-1]),     r[n] = K_O (M q_dot[n] - S[n])
    q_ddot = (tau[n] + r[n]) / M

``r`` follows ``tau_ext`` through a first-order lag of time constant 1/K_O; nothing is
differentiated twice, so the estimate is the measured spring torque over the inertia where the
load moves freely (``r`` ~ 0) and 0 where a hand holds it (``r`` ~ -tau).

A missing sample (``update(..., valid=False)``) is bridged: positions are extrapolated with the
last velocity, rates are held, the observer integrates its model.
"""

from __future__ import annotations

import math
from typing import Protocol

from sea_hil.config.model import EstimatorConfig, EstimatorKind, LoadAcceleration, RigConfig
from sea_hil.errors import ConfigError
from sea_hil.protocol.units import EncoderScale


class Estimator(Protocol):
    """What the controller and the stability check use of an estimator (SI units)."""

    q: float
    theta: float
    tau: float
    q_dot: float
    theta_dot: float
    tau_dot: float
    q_ddot: float
    q_dddot: float
    tau_ext: float

    @property
    def memory_names(self) -> tuple[str, ...]: ...
    def memory_in_use(self, kind: LoadAcceleration) -> tuple[int, ...]: ...
    def observer_states(self) -> tuple[str, ...]: ...
    def reset(self) -> None: ...
    def settle_samples(self) -> int: ...
    def load_acceleration(self, kind: LoadAcceleration) -> float: ...
    def update_counts(self, motor_counts: int, load_counts: int, valid: bool = True,
                      dt: float | None = None, tau_m: float = 0.0) -> None: ...
    def update(self, theta: float, q: float, valid: bool = True, dt: float | None = None,
               tau_m: float = 0.0) -> None: ...
    def memory(self) -> tuple[float, ...]: ...
    def set_memory(self, values: tuple[float, ...] | list[float]) -> None: ...
    def velocity_delay(self) -> float: ...


def make_estimator(rig: RigConfig, estimator: EstimatorConfig, higher_derivatives: bool,
                   load_acceleration: LoadAcceleration) -> Estimator:
    """The estimator ``estimator.kind`` names (``higher_derivatives``: the difference estimator's
    filtered acceleration and jerk; the Kalman filter has them from its model)."""
    if estimator.kind is EstimatorKind.KALMAN:
        if load_acceleration is LoadAcceleration.DIFFERENCE:
            raise ConfigError("controller.yaml", "torque_loop.load_acceleration", (
                "'difference' is the difference estimator's second difference; with estimator.kind "
                "'kalman' the load acceleration is the filter's model (use 'observer') or 'neglected'"))
        from sea_hil.control.kalman import KalmanEstimator

        return KalmanEstimator(rig, estimator)
    return DifferenceEstimator(rig, estimator, higher_derivatives)


def smoothing_factor(cutoff_hz: float, period: float) -> float:
    """``a = 1 - exp(-2 pi f_c h)`` of the discrete first-order low-pass (-)."""
    return 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * period)


def velocity_delay(cutoff_hz: float, period: float) -> float:
    """Low-frequency group delay (s) of backward difference + first-order low-pass."""
    a = smoothing_factor(cutoff_hz, period)
    return 0.5 * period + period * (1.0 - a) / a


class DifferenceEstimator:
    """q, theta (rad), tau (Nm), q_dot, theta_dot (rad/s), q_ddot (rad/s^2), q_dddot (rad/s^3)."""

    __slots__ = (
        "_M",
        "_a",
        "_bandwidth",
        "_cutoff",
        "_first",
        "_h",
        "_higher",
        "_k",
        "_ko",
        "_scale",
        "_w",
        "momentum_integral",
        "q",
        "q_dddot",
        "q_ddot",
        "q_dot",
        "tau",
        "tau_dot",
        "tau_ext",
        "theta",
        "theta_dot",
    )

    #: names of :meth:`memory`, in order (the linear stability model perturbs each)
    MEMORY = ("q", "theta", "q_dot", "theta_dot", "q_ddot", "q_dddot", "momentum_integral", "tau_ext")

    def __init__(self, rig: RigConfig, estimator: EstimatorConfig, higher_derivatives: bool) -> None:
        self._scale = EncoderScale.from_rig(rig)
        self._cutoff = estimator.velocity_cutoff
        self._bandwidth = estimator.observer_bandwidth
        self._h = rig.period
        self._k = rig.plant.spring_stiffness
        self._M = rig.plant.load_inertia
        self._a = smoothing_factor(estimator.velocity_cutoff, self._h)
        self._w = 2.0 * math.pi * estimator.velocity_cutoff  # rad/s
        self._ko = 2.0 * math.pi * estimator.observer_bandwidth  # 1/s
        self._higher = higher_derivatives
        self.reset()

    def reset(self) -> None:
        """Forget the history; the next sample initialises positions with zero rates."""
        self._first = True
        self.q = self.theta = self.tau = 0.0
        self.q_dot = self.theta_dot = self.tau_dot = 0.0
        self.q_ddot = self.q_dddot = 0.0
        self.momentum_integral = 0.0  # S, N m s
        self.tau_ext = 0.0  # r: estimated external torque on the load, Nm

    @property
    def q_ddot_observed(self) -> float:
        """Load acceleration (rad/s^2) from the momentum observer: ``(tau + tau_ext) / M``."""
        return (self.tau + self.tau_ext) / self._M

    def load_acceleration(self, kind: LoadAcceleration) -> float:
        """The load acceleration (rad/s^2) the torque loop uses (``torque_loop.load_acceleration``;
        ``difference`` needs the estimator built with higher derivatives)."""
        if kind is LoadAcceleration.OBSERVER:
            return self.q_ddot_observed
        if kind is LoadAcceleration.DIFFERENCE:
            return self.q_ddot
        return 0.0

    @property
    def memory_names(self) -> tuple[str, ...]:
        """Names of :meth:`memory`, in order."""
        return self.MEMORY

    def memory_in_use(self, kind: LoadAcceleration) -> tuple[int, ...]:
        """Indices of :data:`MEMORY` the control law depends on (the others are held constant)."""
        used = [0, 1, 2, 3]
        if self._higher:
            used += [4, 5]
        if kind is LoadAcceleration.OBSERVER:
            used += [6, 7]
        return tuple(used)

    def observer_states(self) -> tuple[str, ...]:
        """Names of the momentum observer's memory (the stability report's "observer" group)."""
        return ("momentum_integral", "tau_ext")

    def settle_samples(self) -> int:
        """Samples the momentum observer needs to settle (three of its time constants)."""
        return math.ceil(3.0 / (2.0 * math.pi * self._bandwidth * self._h))

    def velocity_delay(self) -> float:
        """s: the low-frequency group delay of the velocities (:func:`velocity_delay`)."""
        return velocity_delay(self._cutoff, self._h)

    def update_counts(self, motor_counts: int, load_counts: int, valid: bool = True,
                      dt: float | None = None, tau_m: float = 0.0) -> None:
        """One control period from unwrapped counts (ignored when ``valid`` is False)."""
        self.update(self._scale.theta(motor_counts), self._scale.q(load_counts), valid, dt)

    def update(self, theta: float, q: float, valid: bool = True, dt: float | None = None,
               tau_m: float = 0.0) -> None:
        """One control period from positions in rad; ``valid=False`` bridges (extrapolates).

        ``dt`` (s) is the time since the previous valid sample (default: one period); ``tau_m``
        (the previous command) is not used by this estimator.
        """
        h = self._h
        if not valid:
            if not self._first:
                self.momentum_integral += h * (self.tau + self.tau_ext)
                self.q += self.q_dot * h
                self.theta += self.theta_dot * h
                self.tau = self._k * (self.theta - self.q)
            return
        if self._first:
            self._first = False
            self.q, self.theta = q, theta
            self.tau = self._k * (theta - q)
            self.momentum_integral = self._M * self.q_dot
            return
        if dt is None or dt == h:
            a = self._a
        else:
            a = 1.0 - math.exp(-self._w * dt)
            h = dt
        q_dot = self.q_dot + a * ((q - self.q) / h - self.q_dot)
        theta_dot = self.theta_dot + a * ((theta - self.theta) / h - self.theta_dot)
        if self._higher:
            q_ddot = self.q_ddot + a * ((q_dot - self.q_dot) / h - self.q_ddot)
            self.q_dddot += a * ((q_ddot - self.q_ddot) / h - self.q_dddot)
            self.q_ddot = q_ddot
        self.momentum_integral += h * (self.tau + self.tau_ext)  # the previous sample's torques
        self.q, self.theta = q, theta
        self.q_dot, self.theta_dot = q_dot, theta_dot
        self.tau = self._k * (theta - q)
        self.tau_dot = self._k * (theta_dot - q_dot)
        self.tau_ext = self._ko * (self._M * q_dot - self.momentum_integral)

    def memory(self) -> tuple[float, ...]:
        """The estimator's memory, in the order of :data:`MEMORY`."""
        return (self.q, self.theta, self.q_dot, self.theta_dot, self.q_ddot, self.q_dddot,
                self.momentum_integral, self.tau_ext)

    def set_memory(self, values: tuple[float, ...] | list[float]) -> None:
        """Set the memory (as after a valid sample), in the order of :data:`MEMORY`; used by the
        linear stability model."""
        self._first = False
        (self.q, self.theta, self.q_dot, self.theta_dot, self.q_ddot, self.q_dddot,
         self.momentum_integral, self.tau_ext) = values
        self.tau = self._k * (self.theta - self.q)
        self.tau_dot = self._k * (self.theta_dot - self.q_dot)
