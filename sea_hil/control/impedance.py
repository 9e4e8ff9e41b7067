"""Impedance law (7)/(8) and its energy-based modulation (16)-(19), with the modes of Table I.

All functions are pure; SI units (rad, rad/s, Nm/rad, Nm s/rad, J, W, Nm).

Tracking (q* != 0): the modulation acts on the tracking error ``e = q* - q`` and its rate
``e_dot = q*_dot - q_dot``, i.e. (16)-(19) with q -> e and q_dot -> e_dot.  Since
``q q_dot = e e_dot`` in the regulation case, this is exactly the paper's law there; in tracking
it limits the energy in the virtual error spring and the power that spring-damper releases
relative to the reference.

Guards (they never change the law where it is defined):

* (17): its branch ``K_nom e^2 / 2 > E_max >= 0`` implies ``e^2 > 0``, so ``2 E_max / e^2`` is
  always defined; no guard is needed.
* (19): its branch ``-K e e_dot - D_bar e_dot^2 > P_max >= 0`` implies ``e_dot != 0``; the only
  guard is ``e_dot^2 > 0`` against floating-point underflow (|e_dot| < 1e-154 rad/s), where the
  nominal ``D_bar`` is kept.  The result is also clamped to ``>= D_bar`` against rounding, which
  the branch condition guarantees mathematically.
"""

from __future__ import annotations

import math

from sea_hil.config.model import ControllerConfig, RigConfig, SafetyMode

MODE_OFF = "off"
MODE_PASSIVE = "passive"
MODE_DISSIPATIVE = "dissipative"
MODE_STOP = "stop"
MODE_REFLEX = "reflex"  # the release-aware law's release reflex (control/release.py)
MODE_TORQUE = "torque"  # a policy's torque request (then the energy/power filter, control/energy_filter.py)


def impedance_torque(K: float, D: float, e: float, e_dot: float, M: float, q_ref_ddot: float) -> float:
    """tau* of eq. (8) in Nm: ``K e + D e_dot + M q*_ddot`` (eq. (7) when q* = 0)."""
    return K * e + D * e_dot + M * q_ref_ddot


def virtual_energy(K: float, e: float) -> float:
    """E_p of eq. (16) in J: ``K e^2 / 2``."""
    return 0.5 * K * e * e


def nominal_damping(K: float, M: float, zeta: float) -> float:
    """D_bar of eq. (18) in Nm s/rad: ``2 M zeta sqrt(K / M)``."""
    return 2.0 * M * zeta * math.sqrt(K / M) if K > 0.0 else 0.0


def limited_stiffness(e: float, K_nominal: float, E_max: float) -> tuple[float, bool]:
    """Eq. (17) with K_nominal in place of k: (K, limited)."""
    e2 = e * e
    if 0.5 * K_nominal * e2 > E_max:
        return 2.0 * E_max / e2, True
    return K_nominal, False


def limited_damping(e: float, e_dot: float, K: float, D_bar: float, P_max: float) -> tuple[float, bool]:
    """Eq. (19): (D, limited); D >= D_bar keeps the released power ``-K e e_dot - D e_dot^2 <= P_max``."""
    v2 = e_dot * e_dot
    if -K * e * e_dot - D_bar * v2 > P_max and v2 > 0.0:
        D = -(K * e * e_dot + P_max) / v2
        return (D if D_bar < D else D_bar), True
    return D_bar, False


def field_potential(x: float, K_nominal: float, E_max: float, cap: float = math.inf) -> float:
    """Work (J) the modulated spring does on the load from deflection ``x`` (rad) back to 0.

    The field is ``|tau*| = min(K x, cap, 2 E_max / x)`` ((17), with the release-aware law's cap);
    its potential ``int_0^x`` is ``K x^2 / 2`` up to the first corner, then linear under the cap,
    then ``2 E_max ln`` beyond: unlike ``E_p = K e^2 / 2`` it is not bounded by E_max.
    """
    if K_nominal <= 0.0 or x <= 0.0:
        return 0.0
    q_s = math.sqrt(2.0 * E_max / K_nominal)
    if cap >= K_nominal * q_s:  # no cap below the energy limit's corner: (17) alone
        x1 = x2 = q_s
    else:
        x1, x2 = cap / K_nominal, 2.0 * E_max / cap  # K x = cap, cap = 2 E_max / x
    if x <= x1:
        return 0.5 * K_nominal * x * x
    u = 0.5 * K_nominal * x1 * x1
    if x <= x2:
        return u + cap * (x - x1)
    return u + (cap * (x2 - x1) if x2 > x1 else 0.0) + 2.0 * E_max * math.log(x / x2)


def max_modulated_damping(K_nominal: float, E_max: float, P_max: float, D_bar_nominal: float) -> float:
    """Largest D that (19) can command (Nm s/rad), for the stability check.

    In (19), ``D - D_bar < (a |e_dot| - P_max) / e_dot^2`` with ``a = K |e|``; with K from (17),
    ``a <= sqrt(2 E_max K_nominal)`` (reached at the switching deflection).  Maximising over
    e_dot gives ``a^2 / (4 P_max) = E_max K_nominal / (2 P_max)``.  Unbounded for P_max = 0.
    """
    if P_max <= 0.0:
        return math.inf if E_max > 0.0 else D_bar_nominal
    return max(D_bar_nominal, E_max * K_nominal / (2.0 * P_max))


