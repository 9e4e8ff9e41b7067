"""The release-aware law's two parts beyond the paper: a hold-torque cap and a release reflex.

Pure and deterministic (SI units: s, rad, rad/s, Nm, Nm/s).

Why.  A hand can let go of the load at any moment.  The spring torque ``tau0`` it held against
then accelerates the load (``P_act = tau q_dot``) until the motor has moved the flywheel far
enough to null the deflection, which no law can do faster than the physical bound of
:mod:`sea_hil.safety.release_bound` allows (full motor torque after the reaction delay).  The
paper's law (16)-(19) bounds the stored energy ``E_p`` but not ``tau0``: at the energy limit's
switching deflection the hold torque is ``sqrt(2 E_max K_nominal)`` and the release peaks far above
``P_max`` whatever the torque loop does.

Cap.  While held, ``|tau*|`` is limited to ``tau_cap`` (K reduced as in (17): ``K = tau_cap /
|e|``), the largest hold the bound lets a reaction of delay ``d`` release within ``P_max``
(:func:`hold_torque_cap`).  ``d`` is how long the reflex can take to see the release: the load,
accelerated at ``tau_cap / M``, must move :func:`detection_counts` encoder counts
(``release.detection_counts`` plus a margin for ``rig.encoders.noise_counts``), seen at the next
sample (``ceil(t_count / h)`` periods after a release just after a sample), plus
``rig.bus.command_latency``.  Cap and delay are solved together (a higher cap is seen sooner).

Reflex (:class:`ReleaseReflex`).  Held = the load slower than ``release.held_speed`` with a spring
torque above ``release.min_torque``, and an external torque (a hand, a wall: the momentum
observer's estimate ``tau_ext``) balancing at least ``release.held_balance`` of it -- a load the
actuator itself sets moving from rest is not held, so its first count of motion is no release;
its position, or the farthest it is pulled against the spring since, is the anchor.  Released =
it has moved :func:`detection_counts` counts from the anchor towards the spring torque (a hand pulling
moves it the other way).  Then, for at most
``release.reflex_time``, the motor torque is ``-reflex_kp tau - reflex_kd tau_dot`` clamped to the
amplifier: full torque towards null at first, then landing with the flywheel's relative speed
damped; it ends when that command falls below ``release.min_torque`` (nothing left to null).  The
reflex renders K = D = 0 (a free load): it stores nothing, it only takes energy out of the
physical spring, so it is passive; a false trigger only lowers the torque (it fails towards less
torque).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

from sea_hil.config.model import Config, SafetyMode
from sea_hil.errors import ConfigError
from sea_hil.safety.release_bound import ReleaseModel, largest_feasible_hold, release_bound

#: periods of detection delay tried when solving cap and delay together
MAX_DETECTION_PERIODS = 50


@dataclass(frozen=True, slots=True)
class HoldCap:
    """The cap in force and how it was derived."""

    torque: float  # Nm, |tau*| while held (inf = no cap)
    delay: float  # s, reaction delay assumed: detection + command latency
    feasible: float  # Nm, largest hold the bound lets that delay release within P_max
    bound_at_cap: float  # W, the physical bound's peak power at the cap


#: standard deviations of the difference of two noisy load encoder readings a release must exceed
NOISE_SIGMAS = 4.0


def detection_counts(config: Config) -> int:
    """Load encoder counts of motion that mean "let go": ``release.detection_counts``, plus what
    ``rig.encoders.noise_counts`` (std, counts) can fake between the anchor and a later sample
    (:data:`NOISE_SIGMAS` standard deviations of their difference, rounded up)."""
    noise = config.rig.encoders.noise_counts
    margin = math.ceil(NOISE_SIGMAS * math.sqrt(2.0) * noise - 1e-9)
    return config.controller.safety.release.detection_counts + margin


def detection_time(config: Config, hold_torque: float) -> float:
    """s from a release (just after a sample) to the sample that sees the load moved
    :func:`detection_counts` counts, for a load accelerated at ``hold_torque / M``."""
    rig = config.rig
    h = rig.period
    if hold_torque <= 0.0:
        return math.inf
    counts = detection_counts(config)
    res = 2.0 * math.pi / rig.encoders.load_counts_per_rev
    t_move = math.sqrt(2.0 * counts * res * rig.plant.load_inertia / hold_torque)
    return h * math.ceil(t_move / h - 1e-12)


@functools.lru_cache(maxsize=256)
def detectable_hold(config: Config) -> tuple[float, float]:
    """(Nm, s): the largest hold whose release, seen after :func:`detection_counts` load encoder
    counts of motion and the command latency, the physical bound lets any law release within
    P_max, and that reaction delay; cap and delay solved together (a higher hold is seen sooner).
    The release-aware law's cap and the energy filter's for every policy (whatever the law)."""
    safety, rig = config.controller.safety, config.rig
    model = ReleaseModel.from_rig(rig)
    h = rig.period
    for k in range(1, MAX_DETECTION_PERIODS + 1):
        d = k * h + rig.bus.command_latency
        cap = largest_feasible_hold(model, safety.power_max, d)
        if detection_time(config, cap) <= k * h + 1e-12:  # a release of this hold is seen in k periods
            return cap, d
    return 0.0, math.inf


@functools.lru_cache(maxsize=256)
def hold_torque_cap(config: Config) -> HoldCap:
    """The release-aware law's cap on the hold torque (module docstring); :class:`ConfigError`
    when a configured ``hold_torque_max`` is above what the bound allows (unless permitted)."""
    safety = config.controller.safety
    rel = safety.release
    rig = config.rig
    model = ReleaseModel.from_rig(rig)
    latency = rig.bus.command_latency
    if safety.modulation is not SafetyMode.RELEASE_AWARE:
        return HoldCap(math.inf, math.nan, math.nan, math.nan)
    feasible, delay = detectable_hold(config)
    if rel.hold_torque_max == 0.0:
        torque = feasible
    else:
        torque = rel.hold_torque_max
        delay = detection_time(config, torque) + latency
        feasible = largest_feasible_hold(model, safety.power_max, delay)
        if torque > feasible * (1.0 + 1e-9) and not rel.allow_infeasible_hold:
            peak = release_bound(model, min(torque, model.torque_max), delay).peak_power
            raise ConfigError("controller.yaml", "safety.release.hold_torque_max", (
                f"{torque:g} Nm cannot be released within P_max = {safety.power_max:g} W by any law: "
                f"the physical bound (full motor torque {model.torque_max:.3g} Nm after the "
                f"{delay * 1e3:.1f} ms it takes to see the release) peaks at {peak:.3f} W; the "
                f"largest hold it allows is {feasible:.3f} Nm. Use 0 (derive it), a smaller value, "
                "or set allow_infeasible_hold: true"))
    bound = release_bound(model, min(torque, model.torque_max), delay).peak_power if torque > 0 else 0.0
    return HoldCap(torque, delay, feasible, bound)


class ReleaseReflex:
    """Detects a release from the measured state and nulls the spring (module docstring)."""

    __slots__ = ("_anchor", "_balance", "_held", "_kd", "_kp", "_min_torque", "_res", "_sign", "_speed",
                 "_time", "_until", "active", "count")

    def __init__(self, config: Config) -> None:
        rel = config.controller.safety.release
        self._res = detection_counts(config) * 2.0 * math.pi / config.rig.encoders.load_counts_per_rev
        self._speed = rel.held_speed
        self._balance = rel.held_balance
        self._min_torque = rel.min_torque
        self._kp = rel.reflex_kp
        self._kd = rel.reflex_kd
        self._time = rel.reflex_time
        self.count = 0  # reflexes so far
        self.reset()

    def reset(self) -> None:
        """Forget any hold and any reflex in progress."""
        self._anchor = math.nan  # rad, where the load was held
        self._sign = 0.0  # sign of the spring torque it was held against
        self._held = False
        self._until = -math.inf
        self.active = False

    def update(self, t: float, q: float, q_dot: float, tau: float, tau_dot: float,
               tau_ext: float = math.nan) -> bool:
        """One valid sample (s, rad, rad/s, Nm, Nm/s; ``tau_ext`` the estimated external torque on
        the load, Nm, NaN = unknown: the speed alone decides); True while the reflex acts."""
        if self.active:
            nulled = abs(self.torque(tau, tau_dot)) < self._min_torque  # nothing left to null
            if t >= self._until or nulled:
                self.active = False
                self._held = False
            return self.active
        if abs(tau) <= self._min_torque:
            self._held = False
            return False
        sign = math.copysign(1.0, tau)
        if self._held and sign != self._sign:
            self._held = False
        balanced = not -tau_ext * sign < self._balance * abs(tau)  # NaN: unknown, counts as balanced
        if not self._held and abs(q_dot) < self._speed and balanced:  # held here, against tau
            self._held = True
            self._anchor, self._sign = q, sign
        if not self._held:
            return False
        if (q - self._anchor) * sign < 0.0:  # pulled further against the spring: the new anchor
            self._anchor = q
        elif (q - self._anchor) * sign >= self._res - 1e-12:
            self.active = True
            self.count += 1
            self._until = t + self._time
        return self.active

    def torque(self, tau: float, tau_dot: float) -> float:
        """The reflex's motor torque at the flywheel (Nm, unclamped): towards a nulled spring."""
        return -self._kp * tau - self._kd * tau_dot


