"""The policy's requests turned into commands (pure): the torque filter's rules, impedance requests
against eqs. (17)-(19), and what a policy may return (issue 14)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sea_hil.config.loading import load_config
from sea_hil.control.command import End, Impedance, Torque, check_request, held
from sea_hil.control.controller import SafetyController, Sample
from sea_hil.control.impedance import ImpedanceLaw, nominal_damping
from sea_hil.control.reference import Reference
from sea_hil.control.release import hold_torque_cap
from sea_hil.control.torque_filter import TorqueFilter, filter_torque, power_limited_torque
from sea_hil.safety.release_bound import ReleaseModel, largest_feasible_hold

CONFIG = load_config()
RIG = CONFIG.rig
k, M, h = RIG.plant.spring_stiffness, RIG.plant.load_inertia, RIG.period
E_MAX, P_MAX = CONFIG.controller.safety.energy_max, CONFIG.controller.safety.power_max
H = 2 * h + RIG.bus.command_latency
CAP = largest_feasible_hold(ReleaseModel.from_rig(RIG), P_MAX, H)

finite = st.floats(-100.0, 100.0, allow_nan=False)
speed = st.floats(-50.0, 50.0, allow_nan=False)
level = st.floats(-1.0, E_MAX, allow_nan=False)


def test_the_controllers_filter_uses_the_horizon_and_the_physical_hold_cap() -> None:
    tf = SafetyController(CONFIG).torque_filter
    assert tf.horizon == pytest.approx(H) and tf.cap == pytest.approx(CAP)
    assert tf.tau_max == pytest.approx(min(math.sqrt(2 * k * E_MAX), CAP))
    # the release-aware law's hold cap is the same derivation (detection + latency = H here)
    aware = load_config(overrides=["controller.safety.modulation=release_aware"])
    assert SafetyController(aware).torque_filter.cap == pytest.approx(hold_torque_cap(aware).torque)


@settings(max_examples=300, deadline=None)
@given(tau=finite, q_dot=speed, budget=level)
def test_the_filter_never_exceeds_its_rules(tau: float, q_dot: float, budget: float) -> None:
    out, e_lim, p_lim = filter_torque(tau, q_dot, budget, E_MAX, P_MAX, k, CAP, H, M)
    assert abs(out) <= abs(tau) and (out == 0.0 or math.copysign(1.0, out) == math.copysign(1.0, tau))
    assert abs(out) <= CAP * (1 + 1e-12)  # rule 1, both directions
    assert out * out / (2 * k) <= E_MAX * (1 + 1e-12)  # rule 2: the spring's energy
    if tau * q_dot >= 0.0:  # pushing: the tank and the released power at the horizon
        assert out * out / (2 * k) <= max(budget, 0.0) * (1 + 1e-9) + 1e-15
        assert abs(out) * (abs(q_dot) + abs(out) * H / M) <= P_MAX * (1 + 1e-9)
    if not (e_lim or p_lim):
        assert out == tau


def test_the_power_rule_is_eq_19s_role_for_a_fast_load_and_the_horizon_at_rest() -> None:
    assert power_limited_torque(0.0, P_MAX, H, M) == pytest.approx(math.sqrt(P_MAX * M / H))
    assert power_limited_torque(100.0, P_MAX, H, M) == pytest.approx(P_MAX / 100.0, rel=1e-3)
    assert power_limited_torque(3.0, 0.0, H, M) == 0.0


def test_a_braking_request_is_not_limited_by_the_tank_but_by_the_caps() -> None:
    out, e_lim, _ = filter_torque(-5.0, 2.0, 0.0, E_MAX, P_MAX, k, CAP, H, M)  # empty tank, braking
    assert out == pytest.approx(-CAP) and e_lim
    out, _, _ = filter_torque(5.0, 2.0, 0.0, E_MAX, P_MAX, k, CAP, H, M)  # empty tank, pushing
    assert out == 0.0


def test_the_tank_loses_the_work_done_on_the_load_and_regains_what_comes_back() -> None:
    tf = TorqueFilter(k, M, h, H, E_MAX, P_MAX, CAP)
    tf.account(0.2)
    assert tf.level == pytest.approx(E_MAX - 0.2 * h)
    tf.account(-1.0)
    assert tf.level == E_MAX  # never above the capacity
    for _ in range(round(E_MAX / (0.25 * h)) + 1):
        tf.account(0.25)
    assert tf.level < 0.0 and tf.limit(1.0, 1.0)[0] == 0.0


def test_urgent_unloading_when_the_measured_spring_would_release_more_than_p_max() -> None:
    tf = TorqueFilter(k, M, h, H, E_MAX, P_MAX, CAP)
    assert not tf.urgent(CAP, 0.0)  # the cap itself, held still: not urgent
    assert tf.urgent(0.1, 5.0)  # 0.5 W now
    target = tf.unloading_target(0.05, 0.1, 5.0)
    ratio = P_MAX / tf.predicted_power(0.1, 5.0)
    assert target == pytest.approx(0.05 * ratio * ratio)
    assert tf.unloading_target(-0.05, 0.1, 5.0) == -0.05  # a target of the other sign: as it is


def test_modulation_off_passes_a_request_and_dissipative_renders_nothing() -> None:
    off = SafetyController(load_config(overrides=["controller.safety.modulation=off"])).torque_filter
    assert off.limit(7.0, 3.0) == (7.0, False, False) and off.tau_max == math.inf
    dis = SafetyController(load_config(overrides=["controller.safety.energy_max=0",
                                                  "controller.safety.power_max=0"])).torque_filter
    assert dis.limit(1.0, 0.0)[0] == 0.0 and dis.limit(-1.0, 2.0)[0] == 0.0


LAW = ImpedanceLaw(RIG, CONFIG.controller, CONFIG.supervisor.category1_damping)


@settings(max_examples=300, deadline=None)
@given(K=st.floats(0.0, 10.0), D=st.floats(0.0, 5.0), e=st.floats(-5.0, 5.0), e_dot=st.floats(-50.0, 50.0))
def test_an_impedance_request_is_limited_by_eqs_17_to_19_and_never_exceeded(K, D, e, e_dot) -> None:
    K_out, D_out, D_bar, _e_lim, p_lim, _mode, K_field = LAW.requested_gains(K, D, e, e_dot, False)
    assert K_out <= min(K, LAW.K_max) * (1 + 1e-12)
    assert K_field == min(K, LAW.K_max)
    assert 0.5 * K_out * e * e <= E_MAX * (1 + 1e-9)  # (16)/(17)
    floor = nominal_damping(K_field, M, CONFIG.controller.impedance.damping_ratio)  # (18) of the request
    assert D_bar == pytest.approx(min(max(D, floor), max(LAW.D_max, floor)))  # into the verified range
    assert D_out >= D_bar  # (19) only raises it
    if p_lim:  # (19): the released power of the rendered spring-damper is P_max
        assert -K_out * e * e_dot - D_out * e_dot * e_dot == pytest.approx(P_MAX, rel=1e-6, abs=1e-9)
    else:
        assert -K_out * e * e_dot - D_out * e_dot * e_dot <= P_MAX * (1 + 1e-9)


def test_an_impedance_request_of_the_nominal_values_is_the_papers_law() -> None:
    for e, e_dot in ((0.1, 0.0), (2.0, -1.0), (-3.0, 4.0), (0.5, -20.0)):
        paper = LAW.gains(e, e_dot, False)
        asked = LAW.requested_gains(LAW.K_nominal, LAW.D_bar_nominal, e, e_dot, False)
        assert asked[0] == pytest.approx(paper[0])  # the same K from (17)
        assert asked[1] >= paper[1] - 1e-12  # D_bar of the nominal K: at least the paper's damping


@pytest.mark.parametrize(("value", "words"), [
    (1.0, "returned float"), ("up", "returned str"), (Torque(math.nan), "tau = nan is not finite"),
    (Reference(q=math.inf), "q = inf"), (Impedance(K=-1.0, D=0.1), "both must be >= 0"),
    (Torque("1"), "is not a number"), (Impedance(K=True, D=0.0), "is not a number"),  # type: ignore[arg-type]
])
def test_what_a_policy_may_not_return_is_named(value: object, words: str) -> None:
    assert words in check_request(value)


def test_valid_returns_and_what_holding_them_means() -> None:
    for value in (None, End(), Reference(q=1.0, q_dot=2.0), Impedance(K=0.1, D=0.01, q=1.0), Torque(0.1)):
        assert check_request(value) == ""
    assert held(Reference(q=1.0, q_dot=2.0, q_ddot=3.0)) == Reference(q=1.0)
    assert held(Impedance(K=0.1, D=0.2, q=1.0, q_dot=3.0)) == Impedance(K=0.1, D=0.2, q=1.0)
    assert held(Torque(0.3)) == Torque(0.3)


def test_no_request_and_the_samples_reference_as_a_request_are_the_same_command() -> None:
    ref = Reference(q=0.5, q_dot=0.2)
    a, b, c = SafetyController(CONFIG), SafetyController(CONFIG), SafetyController(CONFIG)
    for n in range(40):
        sample = Sample(t=n * h, motor_counts=3 * n, load_counts=n, reference=ref)
        out_a = a.step(sample)
        out_b = b.control(sample, b.estimate(sample), ref)
        out_c = c.control(sample, c.estimate(sample), None)
        assert out_a == out_b == out_c


# -- the policy runner, with a fake clock (no rig, no wall clock)

class FakeClock:
    """Read twice per call (before, after): each call takes ``cost`` s."""

    def __init__(self) -> None:
        self.now = 0.0
        self.cost = 0.0
        self._reads = 0

    def __call__(self) -> float:
        self._reads += 1
        if self._reads % 2 == 0:
            self.now += self.cost
        return self.now


def runner_with(policy, max_errors: int = 0):
    from sea_hil.host.policy import PolicyRunner

    config = load_config(overrides=[f"supervisor.policy.max_errors={max_errors}"])
    clock = FakeClock()
    return PolicyRunner(policy, config, SafetyController(config), perf=clock), clock


def a_state(runner, t: float = 0.0):
    from sea_hil.control.controller import Estimate

    est = Estimate(q=0.1, q_dot=0.0, q_ddot=0.0, q_dddot=0.0, theta=0.1, theta_dot=0.0, tau=0.0,
                   tau_dot=0.0, dt=None)
    return runner.state(t, 7, est, True, None, "RUNNING")


def test_the_runner_uses_a_valid_request_and_holds_it_at_rest():
    runner, _ = runner_with(lambda s, t: Reference(q=1.0, q_dot=2.0))
    assert runner(a_state(runner)) == (Reference(q=1.0, q_dot=2.0), False, "", "")
    assert runner.last == Reference(q=1.0)


def test_the_runner_discards_a_slow_call_and_reports_it_as_an_overrun():
    runner, clock = runner_with(lambda s, t: Torque(1.0))
    clock.cost = 2 * runner.budget
    assert runner(a_state(runner)) == (None, True, "", "")  # nothing accepted yet: the scenario's q*
    clock.cost = 0.5 * runner.budget
    assert runner(a_state(runner))[0] == Torque(1.0)
    assert runner.slow == 1 and runner.holds == 1 and len(runner.times) == 2


def test_the_runner_holds_through_max_errors_then_stops():
    answers = iter([Torque(0.1), Torque(math.nan), Torque(math.nan), Torque(math.nan)])
    runner, _ = runner_with(lambda s, t: next(answers), max_errors=2)
    assert runner(a_state(runner))[0] == Torque(0.1)
    assert runner(a_state(runner))[:3] == (Torque(0.1), False, "")  # held
    assert runner(a_state(runner))[:3] == (Torque(0.1), False, "")
    _request, _slow, fault, _ = runner(a_state(runner, 0.25))
    assert "tau = nan is not finite" in fault and "t = 0.250 s, cycle 7" in fault
    assert runner.errors == 3 and runner.first_error.startswith("policy returned Torque")


def test_the_runner_reports_an_end_and_refuses_what_is_not_callable():
    runner, _ = runner_with(lambda s, t: End("done"))
    assert runner(a_state(runner))[3] == "done"
    with pytest.raises(TypeError, match="callable"):
        runner_with(42)


def test_a_user_topic_from_a_dataclass_within_the_viewers_rules():
    import dataclasses

    from sea_hil.log.user import user_topic
    from sea_hil.log.viewer_rules import check_schema

    @dataclasses.dataclass
    class Row:
        x: float
        n: int
        ok: bool
        label: str

    topic = user_topic("lab/row", Row)
    assert topic.topic == "/user/lab/row"
    check_schema(topic.spec.schema, topic.spec.schema_name)
    props = topic.spec.schema["properties"]
    assert [props[f]["type"] for f in ("x", "n", "ok", "label")] == ["number", "integer", "boolean", "string"]
    assert "May be null" in props["x"]["description"]
    assert topic.values(Row(1.0, 2, True, "a")) == {"x": 1.0, "n": 2, "ok": True, "label": "a"}
    with pytest.raises(ValueError, match="user log name"):
        user_topic("has space", Row)
    with pytest.raises(TypeError, match="dataclass"):
        user_topic("plain", dict)

    @dataclasses.dataclass
    class Nested:
        inner: Row

    with pytest.raises(TypeError, match="Nested"):  # a dataclass field: not a JSON scalar
        user_topic("nested", Nested)


def test_a_policys_reference_is_bounded_in_speed_feed_forward_and_what_its_derivatives_add():
    from sea_hil.control.command import limit_reference

    speed = math.sqrt(2 * E_MAX / M)
    out = limit_reference(Reference(q=5.0, q_dot=1e3, q_ddot=-1e6, q_dddot=7.0), M, speed, CAP)
    assert out == Reference(q=5.0, q_dot=speed, q_ddot=-CAP / M, q_dddot=7.0)
    calm = Reference(q=0.5, q_dot=1.0, q_ddot=2.0, q_dddot=3.0, q_ddddot=4.0)
    assert limit_reference(calm, M, speed, CAP) == calm

    wild = Reference(q=0.0, q_dot=0.0, q_ddot=1e9, q_dddot=1e12, q_ddddot=1e15)
    a, b = SafetyController(CONFIG), SafetyController(CONFIG)
    for n in range(20):
        sample = Sample(t=n * h, motor_counts=0, load_counts=0)
        out_wild = a.control(sample, a.estimate(sample), wild)
        out_rest = b.control(sample, b.estimate(sample), Reference(q=0.0))
        assert abs(out_wild.tau_m - out_rest.tau_m) <= a.torque_filter.tau_max * (1 + 1e-9) + 1e-12
        assert abs(out_wild.tau_ref - out_rest.tau_ref) <= a.torque_filter.tau_max * (1 + 1e-9)