class ImpedanceLaw:
    """K, D and tau* per cycle from the config (modes of Table I, stop, off)."""

    __slots__ = ("D_bar_nominal", "D_dissipative", "D_max", "D_stop", "E_max", "K_max", "K_nominal", "M",
                 "P_max", "hold_cap", "mode", "zeta")

    def __init__(self, rig: RigConfig, controller: ControllerConfig, stop_damping: float,
                 hold_cap: float = math.inf) -> None:
        """``hold_cap`` (Nm): the release-aware law's cap on ``|K e|`` (inf = none)."""
        k = rig.plant.spring_stiffness
        self.M = rig.plant.load_inertia
        self.zeta = controller.impedance.damping_ratio
        self.K_nominal = controller.impedance.nominal_stiffness_ratio * k
        self.D_bar_nominal = nominal_damping(self.K_nominal, self.M, self.zeta)
        safety = controller.safety
        self.E_max = safety.energy_max
        self.P_max = safety.power_max
        self.D_dissipative = safety.dissipative_damping
        self.D_stop = stop_damping
        self.hold_cap = hold_cap
        if safety.modulation is SafetyMode.OFF:
            self.mode = MODE_OFF
        elif self.E_max == 0.0 and self.P_max == 0.0:
            self.mode = MODE_DISSIPATIVE
        else:
            # both > 0 (passive, Table I), or a mixed cell explicitly allowed as unsafe: the
            # literal law (17)/(19) is applied either way.
            self.mode = MODE_PASSIVE
        #: the range an impedance request is clamped to: the one the stability check verifies
        #: (sea_hil.control.stability.operating_points): K up to K_nominal, D up to the largest
        #: D that (19) commands (D_bar_nominal with modulation off)
        self.K_max = self.K_nominal
        self.D_max = (max_modulated_damping(self.K_nominal, self.E_max, self.P_max, self.D_bar_nominal)
                      if self.mode is MODE_PASSIVE else self.D_bar_nominal)

    def potential(self, e: float, K_nominal: float | None = None) -> float:
        """Work (J) the rendered field can still do on the load from error ``e`` (rad) back to 0;
        ``K_nominal`` (Nm/rad): an impedance request's K in the configured one's place."""
        x = abs(e)
        K = self.K_nominal if K_nominal is None else K_nominal
        if self.mode is MODE_OFF:
            return 0.5 * K * x * x
        if self.mode is not MODE_PASSIVE:
            return 0.0  # dissipative: K = 0
        return field_potential(x, K, self.E_max, self.hold_cap)

    def request_limits(self, K: float, D: float) -> tuple[float, float]:
        """An impedance request's (K, D) clamped into the verified range: K in [0, K_max] (Nm/rad),
        D in [D_bar(K) of (18), D_max] (Nm s/rad): no less damping than the configured ratio zeta
        gives that K (the stability check's premise), no more than it verified."""
        K = min(max(K, 0.0), self.K_max)
        floor = nominal_damping(K, self.M, self.zeta)
        return K, min(max(D, floor), max(self.D_max, floor))

    def requested_gains(self, K_request: float, D_request: float, e: float, e_dot: float,
                        stop: bool) -> tuple[float, float, float, bool, bool, str, float]:
        """(K, D, D_bar, energy_limited, power_limited, mode, K_nominal) for an impedance request.

        The request (clamped by :meth:`request_limits`) takes the nominal values' place: K_nominal
        := the requested K in (17) (and the release-aware cap), D_bar := the requested D in (19).
        The rendered K never exceeds the request; D is raised above it only by (19).  Stop and the
        strictly dissipative mode ignore the request.  The last item is the K_nominal used.
        """
        if stop or self.mode is MODE_DISSIPATIVE:
            return (*self.gains(e, e_dot, stop), 0.0)
        K_nom, D_req = self.request_limits(K_request, D_request)
        if self.mode is MODE_OFF:
            return K_nom, D_req, D_req, False, False, MODE_OFF, K_nom
        K, e_lim = limited_stiffness(e, K_nom, self.E_max)
        if K * abs(e) > self.hold_cap:
            K, e_lim = self.hold_cap / abs(e), True
        D, p_lim = limited_damping(e, e_dot, K, D_req, self.P_max)
        return K, D, D_req, e_lim, p_lim, MODE_PASSIVE, K_nom

    def gains(self, e: float, e_dot: float, stop: bool) -> tuple[float, float, float, bool, bool, str]:
        """(K, D, D_bar, energy_limited, power_limited, mode) for error e (rad), e_dot (rad/s)."""
        if stop:
            return 0.0, self.D_stop, 0.0, True, False, MODE_STOP
        mode = self.mode
        if mode is MODE_OFF:
            return self.K_nominal, self.D_bar_nominal, self.D_bar_nominal, False, False, MODE_OFF
        if mode is MODE_DISSIPATIVE:
            # Table I, E_max = P_max = 0: K = 0, D >= 0; (18) would give D_bar = 0, so the
            # configured safety.dissipative_damping makes the port really absorb.
            return 0.0, self.D_dissipative, 0.0, True, False, MODE_DISSIPATIVE
        K, e_lim = limited_stiffness(e, self.K_nominal, self.E_max)
        if K * abs(e) > self.hold_cap:  # release-aware: the hold torque the bound allows
            K, e_lim = self.hold_cap / abs(e), True
        D_bar = nominal_damping(K, self.M, self.zeta)
        D, p_lim = limited_damping(e, e_dot, K, D_bar, self.P_max)
        return K, D, D_bar, e_lim, p_lim, MODE_PASSIVE
