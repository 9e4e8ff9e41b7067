"""The Kalman filter on the SEA model (``estimator.kind: kalman``, shipped), against the plant it models.

The filter is fed what the host has: the two encoders' counts of the virtual rig's plant (eqs. 3-4
with friction and the current loop) and the current commanded in the previous cycle.  It is judged
on the plant's true state.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sea_hil.config.loading import load_config
from sea_hil.config.model import Config
from sea_hil.control.estimator import DifferenceEstimator, make_estimator
from sea_hil.control.kalman import KalmanEstimator, kalman_model, steady_state_gain
from sea_hil.control.stability import _estimator_maps
from sea_hil.errors import ConfigError
from sea_hil.protocol.units import EncoderScale
from sea_hil.rig.plant import NO_EXTERNAL, Plant, PlantState

CFG = load_config()


class ConstantTorque:
    """A hand holding the load with a constant torque (Nm)."""

    empty = False

    def __init__(self, torque: float) -> None:
        self.value = torque

    def torque(self, t: float, q: float, q_dot: float) -> float:
        return self.value


def drive(config: Config, seconds: float, current, external=NO_EXTERNAL, state: PlantState | None = None):
    """The plant under ``current(t)`` (A); per sample: (truth, motor counts, load counts, current)."""
    rig = config.rig
    h = rig.period
    plant, scale = Plant(rig, h), EncoderScale.from_rig(rig)
    state = state or PlantState()
    out = []
    for n in range(round(seconds / h)):
        t = n * h
        i = current(t)
        out.append((plant.truth(state, external, t), scale.motor_counts(state.theta),
                    scale.load_counts(state.q), i))
        state = plant.step(state, i, external, t)
    return out


def estimate(estimator, samples, amps_per_nm: float):
    """Feed the samples (each with the current of the previous cycle as the filter's input)."""
    rows = []
    previous = 0.0
    for truth, motor, load, i in samples:
        estimator.update_counts(motor, load, tau_m=previous / amps_per_nm)
        rows.append((truth, estimator.q_dot, estimator.theta_dot, estimator.tau_ext, estimator.q_ddot))
        previous = i
    return rows


def amps_per_nm(config: Config) -> float:
    return 1.0 / (config.rig.plant.belt_ratio * config.rig.amplifier.torque_constant)


def test_the_velocities_are_far_closer_to_the_truth_than_differenced_counts():
    # a moving actuator: 1 Hz and 7 Hz currents, the load swinging on the spring
    samples = drive(CFG, 4.0, lambda t: 2.0 * math.sin(2 * math.pi * t) + 1.0 * math.sin(2 * math.pi * 7 * t))
    per = amps_per_nm(CFG)
    kal = estimate(KalmanEstimator(CFG.rig, CFG.controller.estimator), samples, per)
    diff = estimate(DifferenceEstimator(CFG.rig, CFG.controller.estimator, False), samples, per)
    settle = round(0.5 / CFG.rig.period)

    def rms(rows, i, true):
        return math.sqrt(np.mean([(r[i] - true(r[0])) ** 2 for r in rows[settle:]]))

    for i, true in ((1, lambda tr: tr.q_dot), (2, lambda tr: tr.theta_dot)):
        assert rms(kal, i, true) < 0.5 * rms(diff, i, true), i
    speed = math.sqrt(np.mean([r[0].q_dot ** 2 for r in kal[settle:]]))
    assert rms(kal, 1, lambda tr: tr.q_dot) < 0.05 * speed  # within 5 % of the motion's RMS speed


def test_a_hand_holding_the_load_is_estimated_and_the_load_acceleration_is_zero():
    hold = ConstantTorque(-0.2)  # the hand pulls the load against a loaded spring
    k = CFG.rig.plant.spring_stiffness
    # spring loaded by 0.2 Nm, balanced: theta - q = 0.2 / k, nothing moves
    start = PlantState(theta=0.2 / k, q=0.0)
    samples = drive(CFG, 3.0, lambda t: 0.2 * amps_per_nm(CFG), hold, start)
    est = KalmanEstimator(CFG.rig, CFG.controller.estimator)
    rows = estimate(est, samples, amps_per_nm(CFG))
    settled = rows[est.settle_samples():]
    assert all(abs(r[3] - hold.value) < 0.01 for r in settled)  # tau_ext within 10 mNm
    assert all(abs(r[4]) < 1.0 for r in settled)  # q_dd ~ 0 (one count of tau / M is 1.3 rad/s^2)


def test_the_gain_is_the_steady_state_of_the_kalman_recursion():
    model = kalman_model(CFG.rig, CFG.controller.estimator)
    n = len(model.names)
    C = np.zeros((2, n))
    C[0, 0] = C[1, 2] = 1.0
    rng = np.random.default_rng(1)
    A = rng.normal(size=(n, n))
    Q, R = A @ A.T + np.eye(n), np.diag([1.0, 2.0])
    phi = model.phi
    # the plain recursion, long enough to converge, against the doubling algorithm
    P = np.eye(n)
    for _ in range(5000):
        L = P @ C.T @ np.linalg.inv(C @ P @ C.T + R)
        P = phi @ (P - L @ C @ P) @ phi.T + Q
    L = P @ C.T @ np.linalg.inv(C @ P @ C.T + R)
    assert np.allclose(steady_state_gain(phi, C, Q, R), L, rtol=1e-8, atol=1e-10)


def test_the_stability_check_reads_the_filter_itself():
    # est_new = Fe est + Fy y + Fu u: the filter's (I - L C) phi, L, (I - L C) gamma, read off the code
    model = kalman_model(CFG.rig, CFG.controller.estimator)
    Fe, Fy, Fu = _estimator_maps(CFG)
    n = len(model.names)
    C = np.zeros((2, n))
    C[0, 0] = C[1, 2] = 1.0
    IL = np.eye(n) - model.gain @ C
    assert np.allclose(Fe[2:, 2:], IL @ model.phi)  # the memory after the two measured positions
    assert np.allclose(Fy[2:, :], model.gain)
    assert np.allclose(Fu[2:], IL @ model.gamma * amps_per_nm(CFG))


def test_a_missing_sample_is_bridged_by_the_model_and_an_irregular_interval_by_its_length():
    samples = drive(CFG, 1.0, lambda t: 1.5 * math.sin(2 * math.pi * 2 * t))
    per = amps_per_nm(CFG)
    est = KalmanEstimator(CFG.rig, CFG.controller.estimator)
    previous = 0.0
    valid_errors, bridged_errors = [], []
    for n, (truth, motor, load, i) in enumerate(samples):
        est.update_counts(motor, load, valid=n % 10 != 5, tau_m=previous / per)
        previous = i
        if n > 50:
            (bridged_errors if n % 10 == 5 else valid_errors).append(abs(est.q_dot - truth.q_dot))
    # a bridged sample (the prediction alone) is about as good as a measured one
    assert max(bridged_errors) < 3.0 * math.sqrt(np.mean(np.square(valid_errors)))
    # a sample twice as late: predicted over two periods, not one
    a = KalmanEstimator(CFG.rig, CFG.controller.estimator)
    b = KalmanEstimator(CFG.rig, CFG.controller.estimator)
    for e in (a, b):
        e.update(0.0, 0.0)
        e.set_memory([0.0, 0.0, 0.0, 1.0, 0.0, 1.0] + [0.0] * (len(e.memory_names) - 6))
    h = CFG.rig.period
    a.update(2 * h, 2 * h, dt=2 * h)
    b.update(2 * h, 2 * h, valid=False)
    b.update(2 * h, 2 * h)
    assert a.q_dot == pytest.approx(b.q_dot, rel=0.05)


def test_the_kalman_filter_has_no_differenced_load_acceleration():
    with pytest.raises(ConfigError, match=r"torque_loop\.load_acceleration"):
        cfg = load_config(overrides=["controller.torque_loop.load_acceleration=difference"])
        make_estimator(cfg.rig, cfg.controller.estimator, True, cfg.controller.torque_loop.load_acceleration)


def test_the_measurement_noise_is_the_encoders_quantisation_and_their_noise():
    quiet = kalman_model(CFG.rig, CFG.controller.estimator)
    noisy_cfg = load_config(overrides=["rig.encoders.noise_counts=0.5"])
    noisy = kalman_model(noisy_cfg.rig, noisy_cfg.controller.estimator)
    # noisier encoders: the filter trusts them less, on both positions
    assert noisy.gain[0, 0] < quiet.gain[0, 0] and noisy.gain[2, 1] < quiet.gain[2, 1]
