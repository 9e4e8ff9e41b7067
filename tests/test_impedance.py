"""Eqs. (7), (8), (16)-(19) and Table I against hand-computed values."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from sea_hil.config.loading import load_config
from sea_hil.control.impedance import (
    ImpedanceLaw,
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
    else:
        load_config(overrides=unsafe)
