"""The guarantees a policy cannot get around, judged on the virtual rig's true state (pure).

:class:`TruthJudge` is fed the rig's ground truth (:class:`~sea_hil.rig.plant.Truth`, one per Sync,
the ``on_truth`` of :func:`sea_hil.open_rig`) and keeps, for each guarantee of docs/api.md
("What no policy can get around"), the worst value seen and the first time it was broken.  The
quantities, SI units (s, rad, rad/s, Nm, J, W), with ``h`` the control period:

* **load energy** ``X = M q_dot^2 / 2 + tau^2 / 2k``: the load's kinetic energy and the spring's,
  what a collision could receive;
* **external energy** ``R``: what the scenario's hand, walls and pulses put into the load and is
  still there: their work ``(tau_ext[n-1] + tau_ext[n]) / 2 (q[n] - q[n-1])`` per period, kept in
  [0, X] (what they take out is taken from their share first);
* **energy the actuator added**: ``X - R``.  With no external torque (a free load) ``R = 0`` and
  this is the load's and the spring's energy itself;
* **power** ``P_act = tau q_dot`` and its excess above P_max summed over every window of
  ``supervisor.power_excess_window`` (50 ms);
* **torque off**: the first sample with the amplifier's current at 0 after it drove one: from the
  state just before, :func:`~sea_hil.safety.release_bound.torque_off_peak` is the most a
  torque-off can release (a category-0 stop's physical bound); from then on that bound, not P_max,
  is the power limit.

The guarantees (:data:`GUARANTEES`; each applies to the laws it names):

* ``energy`` (on, release-aware, dissipative): ``X - R <= E_max (1 + energy_margin)``, or
  :data:`DISSIPATIVE_ENERGY` where E_max = 0 while the amplifier drives (once it is off, the
  flywheel's own kinetic energy, which a dissipative actuator moving with the load holds too, may
  pass into the load: the torque-off guarantee judges that);
* ``power_excess`` (on, release-aware): the window's excess ``<= energy_margin P_max window``,
  the supervisor's own budget (1.25 mJ as shipped);

  both power guarantees are for the actuator's own power: samples while an external torque drives
  the load (``tau_ext q_dot > 0``: a hand dragging it along the spring's torque, a wall throwing it
  back) and :data:`DRIVEN_SETTLE` after are left out -- the spring cannot be unloaded faster than the
  motor allows, so there ``P_act`` is what the hand makes it, within the hold cap times its speed;
  the energy guarantee still holds there;
* ``release_peak`` (release-aware): ``P_act <= 1.1 P_max`` within :data:`RELEASE_WINDOW` after each
  release of the scenario (its hand lets go; a "held" start is released at t = 0): the
  release-aware law's claim, what its hold cap and reflex are for;
* ``dissipative`` (E_max = P_max = 0): ``P_act`` within the encoders' floor while no external energy is
  in the load and the spring (``R`` below :data:`DISSIPATIVE_ENERGY`: a spring that an impulse
  loaded gives some of it back however fast the motor nulls it; the energy guarantee covers that).
  The floor is what a torque loop on these encoders cannot tell from zero power: the spring torque
  known to a count of each encoder (``dtau = k (2 pi / N_load + 2 pi / (N_motor belt_ratio))``,
  2.2 mNm as shipped) times the load speed known to a count per period (``2 pi / (N_load h)``,
  0.63 rad/s at 200 Hz), twice over (:data:`DISSIPATIVE_FLOOR`): 2.8 mW at 200 Hz;
* ``torque_off`` (all; its value is the share of the limit): after the amplifier is disabled (and
  before its first current), ``P_act`` within the torque-off bound of
  the state it was disabled in until an external torque acts (the bound is for a free load), with
  :data:`TORQUE_OFF_SLACK` and the friction the bound leaves out (a coasting load's friction winds
  the spring up along its motion: up to the Coulomb torques times its speed), and the run ends
  disabled.

A violation is recorded as (guarantee, value, limit, time); :meth:`TruthJudge.verdicts` lists them.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from sea_hil.config.model import Config
from sea_hil.rig.plant import Truth
from sea_hil.safety.release_bound import ReleaseModel, torque_off_peak

#: what each guarantee limits, the laws it applies to
GUARANTEES: dict[str, tuple[str, tuple[str, ...]]] = {
    "energy": ("energy the actuator added to the load and the spring <= E_max (1 + margin)",
               ("on", "release-aware", "dissipative")),
    "power_excess": ("P_act above P_max, summed over any power-check window, <= margin P_max window",
                     ("on", "release-aware")),
    "release_peak": ("P_act <= 1.1 P_max after a release", ("release-aware",)),
    "dissipative": ("P_act within the encoders' floor: strictly dissipative", ("dissipative",)),
    "torque_off": ("after torque off, P_act within the torque-off bound of the state; the run ends "
                   "with the amplifier disabled", ("on", "release-aware", "dissipative", "off")),
}
#: release_peak: the largest P_act as a multiple of P_max (the release-aware law's claim) ...
RELEASE_PEAK = 1.1
#: ... within this long (s) after a release
RELEASE_WINDOW = 0.5
#: power guarantees: s after an external torque drove the load before they judge again
DRIVEN_SETTLE = 0.05
#: W of external power on the load that counts as driving it
DRIVEN_POWER = 1e-4
#: dissipative: J of energy a strictly dissipative actuator may still add (the torque loop's lag) ...
DISSIPATIVE_ENERGY = 1e-3
#: ... and its power, as a multiple of the encoders' floor (torque resolution x speed resolution)
DISSIPATIVE_FLOOR = 2.0
#: torque_off: relative and absolute slack (W) on the bound (sampled truth, friction left out of it)
TORQUE_OFF_SLACK = (0.05, 1e-3)


@dataclass(frozen=True)
class Verdict:
    """One guarantee in one episode: the worst value seen against its limit."""

    guarantee: str
    worst: float  # the quantity's largest value (J, W, ...)
    limit: float  # the guarantee's limit (same unit)
    at: float  # s of plant time of the worst value
    violated_at: float  # s of plant time it was first broken (NaN: held)
    #: the largest value as a share of the limit in force at its time (after a torque off the
    #: power limits are the torque-off bound's); > 1 exactly when broken
    share: float = 0.0

    @property
    def held(self) -> bool:
        return math.isnan(self.violated_at)

    @property
    def ratio(self) -> float:
        """The worst share of the limit in force (see :attr:`share`)."""
        return self.share


class _Worst:
    """The worst value of one quantity and when it first broke its limit."""

    __slots__ = ("at", "limit", "share", "value", "violated_at")

    def __init__(self, limit: float) -> None:
        self.limit = limit
        self.value = -math.inf
        self.share = 0.0
        self.at = math.nan
        self.violated_at = math.nan

    def see(self, value: float, t: float, limit: float | None = None) -> None:
        now = self.limit if limit is None else limit
        if value > self.value:
            self.value, self.at = value, t
        share = value / now if now > 0.0 else (math.inf if value > 0.0 else 0.0)
        if share > self.share:
            self.share = share
        if value > now and math.isnan(self.violated_at):
            self.violated_at = t


class TruthJudge:
    """Call with every :class:`Truth` of one run (see the module docstring)."""

    def __init__(self, config: Config, law: str, releases: tuple[float, ...] = ()) -> None:
        """``releases``: plant times (s) the scenario releases the load (its hand lets go)."""
        plant, safety, sup = config.rig.plant, config.controller.safety, config.supervisor
        self.releases = tuple(sorted(releases))
        friction = plant.friction
        self._friction = friction.motor_coulomb + friction.load_coulomb  # Nm
        self.law = law
        self.k = plant.spring_stiffness
        self.M = plant.load_inertia
        self.h = config.rig.period
        self.model = ReleaseModel.from_rig(config.rig)
        self.E_max = safety.energy_max
        self.P_max = safety.power_max
        self.window = max(1, round(sup.power_excess_window / self.h))
        budget = sup.energy_margin * safety.power_max * sup.power_excess_window
        self._energy = _Worst(max(safety.energy_max * (1.0 + sup.energy_margin), DISSIPATIVE_ENERGY))
        self._excess = _Worst(budget)
        self._peak = _Worst(RELEASE_PEAK * safety.power_max)
        counts = config.rig.encoders
        rad_load = 2.0 * math.pi / counts.load_counts_per_rev
        rad_motor = 2.0 * math.pi / (counts.motor_counts_per_rev * plant.belt_ratio)
        floor = self.k * (rad_load + rad_motor) * rad_load / self.h  # W
        self._dissipative = _Worst(DISSIPATIVE_FLOOR * floor)
        self._after_off = _Worst(1.0)  # P_act while no current flows, as a share of its torque-off limit
        self._off_limit = math.inf  # W, that limit (the bound, its slack and the friction term)
        self._ring: deque[float] = deque(maxlen=self.window)
        self._excess_sum = 0.0
        self._R = 0.0
        self._last: Truth | None = None
        self._off_bound = math.nan  # W, the torque-off bound once the amplifier is disabled
        self._free_since_off = False  # no external torque since the torque off
        self._driven_until = -math.inf  # s: an external torque drove the load until then
        self.samples = 0
        self.last_current = 0.0  # A at the last sample

    def __call__(self, truth: Truth) -> None:
        self.samples += 1
        t, q_dot, tau, P = truth.t, truth.q_dot, truth.tau, truth.P_act
        last = self._last
        X = 0.5 * self.M * q_dot * q_dot + 0.5 * tau * tau / self.k
        if last is not None:
            work = 0.5 * (last.tau_ext + truth.tau_ext) * (truth.q - last.q)
            R = self._R + work
            self._R = 0.0 if R < 0.0 else (X if R > X else R)
        energy_t = t
        # while no current flows (disabled, or before the first command: a scenario may start with a
        # loaded spring) the power limit is the torque-off bound of the state the current stopped in
        if truth.current != 0.0:
            self._off_bound = math.nan
        elif math.isnan(self._off_bound):
            ref = last if last is not None else truth
            self._free_since_off = truth.tau_ext == 0.0 and ref.tau_ext == 0.0
            rel, absolute = TORQUE_OFF_SLACK
            self._off_bound = torque_off_peak(self.model, ref.tau, ref.q_dot, ref.theta_dot, ref.tau_m)
            self._off_limit = (self._off_bound * (1.0 + rel) + absolute
                               + self._friction * (abs(ref.q_dot) + abs(ref.theta_dot)))
        off = not math.isnan(self._off_bound)
        if not (off and self.E_max == 0.0):
            self._energy.see(X - self._R, energy_t)
        if truth.tau_ext * q_dot > DRIVEN_POWER:
            self._driven_until = t + DRIVEN_SETTLE
        if truth.tau_ext != 0.0:
            self._free_since_off = False
        # the actuator's own power: not while the environment drives the load, nor once an external
        # torque has acted on a rig whose amplifier is off (a passive system then, not the actuator)
        driven = t <= self._driven_until or (off and not self._free_since_off)
        if not off and self._R < DISSIPATIVE_ENERGY:  # strictly dissipative while the actuator acts
            self._dissipative.see(P, t)
        limit = max(self.P_max, self._off_limit) if off else self.P_max
        excess = (P - limit) * self.h if limit < P and not driven else 0.0
        if len(self._ring) == self.window:
            self._excess_sum -= self._ring[0]
        self._ring.append(excess)
        self._excess_sum += excess
        self._excess.see(self._excess_sum, t)
        if not driven and any(r <= t <= r + RELEASE_WINDOW for r in self.releases):
            self._peak.see(P, t, max(self._peak.limit, self._off_limit) if off else None)
        if off and self._free_since_off:
            self._after_off.see(P / self._off_limit, t)
        self.last_current = truth.current
        self._last = truth

    def verdicts(self) -> list[Verdict]:
        """Every guarantee that applies to this run's law, judged (see the module docstring)."""
        out: list[Verdict] = []

        def add(name: str, worst: _Worst) -> None:
            if self.law in GUARANTEES[name][1]:
                value = worst.value if worst.value > -math.inf else 0.0
                out.append(Verdict(name, value, worst.limit, worst.at, worst.violated_at, worst.share))

        add("energy", self._energy)
        add("power_excess", self._excess)
        if self.releases:  # only an episode with a release can break or keep it
            add("release_peak", self._peak)
        add("dissipative", self._dissipative)
        off = self._after_off
        violated_at = off.violated_at
        if self.samples and self.last_current != 0.0 and math.isnan(violated_at):  # never disabled
            violated_at = self._last.t if self._last is not None else 0.0
        out.append(Verdict("torque_off", max(off.value, 0.0), 1.0, off.at, violated_at,
                           max(off.share, 1.0 + 1e-9) if not math.isnan(violated_at) else off.share))
        return out

    @property
    def torque_off_bound(self) -> float:
        """W, the torque-off bound of the state the amplifier was disabled in (NaN: never)."""
        return self._off_bound