@dataclass(frozen=True, slots=True)
class Feasibility:
    """What physics allows the configured limits at an unexpected release (SI units)."""

    power_max: float  # W
    delay: float  # s, the fastest reaction: the next sample plus the command latency
    feasible_hold: float  # Nm, the largest hold any law can release within P_max after ``delay``
    law_hold: float  # Nm, the largest hold the law in force renders (inf: no limit, modulation off)
    law_bound: float  # W, the least peak any torque loop gives releasing ``law_hold``

    @property
    def feasible(self) -> bool:
        """The law in force holds nothing that physics could not release within P_max."""
        return self.law_hold <= self.feasible_hold * (1.0 + 1e-9)

    @property
    def infeasible_hold(self) -> bool:
        """The law limits the hold torque, but to more than any law can release within P_max
        (modulation off limits nothing: its hold is infinite and not warned about)."""
        return not self.feasible and math.isfinite(self.law_hold)


def release_feasibility(config: Config) -> Feasibility:
    """Compare the law's largest hold torque with the physical bound (:mod:`sea_hil.safety.release_bound`).

    The paper's law holds at most ``sqrt(2 E_max K_nominal)`` (at the switching deflection q_s),
    the release-aware law its cap (:func:`hold_torque_cap`), modulation off ``K_nominal`` times
    any deflection; the bound assumes the quickest possible reaction, one period plus the command
    latency, so it is the best case for every law.
    """
    rig, safety = config.rig, config.controller.safety
    model = ReleaseModel.from_rig(rig)
    delay = rig.period + rig.bus.command_latency
    p_max = safety.power_max
    feasible = largest_feasible_hold(model, p_max, delay) if p_max > 0.0 else 0.0
    K_nom = config.K_nominal
    if safety.modulation is SafetyMode.OFF:
        hold = math.inf
    elif safety.modulation is SafetyMode.RELEASE_AWARE:
        hold = hold_torque_cap(config).torque
    else:
        hold = math.sqrt(2.0 * safety.energy_max * K_nom)
    held = min(hold, model.torque_max)
    bound = release_bound(model, held, delay).peak_power if held > 0.0 else 0.0
    return Feasibility(p_max, delay, feasible, hold, bound)
