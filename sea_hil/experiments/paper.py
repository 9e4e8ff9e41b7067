"""``sea-hil experiment paper``: the paper's Sec. IV experiment on the virtual rig, with a report.

W. Roozing, S. S. Groothuis, S. Stramigioli, "Energy-based Safety in Series Elastic Actuation".
Lockstep runs with the settings of ``configs/`` (the paper's: 200 Hz, K = k/2, zeta = 1,
E_max = 0.25 J, P_act_max = 0.25 W) plus any ``--set`` overrides: modulation off on the +-2 rad
pull-and-release (Figs. 6-7), then modulation on including the +-4 rad pulls (Figs. 8-10).
Each run is logged to its own MCAP; every number of the report (Markdown + PNG figures) is
computed from the logs (plus the scenario's release times), so it says what a user would find in
them, and is put next to the paper's.

A run is a :class:`Case` (a column of the report): a scenario, the modulation and any further
settings of its own (``overrides``, e.g. another torque law), compared with one of the paper's
two experiments (``paper``).  A variant is one more entry of :data:`CASES`; its column, its
settings and its notes on the differences from the paper follow from it.

The report can end with the release envelope (:mod:`sea_hil.experiments.envelope`, run by the
CLI): the peak released power over all hold deflections, of which the runs above are points.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sea_hil.config.model import Config, SafetyMode
from sea_hil.config.scenario import Scenario
from sea_hil.errors import LogError
from sea_hil.log.reader import LOG_TIME, Log
from sea_hil.numerics import expm

CITATION = ('W. Roozing, S. S. Groothuis and S. Stramigioli, "Energy-based Safety in Series Elastic '
            'Actuation"')


@dataclass(frozen=True)
class Case:
    """One run of the experiment: a column of the report."""

    key: str
    scenario: str
    modulation: str
    figures: str  # the paper's figures this run corresponds to
    paper: str  # which of the paper's experiments (a key of PAPER) it is compared with
    overrides: tuple[str, ...] = ()  # further settings of this run (a variant), as --set KEY=VALUE

    def run_overrides(self) -> list[str]:
        """The ``--set`` overrides this run adds to the user's (they come last, so they win)."""
        return [f"controller.safety.modulation={self.modulation}", *self.overrides]


CASES = (
    Case("off", "paper-pull-release", "off", "Figs. 6-7", "off"),
    Case("on", "paper-pull-release-4rad", "on", "Figs. 8-10", "on"),
)

#: What the paper reports in Sec. IV (read off the text; the figures are not numeric data).
PAPER = {
    "off": {"E_p": "approx. 0.7 J", "tau": "approx. 0.66 Nm", "P_act": "over 3.3 W"},
    "on": {"E_p": "limited to 0.25 J", "tau": "lower than off", "P_act": "almost 0.6 W"},
}
#: The paper's numbers behind PAPER's text (J, W).
PAPER_E_OFF = 0.7
PAPER_P_OFF_BOUND = 3.3
PAPER_P_ON_PEAK = 0.6

#: Simulated seconds of the shortened (``--short``) runs: the first pull and its release.
SHORT_DURATION = 7.0
#: The load counts as held still below this speed (rad/s) and beyond this deflection (rad).
HELD_SPEED = 0.05
HELD_DEFLECTION = 0.5
#: "Above a limit" means above it by more than float round-off (E_p = E_max exactly when limited).
ABOVE = 1.0 + 1e-9
#: After a release, the actuation power must be back under P_max within this time (s) -- and stay
#: under it until the hand takes the load again -- for "converges quickly".
CONVERGENCE_WINDOW = 1.0
#: "Limited to E_max": the peak E_p within this share of E_max, on both sides (reached, not exceeded).
ENERGY_TOLERANCE = 0.02
#: ... and the energy of the spring the load really feels while held within this share above it.
HELD_ENERGY_TOLERANCE = 0.05
#: "A significant reduction": the modulated peak below this share of the unmodulated one.
REDUCTION = 0.5
#: The time after each release (s) over which the velocity estimate's lag is fitted.
LAG_WINDOW = 0.2


#: What each modulation law is (a law without an entry is named by its config value).
MODULATION_TEXT = {SafetyMode.ON: "on: eqs. (16)-(19)", SafetyMode.OFF: "off: nominal K and D",
                   SafetyMode.RELEASE_AWARE: "release-aware: (16)-(19), hold-torque cap, release reflex"}


