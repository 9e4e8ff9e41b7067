"""Issue 12: the torque loop renders the commanded impedance, and the release-aware law keeps an
unexpected release within P_max at every hold deflection -- checked against the physics.

Pure closed loop (plant + controller, lockstep): a stiff hand holds the load at ``q0`` and lets
go at several phases of the control period; the worst over phases counts.  The full envelope over
the real system (rig firmware, bus, supervisor) is ``sea-hil experiment envelope``
(tests/test_envelope.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from closed_loop_harness import run_scenario

from sea_hil.config.laws import LAWS
from sea_hil.config.loading import load_config, scenario_from_mapping
from sea_hil.config.model import Config
from sea_hil.control.controller import SafetyController, Sample
from sea_hil.control.reference import ReferenceTrajectory
from sea_hil.control.release import ReleaseReflex, detection_time, hold_torque_cap
from sea_hil.control.stability import analyse
from sea_hil.errors import ConfigError
from sea_hil.protocol.units import EncoderScale
from sea_hil.rig.plant import Plant
from sea_hil.rig.world import World
from sea_hil.safety.release_bound import ReleaseModel, largest_feasible_hold, release_bound

RELEASE_AWARE = ["controller.safety.modulation=release_aware"]
#: the issue's limit for the release-aware law: never more than 10 % above P_max
TOLERANCE = 1.1
#: release phases within a control period (fractions)
PHASES = (0.0, 0.25, 0.5, 0.75)

#: the paper's law (eqs. 16-19): the shipped default is release-aware
PAPER_LAW = LAWS["on"]


def ideal_release_peak(M: float, K: float, q0: float) -> float:
    """Peak of tau q_dot (W) for the ideal critically damped impedance released from rest at q0:
    q = q0 (1 + w t) e^(-w t) gives P = M q0^2 w^3 x (1 - x) e^(-2x), x = w t, largest at
    x = 1 - 1/sqrt(2)."""
    w = math.sqrt(K / M)
    x = 1.0 - 1.0 / math.sqrt(2.0)
    return M * q0 * q0 * w ** 3 * x * (1.0 - x) * math.exp(-2.0 * x)


def reversals(q_dot: np.ndarray, share: float = 0.05) -> int:
    """Sign changes of the load velocity whose lobe peaks above ``share`` of the largest speed."""
    lobes: list[float] = []
    for v in q_dot:
        if v == 0.0:
            continue
        if lobes and math.copysign(1.0, v) == math.copysign(1.0, lobes[-1]):
            lobes[-1] = v if abs(v) > abs(lobes[-1]) else lobes[-1]
        else:
            lobes.append(float(v))
    top = max(abs(x) for x in lobes)
    return sum(1 for x in lobes[1:] if abs(x) > share * top)


def release_peak(config: Config, q0: float, phase: float) -> tuple[float, float]:
    """(hold torque Nm, peak true P_act W after the release) for a hand releasing at ``q0``."""
    h = config.rig.period
    release = 1.6 + phase * h
    scenario = scenario_from_mapping("hold", {
        "duration": release + 1.0, "initial_state": {"q": 0.0, "theta": 0.0},
        "hand": {"stiffness": 200.0, "damping": 0.5, "engage_time": 0.05, "release_time": 0.005,
                 "grabs": [{"start": 0.1, "target": q0, "reach_time": 1.0, "release": release}]}})
    rig = config.rig
    world, reference = World(scenario.config), ReferenceTrajectory(scenario.config.reference)
    plant, scale, ctrl = Plant(rig, h), EncoderScale.from_rig(rig), SafetyController(config)
    state = world.initial_state(rig)
    hold, peak = 0.0, 0.0
    for n in range(round(scenario.duration / h)):
        t = n * h
        truth = plant.truth(state, world, t)
        if t < release:
            hold = truth.tau
        else:
            peak = max(peak, truth.P_act)
        out = ctrl.step(Sample(t, scale.motor_counts(state.theta), scale.load_counts(state.q),
                               reference=reference(t)))
        state = plant.step(state, out.current, world, t)
    return abs(hold), peak


def q_switch(config: Config) -> float:
    """The energy limit's switching deflection sqrt(2 E_max / K_nominal) (rad)."""
    K_nom = config.controller.impedance.nominal_stiffness_ratio * config.rig.plant.spring_stiffness
    return math.sqrt(2.0 * config.controller.safety.energy_max / K_nom)


# ---------------------------------------------------------------- the torque loop renders K, D


def test_free_release_without_modulation_renders_the_commanded_impedance():
    config = load_config(overrides=["controller.safety.modulation=off"])
    run = run_scenario(config, "free-release")
    q_dot = np.array([tr.q_dot for tr in run.truths])
    peak = max(tr.P_act for tr in run.truths)
    K = config.controller.impedance.nominal_stiffness_ratio * config.rig.plant.spring_stiffness
    ideal = ideal_release_peak(config.rig.plant.load_inertia, K, run.truths[0].q)
    assert reversals(q_dot) <= 1  # the paper's simplification bounces 3 times
    assert peak <= 1.4 * ideal, (peak, ideal)


def test_the_papers_simplified_rate_term_bounces():
    # The same release with q_dd neglected in the rate term of (9) (the paper's Sec. IV), with
    # gains that pass the stability check for it: the load overshoots and comes back.
    config = load_config(overrides=["controller.safety.modulation=off",
                                    "controller.torque_loop.load_acceleration=neglected",
                                    "controller.torque_loop.kp=0.5", "controller.torque_loop.kd=0.15"])
    run = run_scenario(config, "free-release")
    assert reversals(np.array([tr.q_dot for tr in run.truths])) >= 2


