"""The energy/power filter every request of a policy passes (control/energy_filter.py, issue 20):
its rules checked exactly, for any target, load speed and spring torque."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sea_hil.config.loading import load_config
from sea_hil.control.controller import SafetyController
from sea_hil.control.energy_filter import (
    EnergyFilter,
    energy_limited_torque,
    load_energy,
    power_limited_torque,
)
from sea_hil.control.release import hold_torque_cap
from sea_hil.safety.release_bound import ReleaseModel, largest_feasible_hold, push_horizon, push_peak

CONFIG = load_config()
RIG = CONFIG.rig
k, M, h = RIG.plant.spring_stiffness, RIG.plant.load_inertia, RIG.period
E_MAX, P_MAX = CONFIG.controller.safety.energy_max, CONFIG.controller.safety.power_max
H = 2 * h + RIG.bus.command_latency
CAP = largest_feasible_hold(ReleaseModel.from_rig(RIG), P_MAX, H)
FILTER = EnergyFilter(k, M, H, E_MAX, P_MAX, CAP)

target = st.floats(-100.0, 100.0, allow_nan=False)
speed = st.floats(-50.0, 50.0, allow_nan=False)


def test_the_controllers_filter_uses_the_push_horizon_and_the_physical_hold_cap() -> None:
    """The horizon makes rule 3 the physical push bound at the cap from rest; rule 4 looks further
    by the torque loop's time constant; the filter aims below P_max by the supervisor's margin."""
    f = SafetyController(CONFIG).filter
    model = ReleaseModel.from_rig(RIG)
    assert f.horizon == pytest.approx(push_horizon(model, f.cap, H))
    assert CAP * (CAP * f.horizon / M) == pytest.approx(push_peak(model, CAP, 0.0, H), rel=1e-9)
    w_t = math.sqrt(k * (1 + CONFIG.controller.torque_loop.kp) / RIG.plant.motor_inertia)
    assert f.unloading_horizon == pytest.approx(f.horizon + 1.0 / w_t)
    assert f.power_max == pytest.approx(P_MAX * (1 - CONFIG.supervisor.energy_margin))
    assert f.cap == pytest.approx(CAP)
    assert f.tau_max == pytest.approx(min(math.sqrt(2 * k * E_MAX), CAP))
    # the release-aware law's hold cap is the same derivation (detection + latency = H here)
    aware = load_config(overrides=["controller.safety.modulation=release_aware"])
    assert SafetyController(aware).filter.cap == pytest.approx(hold_torque_cap(aware).torque)


@settings(max_examples=400, deadline=None)
@given(tau=target, q_dot=speed)
def test_the_filter_never_exceeds_its_rules(tau: float, q_dot: float) -> None:
    out, e_lim, p_lim = FILTER.limit(tau, q_dot)
    assert abs(out) <= abs(tau) and (out == 0.0 or math.copysign(1.0, out) == math.copysign(1.0, tau))
    assert abs(out) <= CAP * (1 + 1e-12)  # rule 1, both directions
    if tau * q_dot >= 0.0:  # pushing: the load's energy and the released power at the horizon
        v = abs(q_dot) + abs(out) * H / M
        assert 0.5 * M * v * v + out * out / (2 * k) <= max(E_MAX, 0.5 * M * q_dot * q_dot) * (1 + 1e-9)
        if 0.5 * M * q_dot * q_dot >= E_MAX:
            assert out == 0.0  # a load that holds E_max already is not pushed at all
        assert abs(out) * (abs(q_dot) + abs(out) * H / M) <= P_MAX * (1 + 1e-9)
    if not (e_lim or p_lim):
        assert out == tau


def test_the_energy_rule_is_the_root_of_the_load_energy_at_the_horizon() -> None:
    for v in (0.0, 1.0, 5.0, 15.0):
        tau = energy_limited_torque(v, E_MAX, H, M, k)
        assert 0.5 * M * (v + tau * H / M) ** 2 + tau * tau / (2 * k) == pytest.approx(E_MAX, rel=1e-12)
    assert energy_limited_torque(math.sqrt(2 * E_MAX / M), E_MAX, H, M, k) == 0.0
    assert load_energy(2.0, 0.1, M, k) == pytest.approx(0.5 * M * 4 + 0.01 / (2 * k))


def test_the_power_rule_is_eq_19s_role_for_a_fast_load_and_the_horizon_at_rest() -> None:
    assert power_limited_torque(0.0, P_MAX, H, M) == pytest.approx(math.sqrt(P_MAX * M / H))
    assert power_limited_torque(100.0, P_MAX, H, M) == pytest.approx(P_MAX / 100.0, rel=1e-3)
    assert power_limited_torque(3.0, 0.0, H, M) == 0.0


def test_braking_is_limited_only_by_the_cap_and_pushing_a_full_load_not_at_all() -> None:
    fast = 1.01 * math.sqrt(2 * E_MAX / M)  # the load holds more than E_max (a hand threw it)
    out, e_lim, _ = FILTER.limit(-5.0, fast)
    assert out == pytest.approx(-CAP) and e_lim
    assert FILTER.limit(5.0, fast)[0] == 0.0
    assert FILTER.limit(0.01, 0.0) == (0.01, False, False)  # small, from rest: untouched


def test_urgent_unloading_when_the_measured_spring_would_release_too_much() -> None:
    f = FILTER
    assert not f.urgent(CAP, 0.0)  # the cap itself, held still: not urgent
    assert not f.urgent(0.1, -5.0)  # a braking spring is never urgent
    assert f.urgent(0.1, 5.0)  # 0.5 W now
    target = f.unloading_target(0.05, 0.1, 5.0)
    ratio = P_MAX / f.predicted_power(0.1, 5.0)
    assert target == pytest.approx(0.05 * ratio * ratio)
    assert f.unloading_target(-0.05, 0.1, 5.0) == -0.05  # a target of the other sign: as it is
    fast = math.sqrt(2 * E_MAX / M)
    assert f.urgent(0.001, fast) and f.unloading_target(0.001, 0.001, fast) == 0.0  # energy over: null it


def test_modulation_off_passes_a_request_and_dissipative_pushes_nothing() -> None:
    off = SafetyController(load_config(overrides=["controller.safety.modulation=off"])).filter
    assert off.limit(7.0, 3.0) == (7.0, False, False) and off.tau_max == math.inf and not off.urgent(1, 1)
    dis = SafetyController(load_config(overrides=["controller.safety.energy_max=0",
                                                  "controller.safety.power_max=0"])).filter
    assert dis.limit(1.0, 0.0)[0] == 0.0 and dis.limit(-1.0, 2.0)[0] == 0.0 and dis.tau_max == 0.0
    assert dis.urgent(1e-6, 1e-6)  # any pushing spring is unloaded
