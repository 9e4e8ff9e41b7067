"""A steady-state Kalman filter on the SEA model, from both encoders and the commanded current.

State (SI: rad, rad/s, A, Nm)::

    x = [theta, theta_dot, q, q_dot, (i), d_m, d_l]

eqs. (3)-(4) with the rig's viscous friction and its current loop (:func:`sea_hil.model.linear_model`,
the state ``i`` only with ``amplifier.current_time_constant`` > 0), and two slowly varying torques
the model does not know, each a random walk: ``d_m`` on the flywheel (Coulomb friction, a torque
constant that is off) and ``d_l`` on the load (a hand, a contact, friction)::

    B theta_dd = r Kt i - k (theta - q) - b_m theta_dot + d_m + w_m
    M q_dd     = k (theta - q) - b_l q_dot + d_l + w_l
    d_m' = v_m,  d_l' = v_l

with white torques ``w_m``, ``w_l`` (``estimator.kalman.motor_torque_noise``,
``load_torque_noise``, Nm/sqrt(Hz)) and white rates ``v_m``, ``v_l`` (``motor_disturbance_rate``,
``load_disturbance_rate``, Nm/(s sqrt(Hz))).  The input is the current commanded in the previous
cycle (held over the period, zero-order hold); the measurements are the two encoder positions,
with the variance of their quantisation, ``(1/12 + noise_counts^2)`` counts^2 (uniform rounding plus
``rig.encoders.noise_counts``).  Discretised exactly for the control period (Van Loan for the
noise), the gain is the steady state of the Riccati equation (:func:`steady_state_gain`, a
structured doubling algorithm): a linear, time-invariant filter, so the closed-loop stability
check (:mod:`sea_hil.control.stability`) reads it off this code like the difference estimator.

What it gives the controller (:class:`KalmanEstimator`): the measured positions as they are (the
spring torque ``tau = k (theta - q)`` stays the paper's torque sensor, and the release reflex sees
the load's first count at once), the filtered rates ``q_dot``, ``theta_dot``, ``tau_dot`` (no
differentiated count steps: the torque loop's rate terms no longer chatter), the load's external
torque ``tau_ext = d_l`` and its acceleration ``q_dd`` from the model.  A sample that did not arrive
(``valid=False``) is bridged by the prediction alone; a sample interval other than the period
(real time) is predicted over whole periods plus a first-order correction for the rest.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from sea_hil.config.model import EstimatorConfig, LoadAcceleration, RigConfig
from sea_hil.model import linear_model, zero_order_hold
from sea_hil.numerics import expm
from sea_hil.protocol.units import EncoderScale

#: doubling steps of the Riccati solver at most (it converges quadratically: ~20-40 are used)
MAX_DOUBLINGS = 200


@dataclass(frozen=True, slots=True, eq=False)
class KalmanModel:
    """The filter's discrete model and gain for one rig, estimator and period."""

    phi: np.ndarray  # n x n, state transition over a period
    gamma: np.ndarray  # n, per A of commanded current
    A: np.ndarray  # n x n, continuous (for a first-order correction of an off-period interval)
    b: np.ndarray  # n, continuous input column
    gain: np.ndarray  # n x 2, steady-state Kalman gain on the innovation [theta, q]
    names: tuple[str, ...]  # the state's names
    current: bool  # the state includes the current loop


def _van_loan(A: np.ndarray, Qc: np.ndarray, h: float) -> np.ndarray:
    """Discrete process-noise covariance of x' = A x + w, E[w w^T] = Qc delta (Van Loan)."""
    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A * h
    M[:n, n:] = Qc * h
    M[n:, n:] = A.T * h
    E = expm(M)
    phi = E[n:, n:].T
    Qd = phi @ E[:n, n:]
    return 0.5 * (Qd + Qd.T)