def case_title(case: Case, config: Config) -> str:
    """What a run is, with the values in force (``config`` is the run's own)."""
    safety = config.controller.safety
    if safety.modulation is SafetyMode.OFF:
        title = "safety off (no modulation)"
    else:
        title = (f"safety {safety.modulation.value} (E_max = {safety.energy_max:g} J, "
                 f"P_max = {safety.power_max:g} W)")
    return f"{title} [{', '.join(case.overrides)}]" if case.overrides else title


def settings(config: Config) -> dict[str, str]:
    """The settings of a run that the paper names, as in force (label -> value with unit)."""
    imp, safety = config.controller.impedance, config.controller.safety
    k = config.rig.plant.spring_stiffness
    off_note = " (not in force: modulation off)" if safety.modulation is SafetyMode.OFF else ""
    return {
        "control rate": f"{config.rig.control_rate:g} Hz",
        "K_nominal": f"{imp.nominal_stiffness_ratio:g} k = {imp.nominal_stiffness_ratio * k:.4g} Nm/rad",
        "zeta": f"{imp.damping_ratio:g}",
        "modulation": MODULATION_TEXT.get(safety.modulation, safety.modulation.value),
        "E_max": f"{safety.energy_max:g} J{off_note}",
        "P_max": f"{safety.power_max:g} W{off_note}",
        "torque law": imp.torque_law.value,
    }


def settings_line(runs: Sequence[tuple[str, Config]]) -> str:
    """One line of the settings in force: the ones all runs share once, the others per run."""
    table = [(key, settings(config)) for key, config in runs]
    parts = []
    for label in ("control rate", "K_nominal", "zeta", "torque law"):
        values = {s[label] for _, s in table}
        parts.append(f"{label} {values.pop()}" if len(values) == 1 else
                     f"{label} " + ", ".join(f"{s[label]} ({key})" for key, s in table))
    mods = []
    for key, config in runs:
        safety = config.controller.safety
        mods.append(f"{safety.modulation.value} ({key})" if safety.modulation is SafetyMode.OFF else
                    f"{safety.modulation.value} ({key}: E_max {safety.energy_max:g} J, "
                    f"P_max {safety.power_max:g} W)")
    return ", ".join(parts) + "; modulation " + ", ".join(mods)


# ------------------------------------------------------------------------------ analysis


@dataclass(frozen=True)
class Release:
    """The actuation power after one release of the load (times in s of the scenario, W, Nm).

    The window runs from the release to when the hand takes the load again (``end``: the next
    grab's start, or the end of the run).  ``above_true``/``above``: how long after the release
    the true/measured power is last above P_max, plus one period, i.e. when it is back under it
    for good; None when it never exceeds P_max in the window.
    """

    t: float
    end: float
    q0: float  # rad, the true load angle at the release
    P_true_peak: float
    P_peak: float
    t_peak: float  # time of the measured peak
    above_true: float | None
    above: float | None
    P_law_at_peak: float  # tau* q_dot at the measured peak: the power the law asks for (eq. 19)
    tau_at_peak: float  # measured spring torque there
    tau_ref_at_peak: float  # tau* there
    K_at_peak: float  # rendered stiffness there, Nm/rad
    tau_ref_rate: float  # largest |d tau*/dt| in the 0.1 s after the release, Nm/s


@dataclass(frozen=True)
class Metrics:
    """Peaks and times computed from one log (SI units)."""

    duration: float  # s of control
    E_p_peak: float
    held_energy_true: float  # max 1/2 |tau q| of the true state while the load is held still, J
    held_energy_true_median: float  # its median over the holds, J
    held_energy_true_t: float  # s, when the max is
    held_torque_ratio: float  # true tau / tau* there (1 = the law's torque exactly)
    tau_peak: float
    P_act_peak: float
    P_act_true_peak: float
    time_above_E: float
    time_above_P: float
    time_above_P_true: float
    longest_P_excursion: float
    longest_P_excursion_true: float
    releases: list[Release] = field(default_factory=list)
    velocity_lag: float = math.nan  # s, least-squares lag of the measured q_dot behind the true one
    peak_q_dot_true: float = math.nan  # rad/s, true load speed at the true power peak
    peak_q_dot: float = math.nan  # rad/s, measured load speed there
    peak_tau_true: float = math.nan  # Nm, true spring torque there
    peak_tau: float = math.nan  # Nm, measured spring torque there
    final_state: str = ""
    final_reason: str = ""


