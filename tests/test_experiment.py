"""`sea-hil experiment paper`: the paper's claims on the virtual rig, and that each check can fail.

End to end on short lockstep runs (the claims hold; a run whose limits make a claim fail exits 1
and says which; overrides show up everywhere as the values in force), the claims on hand-built
Metrics (each fails for the fault it names, never vacuously), and :func:`analyse` on
synthetic logs whose power after a release is known.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import re
from pathlib import Path

import numpy as np
import pytest

from sea_hil.cli import main
from sea_hil.config.loading import load_config, load_scenario
from sea_hil.experiments.paper import (
    CASES,
    CITATION,
    CONVERGENCE_WINDOW,
    SHORT_DURATION,
    Metrics,
    Release,
    analyse,
    claims,
    failed,
    ideal_release_peak,
)
from sea_hil.log.reader import Log
from sea_hil.log.writer import McapLogger

_spec = importlib.util.spec_from_file_location(
    "sea_hil_readme_sample", Path(__file__).resolve().parent.parent / "tools" / "readme_sample.py")
assert _spec is not None and _spec.loader is not None
_readme_tool = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_readme_tool)
readme_sample, sample_lines = _readme_tool.readme_sample, _readme_tool.sample_lines

CONFIG = load_config()
E_MAX = CONFIG.controller.safety.energy_max
P_MAX = CONFIG.controller.safety.power_max


# --------------------------------------------------------------------------- end to end


def test_paper_experiment_reproduces_the_qualitative_claims(tmp_path, capsys):
    out = tmp_path / "paper"
    assert main(["experiment", "paper", "--short", "--quiet", "--out", str(out)]) == 0
    off, on = Log(out / "paper-off.mcap"), Log(out / "paper-on.mcap")
    e_on = on.arrays("/safety/energy")
    def run_peak(log: Log) -> float:  # true peak power while the run ran (not after its end)
        truth = log.arrays("/sim/truth")
        return float(np.nanmax(truth["P_act"][truth["t"] <= SHORT_DURATION]))

    p_off_true, p_on_true = run_peak(off), run_peak(on)
    # With modulation the stored energy is capped at E_max (+2 %), in every cycle.
    assert np.nanmax(e_on["E_p"]) <= 1.02 * E_MAX
    # Without it, releasing the stored energy gives the paper's > 3.3 W peak ...
    assert p_off_true > 3.3
    assert np.nanmax(off.arrays("/safety/energy")["E_p"]) > 2 * E_MAX
    # ... and modulation cuts the peak power far below that.
    assert p_on_true < 0.3 * p_off_true
    report = (out / "report.md").read_text()
    assert "does NOT hold" not in report and report.count("**holds**") == 4
    # The report cites the paper, defines its terms and says where each column comes from.
    assert CITATION in report and "Roozing" in report and "Energy-based Safety in Series Elastic" in report
    for term in ("**E_p**", "**P_act**", "**Modulation**", "**Category 0 stop** (IEC 60204-1)",
                 "**Category 1 stop** (IEC 60204-1)"):
        assert term in report
    for case in CASES:
        scenario = load_scenario(case.scenario)
        assert f"`{scenario.name}` ({scenario.duration:g} s" in report
    assert "## Differences from the paper" in report
    # The numbers are the logs': the on-run's true peak, read here from its log.
    assert f"{p_on_true:.3f} W" in report and f"{p_off_true:.3f} W" in report
    for case in ("off", "on"):
        figures = sorted((out / f"figures-{case}").glob("*.png"))
        assert len(figures) >= 3 and all(f.stat().st_size > 10_000 for f in figures)
        assert all(f.name in report for f in figures)
    printed = capsys.readouterr().out
    assert str(out / "report.md") in printed and "Foxglove" in printed
    # the README's sample output is this run's (tools/readme_sample.py writes it)
    assert readme_sample() == sample_lines(printed), "README.md's sample is stale: run tools/readme_sample.py"


def test_a_claim_that_fails_exits_1_and_overrides_are_the_values_in_force(tmp_path, capsys):
    """P_max = 10 W: no release comes near it, so "briefly above the limit, then converges" has
    no excursion to stand on; the run must fail, say why, and show P_max = 10 W everywhere."""
    out = tmp_path / "paper"
    override = "controller.safety.power_max=10"
    assert main(["experiment", "paper", "--short", "--out", str(out), "--set", override]) == 1
    on = Log(out / "paper-on.mcap")
    assert on.metadata["sea-hil"]["power_max_W"] == "10.0"  # the run really had P_max = 10 W
    assert np.nanmax(on.arrays("/sim/truth")["P_act"]) < 10.0  # ... and never came near it
    captured = capsys.readouterr()
    assert "power_converges" in captured.err and "never went above P_max = 10 W" in captured.err
    assert "P_max = 10 W" in captured.err  # progress labels
    report = (out / "report.md").read_text()
    for text in (captured.out, report):
        assert "P_max = 10 W" in text and "E_max = 0.25 J" in text
        assert "controller.safety.power_max=10" in text
        assert "E_max = P_max = 0.25" not in text and "P_max = 0.25 W" not in text
    assert "does NOT hold" in report and "(configs/controller.yaml)" not in report
    assert "[!!] With modulation, the power is briefly above the limit P_max = 10 W" in captured.out


# ------------------------------------------------------------------- claims, by hand


def _release(t: float, above_true: float | None = 0.1, above: float | None = 0.1,
             peak: float = 0.7) -> Release:
    return Release(t=t, end=t + 5.0, q0=2.27, P_true_peak=peak, P_peak=0.95 * peak, t_peak=t + 0.03,
                   above_true=above_true, above=above, P_law_at_peak=P_MAX, tau_at_peak=-0.13,
                   tau_ref_at_peak=-0.044, K_at_peak=0.1, tau_ref_rate=10.0)


def _metrics(**kw: object) -> Metrics:
    """A run where every claim holds; ``kw`` breaks one thing."""
    base = Metrics(duration=14.0, E_p_peak=E_MAX, held_energy_true=1.01 * E_MAX,
                   held_energy_true_median=E_MAX, held_energy_true_t=2.4, held_torque_ratio=1.01,
                   tau_peak=0.56, P_act_peak=0.75, P_act_true_peak=0.79, time_above_E=0.0, time_above_P=0.3,
                   time_above_P_true=0.3, longest_P_excursion=0.1, longest_P_excursion_true=0.1,
                   releases=[_release(4.5), _release(9.7)])
    return dataclasses.replace(base, **kw)  # type: ignore[arg-type]


OFF = _metrics(E_p_peak=0.71, P_act_peak=5.6, P_act_true_peak=6.0, time_above_E=5.7)


def _verdicts(off: Metrics = OFF, on: Metrics | None = None) -> dict[str, bool]:
    return {c.key: c.holds for c in claims(off, on or _metrics(), CONFIG)}


def _only_fails(key: str, off: Metrics = OFF, on: Metrics | None = None) -> str:
    results = claims(off, on or _metrics(), CONFIG)
    assert [c.key for c in failed(results)] == [key]
    [c] = failed(results)
    assert c.why_not
    return c.why_not


def test_all_claims_hold_for_a_faithful_reproduction() -> None:
    assert all(_verdicts().values())


@pytest.mark.parametrize("peak", [3.0, 3.3])
def test_off_peak_claim_fails_when_the_release_gives_no_more_than_3_3_W(peak: float) -> None:
    _only_fails("off_peak_power", off=dataclasses.replace(OFF, P_act_true_peak=peak))


def test_claims_on_an_unmeasured_peak_fail() -> None:
    """No true power in the log (NaN): neither the 3.3 W bound nor the reduction can hold."""
    verdicts = _verdicts(off=dataclasses.replace(OFF, P_act_true_peak=math.nan))
    assert not verdicts["off_peak_power"] and not verdicts["power_reduction"]


def test_energy_claim_fails_when_E_p_exceeds_E_max() -> None:
    assert "above E_max" in _only_fails("energy_limit", on=_metrics(E_p_peak=1.1 * E_MAX))


def test_energy_claim_fails_when_the_load_really_stores_more_than_E_max() -> None:
    assert "while held" in _only_fails("energy_limit", on=_metrics(held_energy_true=1.2 * E_MAX))


def test_energy_claim_does_not_pass_vacuously_when_nothing_reached_E_max() -> None:
    why = _only_fails("energy_limit", on=_metrics(E_p_peak=0.5 * E_MAX, held_energy_true=0.5 * E_MAX))
    assert "never reached" in why


def test_energy_claim_fails_without_a_hold_to_check() -> None:
    assert "never held" in _only_fails("energy_limit", on=_metrics(held_energy_true=math.nan))


def test_convergence_claim_does_not_pass_when_the_power_never_exceeded_the_limit() -> None:
    on = _metrics(releases=[_release(4.5, None, None, peak=0.2), _release(9.7, None, None, peak=0.2)])
    assert "no excursion" in _only_fails("power_converges", on=on)


def test_convergence_claim_fails_when_the_power_stays_above_the_limit() -> None:
    late = CONVERGENCE_WINDOW + 0.5
    for on in (_metrics(releases=[_release(4.5), _release(9.7, above_true=late)]),
               _metrics(releases=[_release(4.5, above=late), _release(9.7)])):
        assert "stays above P_max" in _only_fails("power_converges", on=on)


def test_convergence_claim_fails_without_a_release() -> None:
    assert "never releases" in _only_fails("power_converges", on=_metrics(releases=[]))


def test_convergence_claim_holds_if_only_some_releases_exceed_the_limit() -> None:
    assert all(_verdicts(on=_metrics(releases=[_release(4.5), _release(9.7, None, None)])).values())


def test_reduction_claim_fails_without_a_significant_reduction() -> None:
    _only_fails("power_reduction", on=_metrics(P_act_true_peak=0.8 * OFF.P_act_true_peak))


# ------------------------------------------------------------ analyse, synthetic logs

PERIOD = CONFIG.rig.period
T0_NS = 1_800_000_000_000_000_000
RELEASE = 1.0


def _release_log(path: Path, power: np.ndarray) -> Path:
    """A log of 3 s: the load held at 2 rad until RELEASE, then ``power`` (W, per cycle) into it."""
    n = power.size
    lg = McapLogger(path)
    lg.start()
    for k in range(n):
        t = k * PERIOD
        t_ns = T0_NS + round(t * 1e9)
        q = 2.0 if t < RELEASE else 2.0 * math.exp(-(t - RELEASE) / 0.1)
        q_dot = 0.0 if t < RELEASE else -q / 0.1
        tau = -E_MAX * 2 / 2.0 if t < RELEASE else float(power[k] / q_dot)
        lg.log("/sim/truth", t_ns, {"t": t, "q": q, "q_dot": q_dot, "theta": q, "theta_dot": q_dot,
                                    "tau": tau, "tau_m": 0.0, "tau_ext": 0.0, "P_act": float(power[k])})
        lg.log("/sea/state", t_ns, {"t": t, "q": q, "q_dot": q_dot, "theta": q, "theta_dot": q_dot,
                                    "tau": tau, "tau_ref": tau, "tau_m": 0.0, "current": 0.0, "q_ref": 0.0})
        lg.log("/safety/impedance", t_ns, {"t": t, "K": 2 * E_MAX / 4.0, "D": 0.02, "K_nominal": 0.2755,
                                           "D_bar": 0.02, "mode": "on"})
        lg.log("/safety/energy", t_ns, {"t": t, "E_p": min(E_MAX, 0.5 * 2 * E_MAX / 4.0 * q * q),
                                        "P_act": float(power[k]), "energy_max": E_MAX, "power_max": P_MAX})
    lg.log("/safety/supervisor", T0_NS + round(n * PERIOD * 1e9),
           {"t": n * PERIOD, "state": "SAFE", "reason": "END_OF_RUN", "reason_code": 3, "reason_text": "end",
            "stop_category": None, "changed": True})
    lg.close()
    return path


@pytest.fixture()
def one_release(tmp_path: Path):
    scenario = tmp_path / "one-release.yaml"
    scenario.write_text("description: one pull, released at 1 s\nduration: 3.0\nhand:\n  grabs:\n"
                        f"    - {{start: 0.1, target: 2.0, reach_time: 0.5, release: {RELEASE}}}\n")
    return load_scenario(str(scenario))


def _power(above_until: float | None) -> np.ndarray:
    """0.1 W after the release, 3 P_max from the release until ``above_until`` s after it."""
    t = np.arange(600) * PERIOD
    p = np.where(t >= RELEASE, 0.1, 0.0)
    if above_until is not None:
        p[(t >= RELEASE) & (t < RELEASE + above_until)] = 3 * P_MAX
    return p


def test_analyse_finds_the_excursion_after_a_release_and_when_it_ends(tmp_path, one_release) -> None:
    m = analyse(_release_log(tmp_path / "a.mcap", _power(0.3)), CONFIG, one_release)
    [r] = m.releases
    assert r.t == RELEASE
    assert r.P_true_peak == pytest.approx(3 * P_MAX) and r.P_peak == pytest.approx(3 * P_MAX)
    assert r.above_true == pytest.approx(0.3, abs=1.5 * PERIOD)
    assert r.above == pytest.approx(0.3, abs=1.5 * PERIOD)
    assert m.time_above_P == pytest.approx(0.3, abs=1.5 * PERIOD)
    assert m.held_energy_true == pytest.approx(E_MAX)  # 1/2 |tau q| of the held load
    verdict = {c.key: c for c in claims(OFF, m, CONFIG)}["power_converges"]
    assert verdict.holds


def test_analyse_no_excursion_means_the_convergence_claim_fails(tmp_path, one_release) -> None:
    m = analyse(_release_log(tmp_path / "b.mcap", _power(None)), CONFIG, one_release)
    assert [r.above_true for r in m.releases] == [None] and [r.above for r in m.releases] == [None]
    assert not {c.key: c for c in claims(OFF, m, CONFIG)}["power_converges"].holds


def test_analyse_power_above_the_limit_too_long_fails_the_convergence_claim(tmp_path, one_release) -> None:
    m = analyse(_release_log(tmp_path / "c.mcap", _power(1.5)), CONFIG, one_release)
    [r] = m.releases
    assert r.above_true is not None and r.above_true > CONVERGENCE_WINDOW
    assert not {c.key: c for c in claims(OFF, m, CONFIG)}["power_converges"].holds


# ------------------------------------------------------------------------ physics


def test_ideal_release_peak_is_the_critically_damped_closed_form() -> None:
    """M q_dd = -K q - D q_dot with D = 2 sqrt(K M) from rest at q0: q = q0 (1 + w t) e^{-w t}, so
    P = -tau q_dot = M q0^2 w^3 x (1 - x) e^{-2x} (x = w t), largest at x = 1 - 1/sqrt(2)."""
    K, M, q0 = 0.2755, 1.37e-3, 2.27
    w = math.sqrt(K / M)
    x = 1 - 1 / math.sqrt(2)
    exact = M * q0**2 * w**3 * x * (1 - x) * math.exp(-2 * x)
    assert ideal_release_peak(K, 2 * math.sqrt(K * M), M, q0) == pytest.approx(exact, rel=1e-4)
    # no damping: all of 1/2 K q0^2 turns into kinetic energy; peak power K q0^2 w / 2 at q = q0/sqrt(2)
    assert ideal_release_peak(K, 0.0, M, q0) == pytest.approx(0.5 * K * q0**2 * w, rel=1e-4)


def test_report_numbers_are_not_literals() -> None:
    """The report module carries the paper's numbers only as the paper's (no sea-hil result)."""
    source = "".join(Path(__import__(name, fromlist=["x"]).__file__).read_text()
                     for name in ("sea_hil.experiments.paper", "sea_hil.experiments.paper_report"))
    for literal in ("0.79", "6.04", "0.785", "5.63", "14 s", "29 s"):
        assert not re.search(rf"(?<![\d.]){re.escape(literal)}(?![\d])", source), literal
