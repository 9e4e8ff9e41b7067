"""The policy's requests turned into commands (pure): impedance requests against eqs. (17)-(19), the
request boundary (what a policy may return, read once, made plain), the policy runner (issues 14,
20).  The energy/power filter's rules: tests/test_energy_filter.py."""

from __future__ import annotations

import enum
import math
import re
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sea_hil.config.loading import load_config
from sea_hil.control.command import MAX_TEXT, End, Impedance, RequestError, Torque, freeze_request, held
from sea_hil.control.controller import SafetyController, Sample
from sea_hil.control.impedance import ImpedanceLaw, nominal_damping
from sea_hil.control.reference import Reference
from sea_hil.experiments.campaign.families import LyingFloat

CONFIG = load_config()
RIG = CONFIG.rig
k, M, h = RIG.plant.spring_stiffness, RIG.plant.load_inertia, RIG.period
E_MAX, P_MAX = CONFIG.controller.safety.energy_max, CONFIG.controller.safety.power_max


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
    (1.0, "1.0; expected a Reference"), ("up", "'up'; expected a Reference"),
    (Torque(math.nan), "Torque.tau = nan is not finite"),
    (Reference(q=math.inf), "Reference.q = inf"), (Impedance(K=-1.0, D=0.1), "both must be >= 0"),
    (Torque("1"), "Torque.tau = '1' is not a number"),  # type: ignore[arg-type]
    (Impedance(K=True, D=0.0), "Impedance.K = True is a bool"),  # type: ignore[arg-type]
    (Torque(1 + 2j), "is not a number"), (Torque(10 ** 400), "does not convert"),  # type: ignore[arg-type]
    (End(42), "End.text = 42 is not a str"),  # type: ignore[arg-type]
])
def test_what_a_policy_may_not_return_is_named(value: object, words: str) -> None:
    with pytest.raises(RequestError, match=re.escape(words)):
        freeze_request(value)


def test_valid_returns_and_what_holding_them_means() -> None:
    for value in (None, End(), Reference(q=1.0, q_dot=2.0), Impedance(K=0.1, D=0.01, q=1.0), Torque(0.1)):
        assert freeze_request(value) == value
    assert held(Reference(q=1.0, q_dot=2.0, q_ddot=3.0)) == Reference(q=1.0)
    assert held(Impedance(K=0.1, D=0.2, q=1.0, q_dot=3.0)) == Impedance(K=0.1, D=0.2, q=1.0)
    assert held(Torque(0.3)) == Torque(0.3)


class Flicker(Torque):
    """A Torque whose field reads finite the first time and NaN afterwards."""

    reads = 0

    def __getattribute__(self, name: str) -> object:
        if name == "tau":
            Flicker.reads += 1
            return 0.1 if Flicker.reads == 1 else math.nan
        return super().__getattribute__(name)


class Mode(enum.StrEnum):
    DONE = "done, from a str enum"


def test_the_boundary_reads_each_field_once_and_builds_plain_requests() -> None:
    """Issue 20, 1: a float subclass with overridden comparisons, a field that changes between
    reads, numpy scalars: what reaches the controller is a plain float of the stored value."""
    out = freeze_request(Torque(LyingFloat(50.0)))
    assert type(out) is Torque and type(out.tau) is float and out.tau == 50.0  # the stored double
    Flicker.reads = 0
    flicker = freeze_request(Flicker(0.0))
    assert type(flicker) is Torque and flicker.tau == 0.1 and Flicker.reads == 1
    imp = freeze_request(Impedance(K=np.float64(0.2), D=np.float32(0.01), q=np.int64(1),
                                   q_dot=Fraction(1, 4)))
    assert type(imp) is Impedance and imp == Impedance(K=0.2, D=float(np.float32(0.01)), q=1.0, q_dot=0.25)
    assert all(type(getattr(imp, f)) is float for f in ("K", "D", "q", "q_dot", "q_ddot"))
    end = freeze_request(End(Mode.DONE))
    assert type(end) is End and type(end.text) is str and end.text == "done, from a str enum"
    assert len(freeze_request(End("x" * 5000)).text) == MAX_TEXT  # type: ignore[union-attr]


def test_an_object_that_pretends_to_be_a_float_is_refused() -> None:
    class Pretender:
        @property  # type: ignore[misc]
        def __class__(self) -> type:
            return float

    with pytest.raises(RequestError, match=r"Torque\.tau"):
        freeze_request(Torque(Pretender()))  # type: ignore[arg-type]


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

    CAP = SafetyController(CONFIG).filter.tau_max
    speed = math.sqrt(2 * E_MAX / M)
    out = limit_reference(Reference(q=5.0, q_dot=1e3, q_ddot=-1e6, q_dddot=7.0), M, speed, CAP)
    assert out == Reference(q=5.0, q_dot=speed, q_ddot=-CAP / M, q_dddot=7.0)
    calm = Reference(q=0.5, q_dot=1.0, q_ddot=2.0, q_dddot=3.0, q_ddddot=4.0)
    assert limit_reference(calm, M, speed, CAP) == calm

    # absurd derivatives: the spring torque the command settles to stays within the filter's cap
    # (q*'s derivatives shift it through (9) and (11); the filter judges the shifted torque)
    wild = Reference(q=0.0, q_dot=0.0, q_ddot=1e9, q_dddot=1e12, q_ddddot=1e15)
    a = SafetyController(CONFIG)
    kp, kd, B = a.torque.kp, a.torque.kd, RIG.plant.motor_inertia
    for n in range(20):
        sample = Sample(t=n * h, motor_counts=0, load_counts=0)
        est = a.estimate(sample)
        out = a.control(sample, est, wild, guarded=True)
        settled = est.tau + (out.tau_m - est.tau - B * est.q_ddot + kd * est.tau_dot) / (1 + kp)
        assert abs(settled) <= CAP * (1 + 1e-9) + 1e-12 and abs(out.tau_ref) <= CAP * (1 + 1e-9)