def ideal_release_peak(K: float, D: float, M: float, q0: float, horizon: float = 2.0,
                       step: float = 1e-4) -> float:
    """Peak P_act (W) of an ideally rendered impedance (7), M q_dd = -K q - D q_dot, released at
    rest from q0 (rad): the load alone on the spring-damper, sampled exactly every ``step`` s."""
    phi = expm(np.array([[0.0, 1.0], [-K / M, -D / M]]) * step)
    x = np.array([q0, 0.0])
    peak = 0.0
    for _ in range(int(horizon / step)):
        x = phi @ x
        peak = max(peak, float(-(K * x[0] + D * x[1]) * x[1]))
    return peak


def _excursions(t: np.ndarray, above: np.ndarray) -> float:
    """Longest contiguous time (s) the boolean series is True."""
    longest = 0.0
    start = None
    for ti, a in zip(t, above, strict=True):
        if a and start is None:
            start = ti
        elif not a and start is not None:
            longest = max(longest, ti - start)
            start = None
    if start is not None:
        longest = max(longest, t[-1] - start)
    return float(longest)


def release_times(scenario: Scenario) -> list[float]:
    """When the scenario's hand lets go of the load (s)."""
    return [r for r, _ in release_segments(scenario, math.inf)]


def release_segments(scenario: Scenario, run_end: float) -> list[tuple[float, float]]:
    """(release, next grab's start or ``run_end``) for each release within the run (s)."""
    hand = scenario.config.hand
    grabs = [] if hand is None else list(hand.grabs)
    out = []
    for i, g in enumerate(grabs):
        end = grabs[i + 1].start if i + 1 < len(grabs) else run_end
        if g.release < run_end:
            out.append((g.release, min(end, run_end)))
    return out


def _last_above(t: np.ndarray, p: np.ndarray, limit: float, release: float, period: float) -> float | None:
    above = np.flatnonzero(p > limit * ABOVE)
    return None if not above.size else float(t[above[-1]] + period - release)


