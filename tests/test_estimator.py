"""The difference estimator (``estimator.kind: difference``): counts -> q, theta, tau; the velocity
filter and its stated delay.  The Kalman filter: tests/test_kalman.py."""

import math

import pytest

from sea_hil.config.loading import load_config
from sea_hil.config.model import LoadAcceleration
from sea_hil.control.estimator import DifferenceEstimator, velocity_delay

CFG = load_config(overrides=["controller.estimator.kind=difference"])
DIFF = CFG.controller.estimator


def test_counts_to_angles_and_torque():
    est = DifferenceEstimator(CFG.rig, DIFF, False)
    est.update_counts(7500, 1000)  # one flywheel turn (2000 * 3.75), half a load turn
    assert est.theta == pytest.approx(2 * math.pi)
    assert est.q == pytest.approx(math.pi)
    assert est.tau == pytest.approx(CFG.rig.plant.spring_stiffness * math.pi)


def test_ramp_velocity_converges_without_error():
    h = CFG.rig.period
    est = DifferenceEstimator(CFG.rig, DIFF, False)
    v = 2.0
    for n in range(200):
        est.update(1.0 - 0.5 * v * n * h, v * n * h)  # the flywheel from 1 rad backwards at v / 2
    assert est.q_dot == pytest.approx(v, rel=1e-9)
    assert est.theta_dot == pytest.approx(-0.5 * v, rel=1e-9)
    k = CFG.rig.plant.spring_stiffness
    assert est.tau_dot == pytest.approx(k * (-0.5 * v - v), rel=1e-9)


def test_velocity_lags_a_constant_acceleration_by_the_stated_delay():
    """Under q = a t^2 / 2 the estimate settles at a (t - delay): the delay check-config states.

    The expected delay is derived here, not taken from the estimator's code: the backward
    difference of a ramp of slope a t is a (t - h/2); the low-pass v[n] = v[n-1] + a_f (x[n] - v[n-1])
    with a_f = 1 - exp(-w h) lags a ramp by (1 - a_f) / a_f = 1 / (exp(w h) - 1) samples.
    """
    h = CFG.rig.period
    f_c = CFG.controller.estimator.velocity_cutoff
    expected = h / 2 + h / math.expm1(2 * math.pi * f_c * h)
    est = DifferenceEstimator(CFG.rig, DIFF, False)
    acc = 3.0  # rad/s^2
    n_end = 400
    for n in range(n_end + 1):
        est.update(0.0, 0.5 * acc * (n * h) ** 2)
    measured_delay = n_end * h - est.q_dot / acc
    assert measured_delay == pytest.approx(expected, rel=1e-6)
    assert velocity_delay(f_c, h) == pytest.approx(expected, rel=1e-12)


def test_bridging_extrapolates():
    # a missing sample: both positions move on with their last velocities, tau follows them, the
    # rates are held and the observer integrates its model (M q_ddot = tau + tau_ext)
    h = CFG.rig.period
    k = CFG.rig.plant.spring_stiffness
    est = DifferenceEstimator(CFG.rig, DIFF, False)
    for n in range(100):
        est.update(0.5 * n * h, n * h)
    q, theta, q_dot, theta_dot = est.q, est.theta, est.q_dot, est.theta_dot
    S, tau, r = est.momentum_integral, est.tau, est.tau_ext
    est.update(99.0, 123.0, valid=False)
    assert est.q == pytest.approx(q + q_dot * h)
    assert est.theta == pytest.approx(theta + theta_dot * h)
    assert est.tau == pytest.approx(k * ((theta + theta_dot * h) - (q + q_dot * h)))
    assert (est.q_dot, est.theta_dot, est.tau_ext) == (q_dot, theta_dot, r)
    assert est.momentum_integral == pytest.approx(S + h * (tau + r))


def test_a_missing_first_sample_is_not_bridged():
    est = DifferenceEstimator(CFG.rig, DIFF, False)
    est.update(1.0, 2.0, valid=False)  # nothing to extrapolate from
    assert (est.q, est.theta, est.tau, est.momentum_integral) == (0.0, 0.0, 0.0, 0.0)
    est.update(0.3, 0.1)  # the first valid sample initialises, with zero rates
    k = CFG.rig.plant.spring_stiffness
    assert (est.theta, est.q, est.q_dot, est.theta_dot) == (0.3, 0.1, 0.0, 0.0)
    assert est.tau == pytest.approx(k * 0.2)


def test_first_sample_then_one_step_gives_the_filtered_difference_quotient():
    # v[1] = a (x[1] - x[0]) / h with a = 1 - exp(-2 pi f_c h); tau_dot = k (theta_dot - q_dot)
    h = CFG.rig.period
    k = CFG.rig.plant.spring_stiffness
    a = 1 - math.exp(-2 * math.pi * CFG.controller.estimator.velocity_cutoff * h)
    est = DifferenceEstimator(CFG.rig, DIFF, False)
    est.update(0.0, 0.0)
    est.update(0.02, 0.01)
    assert est.q_dot == pytest.approx(a * 0.01 / h)
    assert est.theta_dot == pytest.approx(a * 0.02 / h)
    assert est.tau == pytest.approx(k * 0.01)
    assert est.tau_dot == pytest.approx(k * a * 0.01 / h)


