"""Counts -> q, theta, tau; the velocity filter and its stated delay."""

import math

import pytest

from sea_hil.config import load_config
from sea_hil.estimator import StateEstimator, smoothing_factor, velocity_delay

CFG = load_config()


def test_counts_to_angles_and_torque():
    est = StateEstimator(CFG.rig, CFG.controller.estimator, False)
    est.update_counts(7500, 1000)  # one flywheel turn (2000 * 3.75), half a load turn
    assert est.theta == pytest.approx(2 * math.pi)
    assert est.q == pytest.approx(math.pi)
    assert est.tau == pytest.approx(0.551 * math.pi)


def test_ramp_velocity_converges_and_lags_by_stated_delay():
    h = CFG.rig.period
    est = StateEstimator(CFG.rig, CFG.controller.estimator, False)
    v = 2.0
    for n in range(200):
        est.update(0.0, v * n * h)
    assert est.q_dot == pytest.approx(v, rel=1e-9)
    a = smoothing_factor(CFG.controller.estimator.velocity_cutoff, h)
    delay = velocity_delay(CFG.controller.estimator.velocity_cutoff, h)
    assert delay == pytest.approx(h / 2 + h * (1 - a) / a)


def test_bridging_extrapolates():
    h = CFG.rig.period
    est = StateEstimator(CFG.rig, CFG.controller.estimator, False)
    for n in range(100):
        est.update(0.0, n * h)
    q = est.q
    est.update(0.0, 123.0, valid=False)
    assert est.q == pytest.approx(q + est.q_dot * h)
