"""Eqs. (7), (8), (16)-(19) and Table I against hand-computed values."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sea_hil.config.loading import load_config
from sea_hil.control.impedance import (
    ImpedanceLaw,
    field_potential,
    impedance_torque,
    limited_damping,
    limited_stiffness,
    max_modulated_damping,
    nominal_damping,
    virtual_energy,
)
from sea_hil.errors import ConfigError

K_NOM, E_MAX, P_MAX, M = 0.2755, 0.25, 0.25, 1.37e-3


def test_eq7_8_hand_values():
    assert impedance_torque(0.5, 0.1, -2.0, -1.0, M, 0.0) == pytest.approx(-1.1)  # -Kq - Dq_dot
    assert impedance_torque(0.5, 0.1, 1.0, 2.0, M, 10.0) == pytest.approx(0.5 + 0.2 + M * 10.0)


def test_eq16_18_hand_values():
    assert virtual_energy(0.2755, 2.0) == pytest.approx(0.551)
    assert nominal_damping(0.2755, M, 1.0) == pytest.approx(2 * M * math.sqrt(0.2755 / M))
    assert nominal_damping(0.0, M, 1.0) == 0.0
    assert nominal_damping(0.2755, M, 0.7) == pytest.approx(2 * M * 0.7 * math.sqrt(0.2755 / M))


def test_eq17_switching_boundary():
    q_switch = math.sqrt(2 * E_MAX / K_NOM)
    assert limited_stiffness(0.999 * q_switch, K_NOM, E_MAX) == (K_NOM, False)
    K, lim = limited_stiffness(1.001 * q_switch, K_NOM, E_MAX)
    assert lim and pytest.approx(2 * E_MAX / (1.001 * q_switch) ** 2) == K
    assert pytest.approx(K_NOM, rel=3e-3) == K  # continuous at the boundary
    K, _ = limited_stiffness(4.0, K_NOM, E_MAX)
    assert pytest.approx(0.5 / 16) == K and virtual_energy(K, 4.0) == pytest.approx(E_MAX)


def test_eq19_switching_boundary_and_guard():
    K, q = K_NOM, -1.0
    D_bar = nominal_damping(K, M, 1.0)
    # released power -K q q_dot - D_bar q_dot^2 equals P_max at the boundary speed
    v = (K * 1.0 - math.sqrt(K**2 - 4 * D_bar * P_MAX)) / (2 * D_bar)  # root of D_bar v^2 - K v + P = 0
    assert limited_damping(q, 0.99 * v, K, D_bar, P_MAX) == (D_bar, False)
    D, lim = limited_damping(q, 1.01 * v, K, D_bar, P_MAX)
    assert lim and D_bar < D
    assert -K * q * 1.01 * v - D * (1.01 * v) ** 2 == pytest.approx(P_MAX)
    assert limited_damping(q, 0.0, K, D_bar, 0.0) == (D_bar, False)  # q_dot -> 0 guard
    assert limited_damping(0.0, 5.0, K, D_bar, P_MAX) == (D_bar, False)


@settings(max_examples=300)
@given(st.floats(-10, 10), st.floats(-50, 50))
def test_monotone_and_limits_hold(q, v):
    K, _ = limited_stiffness(q, K_NOM, E_MAX)
    D_bar = nominal_damping(K, M, 1.0)
    D, _ = limited_damping(q, v, K, D_bar, P_MAX)
    assert 0.0 <= K <= K_NOM
    assert virtual_energy(K, q) <= E_MAX * (1 + 1e-12)
    assert D_bar <= D
    assert -K * q * v - D * v * v <= P_MAX * (1 + 1e-9) + 1e-12
    assert max_modulated_damping(K_NOM, E_MAX, P_MAX, nominal_damping(K_NOM, M, 1.0)) * (1 + 1e-9) >= D


def _law(*overrides):
    cfg = load_config(overrides=list(overrides))
    return ImpedanceLaw(cfg.rig, cfg.controller, cfg.supervisor.category1_damping)


def test_modes():
    off = _law("controller.safety.modulation=off").gains(3.0, 5.0, False)
    assert off[:2] == (K_NOM, pytest.approx(nominal_damping(K_NOM, M, 1.0)))
    diss = _law("controller.safety.energy_max=0", "controller.safety.power_max=0")
    K, D, _, _, _, mode = diss.gains(1.0, 1.0, False)
    cfg = load_config()
    assert (K, D, mode) == (0.0, cfg.controller.safety.dissipative_damping, "dissipative")
    assert _law().gains(1.0, 1.0, True)[:2] == (0.0, cfg.supervisor.category1_damping)
    assert _law().gains(3.0, 0.0, False)[5] == "passive"


@pytest.mark.parametrize("e, p", [(0.0, 0.25), (0.25, 0.0)])
def test_table1_rejects_mixed_cells(e, p):
    with pytest.raises(ConfigError, match="Table I"):
        load_config(overrides=[f"controller.safety.energy_max={e}", f"controller.safety.power_max={p}"])
    unsafe = [f"controller.safety.energy_max={e}", f"controller.safety.power_max={p}",
              "controller.safety.allow_unsafe_table1_combination=true"]
    if p == 0.0:  # (19) has no finite D: refused even when the unsafe cells are allowed
        with pytest.raises(ConfigError, match="without bound"):
            load_config(overrides=unsafe)
        return
    # the allowed mixed cell (E_max = 0, P_max > 0) applies the literal law (17)/(19): K = 0 at any
    # deflection (no energy may be stored), D_bar(0) = 0, and (19) with K = 0 never raises D
    law = _law(*unsafe)
    assert law.mode == "passive"
    for q, v in ((1.0, -2.0), (-0.3, 5.0), (2.0, 0.0)):
        K, D, D_bar, e_lim, p_lim, mode = law.gains(q, v, False)
        assert (K, D, D_bar, e_lim, p_lim, mode) == (0.0, 0.0, 0.0, True, False, "passive")
    assert law.gains(0.0, 1.0, False)[0] == K_NOM  # no deflection, no energy: the nominal K


def test_eq17_at_exactly_e_max_is_not_limited():
    # "K_nominal e^2 / 2 > E_max": at exactly E_max nothing is reduced (exact binary values)
    assert limited_stiffness(1.0, 0.5, 0.25) == (0.5, False)
    assert limited_stiffness(-1.0, 0.5, 0.25) == (0.5, False)
    assert limited_stiffness(-2.0, 0.5, 0.25) == (0.125, True)


def test_eq19_at_exactly_p_max_and_slow_releases():
    # released power -K e e_dot - D_bar e_dot^2 of exactly P_max: not limited (exact binary values)
    assert limited_damping(-1.0, 1.0, 1.0, 0.5, 0.5) == (0.5, False)
    # a slow release (|e_dot| < 1) above P_max: D solves -K e e_dot - D e_dot^2 = P_max
    for e, e_dot in ((-2.0, 0.5), (2.0, -0.5), (-0.5, 0.8)):
        K, D_bar, P = 0.3, 0.01, 0.02
        D, lim = limited_damping(e, e_dot, K, D_bar, P)
        assert lim and pytest.approx(-(K * e * e_dot + P) / e_dot**2) == D
        assert -K * e * e_dot - D * e_dot**2 == pytest.approx(P)
    # absorbing (e and e_dot of the same sign) never raises D
    assert limited_damping(2.0, 3.0, 0.3, 0.01, 0.02) == (0.01, False)


def test_eq19_guard_against_underflow_keeps_d_bar():
    # |e_dot| so small that e_dot^2 underflows to 0 while -K e e_dot > P_max = 0: D_bar, no division
    assert (1e-170) ** 2 == 0.0
    assert limited_damping(-1.0, 1e-170, K_NOM, 0.04, 0.0) == (0.04, False)


def _numeric_potential(x, K, E, cap=math.inf):
    """int_0^x min(K s, cap, 2 E / s) ds by quadrature (the field of (17) with the cap)."""
    from scipy.integrate import quad

    q_s = math.sqrt(2 * E / K)
    corners = sorted({c for c in (q_s, cap / K, 2 * E / cap if cap > 0 else math.inf) if 0 < c < x})
    return quad(lambda s: min(K * s, cap, 2 * E / s), 0.0, x, points=corners or None, limit=200)[0]


@pytest.mark.parametrize("cap", [math.inf, 0.37, 0.155, 0.05])
@pytest.mark.parametrize("x", [0.1, 0.5, 1.0, 1.347, 2.0, 3.89, 6.0])
def test_field_potential_is_the_work_of_the_rendered_field(x, cap):
    # independent of the closed form: the work of |tau*| = min(K x, cap, 2 E_max / x) back to 0
    assert field_potential(x, K_NOM, E_MAX, cap) == pytest.approx(_numeric_potential(x, K_NOM, E_MAX, cap),
                                                                  rel=1e-7)


def test_field_potential_of_nothing_is_nothing():
    assert field_potential(0.0, K_NOM, E_MAX) == 0.0
    assert field_potential(-1.0, K_NOM, E_MAX) == 0.0  # the caller passes |e|
    assert field_potential(1.0, 0.0, E_MAX) == 0.0  # no stiffness, no field
    assert field_potential(1.0, -0.1, E_MAX) == 0.0


def test_max_modulated_damping_is_attained_and_bounds_every_command():
    # (19) with K from (17): D = (a |e_dot| - P_max) / e_dot^2, a = K |e| <= sqrt(2 E_max K_nominal)
    # at the switching deflection; the largest D is at |e_dot| = 2 P_max / a: a^2 / (4 P_max)
    D_bar = nominal_damping(K_NOM, M, 1.0)
    bound = max_modulated_damping(K_NOM, E_MAX, P_MAX, D_bar)
    q_s = math.sqrt(2 * E_MAX / K_NOM)
    a = K_NOM * q_s
    K, _ = limited_stiffness(q_s, K_NOM, E_MAX)
    D, lim = limited_damping(q_s, -2 * P_MAX / a, K, nominal_damping(K, M, 1.0), P_MAX)
    assert lim and bound == pytest.approx(D, rel=1e-9)
    assert bound == pytest.approx(E_MAX * K_NOM / (2 * P_MAX))
    worst = 0.0
    for i in range(1, 200):
        e = 0.05 * i
        K, _ = limited_stiffness(e, K_NOM, E_MAX)
        for j in range(1, 200):
            v = -0.05 * j
            worst = max(worst, limited_damping(e, v, K, nominal_damping(K, M, 1.0), P_MAX)[0])
    assert worst <= bound * (1 + 1e-9) and worst > 0.98 * bound
    # a nominal damping above it is the bound; without P_max none (E_max > 0) or D_bar (E_max = 0)
    assert max_modulated_damping(K_NOM, E_MAX, P_MAX, 10.0) == 10.0
    assert max_modulated_damping(K_NOM, E_MAX, 0.0, D_bar) == math.inf
    assert max_modulated_damping(K_NOM, 0.0, 0.0, D_bar) == D_bar
    assert max_modulated_damping(K_NOM, 0.0, P_MAX, D_bar) == D_bar


def _capped(cap, *overrides):
    cfg = load_config(overrides=list(overrides))
    return ImpedanceLaw(cfg.rig, cfg.controller, cfg.supervisor.category1_damping, hold_cap=cap)


def test_gains_of_the_modulated_law():
    law = _law()
    K, D, D_bar, e_lim, p_lim, mode = law.gains(3.0, 0.0, False)
    assert pytest.approx(2 * E_MAX / 9) == K and e_lim and not p_lim and mode == "passive"
    assert D_bar == pytest.approx(nominal_damping(K, M, 1.0)) and D_bar == D
    K, D, D_bar, e_lim, p_lim, _ = law.gains(0.1, -0.01, False)  # small: nominal
    assert (K, e_lim, p_lim) == (K_NOM, False, False)
    assert D == D_bar == pytest.approx(nominal_damping(K_NOM, M, 1.0))
    K, D, D_bar, e_lim, p_lim, _ = law.gains(1.0, -3.0, False)  # fast release: power limited
    assert p_lim and D_bar < D and pytest.approx(P_MAX) == -K * 1.0 * -3.0 - D * 9.0


def test_gains_in_stop_off_and_dissipative_modes_name_their_limits():
    cfg = load_config()
    assert _law().gains(2.0, -5.0, True) == (0.0, cfg.supervisor.category1_damping, 0.0, True, False, "stop")
    off = _law("controller.safety.modulation=off").gains(3.0, -50.0, False)
    D_bar = nominal_damping(K_NOM, M, 1.0)
    assert off == (K_NOM, pytest.approx(D_bar), pytest.approx(D_bar), False, False, "off")
    diss = _law("controller.safety.energy_max=0", "controller.safety.power_max=0").gains(2.0, -5.0, False)
    assert diss == (0.0, cfg.controller.safety.dissipative_damping, 0.0, True, False, "dissipative")


@pytest.mark.parametrize("e", [2.0, -2.0, 0.9, -0.9])
def test_the_hold_cap_limits_the_torque_either_way(e):
    cap = 0.155
    K, _, D_bar, e_lim, _, _ = _capped(cap).gains(e, 0.0, False)
    assert K * abs(e) == pytest.approx(cap) and e_lim
    assert D_bar == pytest.approx(nominal_damping(K, M, 1.0))
    K, _, _, e_lim, _, _ = _capped(cap).gains(0.1 * math.copysign(1, e), 0.0, False)  # below the cap
    assert (K, e_lim) == (K_NOM, False)
    exact = _capped(K_NOM * 0.5).gains(0.5, 0.0, False)  # exactly the cap: not limited
    assert exact[0] == K_NOM and not exact[3]


def test_potential_by_mode():
    cap = 0.155
    for e in (2.0, -2.0, 0.3, -0.3):
        x = abs(e)
        assert _law("controller.safety.modulation=off").potential(e) == pytest.approx(0.5 * K_NOM * x * x)
        assert _law().potential(e) == pytest.approx(field_potential(x, K_NOM, E_MAX))
        assert _capped(cap).potential(e) == pytest.approx(field_potential(x, K_NOM, E_MAX, cap))
        assert _law("controller.safety.energy_max=0", "controller.safety.power_max=0").potential(e) == 0.0
    assert _law().potential(-3.0) > _law().potential(-2.0) > 0.0


# ------------------------------------------------------------------ impedance requests (a policy's K, D)


def test_a_request_is_clamped_into_the_verified_range():
    # K in [0, K_nominal]; D in [D_bar(K) of (18), the largest D (19) commands]
    law = _law()
    D_max = max_modulated_damping(K_NOM, E_MAX, P_MAX, nominal_damping(K_NOM, M, 1.0))
    assert (law.K_max, law.D_max) == (K_NOM, pytest.approx(D_max))
    assert law.request_limits(-1.0, 0.0) == (0.0, 0.0)  # no negative stiffness; D_bar(0) = 0
    K, D = law.request_limits(10.0, 100.0)
    assert K == K_NOM and pytest.approx(D_max) == D
    K, D = law.request_limits(0.1, 0.0)  # too little damping for the ratio zeta: raised to D_bar(K)
    assert K == 0.1 and pytest.approx(nominal_damping(0.1, M, 1.0)) == D
    K, D = law.request_limits(0.1, 0.1)  # within the range: as requested
    assert (K, D) == (0.1, 0.1)
    off = _law("controller.safety.modulation=off")  # what the stability check verified without (19)
    assert off.D_max == pytest.approx(nominal_damping(K_NOM, M, 1.0))
    assert off.request_limits(0.1, 10.0)[1] == pytest.approx(off.D_max)


def test_a_requested_impedance_is_modulated_like_the_nominal_one():
    law = _law()
    K, D, D_bar, e_lim, p_lim, mode, K_nom = law.requested_gains(0.2, 0.05, 3.0, 0.0, False)
    assert (K, D, D_bar, e_lim, p_lim, mode, K_nom) == (pytest.approx(2 * E_MAX / 9), 0.05, 0.05, True,
                                                        False, "passive", 0.2)
    K, D, D_bar, e_lim, p_lim, _, _ = law.requested_gains(0.2, 0.05, 1.5, -2.0, False)  # fast release
    assert not e_lim and K == 0.2 and p_lim and D > 0.05 and D_bar == 0.05
    assert pytest.approx(P_MAX) == -K * 1.5 * -2.0 - D * 4.0
    assert law.requested_gains(5.0, 0.05, 0.1, 0.0, False)[0] == K_NOM  # clamped, then (17)


@pytest.mark.parametrize("e", [2.0, -2.0])
def test_a_requested_impedance_keeps_the_hold_cap(e):
    cap = 0.155
    K, _, _, e_lim, _, _, _ = _capped(cap).requested_gains(K_NOM, 0.05, e, 0.0, False)
    assert K * abs(e) == pytest.approx(cap) and e_lim
    K, _, _, e_lim, _, _, _ = _capped(cap).requested_gains(K_NOM, 0.05, 0.5 * math.copysign(1, e), 0.0, False)
    assert K == K_NOM and not e_lim  # 0.138 Nm: below the cap
    exact = _capped(K_NOM * 0.5).requested_gains(K_NOM, 0.05, 0.5, 0.0, False)  # exactly the cap
    assert exact[0] == K_NOM and not exact[3]


def test_stop_off_and_dissipative_modes_for_a_request():
    cfg = load_config()
    law = _law()
    assert law.requested_gains(0.2, 0.05, 2.0, -5.0, True) == (*law.gains(2.0, -5.0, True), 0.0)
    diss = _law("controller.safety.energy_max=0", "controller.safety.power_max=0")
    assert diss.requested_gains(0.2, 0.05, 2.0, -5.0, False) == (
        0.0, cfg.controller.safety.dissipative_damping, 0.0, True, False, "dissipative", 0.0)
    off = _law("controller.safety.modulation=off")
    assert off.requested_gains(0.2, 0.035, 3.0, -50.0, False) == (0.2, 0.035, 0.035, False, False, "off", 0.2)


def test_the_potential_of_a_requested_stiffness():
    law = _law()
    assert law.potential(-2.0, 0.1) == pytest.approx(field_potential(2.0, 0.1, E_MAX))
    off = _law("controller.safety.modulation=off")
    assert off.potential(-2.0, 0.1) == pytest.approx(0.5 * 0.1 * 4.0)
