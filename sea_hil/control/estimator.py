"""State estimation from encoder counts: q, theta, tau = k (theta - q) and their rates.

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

A missing sample (``update(..., valid=False)``) is bridged: positions are extrapolated with the
last velocity, rates are held.
"""

from __future__ import annotations

import math

from sea_hil.config.model import EstimatorConfig, RigConfig
from sea_hil.protocol.units import EncoderScale


def smoothing_factor(cutoff_hz: float, period: float) -> float:
    """``a = 1 - exp(-2 pi f_c h)`` of the discrete first-order low-pass (-)."""
    return 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * period)


def velocity_delay(cutoff_hz: float, period: float) -> float:
    """Low-frequency group delay (s) of backward difference + first-order low-pass."""
    a = smoothing_factor(cutoff_hz, period)
    return 0.5 * period + period * (1.0 - a) / a


class StateEstimator:
    """q, theta (rad), tau (Nm), q_dot, theta_dot (rad/s), q_ddot (rad/s^2), q_dddot (rad/s^3)."""

    __slots__ = (
        "_a",
        "_first",
        "_h",
        "_higher",
        "_k",
        "_scale",
        "_w",
        "q",
        "q_dddot",
        "q_ddot",
        "q_dot",
        "tau",
        "tau_dot",
        "theta",
        "theta_dot",
    )

    def __init__(self, rig: RigConfig, estimator: EstimatorConfig, higher_derivatives: bool) -> None:
        self._scale = EncoderScale.from_rig(rig)
        self._h = rig.period
        self._k = rig.plant.spring_stiffness
        self._a = smoothing_factor(estimator.velocity_cutoff, self._h)
        self._w = 2.0 * math.pi * estimator.velocity_cutoff  # rad/s
        self._higher = higher_derivatives
        self.reset()

    def reset(self) -> None:
        """Forget the history; the next sample initialises positions with zero rates."""
        self._first = True
        self.q = self.theta = self.tau = 0.0
        self.q_dot = self.theta_dot = self.tau_dot = 0.0
        self.q_ddot = self.q_dddot = 0.0

    def update_counts(self, motor_counts: int, load_counts: int, valid: bool = True,
                      dt: float | None = None) -> None:
        """One control period from unwrapped counts (ignored when ``valid`` is False)."""
        self.update(self._scale.theta(motor_counts), self._scale.q(load_counts), valid, dt)

    def update(self, theta: float, q: float, valid: bool = True, dt: float | None = None) -> None:
        """One control period from positions in rad; ``valid=False`` bridges (extrapolates).

        ``dt`` (s) is the time since the previous valid sample (default: one period).
        """
        h = self._h
        if not valid:
            if not self._first:
                self.q += self.q_dot * h
                self.theta += self.theta_dot * h
                self.tau = self._k * (self.theta - self.q)
            return
        if self._first:
            self._first = False
            self.q, self.theta = q, theta
            self.tau = self._k * (theta - q)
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
        self.q, self.theta = q, theta
        self.q_dot, self.theta_dot = q_dot, theta_dot
        self.tau = self._k * (theta - q)
        self.tau_dot = self._k * (theta_dot - q_dot)

    def state(self) -> tuple[float, float, float, float, float, float]:
        """(q, theta, q_dot, theta_dot, q_ddot, q_dddot): the estimator's memory."""
        return self.q, self.theta, self.q_dot, self.theta_dot, self.q_ddot, self.q_dddot

    def set_state(self, q: float, theta: float, q_dot: float, theta_dot: float,
                  q_ddot: float = 0.0, q_dddot: float = 0.0) -> None:
        """Set the memory (as after a valid sample); used by the linear stability model."""
        self._first = False
        self.q, self.theta, self.q_dot, self.theta_dot = q, theta, q_dot, theta_dot
        self.q_ddot, self.q_dddot = q_ddot, q_dddot
        self.tau = self._k * (theta - q)
        self.tau_dot = self._k * (theta_dot - q_dot)
