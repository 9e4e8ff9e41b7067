"""Closed loop with the plant, lockstep, with the command latencies the stability check covers."""

import math

import pytest
from closed_loop_harness import run_scenario

from sea_hil.config.laws import LAWS
from sea_hil.config.loading import load_config, load_scenario
from sea_hil.control.controller import SafetyController, Sample, resolve_held
from sea_hil.protocol.units import EncoderScale
from sea_hil.rig.plant import Plant
from sea_hil.rig.world import World

#: the paper's law (eqs. 16-19): the shipped default is release-aware
PAPER_LAW = LAWS["on"]


def _after(run, t0):
    return [(o, tr) for o, tr in zip(run.outputs, run.truths, strict=True) if tr.t >= t0]


#: Sec. IV with modulation: "the peak of almost 0.6 W is a significant reduction over the earlier
#: >3.3 W without impedance modulation"; the power "converges quickly" (back under P_max within 1 s)
PAPER_PEAK_ON = 0.6  # W
CONVERGED_AFTER = 1.0  # s


def _held_energy(run) -> float:
    """The rendered spring's energy 1/2 |tau q| from the plant's true states while the hand holds
    the load still out of equilibrium: what the load really feels, not the law's E_p."""
    held = [0.5 * abs(tr.tau * tr.q) for tr in run.truths if abs(tr.q_dot) < 0.05 and abs(tr.q) > 0.5]
    assert held, "the scenario holds the load out of equilibrium"
    return max(held)


def _check_release_power(cfg, run) -> None:
    """Every release of the modulated law: the true peak P_act at most the paper's, D raised by
    (19) during it, and back under P_max within CONVERGED_AFTER until the next pull."""
    P_max = cfg.controller.safety.power_max
    releases = run.release_times
    for i, r in enumerate(releases):
        end = releases[i + 1] - 2.0 if i + 1 < len(releases) else math.inf
        peak = max(tr.P_act for tr in run.truths if r <= tr.t < r + CONVERGED_AFTER)
        assert P_max < peak <= PAPER_PEAK_ON, (r, peak)  # briefly above the limit, as in the paper
        assert any(o.power_limited for o in run.outputs if r <= o.t < r + 0.3), "(19) raised D"
        late = [tr.P_act for tr in run.truths if r + CONVERGED_AFTER <= tr.t < end]
        assert late and max(late) <= P_max, (r, max(late))


def test_modulation_on_limits_energy_and_power():
    cfg = load_config(overrides=PAPER_LAW)
    run = run_scenario(cfg)
    E_max = cfg.controller.safety.energy_max
    assert all(o.E_p <= E_max * (1 + 1e-9) for o in run.outputs)  # the law's invariant, eq. (17)
    assert _held_energy(run) <= 1.05 * E_max  # what the load feels, up to torque tracking
    _check_release_power(cfg, run)
    off = run_scenario(load_config(overrides=["controller.safety.modulation=off"]))
    first = min(run.release_times)
    peak_on = max(tr.P_act for _, tr in _after(run, first))
    assert peak_on < 0.5 * max(tr.P_act for _, tr in _after(off, first)), "a significant reduction"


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
    # the delay acts on what the load feels (torque tracking), not on the law's own E_p: the true
    # held energy and the released power are checked, at each latency
    cfg = load_config(overrides=PAPER_LAW)
    run = run_scenario(cfg, "paper-pull-release-4rad", latency=latency)
    assert _held_energy(run) <= 1.05 * cfg.controller.safety.energy_max
    _check_release_power(cfg, run)
    assert not any(o.active for o in run.outputs), "the monitor sees a passive actuator"


@pytest.mark.parametrize("name", ["paper-pull-release", "free-release", "collision", "impulse"])
def test_monitor_never_reports_active_behaviour_in_the_shipped_scenarios(name):
    for modulation in ("off", "on"):
        run = run_scenario(load_config(overrides=[f"controller.safety.modulation={modulation}"]), name)
        assert not any(o.active for o in run.outputs), (name, modulation)


def test_the_same_monitor_reports_an_actuator_that_drives_the_load():
    # the control of the test above: the monitor of the controller does say "active" when the
    # actuator puts energy in (the amplifier applies -1 x the command: the loop pushes the load away)
    cfg = load_config()
    rig, h = cfg.rig, cfg.rig.period
    scenario = resolve_held(load_scenario("free-release"), cfg)
    world = World(scenario.config)
    plant, scale, ctrl = Plant(rig, h), EncoderScale.from_rig(rig), SafetyController(cfg)
    state = world.initial_state(rig)
    active = []
    for n in range(round(1.0 / h)):
        out = ctrl.step(Sample(n * h, scale.motor_counts(state.theta), scale.load_counts(state.q)))
        active.append(out.active)
        state = plant.step(state, -out.current, world, n * h)
    assert any(active)


def test_release_without_modulation_converges_without_overshoot():
    """Sec. IV: after release both inertiae converge asymptotically (zeta = 1) to equilibrium."""
    run = run_scenario(load_config(overrides=["controller.safety.modulation=off"]))
    first = min(run.release_times)
    q_after = [tr.q for tr in run.truths if first < tr.t < first + 1.4]
    assert q_after[0] > 2.0
    assert min(q_after) > -0.02, "no overshoot beyond a few encoder counts"
    assert abs(q_after[-1]) < 0.02, "settled within 1.4 s"
