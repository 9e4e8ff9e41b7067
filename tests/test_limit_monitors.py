"""Issue 12, part 5: the energy and power checks judge physical quantities, and they can trip.

The energy check compares the energy an excursion of ``P_act > 0`` delivers to the load with
what the spring and the rendered field held when it began; the power check, the energy delivered
above ``P_max`` within a short window.  Both run here on the controller's own outputs of a pure
closed loop (tests/closed_loop_harness.py), through the real supervisor.
"""

from __future__ import annotations

import math

import pytest
from closed_loop_harness import run_scenario

from sea_hil.config.laws import LAWS
from sea_hil.config.loading import load_config, load_scenario
from sea_hil.control.controller import SafetyController, Sample, resolve_held
from sea_hil.control.impedance import field_potential
from sea_hil.control.reference import ReferenceTrajectory
from sea_hil.protocol.units import EncoderScale
from sea_hil.rig.plant import Plant
from sea_hil.rig.world import World
from sea_hil.safety.supervisor import Observation, Reason, State, Supervisor

HEARTBEAT = 0.1

#: the paper's law (eqs. 16-19): the shipped default is release-aware
PAPER_LAW = LAWS["on"]


def judge(config, outputs) -> tuple[Supervisor, list[str]]:
    """Feed the limit checks' inputs of every cycle to a running supervisor."""
    sup = Supervisor(config, HEARTBEAT)
    sup.start_bringup(0.0)
    sup.bringup_complete(0.0)
    notices = []
    for o in outputs:
        d = sup.step(Observation(t=o.t, delivered=o.delivered, available=o.available,
                                 power_excess=0.0 if math.isnan(o.power_excess) else o.power_excess))
        if d.notice:
            notices.append(d.notice)
        if d.state is not State.RUNNING:
            break
    return sup, notices


def test_the_field_potential_is_not_bounded_by_e_max():
    # (17) keeps E_p = K e^2 / 2 <= E_max, but the field 2 E_max / e does E_max (1 + 2 ln(e / q_s))
    # of work on the way back: what the energy check allows an excursion to deliver.
    K, E = 0.2755, 0.25
    q_s = math.sqrt(2 * E / K)
    assert field_potential(q_s, K, E) == pytest.approx(E)
    assert field_potential(3.89, K, E) == pytest.approx(E * (1 + 2 * math.log(3.89 / q_s)))
    cap = 0.155  # the release-aware cap: K x, then cap, then 2 E / x again
    x1, x2 = cap / K, 2 * E / cap
    assert field_potential(2.0, K, E, cap) == pytest.approx(0.5 * K * x1 ** 2 + cap * (2.0 - x1))
    assert field_potential(4.0, K, E, cap) == pytest.approx(
        0.5 * K * x1 ** 2 + cap * (x2 - x1) + 2 * E * math.log(4.0 / x2))


@pytest.mark.parametrize("name", ["paper-pull-release", "paper-pull-release-4rad", "free-release",
                                  "collision", "impulse"])
def test_release_aware_never_trips_its_limit_checks_in_the_shipped_scenarios(name):
    config = load_config(overrides=["controller.safety.modulation=release_aware"])
    sup, _ = judge(config, run_scenario(config, name).outputs)
    assert sup.state is State.RUNNING, (sup.reason, sup.text)


def test_the_papers_law_logs_where_it_exceeds_p_max_and_runs_on():
    config = load_config(overrides=PAPER_LAW)  # modulation on, limit_action auto: log
    sup, notices = judge(config, run_scenario(config, "paper-pull-release-4rad").outputs)
    assert sup.state is State.RUNNING
    assert notices and all(n.startswith("POWER_LIMIT") for n in notices), notices


def test_a_motor_wired_backwards_trips_the_energy_or_power_check():
    # The amplifier applies -1 x the command: the loop pushes the load away instead of back.
    config = load_config(overrides=["controller.safety.modulation=release_aware"])
    rig, h = config.rig, config.rig.period
    scenario = resolve_held(load_scenario("free-release"), config)
    world, reference = World(scenario.config), ReferenceTrajectory(scenario.config.reference)
    plant, scale, ctrl = Plant(rig, h), EncoderScale.from_rig(rig), SafetyController(config)
    state = world.initial_state(rig)
    outputs = []
    for n in range(round(2.0 / h)):
        t = n * h
        out = ctrl.step(Sample(t, scale.motor_counts(state.theta), scale.load_counts(state.q),
                               reference=reference(t)))
        outputs.append(out)
        state = plant.step(state, -out.current, world, t)
    sup, _ = judge(config, outputs)
    assert sup.state is State.STOPPING and sup.reason in (Reason.ENERGY_LIMIT, Reason.POWER_LIMIT)
    stopped = sup.transitions[-1][0]
    assert stopped < 0.5, stopped  # s: long before the load runs away
