"""The motor-side momentum check (eq. 3) on its own: physics it must accept, faults it must see.

``B (v_i - v_j) = int (tau_m - tau) dt - int friction dt`` between the middles of two periods a
window apart; the bound is the docstring's sum of quantisation, tolerance, relative, timing and
friction terms.  A flywheel simulated here (exact integration between jittered sample times) is
the physics; a reference written from the docstring's formula pins every term of the bound.
"""

from __future__ import annotations

import math
import random

import pytest

from sea_hil.config.loading import load_config
from sea_hil.protocol.units import EncoderScale
from sea_hil.safety.plausibility import MomentumCheck

CFG = load_config()
RIG, SUP = CFG.rig, CFG.supervisor
B, H = RIG.plant.motor_inertia, RIG.period
FRICTION = RIG.plant.friction
RESOLUTION = EncoderScale.from_rig(RIG).rad_per_motor_count
TIMING = RIG.bus.timing_uncertainty
WINDOW = round(SUP.model_check_window / H)  # periods between the two velocities compared


def check(window: float = SUP.model_check_window, tolerance: float = SUP.model_check_tolerance,
          relative: float = SUP.model_check_relative, coulomb: float = FRICTION.motor_coulomb,
          viscous: float = FRICTION.motor_viscous, resolution: float = RESOLUTION,
          timing: float = TIMING) -> MomentumCheck:
    return MomentumCheck(B, H, window, tolerance, relative, coulomb, viscous, resolution, timing)


def reference(ts, thetas, taus, us, n, tol, rel, coulomb, viscous, resolution, timing):
    """(residual, bound) over the last n periods, written from the module docstring's formula.

    Period m runs from sample m-1 to sample m (dt_m, mean speed v_m, motor torque u_m held over
    it); tau_m is the spring torque at sample m, held half a period either side of it.
    """
    N = len(ts) - 1
    dt = {m: ts[m] - ts[m - 1] for m in range(1, N + 1)}
    v = {m: (thetas[m] - thetas[m - 1]) / dt[m] for m in range(1, N + 1)}
    j, i = N - n, N
    impulse = 0.5 * dt[j] * us[j] + sum(dt[m] * us[m] for m in range(j + 1, i)) + 0.5 * dt[i] * us[i]
    w = {m: 0.5 * (dt[m] + dt[m + 1]) for m in range(j, i)}
    impulse -= sum(w[m] * taus[m] for m in range(j, i))
    net = sum(w[m] * abs(us[m] - taus[m]) for m in range(j, i))
    span = sum(w.values())
    steps = sum(abs(us[m] - us[m - 1]) for m in range(j + 1, i + 1))
    v_max = max(abs(v[m]) for m in range(j, i + 1))
    dt_min = min(dt[j], dt[i])
    residual = B * (v[i] - v[j]) - impulse
    bound = (2 * B * resolution / dt_min + tol + rel * net + steps * timing + 2 * B * v_max * timing / dt_min
             + span * (coulomb + viscous * v_max))
    return residual, bound


def flywheel(n_samples: int, jitter: float, seed: int, spring: float = 0.3,
             friction: bool = True) -> tuple[list[float], list[float], list[float], list[float]]:
    """Sample times, flywheel angles, spring torques and applied motor torques of a simulated
    flywheel: B theta_dd = u - tau - friction, the load held (tau = k_s theta), u a random ZOH."""
    rng = random.Random(seed)
    k_s = spring
    theta, omega, t = 0.0, 0.0, 0.0
    ts, thetas, taus, us = [0.0], [0.0], [0.0], [0.0]
    for _ in range(n_samples):
        u = rng.uniform(-0.3, 0.3)
        t_next = t + H * (1 + rng.uniform(-jitter, jitter))
        sub = 200
        dt = (t_next - t) / sub
        for _ in range(sub):  # semi-implicit Euler on a fine grid
            fr = 0.0
            if friction:
                fr = FRICTION.motor_coulomb * math.tanh(omega / 0.05) + FRICTION.motor_viscous * omega
            omega += dt * (u - k_s * theta - fr) / B
            theta += dt * omega
        t = t_next
        ts.append(t)
        thetas.append(theta)
        taus.append(k_s * theta)
        us.append(u)
    return ts, thetas, taus, us


@pytest.mark.parametrize("jitter", [0.0, 0.2])
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_physical_flywheel_never_violates_the_balance(jitter, seed):
    ts, thetas, taus, us = flywheel(300, jitter, seed)
    m = check(resolution=1e-9)  # exact positions: the physics alone
    verdicts = [m.update(ts[s], thetas[s], taus[s], us[s]) for s in range(len(ts))]
    assert not any(verdicts)
    assert m.count == WINDOW + 1


@pytest.mark.parametrize("jitter", [0.0, 0.2])
def test_residual_and_bound_are_the_docstrings(jitter):
    # every term of the bound and the residual, against the formula, on jittered samples of a
    # flywheel with random torque steps
    ts, thetas, taus, us = flywheel(60, jitter, seed=7)
    params = {"tol": 0.003, "rel": 0.07, "coulomb": 0.005, "viscous": 3e-4, "resolution": 2e-4,
              "timing": 4e-4}
    for n_window in (2, 5, WINDOW):
        m = check(window=n_window * H, tolerance=params["tol"], relative=params["rel"],
                  coulomb=params["coulomb"], viscous=params["viscous"], resolution=params["resolution"],
                  timing=params["timing"])
        for s in range(len(ts)):
            m.update(ts[s], thetas[s], taus[s], us[s])
            if s >= n_window + 1:  # the ring is full from the (n + 2)-th sample on
                residual, bound = reference(ts[: s + 1], thetas, taus, us, n_window, **params)
                assert m.residual == pytest.approx(residual, rel=1e-9, abs=1e-15)
                assert m.bound == pytest.approx(bound, rel=1e-9)