def test_check_config_sees_the_rendered_impedance_and_refuses_lightly_damped_loops():
    config = load_config()
    report = analyse(config)
    f, zeta = report.rendered_impedance()
    K = config.controller.impedance.nominal_stiffness_ratio * config.rig.plant.spring_stiffness
    f_commanded = math.sqrt(K / config.rig.plant.load_inertia) / (2 * math.pi)
    assert abs(f - f_commanded) <= 0.2 * f_commanded and 0.7 <= zeta <= 1.3, (f, zeta)
    assert all(p.loop_damping >= config.controller.stability_min_damping for p in report.points)
    # the gains shipped before: a 21 Hz motor/spring mode with zeta 0.04 once passed; not any more
    old = load_config(overrides=["controller.torque_loop.kp=3.5", "controller.torque_loop.kd=0.23",
                                 "controller.estimator.velocity_cutoff=100",
                                 "controller.torque_loop.load_acceleration=neglected"])
    with pytest.raises(ConfigError, match=r"damping ratio 0\.0"):
        SafetyController(old)


# ---------------------------------------------------------------- the release-aware law


def test_the_cap_is_the_largest_hold_the_physical_bound_lets_the_reflex_release():
    config = load_config(overrides=RELEASE_AWARE)
    cap = hold_torque_cap(config)
    model = ReleaseModel.from_rig(config.rig)
    P_max = config.controller.safety.power_max
    # self-consistent: a release of this hold is seen within the delay the cap was derived for
    assert detection_time(config, cap.torque) + config.rig.bus.command_latency <= cap.delay + 1e-12
    assert cap.torque == pytest.approx(largest_feasible_hold(model, P_max, cap.delay))
    assert release_bound(model, cap.torque, cap.delay).peak_power == pytest.approx(P_max, rel=1e-6)
    assert cap.torque >= 0.14  # the floor for the hold torque it allows


def test_a_hold_torque_the_bound_cannot_release_is_refused_unless_allowed():
    too_much = [*RELEASE_AWARE, "controller.safety.release.hold_torque_max=0.3"]
    with pytest.raises(ConfigError, match=r"hold_torque_max: 0\.3 Nm cannot be released"):
        SafetyController(load_config(overrides=too_much))
    allowed = load_config(overrides=[*too_much, "controller.safety.release.allow_infeasible_hold=true"])
    assert hold_torque_cap(allowed).torque == 0.3


@pytest.mark.parametrize("rate", [200.0, 1000.0])
def test_release_aware_envelope_stays_within_p_max_at_every_hold(rate):
    config = load_config(overrides=[*RELEASE_AWARE, f"rig.control_rate={rate}"])
    P_max = config.controller.safety.power_max
    q_s = q_switch(config)
    points = (0.3, 0.6, 1.0, q_s, 1.6, 2.2, 3.0, 4.0)
    worst = 0.0
    cap = hold_torque_cap(config).torque
    for q0 in points:
        for phase in PHASES if rate == 200.0 else PHASES[:2]:
            hold, peak = release_peak(config, q0, phase)
            worst = max(worst, peak)
            if q0 >= q_s:  # the cap, or the paper's energy limit 2 E_max / q0 beyond it
                assert hold >= min(cap, 2 * config.controller.safety.energy_max / q0) - 0.01
    print(f"\n{rate:g} Hz: worst release peak {worst:.3f} W (P_max {P_max} W), cap {cap:.3f} Nm")
    assert worst <= TOLERANCE * P_max, worst


@pytest.mark.parametrize("name", ["paper-pull-release", "free-release"])
def test_release_aware_keeps_the_shipped_releases_within_p_max(name):
    config = load_config(overrides=RELEASE_AWARE)
    run = run_scenario(config, name)
    first = min(run.release_times, default=0.0)
    peak = max(tr.P_act for tr in run.truths if tr.t >= first)
    assert peak <= TOLERANCE * config.controller.safety.power_max, peak
    assert not any(o.active for o in run.outputs), "the reflex is passive"


def test_the_paper_law_at_q_s_exceeds_p_max_where_release_aware_does_not():
    # The worst case: the energy limit's switching deflection, hold sqrt(2 E_max K_nom).
    on = load_config(overrides=PAPER_LAW)
    hold, peak = max((release_peak(on, q_switch(on), p) for p in PHASES), key=lambda r: r[1])
    assert hold == pytest.approx(math.sqrt(2 * 0.25 * 0.2755), rel=0.03)
    assert peak > 4 * on.controller.safety.power_max  # physics: its bound is ~1.3 W


# ---------------------------------------------------------------- the reflex itself


def test_a_pull_never_triggers_the_reflex_and_a_release_does_within_its_delay():
    config = load_config(overrides=RELEASE_AWARE)
    reflex = ReleaseReflex(config)
    res = 2 * math.pi / config.rig.encoders.load_counts_per_rev
    tau = 0.15  # the spring pulls the load towards +q
    t = 0.0
    # held, then pulled further against the spring, slowly, by 10 counts: no reflex
    for i in range(50):
        assert not reflex.update(t, -i * res * 0.2, -0.1, tau, 0.0)
        t += 0.005
    # let go: the load moves towards the spring torque; one count is enough
    q = -49 * res * 0.2
    assert not reflex.update(t, q + 0.5 * res, 0.2, tau, 0.0)
    assert reflex.update(t + 0.005, q + 1.0 * res, 0.6, tau, 0.0)
    # the reflex commands torque towards a nulled spring, and ends once nothing is left to null
    assert reflex.torque(tau, 0.0) < 0.0
    assert not reflex.update(t + 0.01, q + 2 * res, 1.0, 0.001, 0.0)
