"""Scenarios: shipped files, timelines, contact physics, reference, validation errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sea_hil.config.laws import LAWS
from sea_hil.config.loading import list_scenarios, load_config, load_scenario, scenario_from_mapping
from sea_hil.config.scenario import FaultKind
from sea_hil.control.controller import resolve_held
from sea_hil.control.reference import REGULATION, ReferenceTrajectory
from sea_hil.errors import ConfigError
from sea_hil.resources import CONFIG_DIR
from sea_hil.rig.plant import Plant, PlantState, max_contact_stiffness
from sea_hil.rig.world import World

REQUIRED = {"paper-pull-release", "paper-pull-release-4rad", "free-release", "collision", "impulse"}

#: the paper's law (eqs. 16-19): the shipped default is release-aware
PAPER_LAW = LAWS["on"]


@pytest.fixture(scope="module")
def rig():
    return load_config().rig


def test_shipped_scenarios_load_and_fit_the_plant(rig):
    names = set(list_scenarios())
    assert names >= REQUIRED
    config = load_config()
    for name in names:
        sc = resolve_held(load_scenario(name), config)
        w = World(sc.config)
        w.check(rig)
        assert sc.duration > 0.0 and sc.name == name
        assert isinstance(w.initial_state(rig), PlantState)


def test_name_or_path(tmp_path):
    path = CONFIG_DIR / "scenarios" / "impulse.yaml"
    assert load_scenario(str(path)).duration == load_scenario("impulse").duration
    with pytest.raises(ConfigError, match=r"available: .*impulse"):
        load_scenario("no-such-scenario")


def _hold_position(sc, t, stiffness_to_ground):
    """Static q where the hand balances a spring K to the origin (the rendered stiffness)."""
    weight, p, _ = World(sc.config).hand_position(t)
    k_h = sc.config.hand.stiffness * weight
    return k_h * p / (k_h + stiffness_to_ground)


def test_paper_pull_release_timeline(rig):
    sc = load_scenario("paper-pull-release")
    w = World(sc.config)
    K = 0.5 * rig.plant.spring_stiffness  # the controller's nominal K = k/2
    # "approx. +-2 rad", storing the paper's ~0.7 J (0.66 Nm) against K = k/2 without modulation
    for t, sign in ((4.4, 1.0), (9.6, -1.0)):
        q = _hold_position(sc, t, K)
        assert sign * q == pytest.approx(2.2, abs=0.25)
        assert 0.5 * K * q * q == pytest.approx(0.7, abs=0.05)
        assert K * abs(q) == pytest.approx(0.66, abs=0.05)
    assert w.hand_position(4.52) is None and w.hand_position(9.72) is None
    assert w.hand_position(0.5) is None and w.hand_position(12.0) is None
    # the hand pulls against K = k/2 with about K * 2 rad (paper: 0.66 Nm without modulation)
    q_hold = _hold_position(sc, 4.4, K)
    assert w.external_torque(4.4, q_hold, 0.0) == pytest.approx(K * q_hold, rel=1e-9)
    assert w.external_torque(4.6, q_hold, 0.0) == 0.0
    four = load_scenario("paper-pull-release-4rad")
    assert _hold_position(four, 4.4, K) == pytest.approx(_hold_position(sc, 4.4, K))
    assert _hold_position(four, 19.0, K) == pytest.approx(3.85, abs=0.15)  # "almost 4 rad"
    assert _hold_position(four, 24.0, K) == pytest.approx(-3.85, abs=0.15)
    assert World(four.config).hand_position(14.9) is None and World(four.config).hand_position(25.0) is None


def test_hand_moves_the_free_plant_without_jerks(rig):
    sc = load_scenario("paper-pull-release")
    w = World(sc.config)
    plant = Plant(rig, rig.period)
    s = w.initial_state(rig)
    peak = 0.0
    for i in range(round(4.4 / plant.dt)):
        s = plant.step(s, 0.0, w, i * plant.dt)
        peak = max(peak, abs(s.q_dot))
    assert s.q == pytest.approx(sc.config.hand.grabs[0].target, abs=0.01)
    assert peak < 5.0  # smooth hand path (2.3 rad in 1.5 s, peak 2.46 * 2.3 / 1.5 = 3.8 rad/s)


def test_free_release_starts_displaced_without_hand(rig):
    sc = load_scenario("free-release")
    with pytest.raises(ConfigError, match=r"initial_state\.held"):  # the rig cannot know the law
        World(sc.config).initial_state(rig)
    config = load_config(overrides=PAPER_LAW)  # the paper's law's hold (the release-aware law caps it)
    resolved = resolve_held(sc, config)
    w = World(resolved.config)
    s = w.initial_state(rig)
    assert s.q != 0.0 and s.q_dot == 0.0
    # held by the law in force: the spring torque K(e) e of (17) at e = -q
    safety, K_nom = config.controller.safety, 0.5 * rig.plant.spring_stiffness
    K = min(K_nom, 2 * safety.energy_max / s.q ** 2)
    assert rig.plant.spring_stiffness * (s.theta - s.q) == pytest.approx(-K * s.q)
    for t in np.linspace(0.0, sc.duration, 50):
        assert w.external_torque(float(t), s.q, 0.3) == 0.0


def test_wall_pushes_only_when_penetrated(rig):
    sc = load_scenario("collision")
    w = World(sc.config)
    wall = sc.config.walls[0]
    assert w.wall_torque(wall.position - 0.01, 2.0) == 0.0
    assert w.wall_torque(wall.position + 0.1, 0.0) == pytest.approx(-wall.stiffness * 0.1)
    assert w.wall_torque(wall.position + 0.01, -50.0) == 0.0  # leaving fast: no pull
    # the reference goes beyond the wall, so a tracking load hits it
    reference = ReferenceTrajectory(sc.config.reference)
    assert max(reference(t).q for t in np.linspace(0, sc.duration, 200)) > wall.position


def test_impulse_has_the_analytic_angular_impulse():
    sc = load_scenario("impulse")
    w = World(sc.config)
    p = sc.config.pulses[0]
    t = np.linspace(p.start - 0.01, p.start + p.duration + 0.01, 200001)
    tau = np.array([w.external_torque(float(x), 0.0, 0.0) for x in t])
    assert np.trapezoid(tau, t) == pytest.approx(2.0 / math.pi * p.torque * p.duration, rel=1e-4)


def test_reference_is_c4_and_consistent():
    sc = load_scenario("collision")
    assert ReferenceTrajectory(load_scenario("impulse").config.reference)(1.0) is REGULATION
    reference = ReferenceTrajectory(sc.config.reference)
    moves = sc.config.reference.moves
    assert reference(0.0).q == 0.0
    assert reference(moves[0].start + moves[0].duration + 0.01).q == pytest.approx(moves[0].to)
    h = 1e-5
    for t in np.linspace(1.01, 1.99, 13):
        r, a, b = reference(t), reference(t - h), reference(t + h)
        assert r.q_dot == pytest.approx((b.q - a.q) / (2 * h), rel=1e-5, abs=1e-6)
        assert r.q_ddot == pytest.approx((b.q_dot - a.q_dot) / (2 * h), rel=1e-5, abs=1e-5)
        assert r.q_dddot == pytest.approx((b.q_ddot - a.q_ddot) / (2 * h), rel=1e-5, abs=1e-4)
        assert r.q_ddddot == pytest.approx((b.q_dddot - a.q_dddot) / (2 * h), rel=1e-4, abs=1e-2)
    for edge in (moves[0].start, moves[0].start + moves[0].duration):
        r = reference(edge)
        assert abs(r.q_dot) + abs(r.q_ddot) + abs(r.q_dddot) + abs(r.q_ddddot) < 1e-9


def test_sine_reference():
    sc = scenario_from_mapping("s", {"duration": 1.0, "reference": {"sine_amplitude": 0.5,
                                                                     "sine_frequency": 2.0}})
    w = 4 * math.pi
    r = ReferenceTrajectory(sc.config.reference)(0.1)
    assert r.q == pytest.approx(0.5 * math.sin(w * 0.1))
    assert r.q_ddddot == pytest.approx(0.5 * w ** 4 * math.sin(w * 0.1))


def test_initial_spring_torque(rig):
    sc = scenario_from_mapping("s", {"duration": 1.0, "initial_state": {"q": 1.0, "spring_torque": -0.2}})
    w = World(sc.config)
    s = w.initial_state(rig)
    assert rig.plant.spring_stiffness * (s.theta - s.q) == pytest.approx(-0.2)


@pytest.mark.parametrize(("data", "key", "text"), [
    ({"duration": 1.0, "hande": {}}, "hande", "unknown key"),
    ({"duration": -1.0}, "duration", "out of range"),
    ({}, "duration", "missing"),
    ({"duration": 1.0, "hand": {"stiffness": 1e4}}, "hand.stiffness", r"allowed \(0.0, 500.0\]"),
    ({"duration": 1.0, "hand": {"grabs": [{"start": 1.0, "target": 1.0, "release": 1.2}]}},
     "hand.grabs[0].release", "before the pull ends"),
    ({"duration": 1.0, "walls": [{"position": 0.0, "side": "left"}]}, "walls[0].side", "not one of"),
    ({"duration": 1.0, "faults": [{"kind": "encoder_jump", "node": "amplifier"}]}, "faults[0].node",
     "needs node: encoder"),
    ({"duration": 1.0, "faults": [{"kind": "explode"}]}, "faults[0].kind", "not one of"),
    ({"duration": 1.0, "faults": [{"kind": "babble", "count": 10 ** 6}]}, "faults[0].count", "out of range"),
    ({"duration": 1.0, "initial_state": {"theta": 1.0, "spring_torque": 0.1}}, "initial_state.theta",
     "give one of theta, spring_torque or held"),
])
def test_bad_scenarios_name_file_key_and_range(data, key, text):
    with pytest.raises(ConfigError, match=text) as exc:
        scenario_from_mapping("bad", data, "bad.yaml")
    assert exc.value.source == "bad.yaml"
    assert exc.value.key.startswith(key)


def test_bad_file_names_the_file(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("duration: 1.0\npulses:\n  - {start: 1.0, duration: 0.1, torque: 99}\n")
    with pytest.raises(ConfigError) as exc:
        load_scenario(str(bad))
    assert str(bad) in str(exc.value) and "pulses[0].torque" in str(exc.value)


def test_contact_too_stiff_for_the_integrator_is_refused(rig):
    import dataclasses

    coarse = dataclasses.replace(rig, plant=dataclasses.replace(rig.plant, integration_step=1e-3))
    k = max_contact_stiffness(coarse)
    ok = scenario_from_mapping("s", {"duration": 1.0, "walls": [{"position": 0.0, "stiffness": 0.9 * k}]})
    World(ok.config).check(coarse)
    bad = scenario_from_mapping("s", {"duration": 1.0, "walls": [{"position": 0.0, "stiffness": 1.1 * k}]})
    with pytest.raises(ConfigError, match="too stiff") as exc:
        World(bad.config).check(coarse)
    assert exc.value.key == "walls[0].stiffness"


def test_faults_parse():
    sc = scenario_from_mapping("s", {"duration": 5.0, "faults": [
        {"kind": "drop", "node": "encoder", "at": 1.0, "duration": 0.5, "probability": 0.5, "seed": 3},
        {"kind": "amplifier_fault", "at": 2.0, "fault": "overcurrent"},
    ]})
    assert [f.kind for f in sc.faults] == [FaultKind.DROP, FaultKind.AMPLIFIER_FAULT]
    assert sc.faults[0].active(1.2) and not sc.faults[0].active(1.5)
    assert sc.faults[1].end == math.inf
