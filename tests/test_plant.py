"""Plant physics: energy conservation, eq. (5) balance, eigenfrequencies, non-idealities."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sea_hil.config.loading import load_config
from sea_hil.config.model import RigConfig
from sea_hil.rig.plant import (
    NO_EXTERNAL,
    EncoderModel,
    Plant,
    PlantState,
    max_contact_damping,
    max_contact_stiffness,
)


@pytest.fixture(scope="module")
def rig() -> RigConfig:
    return load_config().rig


def frictionless(rig: RigConfig, **amp: float) -> RigConfig:
    f = dataclasses.replace(rig.plant.friction, motor_viscous=0.0, motor_coulomb=0.0,
                            load_viscous=0.0, load_coulomb=0.0)
    return dataclasses.replace(rig, plant=dataclasses.replace(rig.plant, friction=f),
                               amplifier=dataclasses.replace(rig.amplifier, **amp))


class ConstantTorque:
    def __init__(self, value: float) -> None:
        self.value = value

    def torque(self, t: float, q: float, q_dot: float) -> float:
        return self.value


def test_energy_conserved_over_60_s_without_friction_or_input(rig):
    plant = Plant(frictionless(rig), rig.period)
    s = PlantState(theta=0.3, theta_dot=-2.0, q=-0.2, q_dot=1.0)
    e0 = plant.energy(s)
    worst = 0.0
    for i in range(round(60.0 / plant.dt)):
        s = plant.step(s, 0.0, NO_EXTERNAL, i * plant.dt)
        worst = max(worst, abs(plant.energy(s) - e0) / e0)
    assert worst < 1e-6


def _powers(plant: Plant, s: PlantState, current: float) -> float:
    tau = plant.k * (s.theta - s.q)
    return plant.torque_per_amp * current * s.theta_dot - tau * s.q_dot  # P_con - P_act


@pytest.mark.parametrize("external", [0.0, 0.05])
@pytest.mark.parametrize("lag", [0.0, 5e-4])
def test_eq5_energy_balance_holds_sample_by_sample(rig, external, lag):
    """V(k+1) - V(k) = integral of P_con - P_act over the period (fine Simpson quadrature)."""
    r = frictionless(rig, current_time_constant=lag)
    plant = Plant(r, r.period)
    fine_n = 400  # Simpson intervals per period (even)
    fine = Plant(r, r.period / fine_n, substeps=1)
    ext = ConstantTorque(external)
    s = PlantState(theta=0.1, q=-0.3, q_dot=0.5)
    for k in range(60):
        cmd = 3.0 * math.sin(0.7 * k)
        traj = [s]
        for j in range(fine_n):
            traj.append(fine.step(traj[-1], cmd, ext, k * plant.dt + j * fine.dt))
        # without lag the amplifier current jumps to the command at the start of the period
        p = np.array([_powers(plant, x, cmd if lag == 0.0 else x.current) for x in traj])
        integral = fine.dt / 3.0 * (p[0] + p[-1] + 4.0 * p[1:-1:2].sum() + 2.0 * p[2:-1:2].sum())
        flow = fine.dt * np.abs(p).sum()
        s_next = plant.step(s, cmd, ext, k * plant.dt)
        dv = plant.actuation_energy(s_next) - plant.actuation_energy(s)
        assert abs(dv - integral) <= 1e-6 * max(flow, 1e-9), (k, dv, integral)
        # the coarse and the fine discretisations reach the same state (exact ZOH)
        assert s_next.theta == pytest.approx(traj[-1].theta, abs=1e-12)
        s = s_next


def _crossing_times(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    i = np.nonzero((x[:-1] < 0.0) & (x[1:] >= 0.0))[0]
    return t[i] - x[i] * (t[i + 1] - t[i]) / (x[i + 1] - x[i])


def test_free_oscillation_matches_analytic_eigenfrequency(rig):
    r = frictionless(rig)
    p = r.plant
    omega = math.sqrt(p.spring_stiffness * (1.0 / p.motor_inertia + 1.0 / p.load_inertia))
    dt = 1e-4  # sample finely so zero-crossing interpolation is accurate
    plant = Plant(r, dt)
    a = 0.2  # elastic mode: zero momentum, B theta + M q = 0
    s = PlantState(theta=a, q=-a * p.motor_inertia / p.load_inertia)
    n = round(5.0 / dt)
    t = np.arange(n + 1) * dt
    d = np.empty(n + 1)
    d[0] = s.theta - s.q
    for i in range(n):
        s = plant.step(s, 0.0)
        d[i + 1] = s.theta - s.q
    c = _crossing_times(t, d)
    measured = 2.0 * math.pi * (len(c) - 1) / (c[-1] - c[0])
    assert abs(measured - omega) / omega < 0.005
    assert abs(plant.eigenfrequencies()[1] - omega) / omega < 1e-12


def test_rigid_body_mode_has_zero_frequency(rig):
    plant = Plant(frictionless(rig), rig.period)
    s = PlantState(theta=0.0, theta_dot=1.5, q=0.0, q_dot=1.5)
    for _ in range(400):
        s = plant.step(s, 0.0)
    assert s.q == pytest.approx(1.5 * 400 * plant.dt, rel=1e-9)
    assert s.theta - s.q == pytest.approx(0.0, abs=1e-9)
    assert s.q_dot == pytest.approx(1.5, rel=1e-9)


def test_friction_only_dissipates_and_settles_without_chatter(rig):
    plant = Plant(rig, rig.period)
    s = PlantState(theta=0.5, q=-0.5, q_dot=3.0)
    e_prev = plant.energy(s)
    sign_changes, last_sign = 0, 0
    for i in range(round(20.0 / plant.dt)):
        s = plant.step(s, 0.0, NO_EXTERNAL, i * plant.dt)
        e = plant.energy(s)
        assert e <= e_prev + 1e-12
        e_prev = e
        if i * plant.dt > 15.0:
            sign = int(np.sign(s.q_dot)) if abs(s.q_dot) > 1e-4 else 0
            if sign and last_sign and sign != last_sign:
                sign_changes += 1
            last_sign = sign or last_sign
    assert e_prev < 1e-3 * plant.energy(PlantState(theta=0.5, q=-0.5, q_dot=3.0))
    assert sign_changes <= 2  # smooth tanh: no stick-slip chatter


def test_motor_torque_is_belt_ratio_times_kt_times_current_and_saturates(rig):
    r = frictionless(rig, current_time_constant=0.0)
    plant = Plant(r, r.period)
    s = plant.step(PlantState(), 2.0)
    assert plant.truth(s).tau_m == pytest.approx(r.plant.belt_ratio * r.amplifier.torque_constant * 2.0)
    s = plant.step(PlantState(), 1e3)
    assert s.current == r.amplifier.current_limit
    s = plant.step(PlantState(), -1e3)
    assert s.current == -r.amplifier.current_limit
    s = plant.step(PlantState(), 5.0, current_limit=1.5)  # firmware limit below the hardware's
    assert s.current == 1.5
    s = plant.step(PlantState(), float("nan"))
    assert s.current == 0.0


def test_current_loop_is_first_order_lag(rig):
    tc = rig.amplifier.current_time_constant
    assert tc > 0.0
    plant = Plant(rig, rig.period)
    s = plant.advance(PlantState(), 2.0, NO_EXTERNAL, 0.0, tc)
    assert s.current == pytest.approx(2.0 * (1.0 - math.exp(-1.0)), rel=1e-9)
    s = plant.advance(PlantState(), 2.0, NO_EXTERNAL, 0.0, 3.7 * tc)
    assert s.current == pytest.approx(2.0 * (1.0 - math.exp(-3.7)), rel=1e-9)


def test_advance_agrees_with_step(rig):
    plant = Plant(frictionless(rig), rig.period)
    s0 = PlantState(theta=0.2, q=0.1, q_dot=-1.0)
    a = plant.step(s0, 1.0)
    b = plant.advance(s0, 1.0, NO_EXTERNAL, 0.0, plant.dt)
    assert np.allclose(dataclasses.astuple(a), dataclasses.astuple(b), atol=1e-12)
    fine = Plant(frictionless(rig), plant.h / 10, substeps=1)
    c = plant.advance(s0, 1.0, NO_EXTERNAL, 0.0, 2.5 * plant.h)
    d = s0
    for _ in range(25):
        d = fine.step(d, 1.0)
    assert np.allclose(dataclasses.astuple(c), dataclasses.astuple(d), atol=1e-10)


def test_stiffest_allowed_hand_is_stable(rig):
    class Hand:
        def __init__(self, k: float, c: float) -> None:
            self.k, self.c = k, c

        def torque(self, t: float, q: float, q_dot: float) -> float:
            return self.k * (1.0 - q) - self.c * q_dot

    k, c = max_contact_stiffness(rig), max_contact_damping(rig)
    plant = Plant(rig, rig.period)
    hand = Hand(k, c)
    s = PlantState()
    for i in range(round(2.0 / plant.dt)):
        s = plant.step(s, 0.0, hand, i * plant.dt)
        assert abs(s.q) < 2.0 and math.isfinite(s.q_dot)
    assert s.q == pytest.approx(1.0, abs=1e-3)


def test_encoder_counts_are_floor_of_true_angle(rig):
    enc = EncoderModel(rig)
    cpr_m, cpr_l = rig.encoders.motor_counts_per_rev, rig.encoders.load_counts_per_rev
    rng = np.random.default_rng(7)
    for theta, q in rng.uniform(-20.0, 20.0, (500, 2)):
        m, ld = enc.sample(theta, q)
        assert m == math.floor(theta * rig.plant.belt_ratio * cpr_m / (2 * math.pi))
        assert ld == math.floor(q * cpr_l / (2 * math.pi))
    # one load count (2 pi / 2000 rad) spans belt_ratio motor counts
    m0, l0 = enc.sample(1e-9, 1e-9)
    m1, l1 = enc.sample(2 * math.pi / cpr_l + 1e-9, 2 * math.pi / cpr_l + 1e-9)
    assert (m1 - m0, l1 - l0) == (math.floor(rig.plant.belt_ratio * cpr_m / cpr_l), 1)
    assert enc.sample(-1e-9, -1e-9) == (-1, -1)


def test_encoder_noise_is_seeded(rig):
    noisy = dataclasses.replace(rig, encoders=dataclasses.replace(rig.encoders, noise_counts=2.0))
    a = [EncoderModel(noisy).sample(0.5, 0.5) for _ in range(1)]
    e1, e2 = EncoderModel(noisy), EncoderModel(noisy)
    s1 = [e1.sample(0.5, 0.5) for _ in range(2000)]
    s2 = [e2.sample(0.5, 0.5) for _ in range(2000)]
    assert s1 == s2 and a[0] == s1[0]
    loads = np.array([x[1] for x in s1], dtype=float)
    assert 1.5 < loads.std() < 2.5
