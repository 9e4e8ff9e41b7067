"""The energy/power filter every request of a policy passes (pure).

A policy's request -- a :class:`~sea_hil.control.reference.Reference` or an
:class:`~sea_hil.control.command.Impedance` through the impedance law (8) with its modulation
(16)-(19), or a :class:`~sea_hil.control.command.Torque` -- becomes a spring-torque target tau*
(Nm).  Before the torque loop (9) acts on it, :class:`EnergyFilter` limits it with the measured
load velocity ``q_dot`` (rad/s) and spring torque ``tau`` (Nm), whatever produced it, by the
rules below (docs/api.md and docs/controller.md, "The energy/power filter", derive them).  ``H`` is
the *horizon*: a command computed now acts until the next one, which acts only after the next
sample and its latency (``2 h + rig.bus.command_latency``, ``h`` the control period), and the spring
it loads cannot be nulled faster than the motor allows; ``H`` makes ``tau (v + tau H / M)`` the
physical bound of :func:`~sea_hil.safety.release_bound.push_peak` at the hold cap from rest
(:func:`~sea_hil.safety.release_bound.push_horizon`: 16.1 ms as shipped, covering every smaller
push and every faster load).  "Pushing" means ``tau* q_dot >= 0``.

1. **Hold cap.**  ``|tau*| <= tau_cap``: the largest spring torque any control could still release
   within ``P_max`` if the load were let go now and the reaction came ``H`` later
   (:func:`sea_hil.safety.release_bound.largest_feasible_hold`; with the release-aware law its hold
   cap, the same derivation).  A braking torque is a hold as well: the load can reverse or be let
   go at any moment, so the cap applies in both directions.
2. **Load energy.**  While pushing, the energy of the load and the spring at the end of the horizon,
   with the load accelerated by tau* alone (a free load: the worst case), stays within ``E_max``:
   ``M (|q_dot| + |tau*| H / M)^2 / 2 + tau*^2 / 2k <= E_max`` (:func:`energy_limited_torque`).
   So no request drives the load's kinetic energy plus the spring's above ``E_max``: not a
   feed-forward, not a reference that keeps leading the load, not a torque source; a load that
   already holds ``E_max`` (a hand threw it) is only braked.  Friction and braking cost the
   budget nothing: it is the load's state, not a tank.
3. **Released power.**  While pushing, the power at the end of the horizon stays within ``P_max``
   with the spring torque one count of each encoder above its target (``dtau = k (2 pi / N_load +
   2 pi / (N_motor belt_ratio))``, the torque "sensor's" resolution: what the torque loop cannot
   hold it closer than): ``(|tau*| + dtau) (|q_dot| + |tau*| H / M) <= P_max``
   (:func:`power_limited_torque`); for a fast load this is ``P_max / |q_dot| - dtau``, what eq. (19)
   does by raising D.
4. **Urgent unloading.**  When rule 3 bites, or the *measured* spring torque pushes and would
   release more than ``P_max`` within the unloading horizon ``H_u`` (``tau q_dot + tau^2 H_u / M >
   P_max``) or leave the load and spring with more than ``E_max`` at its end, the spring is driven
   to the target
   with the release reflex's gains (``release.reflex_kp``, ``reflex_kd``: ``tau_m = tau_ff + kp
   (tau_t - tau) - kd tau_dot``) instead of eq. (9)'s: the torque loop alone unloads a spring too
   slowly for this light load.  The target is tau* scaled by ``(P_max / P_pred)^2`` (the further
   behind the spring, the lower it is aimed), 0 when the energy is over.  ``H_u = H + 1 / w_t``
   looks further ahead than rule 3 by the torque loop's time constant (``w_t = sqrt(k (1 + kp) /
   B)``, 6.9 Hz as shipped): the spring follows a falling target only that fast, so a spring that
   would overshoot P_max within that time is unloaded now.

``P_max`` here is the power the filter aims at: the controller gives it ``P_act^max (1 -
supervisor.energy_margin)``, below the limit by the supervisor's margin, so that the torque loop's
tracking error stays within the supervisor's power budget (``energy_margin P_max`` over its
window) instead of starting at the limit.

Strictly dissipative configuration (``E_max = P_max = 0``): nothing pushes (rules 2 and 3 give 0),
braking is kept.  Modulation off: no filter.  Rules 1-3 bound the command exactly (a property
test checks them for any request and state); rule 4 is the closed-loop part, measured on the
virtual rig's ground truth (tests, ``sea-hil experiment campaign``).
"""

from __future__ import annotations

import math


def power_limited_torque(q_dot: float, power_max: float, horizon: float, M: float,
                         resolution: float = 0.0) -> float:
    """Largest |tau| (Nm) with ``(|tau| + resolution) (|q_dot| + |tau| horizon / M) <= power_max``
    (rule 3; ``resolution`` in Nm); 0 when even ``tau = 0`` would not do."""
    v = abs(q_dot)
    if power_max <= 0.0 or resolution * v >= power_max:
        return 0.0
    if horizon <= 0.0:
        return power_max / v - resolution if v > 0.0 else math.inf
    a = horizon / M
    # a tau^2 + (v + a resolution) tau + (resolution v - power_max) = 0, the positive root
    b = v + a * resolution
    c = power_max - resolution * v
    return 2.0 * c / (b + math.sqrt(b * b + 4.0 * a * c))


