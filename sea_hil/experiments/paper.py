"""``sea-hil experiment paper``: the paper's Sec. IV experiment on the virtual rig, with a report.

Two lockstep runs with the paper's settings from ``configs/`` (200 Hz, K = k/2,
zeta = 1, E_max = 0.25 J, P_act_max = 0.25 W): modulation off on the +-2 rad
pull-and-release (Figs. 6-7), then modulation on including the +-4 rad pull
(Figs. 8-10).  Each run is logged to its own MCAP; the report (Markdown + PNG
figures) is computed from the logs alone, so it says what a user would find in
them, and puts sea-hil's numbers next to the paper's.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

import numpy as np

from sea_hil.config.model import Config
from sea_hil.config.scenario import Scenario
from sea_hil.log.reader import LOG_TIME, Log
from sea_hil.resources import layout_path
from sea_hil.session import RunResult


@dataclass(frozen=True)
class Case:
    """One run of the experiment."""

    key: str
    title: str
    scenario: str
    modulation: str
    figures: str  # the paper's figures this run corresponds to


CASES = (
    Case("off", "safety off (no modulation)", "paper-pull-release", "off", "Figs. 6-7"),
    Case("on", "safety on (E_max = P_max = 0.25)", "paper-pull-release-4rad", "on", "Figs. 8-10"),
)

#: What the paper reports in Sec. IV (read off the text; the figures are not numeric data).
PAPER = {
    "off": {"E_p": "approx. 0.7 J", "tau": "approx. 0.66 Nm", "P_act": "over 3.3 W"},
    "on": {"E_p": "limited to 0.25 J", "tau": "lower than off", "P_act": "almost 0.6 W"},
}

#: Simulated seconds of the shortened (``--short``) runs: the first pull and its release.
SHORT_DURATION = 7.0
#: The load counts as held still below this speed (rad/s) and beyond this deflection (rad).
HELD_SPEED = 0.05
HELD_DEFLECTION = 0.5
#: "Above a limit" means above it by more than float round-off (E_p = E_max exactly when limited).
ABOVE = 1.0 + 1e-9
#: After a release, the actuation power must be back under P_max within this time (s)
#: for the report to call it "converging quickly".
CONVERGENCE_WINDOW = 1.0


@dataclass
class Metrics:
    """Peaks and times computed from one log."""

    duration: float
    E_p_peak: float
    held_energy_true: float  # max 1/2 |tau q| of the true state while the load is held still, J
    tau_peak: float
    P_act_peak: float
    P_act_true_peak: float
    time_above_E: float
    time_above_P: float
    time_above_P_true: float
    longest_P_excursion: float
    longest_P_excursion_true: float
    P_after_release: list[float]  # measured P_act CONVERGENCE_WINDOW after each release
    final_state: str
    final_reason: str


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
    hand = scenario.config.hand
    return [] if hand is None else [g.release for g in hand.grabs]


def analyse(log_path: Path, config: Config, scenario: Scenario) -> Metrics:
    """The report's numbers, from the log alone (plus the scenario's release times)."""
    log = Log(log_path)
    energy = log.arrays("/safety/energy")
    state = log.arrays("/sea/state")
    truth = log.arrays("/sim/truth")
    t = energy[LOG_TIME] * 1e-9
    t0 = t[0] if t.size else 0.0
    t = t - t0
    dt = config.rig.period
    e_max = config.controller.safety.energy_max
    p_max = config.controller.safety.power_max
    if truth.get(LOG_TIME) is None or not truth[LOG_TIME].size:
        raise ValueError(f"{log_path}: no /sim/truth (the report needs the virtual rig's ground truth)")
    # the true state while the controller ran (after its last cycle the torque is off: the
    # post-stop observation belongs to the stop, not to the rendered impedance)
    tt = truth[LOG_TIME] * 1e-9 - t0
    controlled = tt <= (t[-1] if t.size else 0.0)
    truth = {name: values[controlled] for name, values in truth.items()}
    tt = tt[controlled]
    p_true = truth["P_act"]
    held = (np.abs(truth["q_dot"]) < HELD_SPEED) & (np.abs(truth["q"]) > HELD_DEFLECTION)
    after = []
    for release in release_times(scenario):
        idx = np.searchsorted(t, release + CONVERGENCE_WINDOW)
        if idx < t.size:
            after.append(float(energy["P_act"][idx]))
    sup = log.messages("/safety/supervisor")
    return Metrics(
        duration=float(t[-1]) if t.size else 0.0,
        E_p_peak=float(np.nanmax(energy["E_p"])),
        held_energy_true=float(np.max(0.5 * np.abs(truth["tau"][held] * truth["q"][held])))
        if held.any() else float("nan"),
        tau_peak=float(np.nanmax(np.abs(state["tau"]))),
        P_act_peak=float(np.nanmax(energy["P_act"])),
        P_act_true_peak=float(np.nanmax(p_true)) if p_true.size else float("nan"),
        time_above_E=float(np.sum(energy["E_p"] > e_max * ABOVE) * dt),
        time_above_P=float(np.sum(energy["P_act"] > p_max * ABOVE) * dt),
        time_above_P_true=float(np.sum(p_true > p_max * ABOVE) * dt),
        longest_P_excursion=_excursions(t, energy["P_act"] > p_max),
        longest_P_excursion_true=_excursions(tt, p_true > p_max) if p_true.size else float("nan"),
        P_after_release=after,
        final_state=sup[-1]["state"] if sup else "",
        final_reason=sup[-1]["reason"] if sup else "",
    )


def claims(m_off: Metrics, m_on: Metrics, config: Config) -> list[tuple[str, bool, str]]:
    """The paper's qualitative claims, each with a verdict and the numbers behind it."""
    e_max = config.controller.safety.energy_max
    p_max = config.controller.safety.power_max
    return [
        ("Without modulation, releasing the stored energy gives a peak actuation power of over 3.3 W",
         m_off.P_act_true_peak > 3.3,
         f"true peak {m_off.P_act_true_peak:.2f} W, measured {m_off.P_act_peak:.2f} W"),
        (f"With modulation, the stored energy is limited to E_max = {e_max} J",
         m_on.E_p_peak <= 1.02 * e_max and m_on.held_energy_true <= 1.05 * e_max,
         f"peak E_p {m_on.E_p_peak:.3f} J (eq. 16); energy of the spring the load really feels while "
         f"held, 1/2 |tau q| from the rig's true state: {m_on.held_energy_true:.3f} J"),
        ("With modulation, the power is briefly above the limit just after release, then converges",
         m_on.longest_P_excursion < CONVERGENCE_WINDOW and all(p <= p_max for p in m_on.P_after_release),
         f"longest excursion above {p_max} W: {m_on.longest_P_excursion:.3f} s measured, "
         f"{m_on.longest_P_excursion_true:.3f} s true; P_act {CONVERGENCE_WINDOW:g} s after each release: "
         + ", ".join(f"{p:.3f} W" for p in m_on.P_after_release)),
        ("With modulation, the peak power is a significant reduction over the unmodulated run",
         m_on.P_act_true_peak < 0.5 * m_off.P_act_true_peak,
         f"{m_on.P_act_true_peak:.2f} W vs {m_off.P_act_true_peak:.2f} W (true)"),
    ]


