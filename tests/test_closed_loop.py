"""Closed loop with the plant, lockstep, with the command latencies the stability check covers."""

import pytest
from closed_loop_harness import run_scenario

from sea_hil.config.loading import load_config


def _after(run, t0):
    return [(o, tr) for o, tr in zip(run.outputs, run.truths, strict=True) if tr.t >= t0]


def test_modulation_on_limits_energy_and_power():
    cfg = load_config()
    run = run_scenario(cfg)
    E_max = cfg.controller.safety.energy_max
    assert all(o.E_p <= 1.02 * E_max for o in run.outputs)  # eq. (16)-(17), every cycle
    P = max(tr.P_act for _, tr in _after(run, min(run.release_times)))
    assert 5 * cfg.controller.safety.power_max > P  # bounded (paper: ~0.6 W peak vs 0.25 W limit)


def test_the_rendered_spring_really_holds_no_more_than_E_max():
    """E_p of eq. (16) is <= E_max by construction of (17); what the load feels is the true spring
    torque: while the hand holds the load still, the rendered spring's energy 1/2 |tau q| (true
    states of the plant) must stay at E_max too, up to the torque loop's tracking error."""
    cfg = load_config()
    run = run_scenario(cfg, "paper-pull-release-4rad")
    E_max = cfg.controller.safety.energy_max
    held = [0.5 * abs(tr.tau * tr.q) for tr in run.truths if abs(tr.q_dot) < 0.05 and abs(tr.q) > 0.5]
    assert held, "the scenario holds the load out of equilibrium"
    assert max(held) <= 1.05 * E_max


def test_modulation_off_reaches_paper_magnitudes():
    run = run_scenario(load_config(overrides=["controller.safety.modulation=off"]))
    assert 0.4 < max(o.E_p for o in run.outputs) < 1.0  # paper: about 0.7 J
    assert max(tr.P_act for _, tr in _after(run, min(run.release_times))) > 3.3  # paper: > 3.3 W


#: Strictly dissipative tolerance (W). K = 0 renders tau* = -D q_dot, whose power is <= 0; what
#: can push the load is the torque loop's tracking error near q_dot = 0, where tau* changes sign:
#: a fraction of one load count (2 pi / 2000 rad) of spring deflection, k * 3.1 mrad = 1.7 mNm,
#: at the ~0.5 rad/s of a reversal is ~1e-3 W. Measured on this scenario: 1.6e-5 W.
DISSIPATIVE_TOLERANCE = 1e-3


#: command latencies (s): none (the lockstep rig) and the longest the stability check covers
LATENCIES = [0.0, load_config().rig.bus.command_latency]


@pytest.mark.parametrize("latency", LATENCIES)
def test_strictly_dissipative_never_releases_power(latency):
    cfg = load_config(overrides=["controller.safety.energy_max=0", "controller.safety.power_max=0"])
    run = run_scenario(cfg, latency=latency)
    assert all(o.K == 0.0 for o in run.outputs)
    assert max(tr.P_act for tr in run.truths) <= DISSIPATIVE_TOLERANCE  # W, every cycle (true power)
    assert min(tr.P_act for tr in run.truths) < -0.1, "the hand's work is absorbed"


@pytest.mark.parametrize("latency", LATENCIES)
def test_energy_limit_holds_at_every_command_latency_checked(latency):
    cfg = load_config()
    run = run_scenario(cfg, "paper-pull-release-4rad", latency=latency)
    E_max = cfg.controller.safety.energy_max
    assert all(o.E_p <= 1.02 * E_max for o in run.outputs)
    assert not any(o.active for o in run.outputs), "the monitor sees a passive actuator"


@pytest.mark.parametrize("name", ["paper-pull-release", "free-release", "collision", "impulse"])
def test_monitor_never_reports_active_behaviour_in_the_shipped_scenarios(name):
    for modulation in ("off", "on"):
        run = run_scenario(load_config(overrides=[f"controller.safety.modulation={modulation}"]), name)
        assert not any(o.active for o in run.outputs), (name, modulation)


def test_release_without_modulation_converges_without_overshoot():
    """Sec. IV: after release both inertiae converge asymptotically (zeta = 1) to equilibrium."""
    run = run_scenario(load_config(overrides=["controller.safety.modulation=off"]))
    first = min(run.release_times)
    q_after = [tr.q for tr in run.truths if first < tr.t < first + 1.4]
    assert q_after[0] > 2.0
    assert min(q_after) > -0.02, "no overshoot beyond a few encoder counts"
    assert abs(q_after[-1]) < 0.02, "settled within 1.4 s"
