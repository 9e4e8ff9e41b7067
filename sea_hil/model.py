"""The SEA's linear model, eqs. (3)-(4) plus the current loop: shared by the rig and the host.

State ``x = [theta, theta_dot, q, q_dot, i]`` (rad, rad/s, rad, rad/s, A), input
``u = [i_cmd (A), tau_nl_motor (Nm), tau_nl_load (Nm)]``::

    B theta_dd = Kt r i - k (theta - q) - b_m theta_dot + tau_nl_motor      (3)
    M q_dd     = k (theta - q) - b_l q_dot + tau_nl_load                    (4)
    T i_dot    = i_cmd - i                                                  current loop

The virtual rig's plant integrates it (:mod:`sea_hil.rig.plant`); the host's stability check
(:mod:`sea_hil.control.stability`) analyses the closed loop around it.  One model, so the two can
never drift apart.  Pure: numbers in, matrices out.
"""

from __future__ import annotations

import numpy as np

from sea_hil.config.model import RigConfig
from sea_hil.numerics import expm


def linear_model(rig: RigConfig, b_m: float, b_l: float) -> tuple[np.ndarray, np.ndarray]:
    """Continuous (A, Bu) of the rig for viscous friction b_m, b_l (Nm s/rad at flywheel / load).

    Without a current lag (``amplifier.current_time_constant`` 0) the command drives the motor
    torque directly and the current state stays 0.
    """
    p, a = rig.plant, rig.amplifier
    k, B, M = p.spring_stiffness, p.motor_inertia, p.load_inertia
    c = p.belt_ratio * a.torque_constant  # Nm at the flywheel per A
    lag = a.current_time_constant
    A = np.zeros((5, 5))
    Bu = np.zeros((5, 3))
    A[0, 1] = 1.0
    A[1, 0], A[1, 1], A[1, 2] = -k / B, -b_m / B, k / B
    A[2, 3] = 1.0
    A[3, 0], A[3, 2], A[3, 3] = k / M, -k / M, -b_l / M
    if lag > 0.0:
        A[1, 4] = c / B
        A[4, 4] = -1.0 / lag
        Bu[4, 0] = 1.0 / lag
    else:
        Bu[1, 0] = c / B
    Bu[1, 1] = 1.0 / B
    Bu[3, 2] = 1.0 / M
    return A, Bu


def zero_order_hold(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation of x' = A x + B u with u held over h: [[Phi, Gamma], [0, I]] =
    expm([[A, B], [0, 0]] h). ``B`` may be a matrix (n x m) or a vector (n)."""
    B2 = B.reshape(B.shape[0], -1)
    n, m = B2.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = A * h
    aug[:n, n:] = B2 * h
    e = expm(aug)
    return e[:n, :n], e[:n, n:].reshape(B.shape)