def analyse(log_path: Path, config: Config, scenario: Scenario) -> Metrics:
    """The report's numbers, from the log alone (plus the scenario's release times).

    Times are the scenario's (the rig's plant time, from ``/sim/truth``), so a release lines up
    with the hand of the scenario.
    """
    log = Log(log_path)
    energy = log.arrays("/safety/energy")
    state = log.arrays("/sea/state")
    imp = log.arrays("/safety/impedance")
    truth = log.arrays("/sim/truth")
    dt = config.rig.period
    e_max = config.controller.safety.energy_max
    p_max = config.controller.safety.power_max
    if truth.get(LOG_TIME) is None or not truth[LOG_TIME].size:
        raise LogError(f"{log_path}: no /sim/truth (the report needs the virtual rig's ground truth)")
    if energy.get(LOG_TIME) is None or not energy[LOG_TIME].size:
        raise LogError(f"{log_path}: no /safety/energy (the run has no control cycle)")
    t_ns = energy[LOG_TIME]
    # the true state while the controller ran (after its last cycle the torque is off: the
    # post-stop observation belongs to the stop, not to the rendered impedance)
    controlled = truth[LOG_TIME] <= t_ns[-1]
    truth = {name: values[controlled] for name, values in truth.items()}
    tt = truth["t"]
    # the true sample at (or just before) each cycle, and the cycles on the plant's time line
    at = np.clip(np.searchsorted(truth[LOG_TIME], t_ns, side="right") - 1, 0, None)
    t = tt[at] + (t_ns - truth[LOG_TIME][at]) * 1e-9
    p_true = truth["P_act"]
    p_meas = energy["P_act"]
    q_dot_true_c, q_dot_c = truth["q_dot"][at], state["q_dot"]

    held = (np.abs(truth["q_dot"][at]) < HELD_SPEED) & (np.abs(truth["q"][at]) > HELD_DEFLECTION)
    held_energy = 0.5 * np.abs(truth["tau"][at] * truth["q"][at])
    k_held = int(np.flatnonzero(held)[np.argmax(held_energy[held])]) if held.any() else -1

    releases = []
    lag_num = lag_den = 0.0
    accel_true = np.gradient(q_dot_true_c, t) if t.size > 1 else np.zeros_like(t)
    for r, end in release_segments(scenario, float(t[-1]) + dt):
        wt, wc = (tt >= r) & (tt < end), (t >= r) & (t < end)
        if not wc.any():
            continue
        i = int(np.flatnonzero(wc)[np.argmax(p_meas[wc])])
        soon = wc & (t < r + 0.1)
        rate = np.abs(np.diff(state["tau_ref"][soon])) / dt if soon.sum() > 1 else np.zeros(1)
        releases.append(Release(
            t=r, end=end, q0=float(np.interp(r, tt, truth["q"])),
            P_true_peak=float(np.max(p_true[wt])) if wt.any() else math.nan,
            P_peak=float(p_meas[i]), t_peak=float(t[i]),
            above_true=_last_above(tt[wt], p_true[wt], p_max, r, dt),
            above=_last_above(t[wc], p_meas[wc], p_max, r, dt),
            P_law_at_peak=float(state["tau_ref"][i] * state["q_dot"][i]),
            tau_at_peak=float(state["tau"][i]), tau_ref_at_peak=float(state["tau_ref"][i]),
            K_at_peak=float(imp["K"][i]), tau_ref_rate=float(np.max(rate))))
        fit = (t >= r) & (t < min(end, r + LAG_WINDOW))  # q_dot_meas(t) ~ q_dot_true(t - lag)
        lag_num += float(np.sum((q_dot_true_c[fit] - q_dot_c[fit]) * accel_true[fit]))
        lag_den += float(np.sum(accel_true[fit] ** 2))

    j = int(np.argmax(p_true[at]))  # the cycle of the true power peak
    sup = log.messages("/safety/supervisor")
    return Metrics(
        duration=float(t[-1] - t[0]),
        E_p_peak=float(np.nanmax(energy["E_p"])),
        held_energy_true=float(held_energy[k_held]) if k_held >= 0 else math.nan,
        held_energy_true_median=float(np.median(held_energy[held])) if k_held >= 0 else math.nan,
        held_energy_true_t=float(t[k_held]) if k_held >= 0 else math.nan,
        held_torque_ratio=float(truth["tau"][at][k_held] / state["tau_ref"][k_held])
        if k_held >= 0 else math.nan,
        tau_peak=float(np.nanmax(np.abs(state["tau"]))),
        P_act_peak=float(np.nanmax(p_meas)),
        P_act_true_peak=float(np.nanmax(p_true)) if p_true.size else math.nan,
        time_above_E=float(np.sum(energy["E_p"] > e_max * ABOVE) * dt),
        time_above_P=float(np.sum(p_meas > p_max * ABOVE) * dt),
        time_above_P_true=float(np.sum(p_true > p_max * ABOVE) * dt),
        longest_P_excursion=_excursions(t, p_meas > p_max * ABOVE),
        longest_P_excursion_true=_excursions(tt, p_true > p_max * ABOVE) if p_true.size else math.nan,
        releases=releases,
        velocity_lag=lag_num / lag_den if lag_den > 0 else math.nan,
        peak_q_dot_true=float(q_dot_true_c[j]), peak_q_dot=float(q_dot_c[j]),
        peak_tau_true=float(truth["tau"][at][j]), peak_tau=float(state["tau"][j]),
        final_state=sup[-1]["state"] if sup else "",
        final_reason=sup[-1]["reason"] if sup else "",
    )


# -------------------------------------------------------------------------------- claims


@dataclass(frozen=True)
class Claim:
    """One of the paper's claims, its verdict on the logs and the numbers behind it."""

    key: str
    text: str
    holds: bool
    numbers: str
    why_not: str = ""  # what failed, when it does not hold


def _ok(x: float, test: Callable[[float], bool]) -> bool:
    """``test(x)`` for a finite x; a NaN (nothing measured) never passes."""
    return math.isfinite(x) and test(x)


def back_text(a: float | None) -> str:
    return "never above" if a is None else f"+{a:.3f} s"


