"""The energy/power filter a :class:`~sea_hil.control.command.Torque` request passes (pure).

A torque request tau* (the spring torque to render, Nm) is limited each cycle, with the measured
load velocity ``q_dot`` (rad/s), by the rules below (docs/api.md and docs/controller.md, "Torque
requests", derive them).  ``h`` is the control period, ``H = 2 h + rig.bus.command_latency`` the
*horizon*: a command computed now acts until the next one, which acts only after the next sample
and its latency, so no later cycle can correct what this one commands for ``H`` s.

1. **Hold cap.**  ``|tau*| <= tau_cap``: the largest spring torque any control could still release
   within ``P_max`` if the load were let go now and the reaction came ``H`` later
   (:func:`sea_hil.safety.release_bound.largest_feasible_hold`; with the release-aware law its hold
   cap, the same derivation).  A braking torque is a hold as well: the load can reverse or be let
   go at any moment, so the cap applies in both directions.
2. **Stored energy.**  ``|tau*| <= sqrt(2 k E_max)`` (the spring energy ``tau*^2 / 2k <= E_max``,
   the role of eq. 17) and, while the request pushes the load (``tau* q_dot >= 0``), ``|tau*| <=
   sqrt(2 k L)``: ``L`` is an energy tank of capacity ``E_max``, full at the start, that loses the
   work done on the load over every period a torque request is in force (``P_act h``, ``P_act =
   tau q_dot`` measured) and regains what the load gives back, never above ``E_max``.  So the
   energy torque requests put into the load, net, plus what the command stores in the spring
   stays within ``E_max``: a careless controller cannot keep pumping energy in.
3. **Released power.**  While pushing, the power at the end of the horizon, with the load
   accelerated by the commanded torque alone (a free load: the worst case), stays within
   ``P_max``: ``|tau*| (|q_dot| + |tau*| H / M) <= P_max``, i.e. ``|tau*| <= (-|q_dot| +
   sqrt(q_dot^2 + 4 P_max H / M)) / (2 H / M)``; for a fast load this is ``P_max / |q_dot|``, what
   eq. (19) does by raising D.
4. **Urgent unloading.**  When the power limit bites, or the *measured* spring torque would
   release more than ``P_max`` within the horizon (``tau q_dot + tau^2 H / M > P_max``), the
   spring is driven to tau* with the release reflex's gains (``release.reflex_kp``,
   ``reflex_kd``: ``tau_m = tau_ff + kp (tau* - tau) - kd tau_dot``) instead of eq. (9)'s:
   the torque loop alone unloads a spring too slowly for this light load (:meth:`urgent`).

Strictly dissipative configuration (``E_max = P_max = 0``): tau* = 0.  Modulation off: no filter.
The rules bound the command; the measured power still overshoots ``P_max`` briefly while the
spring unloads (tests/test_api_torque.py measures it on the virtual rig's ground truth and
keeps it within the supervisor's power check).
"""

from __future__ import annotations

import math


def power_limited_torque(q_dot: float, power_max: float, horizon: float, M: float) -> float:
    """Largest |tau| (Nm) with ``|tau| (|q_dot| + |tau| horizon / M) <= power_max`` (rule 3)."""
    v = abs(q_dot)
    if power_max <= 0.0:
        return 0.0
    if horizon <= 0.0:
        return power_max / v if v > 0.0 else math.inf
    a = horizon / M
    return 2.0 * power_max / (v + math.sqrt(v * v + 4.0 * a * power_max))  # the root, cancellation-free