def test_measured_intervals_set_the_difference_and_the_filter():
    # real time: the samples are dt apart, not h; the quotient and the filter use dt
    h = CFG.rig.period
    w = 2 * math.pi * CFG.controller.estimator.velocity_cutoff
    for dt in (0.5 * h, 2.0 * h):
        est = DifferenceEstimator(CFG.rig, DIFF, False)
        est.update(0.0, 0.0)
        est.update(0.0, 0.01, dt=dt)
        assert est.q_dot == pytest.approx((1 - math.exp(-w * dt)) * 0.01 / dt)
        for n in range(2, 300):  # a ramp sampled every dt: the estimate converges to its slope
            est.update(0.0, 0.01 * n, dt=dt)
        assert est.q_dot == pytest.approx(0.01 / dt, rel=1e-9)
    est = DifferenceEstimator(CFG.rig, DIFF, False)
    est.update(0.0, 0.0)
    est.update(0.0, 0.01, dt=h)  # dt = h: the same as no dt
    assert est.q_dot == pytest.approx((1 - math.exp(-w * h)) * 0.01 / h)


def test_observer_integrates_over_the_measured_interval():
    # S[n] = S[n-1] + dt (tau[n-1] + r[n-1]): a load moving at constant speed with a constant
    # spring torque and no other torque is impossible; the observer sees -tau as external torque
    h = CFG.rig.period
    M = CFG.rig.plant.load_inertia
    k = CFG.rig.plant.spring_stiffness
    ko = 2 * math.pi * CFG.controller.estimator.observer_bandwidth
    est = DifferenceEstimator(CFG.rig, DIFF, False)
    est.update(0.1, 0.0)  # tau = 0.1 k
    S0 = est.momentum_integral
    dt = 2.0 * h
    est.update(0.1, 0.0, dt=dt)
    assert est.momentum_integral == pytest.approx(S0 + dt * k * 0.1)
    assert est.tau_ext == pytest.approx(ko * (M * est.q_dot - est.momentum_integral))


def test_observer_estimates_the_load_acceleration_free_and_held():
    # free load under a spring torque: q_ddot = tau / M; held (q fixed): the hand's torque is
    # -tau and the load acceleration estimate goes to 0
    h = CFG.rig.period
    M = CFG.rig.plant.load_inertia
    est = DifferenceEstimator(CFG.rig, DIFF, False)
    for _ in range(400):
        est.update(0.05, 0.0)  # load held against the deflected spring
    assert est.tau_ext == pytest.approx(-est.tau, rel=1e-3)
    assert est.q_ddot_observed == pytest.approx(0.0, abs=1e-3 * est.tau / M)
    assert est.load_acceleration(LoadAcceleration.OBSERVER) == est.q_ddot_observed
    assert est.load_acceleration(LoadAcceleration.NEGLECTED) == 0.0
    est = DifferenceEstimator(CFG.rig, DIFF, False)
    acc = 2.0
    for n in range(400):  # the load accelerates exactly as the spring torque says
        t = n * h
        q = 0.5 * acc * t * t
        est.update(q + M * acc / CFG.rig.plant.spring_stiffness, q)
    assert est.q_ddot_observed == pytest.approx(acc, rel=0.02)
    assert est.load_acceleration(LoadAcceleration.OBSERVER) == est.q_ddot_observed


def test_higher_derivatives_follow_a_cubic():
    # q = c t^3 / 6: q_ddot -> c (t - delays), q_dddot -> c; without the option both stay 0
    h = CFG.rig.period
    c = 6.0
    est = DifferenceEstimator(CFG.rig, DIFF, True)
    off = DifferenceEstimator(CFG.rig, DIFF, False)
    n_end = 600
    for n in range(n_end + 1):
        q = c * (n * h) ** 3 / 6
        est.update(0.0, q)
        off.update(0.0, q)
    assert est.q_dddot == pytest.approx(c, rel=1e-3)
    delay = 2 * velocity_delay(CFG.controller.estimator.velocity_cutoff, h)  # two stages
    assert est.q_ddot == pytest.approx(c * (n_end * h - delay), rel=1e-3)
    assert est.load_acceleration(LoadAcceleration.DIFFERENCE) == est.q_ddot
    assert (off.q_ddot, off.q_dddot) == (0.0, 0.0)


def test_memory_round_trips_and_sets_the_torques():
    k = CFG.rig.plant.spring_stiffness
    est = DifferenceEstimator(CFG.rig, DIFF, True)
    values = (0.1, 0.3, 1.0, 2.5, 3.0, 4.0, 0.01, -0.02)
    est.set_memory(values)
    assert est.memory() == values
    assert est.tau == pytest.approx(k * 0.2) and est.tau_dot == pytest.approx(k * 1.5)
    est.update(0.3, 0.1, valid=False)  # set_memory counts as a valid sample: bridging extrapolates
    assert est.q == pytest.approx(0.1 + 1.0 * CFG.rig.period)
    lower = DifferenceEstimator(CFG.rig, DIFF, False)
    assert lower.memory_in_use(LoadAcceleration.NEGLECTED) == (0, 1, 2, 3)
    assert est.memory_in_use(LoadAcceleration.OBSERVER) == (0, 1, 2, 3, 4, 5, 6, 7)
    assert lower.memory_in_use(LoadAcceleration.OBSERVER) == (0, 1, 2, 3, 6, 7)