@pytest.mark.parametrize("u", [0.3, -0.3])
def test_a_stuck_motor_encoder_under_torque_is_seen_either_way(u):
    # a net torque u moves the flywheel by B dv = u t; an encoder that shows no motion is wrong
    m = check()
    verdicts = [m.update(s * H, 0.0, 0.0, u) for s in range(WINDOW + 5)]
    assert verdicts.index(True) == WINDOW + 1, "judged once the window is full, not before"
    assert m.residual == pytest.approx(-u * WINDOW * H)  # the whole impulse is missing
    assert abs(m.residual) > m.bound


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_a_wrong_spring_torque_is_seen_either_way(sign):
    # the load encoder reports a deflection the flywheel does not feel: it coasts at constant
    # speed as if no spring torque acted, while tau says 0.3 Nm
    m = check()
    v = 2.0
    verdicts = [m.update(s * H, v * s * H, sign * 0.3, 0.0) for s in range(WINDOW + 5)]
    assert any(verdicts)
    assert m.residual == pytest.approx(sign * 0.3 * WINDOW * H)


def test_the_tolerance_is_what_it_says():
    # a constant unexplained torque whose impulse over the window is just below / above the
    # tolerance (no quantisation, friction, timing or relative term)
    n = WINDOW
    for factor, tripped in ((0.9, False), (1.1, True)):
        m = check(relative=0.0, coulomb=0.0, viscous=0.0, resolution=0.0, timing=0.0)
        u = factor * SUP.model_check_tolerance / (n * H)
        verdicts = [m.update(s * H, 0.0, 0.0, u) for s in range(n + 3)]
        assert any(verdicts) is tripped
        assert m.bound == pytest.approx(SUP.model_check_tolerance)


def test_an_accelerated_flywheel_is_consistent():
    # theta = u t^2 / (2 B) under a constant torque u and no spring: the balance closes exactly
    u = 0.2
    m = check(tolerance=1e-9, relative=0.0, coulomb=0.0, viscous=0.0, resolution=0.0, timing=0.0)
    for s in range(3 * WINDOW):
        t = s * H
        assert not m.update(t, u * t * t / (2 * B), 0.0, u)
    assert m.residual == pytest.approx(0.0, abs=1e-12)


def test_the_window_is_at_least_two_periods():
    m = check(window=0.0)
    verdicts = [m.update(s * H, 0.0, 0.0, 0.3) for s in range(6)]
    assert verdicts.index(True) == 3  # two periods between the velocities: four samples


def test_a_time_stamp_that_does_not_advance_counts_as_one_period():
    # samples without advancing times (a caller without a clock) are taken one control period apart
    u = 0.2
    m = check(tolerance=1e-9, relative=0.0, coulomb=0.0, viscous=0.0, resolution=0.0, timing=0.0)
    for s in range(3 * WINDOW):
        assert not m.update(0.0, u * (s * H) ** 2 / (2 * B), 0.0, u)
    assert m.count == WINDOW + 1 and m.residual == pytest.approx(0.0, abs=1e-12)


def test_reset_forgets_the_history():
    m = check()
    for s in range(WINDOW + 5):
        m.update(s * H, 0.0, 0.0, 0.3)
    m.reset()
    assert (m.count, m.residual, m.bound) == (0, 0.0, 0.0)
    # a new history, at rest: nothing to judge for a full window, then consistent
    assert not any(m.update(1.0 + s * H, 5.0, 0.0, 0.0) for s in range(WINDOW + 5))


def test_quantisation_term_grows_with_the_control_rate():
    # 2 B r / dt: each mean speed is off by less than one count over its period
    m = check(tolerance=0.0, relative=0.0, coulomb=0.0, viscous=0.0, timing=0.0)
    for s in range(WINDOW + 2):
        m.update(s * H, 0.0, 0.0, 0.0)
    assert m.bound == pytest.approx(2 * B * RESOLUTION / H)
    fast = MomentumCheck(B, H / 5, SUP.model_check_window, 0.0, 0.0, 0.0, 0.0, RESOLUTION, 0.0)
    for s in range(5 * WINDOW + 2):
        fast.update(s * H / 5, 0.0, 0.0, 0.0)
    assert fast.bound == pytest.approx(5 * m.bound)


def test_without_a_timing_uncertainty_the_sampling_moments_are_exact():
    # the default: no timing terms in the bound (torque steps and speeds do not widen it)
    m = MomentumCheck(B, H, SUP.model_check_window, 0.001, 0.0, 0.0, 0.0, 0.0)
    for s in range(WINDOW + 2):
        m.update(s * H, 0.5 * s * H, 0.0, 0.1 if s % 2 else -0.1)
    assert m.bound == pytest.approx(0.001)


def test_a_balance_that_closes_exactly_is_no_mismatch_even_without_allowance():
    # "violated" means the residual exceeds its bound; at rest with nothing allowed both are 0
    m = MomentumCheck(B, H, SUP.model_check_window, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert not any(m.update(s * H, 0.25, 0.0, 0.0) for s in range(WINDOW + 5))
    assert (m.residual, m.bound) == (0.0, 0.0)