def filter_torque(tau: float, q_dot: float, budget: float, energy_max: float, power_max: float,
                  k: float, cap: float, horizon: float, M: float) -> tuple[float, bool, bool]:
    """Rules 1-3 of the module docstring: (tau* Nm, energy_limited, power_limited).

    ``budget`` is the tank's level ``L`` (J), ``energy_max`` (J), ``power_max`` (W), ``k`` the
    spring stiffness (Nm/rad), ``cap`` the hold cap (Nm), ``horizon`` (s), ``M`` the load inertia
    (kg m^2).
    """
    pushing = tau * q_dot >= 0.0
    limit = math.sqrt(2.0 * k * energy_max)
    if pushing:
        tank = math.sqrt(2.0 * k * budget) if budget > 0.0 else 0.0
        if tank < limit:
            limit = tank
    if cap < limit:
        limit = cap
    e_lim = p_lim = False
    if tau > limit:
        tau, e_lim = limit, True
    elif tau < -limit:
        tau, e_lim = -limit, True
    if pushing and tau != 0.0:
        p = power_limited_torque(q_dot, power_max, horizon, M)
        if abs(tau) > p:
            tau, p_lim = math.copysign(p, tau), True
    return tau, e_lim, p_lim


class TorqueFilter:
    """The filter of the module docstring with its energy tank (state: the level ``L``, J)."""

    __slots__ = ("M", "cap", "energy_max", "h", "horizon", "k", "level", "on", "power_max")

    def __init__(self, k: float, M: float, period: float, horizon: float, energy_max: float,
                 power_max: float, cap: float, on: bool = True) -> None:
        """SI units; ``on`` False (modulation off): requests pass unchanged."""
        self.k = k
        self.M = M
        self.h = period
        self.horizon = horizon
        self.energy_max = energy_max
        self.power_max = power_max
        self.cap = cap
        self.on = on
        self.level = energy_max

    @property
    def tau_max(self) -> float:
        """The largest |tau*| the filter ever passes (Nm): ``min(sqrt(2 k E_max), cap)``, inf if off."""
        if not self.on:
            return math.inf
        return min(math.sqrt(2.0 * self.k * self.energy_max), self.cap)

    def reset(self) -> None:
        """A full tank."""
        self.level = self.energy_max

    def account(self, P_act: float) -> None:
        """One period with a torque request in force and the measured power ``P_act`` (W) into the load."""
        level = self.level - P_act * self.h
        self.level = level if level < self.energy_max else self.energy_max

    def limit(self, tau: float, q_dot: float) -> tuple[float, bool, bool]:
        """(tau* Nm, energy_limited, power_limited) for a request ``tau`` (Nm) at load speed ``q_dot``."""
        if not self.on:
            return tau, False, False
        return filter_torque(tau, q_dot, self.level, self.energy_max, self.power_max, self.k, self.cap,
                             self.horizon, self.M)

    def predicted_power(self, tau: float, q_dot: float) -> float:
        """W the spring torque ``tau`` (Nm) releases into a free load at the end of the horizon,
        the load now at ``q_dot`` (rad/s): ``tau q_dot + tau^2 H / M``."""
        return tau * q_dot + tau * tau * self.horizon / self.M

    def urgent(self, tau: float, q_dot: float) -> bool:
        """Rule 4: the measured spring torque ``tau`` (Nm) would release more than P_max within the
        horizon at load speed ``q_dot`` (rad/s), or, pushing the load, holds more energy than the
        tank has left."""
        if not self.on:
            return False
        if self.predicted_power(tau, q_dot) > self.power_max:
            return True
        return tau * q_dot > 0.0 and 0.5 * tau * tau / self.k > self.level

    def unloading_target(self, tau_ref: float, tau: float, q_dot: float) -> float:
        """Rule 4's target (Nm): tau* scaled by ``(P_max / P_pred)^2`` while the measured spring
        torque, of the same sign, is predicted to release ``P_pred > P_max``: the further the spring
        is behind, the lower it is aimed (the torque loop's lag would otherwise carry it over the
        limit; tests/test_torque_filter.py measures the square against the proportional ratio)."""
        predicted = self.predicted_power(tau, q_dot)
        if predicted > self.power_max and tau_ref * tau > 0.0:
            ratio = self.power_max / predicted
            return tau_ref * ratio * ratio
        return tau_ref
