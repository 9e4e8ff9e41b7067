"""Counts -> q, theta, tau; the velocity filter and its stated delay."""

import math

import pytest

from sea_hil.config.loading import load_config
from sea_hil.control.estimator import StateEstimator, velocity_delay

CFG = load_config()


def test_counts_to_angles_and_torque():
    est = StateEstimator(CFG.rig, CFG.controller.estimator, False)
    est.update_counts(7500, 1000)  # one flywheel turn (2000 * 3.75), half a load turn
    assert est.theta == pytest.approx(2 * math.pi)
    assert est.q == pytest.approx(math.pi)
    assert est.tau == pytest.approx(CFG.rig.plant.spring_stiffness * math.pi)


def test_ramp_velocity_converges_without_error():
    h = CFG.rig.period
    est = StateEstimator(CFG.rig, CFG.controller.estimator, False)
    v = 2.0
    for n in range(200):
        est.update(0.0, v * n * h)
    assert est.q_dot == pytest.approx(v, rel=1e-9)


def test_velocity_lags_a_constant_acceleration_by_the_stated_delay():
    """Under q = a t^2 / 2 the estimate settles at a (t - delay): the delay check-config states."""
    h = CFG.rig.period
    est = StateEstimator(CFG.rig, CFG.controller.estimator, False)
    acc = 3.0  # rad/s^2
    n_end = 400
    for n in range(n_end + 1):
        est.update(0.0, 0.5 * acc * (n * h) ** 2)
    measured_delay = n_end * h - est.q_dot / acc
    assert measured_delay == pytest.approx(velocity_delay(CFG.controller.estimator.velocity_cutoff, h),
                                           rel=1e-6)


def test_bridging_extrapolates():
    h = CFG.rig.period
    est = StateEstimator(CFG.rig, CFG.controller.estimator, False)
    for n in range(100):
        est.update(0.0, n * h)
    q = est.q
    est.update(0.0, 123.0, valid=False)
    assert est.q == pytest.approx(q + est.q_dot * h)
