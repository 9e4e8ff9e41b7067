"""The discrete-time check accepts the defaults and rejects a known-unstable gain set."""

import math

import pytest

from sea_hil.config.loading import load_config
from sea_hil.control.controller import SafetyController
from sea_hil.control.stability import analyse, check_stability
from sea_hil.errors import ConfigError


def test_defaults_accepted_with_margin():
    cfg = load_config()
    report = check_stability(cfg)
    assert report.ok
    nominal = report.points[0]
    assert nominal.radius < math.exp(-cfg.controller.stability_decay_rate * cfg.rig.period)


def test_naive_gains_rejected_with_radius_and_mode():
    cfg = load_config(overrides=["controller.torque_loop.kp=2.0", "controller.torque_loop.kd=0.01"])
    assert analyse(cfg).points[0].radius > 1.0
    with pytest.raises(ConfigError, match=r"operating point .*\|lambda\| 1\.\d+ >= .*sea-hil check-config"):
        SafetyController(cfg)


def test_free_load_is_marginal_not_rejected():
    report = analyse(load_config())
    stop = next(p for p in report.points if p.name == "category-1 stop")
    assert stop.ok and stop.radius == pytest.approx(1.0, abs=1e-6)  # K = 0: rigid-body mode of the load


def test_intrinsic_law_is_refused_with_modulation():
    """Eqs. (13)-(15) assume K = k; the energy limit (17) lowers K."""
    cfg = load_config(overrides=["controller.impedance.torque_law=intrinsic",
                                 "controller.impedance.nominal_stiffness_ratio=1.0"])
    with pytest.raises(ConfigError, match="intrinsic"):
        check_stability(cfg)