def energy_limited_torque(q_dot: float, energy_max: float, horizon: float, M: float, k: float) -> float:
    """Largest |tau| (Nm) with ``M (|q_dot| + |tau| H / M)^2 / 2 + tau^2 / 2k <= energy_max`` (rule 2);
    0 when the load's kinetic energy alone is at or above ``energy_max`` (J)."""
    v = abs(q_dot)
    room = energy_max - 0.5 * M * v * v  # J the load may still gain
    if room <= 0.0:
        return 0.0
    # (H^2 / 2M + 1 / 2k) tau^2 + v H tau - room = 0, the positive root without cancellation
    a = 0.5 * horizon * horizon / M + 0.5 / k
    b = v * horizon
    return 2.0 * room / (b + math.sqrt(b * b + 4.0 * a * room))


def load_energy(q_dot: float, tau: float, M: float, k: float) -> float:
    """J in the load and the spring: ``M q_dot^2 / 2 + tau^2 / 2k`` (rad/s, Nm, kg m^2, Nm/rad)."""
    return 0.5 * M * q_dot * q_dot + 0.5 * tau * tau / k


class EnergyFilter:
    """Rules 1-4 of the module docstring for one axis (no state: every cycle stands on its own).

    SI units: ``k`` (Nm/rad), ``M`` (kg m^2), ``horizon`` (s), ``energy_max`` (J), ``power_max``
    (W), ``cap`` (Nm).  ``on`` False (modulation off): requests pass unchanged.
    """

    __slots__ = ("M", "cap", "energy_max", "horizon", "k", "on", "power_max", "resolution",
                 "unloading_horizon")

    def __init__(self, k: float, M: float, horizon: float, energy_max: float, power_max: float,
                 cap: float, on: bool = True, resolution: float = 0.0, loop_lag: float = 0.0) -> None:
        """``resolution`` (Nm): the spring torque's measurement resolution (rule 3's margin);
        ``loop_lag`` (s): how long the spring takes to follow its target (rule 4 looks that much
        further ahead than rule 3: ``H_u = H + loop_lag``)."""
        self.k = k
        self.resolution = resolution
        self.unloading_horizon = horizon + loop_lag
        self.M = M
        self.horizon = horizon
        self.energy_max = energy_max
        self.power_max = power_max
        self.cap = cap
        self.on = on

    @property
    def tau_max(self) -> float:
        """The largest |tau*| the filter ever passes (Nm): ``min(sqrt(2 k E_max), cap)``, inf if off."""
        if not self.on:
            return math.inf
        return min(math.sqrt(2.0 * self.k * self.energy_max), self.cap)

    def limit(self, tau: float, q_dot: float) -> tuple[float, bool, bool]:
        """(tau* Nm, energy_limited, power_limited) for a target ``tau`` (Nm) at load speed ``q_dot``
        (rad/s): rules 1-3 (the cap counts as an energy limit: it bounds the hold)."""
        if not self.on:
            return tau, False, False
        pushing = tau * q_dot >= 0.0
        limit = self.cap
        if pushing:
            energy = energy_limited_torque(q_dot, self.energy_max, self.horizon, self.M, self.k)
            if energy < limit:
                limit = energy
        e_lim = p_lim = False
        if tau > limit or tau < -limit:
            tau, e_lim = math.copysign(limit, tau), True
        if pushing and tau != 0.0:
            p = power_limited_torque(q_dot, self.power_max, self.horizon, self.M, self.resolution)
            if tau > p or tau < -p:
                tau, p_lim = math.copysign(p, tau), True
        return tau, e_lim, p_lim

    def predicted_power(self, tau: float, q_dot: float) -> float:
        """W the measured spring torque ``tau`` (Nm) releases into a free load at the end of the
        unloading horizon, the load now at ``q_dot`` (rad/s): ``tau q_dot + tau^2 H_u / M``."""
        return tau * q_dot + tau * tau * self.unloading_horizon / self.M

    def predicted_energy(self, tau: float, q_dot: float) -> float:
        """J in the load and the spring at the end of the unloading horizon with the measured spring
        torque ``tau`` (Nm) pushing a free load now at ``q_dot`` (rad/s)."""
        v = abs(q_dot) + abs(tau) * self.unloading_horizon / self.M
        return 0.5 * self.M * v * v + 0.5 * tau * tau / self.k

    def urgent(self, tau: float, q_dot: float) -> bool:
        """Rule 4: the measured spring torque ``tau`` (Nm) pushes the load at ``q_dot`` (rad/s) and
        would release more than P_max, or leave more than E_max in the load and spring, within
        the horizon."""
        if not self.on or tau * q_dot <= 0.0:
            return False
        return (self.predicted_power(tau, q_dot) > self.power_max
                or self.predicted_energy(tau, q_dot) > self.energy_max)

    def unloading_target(self, tau_ref: float, tau: float, q_dot: float) -> float:
        """Rule 4's target (Nm): 0 while the measured spring would overfill the energy budget;
        tau* scaled by ``(P_max / P_pred)^2`` while the measured spring torque, of the same sign,
        is predicted to release ``P_pred > P_max`` (the further the spring is behind, the lower it is
        aimed: the torque loop's lag would otherwise carry it over the limit)."""
        if tau_ref * tau <= 0.0:
            return tau_ref
        if tau * q_dot > 0.0 and self.predicted_energy(tau, q_dot) > self.energy_max:
            return 0.0
        predicted = self.predicted_power(tau, q_dot)
        if predicted > self.power_max:
            ratio = self.power_max / predicted
            return tau_ref * ratio * ratio
        return tau_ref