def write_report(out: Path, config: Config, results: dict[str, tuple[Case, RunResult, Metrics, list[Path]]],
                 short: bool) -> Path:
    """report.md next to the logs and figures."""
    e_max = config.controller.safety.energy_max
    p_max = config.controller.safety.power_max
    lines = [
        "# sea-hil: the paper's Sec. IV experiment on the virtual rig",
        "",
        f"Generated {datetime.now().isoformat(timespec='seconds')} by `sea-hil experiment paper"
        f"{' --short' if short else ''}`. Rate {config.rig.control_rate:g} Hz, "
        f"K_nominal = {config.controller.impedance.nominal_stiffness_ratio:g} k, "
        f"zeta = {config.controller.impedance.damping_ratio:g}, E_max = {e_max} J, P_act_max = {p_max} W "
        "(configs/controller.yaml). Every number below is computed from the MCAP logs.",
        "",
        "| quantity | paper, off | sea-hil, off | paper, on | sea-hil, on |",
        "|---|---|---|---|---|",
    ]
    m = {k: v[2] for k, v in results.items()}
    rows = [
        ("peak stored energy E_p", "E_p", lambda x: f"{x.E_p_peak:.3f} J"),
        ("peak torque \\|tau\\|", "tau", lambda x: f"{x.tau_peak:.3f} Nm"),
        ("peak actuation power after release (true)", "P_act", lambda x: f"{x.P_act_true_peak:.3f} W"),
        ("peak actuation power after release (measured)", "P_act", lambda x: f"{x.P_act_peak:.3f} W"),
    ]
    for label, key, fmt in rows:
        off, on = PAPER["off"][key], PAPER["on"][key]
        lines.append(f"| {label} | {off} | {fmt(m['off'])} | {on} | {fmt(m['on'])} |")
    lines += [
        f"| time with E_p > E_max | - | {m['off'].time_above_E:.3f} s | - | {m['on'].time_above_E:.3f} s |",
        f"| time with P_act > P_max (true / measured) | - | {m['off'].time_above_P_true:.3f} / "
        f"{m['off'].time_above_P:.3f} s | - | {m['on'].time_above_P_true:.3f} / "
        f"{m['on'].time_above_P:.3f} s |",
        f"| longest excursion above P_max (true / measured) | - | {m['off'].longest_P_excursion_true:.3f} / "
        f"{m['off'].longest_P_excursion:.3f} s | \"briefly\" | {m['on'].longest_P_excursion_true:.3f} / "
        f"{m['on'].longest_P_excursion:.3f} s |",
        "",
        "True power is the virtual rig's ground truth (tau q_dot from the simulated state, `/sim/truth`); "
        "measured power is what the controller sees from quantised encoders and filtered velocities "
        "(`/safety/energy`).",
        "",
        "## The paper's claims",
        "",
    ]
    for text, ok, numbers in claims(m["off"], m["on"], config):
        lines.append(f"- **{'holds' if ok else 'does NOT hold'}**: {text} ({numbers}).")
    lines += ["", "## Runs", ""]
    for case, result, metrics, figures in results.values():
        log = result.log_path.name if result.log_path else "-"
        lines += [
            f"### {case.title} ({case.figures})",
            "",
            f"Scenario `{case.scenario}`, log `{log}`, {result.summary.cycles} cycles, "
            f"ended {metrics.final_state} ({metrics.final_reason}).",
            "",
        ]
        lines += [f"![{f.stem}]({f.relative_to(out).as_posix()})" for f in figures]
        lines.append("")
    lines += [
        "## Open the logs in Foxglove",
        "",
        "Foxglove (desktop app or https://app.foxglove.dev): *Open local file* and pick a `.mcap` above, "
        f"then *Layout -> Import from file* `{layout_path()}`. See docs/foxglove.md.",
        "",
    ]
    path = out / "report.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path