def _release_text(r: Release) -> str:
    return (f"{r.t:g} s: peak {r.P_true_peak:.3f} / {r.P_peak:.3f} W, back under P_max at "
            f"{back_text(r.above_true)} / {back_text(r.above)}")


def claims(m_off: Metrics, m_on: Metrics, config: Config) -> list[Claim]:
    """The paper's qualitative claims, each with a verdict and the numbers behind it.

    ``config`` is the modulated run's (its E_max and P_max are the limits in force).
    """
    e_max = config.controller.safety.energy_max
    p_max = config.controller.safety.power_max
    out = []

    why = "" if _ok(m_off.P_act_true_peak, lambda x: x > PAPER_P_OFF_BOUND) else (
        f"the true peak {m_off.P_act_true_peak:.2f} W is not over {PAPER_P_OFF_BOUND} W")
    out.append(Claim(
        "off_peak_power",
        f"Without modulation, releasing the stored energy gives a peak actuation power of over "
        f"{PAPER_P_OFF_BOUND} W", not why,
        f"true peak {m_off.P_act_true_peak:.2f} W, measured {m_off.P_act_peak:.2f} W", why))

    whys = []
    if not _ok(m_on.E_p_peak, lambda x: x <= (1 + ENERGY_TOLERANCE) * e_max):
        whys.append(f"peak E_p {m_on.E_p_peak:.3f} J is above E_max = {e_max:g} J (+{ENERGY_TOLERANCE:.0%})")
    elif not _ok(m_on.E_p_peak, lambda x: x >= (1 - ENERGY_TOLERANCE) * e_max):
        whys.append(f"peak E_p {m_on.E_p_peak:.3f} J never reached E_max = {e_max:g} J: the pulls stored "
                    "too little for the limit to act, nothing was limited")
    if not _ok(m_on.held_energy_true, lambda x: x <= (1 + HELD_ENERGY_TOLERANCE) * e_max):
        whys.append("the load was never held still beyond "
                    f"{HELD_DEFLECTION} rad" if math.isnan(m_on.held_energy_true) else
                    f"the spring the load feels while held stores {m_on.held_energy_true:.3f} J, above "
                    f"E_max = {e_max:g} J (+{HELD_ENERGY_TOLERANCE:.0%})")
    out.append(Claim(
        "energy_limit", f"With modulation, the stored energy is limited to E_max = {e_max:g} J", not whys,
        f"peak E_p {m_on.E_p_peak:.3f} J (eq. 16); energy of the spring the load really feels while "
        f"held, 1/2 |tau q| from the rig's true state: {m_on.held_energy_true:.3f} J", "; ".join(whys)))

    whys = []
    rel = m_on.releases
    if not rel:
        whys.append("the scenario never releases the load")
    elif all(r.above_true is None for r in rel):
        whys.append(f"the true power never went above P_max = {p_max:g} W after a release: there was no "
                    "excursion to converge from")
    for r in rel:
        for what, a in (("true", r.above_true), ("measured", r.above)):
            if a is not None and not a < CONVERGENCE_WINDOW:
                whys.append(f"after the release at {r.t:g} s the {what} power stays above P_max until "
                            f"+{a:.3f} s (not under it within {CONVERGENCE_WINDOW:g} s)")
    out.append(Claim(
        "power_converges",
        f"With modulation, the power is briefly above the limit P_max = {p_max:g} W just after release, "
        f"then converges (back under it within {CONVERGENCE_WINDOW:g} s)", not whys,
        "after the releases at " + "; ".join(_release_text(r) for r in rel) + " (true / measured)"
        if rel else "no release", "; ".join(whys)))

    ok = _ok(m_on.P_act_true_peak, lambda x: x < REDUCTION * m_off.P_act_true_peak)
    out.append(Claim(
        "power_reduction",
        "With modulation, the peak power is a significant reduction over the unmodulated run "
        f"(below {REDUCTION:.0%} of it)", ok,
        f"{m_on.P_act_true_peak:.2f} W vs {m_off.P_act_true_peak:.2f} W (true)",
        "" if ok else f"{m_on.P_act_true_peak:.2f} W is not below {REDUCTION:.0%} of "
                      f"{m_off.P_act_true_peak:.2f} W"))
    return out


def failed(results: Sequence[Claim]) -> list[Claim]:
    """The claims that do not hold."""
    return [c for c in results if not c.holds]
