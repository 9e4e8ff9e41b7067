"""Torque control (9) with the feed-forward of (11) or (14)-(15), and the amplifier current.

``tau_m = Kp (tau* - tau) + Kd (tau*_dot - tau_dot) + s_ff tau_ff``  (9), SI units (Nm, Nm/s).

Feed-forward, from ``theta = q + tau*/k`` (10) substituted into (3):

* cascaded: ``tau_ff = B q_ddot + (B/k) tau*_ddot + tau*`` with
  ``tau*_ddot = K e_ddot + D e^(3) + M q*^(4)``.  This is (11) plus the ``B q_ddot`` term that the
  substitution gives (``theta_ddot = q_ddot + tau*_ddot / k``); with K = k it reduces exactly to
  (14), which (11) as printed would not.
* intrinsic (K = k): (14) ``tau_ff = (B/k)(D e^(3) + M q*^(4)) + B q*_ddot + tau*``; in
  regulation this is (15) ``-(B/k) D q^(3) - D q_dot - k q``.  No load acceleration is needed.

Load acceleration: ``q_ddot`` in the rate term ``tau*_dot = K e_dot + D e_ddot + M q*^(3)``
(``e_ddot = q*_ddot - q_ddot``) and in the feed-forward is the estimate
``torque_loop.load_acceleration`` names: the momentum observer's by default, 0 when ``neglected``
(the paper, Sec. IV: "higher order derivatives were neglected").  At a release ``-D q_ddot`` is the
largest term of ``tau*_dot`` (the spring torque accelerates the load at ``tau / M``); without it the
``Kd`` term fights the torque drop and the rendered impedance bounces (docs/controller.md).  The
load jerk ``q_dddot`` enters only with ``torque_loop.higher_derivatives`` (filtered differences).
K and D are treated as constant over a cycle (their rates from the modulation are not
differentiated).

Current: ``i = tau_m / (belt_ratio Kt)``, clamped to ``amplifier.current_limit``.  There is no
integral action, so no integrator can wind up while the amplifier saturates.
"""

from __future__ import annotations

from sea_hil.config.model import ControllerConfig, RigConfig, TorqueLaw
from sea_hil.control.impedance import impedance_torque


class TorqueController:
    """Eq. (9) + feed-forward -> clamped motor current."""

    __slots__ = ("B", "M", "amps_per_nm", "ff_scale", "i_max", "intrinsic", "k", "kd", "kp", "nm_per_amp")

    def __init__(self, rig: RigConfig, controller: ControllerConfig) -> None:
        loop = controller.torque_loop
        self.k = rig.plant.spring_stiffness
        self.B = rig.plant.motor_inertia
        self.M = rig.plant.load_inertia
        self.kp = loop.kp
        self.kd = loop.kd
        self.ff_scale = loop.feedforward_scale
        self.intrinsic = controller.impedance.torque_law is TorqueLaw.INTRINSIC
        self.nm_per_amp = rig.plant.belt_ratio * rig.amplifier.torque_constant
        self.amps_per_nm = 1.0 / self.nm_per_amp
        self.i_max = rig.amplifier.current_limit

    def feedforward(self, K: float, D: float, tau_ref: float, e_ddot: float, e_dddot: float,
                    q_ddot: float, q_ref_ddot: float, q_ref_ddddot: float) -> float:
        """tau_ff (Nm) of the cascaded law or of (14); accelerations in rad/s^2, jerk rad/s^3."""
        B, k, M = self.B, self.k, self.M
        if self.intrinsic:
            return B / k * (D * e_dddot + M * q_ref_ddddot) + B * q_ref_ddot + tau_ref
        return B * q_ddot + B / k * (K * e_ddot + D * e_dddot + M * q_ref_ddddot) + tau_ref

    def motor_torque(self, tau_ref: float, tau: float, tau_ref_dot: float, tau_dot: float,
                     tau_ff: float) -> float:
        """Eq. (9): unclamped motor torque at the flywheel (Nm)."""
        return self.kp * (tau_ref - tau) + self.kd * (tau_ref_dot - tau_dot) + self.ff_scale * tau_ff

    def current(self, tau_m: float) -> tuple[float, float, bool]:
        """(current A, applied tau_m Nm, saturated) for a flywheel torque request tau_m (Nm)."""
        i = tau_m * self.amps_per_nm
        i_max = self.i_max
        if i > i_max:
            return i_max, i_max * self.nm_per_amp, True
        if i < -i_max:
            return -i_max, -i_max * self.nm_per_amp, True
        return i, tau_m, False

    def settled(self, K: float, D: float, tau_ref: float, e_dot: float, q_ref_ddot: float,
                q_ref_dddot: float, q_ref_ddddot: float, M: float) -> float:
        """The spring torque (Nm) eq. (9) settles to while the reference's derivatives persist.

        In steady state the flywheel follows the load (``tau_m = tau + B q_ddot``), so (9) settles at
        ``tau* + (kd tau*_dot + s (B/k) tau*_ddot) / (1 + kp)`` (cascaded law): a reference whose
        derivatives persist without the reference moving (a ``q*_dot`` the load does not follow, a
        feed-forward ``q*_dd``, ``q*^(3)``, ``q*^(4)``) shifts the spring torque past ``tau*``.  The
        rate terms are the law's with the reference's accelerations only (``e_ddot -> q*_dd``,
        ``e^(3) -> q*^(3)``): the load's own acceleration, estimated, is the noisiest signal of the
        loop and does not shift the settle point (the ``B q_ddot`` term moves the flywheel along).
        """
        rate = K * e_dot + D * q_ref_ddot + M * q_ref_dddot
        if self.intrinsic:
            accel = D * q_ref_dddot + M * q_ref_ddddot
        else:
            accel = K * q_ref_ddot + D * q_ref_dddot + M * q_ref_ddddot
        return tau_ref + (self.kd * rate + self.ff_scale * self.B / self.k * accel) / (1.0 + self.kp)

    def command(self, K: float, D: float, e: float, e_dot: float, e_ddot: float, e_dddot: float,
                q_ddot: float, tau: float, tau_dot: float, q_ref_ddot: float, q_ref_dddot: float,
                q_ref_ddddot: float, M: float) -> tuple[float, float, float]:
        """(tau* of (8), tau_ff, unclamped tau_m of (9)) in Nm for one cycle.

        ``e`` = q* - q (rad) and its derivatives; ``q_ddot`` the estimated load acceleration
        (``torque_loop.load_acceleration``; 0 when neglected); ``tau``, ``tau_dot`` measured
        spring torque and rate.
        """
        tau_ref = impedance_torque(K, D, e, e_dot, M, q_ref_ddot)
        tau_ref_dot = K * e_dot + D * e_ddot + M * q_ref_dddot
        tau_ff = self.feedforward(K, D, tau_ref, e_ddot, e_dddot, q_ddot, q_ref_ddot, q_ref_ddddot)
        return tau_ref, tau_ff, self.motor_torque(tau_ref, tau, tau_ref_dot, tau_dot, tau_ff)
