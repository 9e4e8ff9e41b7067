"""`sea-hil experiment envelope`: the release envelope asserts physics, not printed numbers.

A coarse lockstep envelope (q_s among its points) of every available law: the hold is the one
each law renders, no law releases a hold more gently than the physical bound allows, modulation
on is worst at (or next to) the switching deflection; the numbers do not depend on the number of
jobs, and a point run again with its MCAP log shows the sweep's peak in its /sim/truth.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from sea_hil.cli import main
from sea_hil.config.loading import load_config
from sea_hil.experiments.envelope import (
    FULL,
    LAWS,
    QUICK,
    Envelope,
    law_status,
    nominal_stiffness,
    rerun_point,
    run_envelope,
    sweep_points,
    switching_deflection,
    to_mapping,
    worst_case,
    write_outputs,
)
from sea_hil.experiments.paper_report import EnvelopeReport, _envelope_section
from sea_hil.log.reader import Log
from sea_hil.resources import CONFIG_DIR

CONFIG = load_config()
K_NOMINAL = nominal_stiffness(CONFIG)
E_MAX = CONFIG.controller.safety.energy_max
Q_S = switching_deflection(CONFIG)
#: the bound is continuous in time and frictionless, the measured peak sampled: allow this share
BOUND_TOLERANCE = 0.02
#: the torque loop holds the law's torque to within this (Nm) plus this share (friction, no integral)
HOLD_ABS, HOLD_REL = 3e-3, 0.02


@pytest.fixture(scope="module")
def envelope() -> Envelope:
    """The quick envelope of every available law, on two workers."""
    return run_envelope(settings=QUICK, jobs=2)


def test_the_sweep_covers_the_range_and_includes_q_s_exactly() -> None:
    full = sweep_points(Q_S, FULL)
    assert len(full) >= 30 and full == sorted(full) and len(set(full)) == len(full)
    assert full[0] <= 0.2 and full[-1] >= 4.0 and Q_S in full
    near = [q for q in full if abs(q - Q_S) <= FULL.window]
    assert len(near) >= len(full) // 4  # refined around q_s
    # a --point rerun of a quick point is the same run as in the full sweep
    assert dataclasses.replace(QUICK, points=FULL.points, phases=FULL.phases) == FULL
    quick = sweep_points(Q_S, QUICK)
    assert len(quick) == QUICK.points and Q_S in quick
    k = CONFIG.controller.impedance.nominal_stiffness_ratio * CONFIG.rig.plant.spring_stiffness
    assert math.isclose(Q_S, math.sqrt(2 * E_MAX / k))


def test_every_available_law_ran_and_off_and_on_are_available(envelope: Envelope) -> None:
    available = {s.name for s in envelope.laws if s.available}
    assert {"off", "on"} <= available
    for law in available:
        points = envelope.of(law)
        assert [r.target for r in points] == envelope.targets
        assert all(len(r.phases) == QUICK.phases for r in points)
        # the worst phase is the highest peak of the point's phases
        assert all(r.worst.peak_power == max(p.peak_power for p in r.phases) for r in points)


def test_the_hold_is_the_law_s_torque_at_the_held_deflection(envelope: Envelope) -> None:
    k_hand = envelope.hand[0]
    laws = {"off": lambda q: K_NOMINAL * q, "on": lambda q: min(K_NOMINAL * q, 2 * E_MAX / q)}
    for law, torque in laws.items():
        for r in envelope.of(law):
            w = r.worst
            # held still, within the hand's compliance of the target
            assert w.hold_speed < 1e-2
            assert w.hold_deflection == pytest.approx(r.target - w.hold_torque / k_hand, abs=2e-3)
            assert w.hold_torque == pytest.approx(torque(w.hold_deflection), rel=HOLD_REL, abs=HOLD_ABS)
    at_qs = next(r for r in envelope.of("on") if r.target == Q_S)
    assert at_qs.worst.hold_torque == pytest.approx(math.sqrt(2 * E_MAX * K_NOMINAL), rel=HOLD_REL)


def test_no_law_releases_a_hold_more_gently_than_physics_allows(envelope: Envelope) -> None:
    assert envelope.delay == CONFIG.rig.period
    for r in envelope.results:
        assert math.isfinite(r.bound.peak_power), (r.law, r.target, r.bound.note)
        assert r.worst.peak_power >= (1 - BOUND_TOLERANCE) * r.bound.peak_power, (r.law, r.target)
        # the first lobe delivers at least the least energy that reaches the load before the null
        assert r.worst.energy >= (1 - 0.1) * r.bound.energy_to_load, (r.law, r.target)


def test_modulation_on_is_worst_at_or_next_to_the_switching_deflection(envelope: Envelope) -> None:
    worst = worst_case(envelope.results, "on")
    i, j = envelope.targets.index(worst.target), envelope.targets.index(Q_S)
    assert abs(i - j) <= 1
    # and without modulation the release only grows with the hold
    off = [r.worst.peak_power for r in envelope.of("off")]
    assert off == sorted(off)
    assert worst_case(envelope.results, "off").target == envelope.targets[-1]


def test_the_numbers_do_not_depend_on_the_number_of_jobs() -> None:
    settings = dataclasses.replace(QUICK, points=3, phases=1)

    def numbers(jobs: int) -> object:
        data = to_mapping(run_envelope(settings=settings, laws=["off", "on"], jobs=jobs))
        return data["results"], data["worst"], data["targets"]

    assert numbers(1) == numbers(2)


def test_a_point_run_again_with_its_log_shows_the_sweep_s_peak(envelope: Envelope, tmp_path: Path) -> None:
    point = worst_case(envelope.results, "on")
    log_path = tmp_path / "point.mcap"
    run, bound, tried = rerun_point(CONFIG_DIR, [], "on", point.target, point.worst.phase, QUICK, log_path)
    assert not tried and run == point.worst and bound == point.bound
    truth = Log(log_path).arrays("/sim/truth")
    after = (truth["t"] > run.release) & (truth["t"] <= run.release + QUICK.settle_time)
    assert float(np.max(truth["P_act"][after])) == pytest.approx(point.worst.peak_power, rel=1e-12)


def test_a_law_whose_config_is_refused_is_reported_not_run(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(LAWS, "no-such-law", ("controller.safety.modulation=no_such_law",))
    [status] = law_status(CONFIG_DIR, [], ["no-such-law"])
    assert not status.available and "no_such_law" in status.reason
    env = run_envelope(settings=dataclasses.replace(QUICK, points=3, phases=1), laws=["no-such-law"], jobs=1)
    assert env.results == [] and not env.laws[0].available


def test_outputs_and_the_paper_report_section(envelope: Envelope, tmp_path: Path) -> None:
    paths = write_outputs(envelope, tmp_path / "envelope")
    data = json.loads(paths["json"].read_text())
    assert {"off", "on"} <= set(data["worst"]) and len(data["results"]) == len(envelope.results)
    assert paths["figure"].stat().st_size > 10_000
    md = paths["markdown"].read_text()
    for law in ("off", "on"):
        w = worst_case(envelope.results, law)
        assert f"{w.worst.peak_power:.3f} W" in md and f"## {law} (" in md
    section = "\n".join(_envelope_section(tmp_path, EnvelopeReport(envelope, paths)))
    assert "](envelope/envelope.png)" in section and "**holds**" not in section


def test_cli_sweep_and_single_point(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "env"
    assert main(["experiment", "envelope", "--quick", "--points", "3", "--laws", "on", "--jobs", "1",
                 "--quiet", "--out", str(out)]) == 0
    assert all((out / f"envelope.{ext}").is_file() for ext in ("json", "md", "png"))
    assert str(out / "envelope.md") in capsys.readouterr().out
    assert main(["experiment", "envelope", "--quick", "--point", "q_s", "--law", "on", "--phase", "0.5",
                 "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    [log] = out.glob("*.mcap")
    assert str(log) in printed and Log(log).complete
    # options of the other experiment, a --point without --law: usage errors (exit 2)
    assert main(["experiment", "envelope", "--short"]) == 2
    assert main(["experiment", "envelope", "--point", "1.0"]) == 2
    assert main(["experiment", "paper", "--quick"]) == 2
    assert main(["experiment", "envelope", "--laws", "nope"]) == 2


def test_worst_case_needs_a_measured_point() -> None:
    with pytest.raises(ValueError, match="no measured point"):
        worst_case([], "on")