def steady_state_gain(phi: np.ndarray, C: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Kalman gain ``L = P C^T (C P C^T + R)^-1`` of the steady-state prior covariance ``P`` of
    ``P = phi P phi^T - phi P C^T (C P C^T + R)^-1 C P phi^T + Q`` (structured doubling)."""
    n = phi.shape[0]
    eye = np.eye(n)
    A = phi.T.copy()
    G = C.T @ np.linalg.solve(R, C)
    H = Q.copy()
    for _ in range(MAX_DOUBLINGS):
        W = np.linalg.solve(eye + G @ H, eye)
        A_next = A @ W @ A
        G_next = G + A @ W @ G @ A.T
        H_next = H + A.T @ H @ W @ A
        done = np.linalg.norm(H_next - H) <= 1e-13 * max(1.0, float(np.linalg.norm(H_next)))
        A, G, H = A_next, 0.5 * (G_next + G_next.T), 0.5 * (H_next + H_next.T)
        if done:
            break
    else:
        raise ArithmeticError("the Kalman filter's Riccati equation did not converge")
    P = H
    return P @ C.T @ np.linalg.inv(C @ P @ C.T + R)


@functools.lru_cache(maxsize=64)
def kalman_model(rig: RigConfig, estimator: EstimatorConfig) -> KalmanModel:
    """The filter for ``rig`` at its control period (memoised per configuration)."""
    p, kal = rig.plant, estimator.kalman
    h = rig.period
    A5, Bu = linear_model(rig, p.friction.motor_viscous, p.friction.load_viscous)
    current = rig.amplifier.current_time_constant > 0.0
    nx = 5 if current else 4
    n = nx + 2
    A = np.zeros((n, n))
    A[:nx, :nx] = A5[:nx, :nx]
    A[1, nx] = 1.0 / p.motor_inertia  # d_m on the flywheel
    A[3, nx + 1] = 1.0 / p.load_inertia  # d_l on the load
    b = np.zeros(n)
    b[:nx] = Bu[:nx, 0]
    Qc = np.zeros((n, n))
    Qc[1, 1] = (kal.motor_torque_noise / p.motor_inertia) ** 2
    Qc[3, 3] = (kal.load_torque_noise / p.load_inertia) ** 2
    Qc[nx, nx] = kal.motor_disturbance_rate ** 2
    Qc[nx + 1, nx + 1] = kal.load_disturbance_rate ** 2
    phi, gamma = zero_order_hold(A, b, h)
    Qd = _van_loan(A, Qc, h)
    scale = EncoderScale.from_rig(rig)
    spread = 1.0 / 12.0 + rig.encoders.noise_counts ** 2  # counts^2 per sample
    R = np.diag([spread * scale.rad_per_motor_count ** 2, spread * scale.rad_per_load_count ** 2])
    C = np.zeros((2, n))
    C[0, 0] = C[1, 2] = 1.0
    gain = steady_state_gain(phi, C, Qd, R)
    names = ("theta_hat", "theta_dot", "q_hat", "q_dot", *(("current",) if current else ()),
             "motor_disturbance", "tau_ext")
    for m in (phi, gamma, A, b, gain):
        m.setflags(write=False)
    return KalmanModel(phi, gamma, A, b, gain, names, current)


class KalmanEstimator:
    """q, theta (rad, measured), tau (Nm, measured), q_dot, theta_dot (rad/s), tau_dot (Nm/s),
    q_ddot (rad/s^2), q_dddot (rad/s^3), tau_ext (Nm) from the filter (module docstring)."""

    __slots__ = ("_M", "_amps_per_nm", "_b_l", "_first", "_h", "_k", "_model", "_nx", "_scale", "_x",
                 "q", "q_dddot", "q_ddot", "q_dot", "tau", "tau_dot", "tau_ext", "theta", "theta_dot")

    def __init__(self, rig: RigConfig, estimator: EstimatorConfig) -> None:
        self._model = kalman_model(rig, estimator)
        self._nx = 5 if self._model.current else 4
        self._scale = EncoderScale.from_rig(rig)
        self._h = rig.period
        self._k = rig.plant.spring_stiffness
        self._M = rig.plant.load_inertia
        self._b_l = rig.plant.friction.load_viscous
        self._amps_per_nm = 1.0 / (rig.plant.belt_ratio * rig.amplifier.torque_constant)
        self.reset()

    @property
    def memory_names(self) -> tuple[str, ...]:
        """Names of :meth:`memory`, in order: the measured positions, then the filter's state."""
        return ("q", "theta", *self._model.names)

    def memory_in_use(self, kind: LoadAcceleration) -> tuple[int, ...]:
        """Indices of :meth:`memory` the control law depends on: all of them."""
        return tuple(range(len(self.memory_names)))

    def observer_states(self) -> tuple[str, ...]:
        """Names of the disturbance states (the stability report's "observer" group)."""
        return ("motor_disturbance", "tau_ext")

    def reset(self) -> None:
        """Forget the history; the next sample initialises positions with zero rates."""
        self._first = True
        self._x = np.zeros(len(self._model.names))
        self.q = self.theta = self.tau = 0.0
        self.q_dot = self.theta_dot = self.tau_dot = 0.0
        self.q_ddot = self.q_dddot = 0.0
        self.tau_ext = 0.0

    def settle_samples(self) -> int:
        """Samples until the slowest error mode of the filter has decayed by e^-5 (to < 1 %)."""
        return _settle_samples(self._model)

    def load_acceleration(self, kind: LoadAcceleration) -> float:
        """The load acceleration (rad/s^2) the torque loop uses: the model's (0 when neglected)."""
        return 0.0 if kind is LoadAcceleration.NEGLECTED else self.q_ddot

    def update_counts(self, motor_counts: int, load_counts: int, valid: bool = True,
                      dt: float | None = None, tau_m: float = 0.0) -> None:
        """One control period from unwrapped counts (bridged when ``valid`` is False); ``tau_m``
        (Nm at the flywheel) is the command of the previous cycle."""
        self.update(self._scale.theta(motor_counts), self._scale.q(load_counts), valid, dt, tau_m)

    def update(self, theta: float, q: float, valid: bool = True, dt: float | None = None,
               tau_m: float = 0.0) -> None:
        """One control period from positions in rad (``dt``: s since the previous valid sample,
        default one period); ``valid=False`` predicts only."""
        model = self._model
        if self._first:
            if not valid:
                return
            self._first = False
            x = self._x
            x[:] = 0.0
            x[0], x[2] = theta, q
            self.theta, self.q = theta, q
            self._outputs()
            return
        u = tau_m * self._amps_per_nm
        x = model.phi @ self._x + model.gamma * u
        if dt is not None and dt != self._h:
            x = self._predict_rest(x, u, dt)
        if valid:
            x = x + model.gain @ np.array([theta - x[0], q - x[2]])
            self.theta, self.q = theta, q
        else:
            self.theta += self.theta_dot * self._h
            self.q += self.q_dot * self._h
        self._x = x
        self._outputs()

    def _predict_rest(self, x: np.ndarray, u: float, dt: float) -> np.ndarray:
        """``x`` (predicted over one period) carried on to ``dt``: whole periods exactly, the
        remainder to first order."""
        model = self._model
        periods = max(1, round(dt / self._h))
        for _ in range(periods - 1):
            x = model.phi @ x + model.gamma * u
        rest = dt - periods * self._h
        return x + (model.A @ x + model.b * u) * rest

    def _outputs(self) -> None:
        x, nx, k, M = self._x, self._nx, self._k, self._M
        self.theta_dot, self.q_dot = float(x[1]), float(x[3])
        self.tau = k * (self.theta - self.q)
        self.tau_dot = k * (self.theta_dot - self.q_dot)
        self.tau_ext = float(x[nx + 1])
        self.q_ddot = (k * (float(x[0]) - float(x[2])) - self._b_l * self.q_dot + self.tau_ext) / M
        self.q_dddot = (self.tau_dot - self._b_l * self.q_ddot) / M

    def memory(self) -> tuple[float, ...]:
        """The estimator's memory, in the order of :attr:`memory_names`."""
        return (self.q, self.theta, *(float(v) for v in self._x))

    def set_memory(self, values: tuple[float, ...] | list[float]) -> None:
        """Set the memory (as after a valid sample); used by the linear stability model."""
        self._first = False
        self.q, self.theta = values[0], values[1]
        self._x = np.array(values[2:], dtype=float)
        self._outputs()

    def velocity_delay(self) -> float:
        """s: the low-frequency lag of the filtered load speed behind a ramp of both encoders."""
        return _ramp_delay(self._model, self._h)


@functools.lru_cache(maxsize=64)
def _settle_samples(model: KalmanModel) -> int:
    n = len(model.names)
    C = np.zeros((2, n))
    C[0, 0] = C[1, 2] = 1.0
    error = (np.eye(n) - model.gain @ C) @ model.phi
    radius = float(max(abs(np.linalg.eigvals(error))))
    if radius <= 0.0:
        return 1
    return max(1, math.ceil(-5.0 / math.log(min(radius, 1.0 - 1e-12))))


@functools.lru_cache(maxsize=64)
def _ramp_delay(model: KalmanModel, h: float, samples: int = 4000) -> float:
    """Lag (s) of q_dot behind a unit ramp of theta and q (no deflection, no current): the area
    between 1 and the estimate over the ramp."""
    x = np.zeros(len(model.names))
    C = np.zeros((2, len(model.names)))
    C[0, 0] = C[1, 2] = 1.0
    area = 0.0
    for n in range(1, samples + 1):
        x = model.phi @ x
        x = x + model.gain @ (np.array([n * h, n * h]) - C @ x)
        area += (1.0 - x[3]) * h
    return area
