"""The physical bound on released power at an unexpected release (sea_hil.safety.release_bound).

Everything here is checked against models written in this file: a solve_ivp of the full ODE
(q, theta, q_dot, theta_dot and the amplifier's applied torque), an exact (matrix exponential)
discretisation for a brute-force minimax over piecewise-constant controls, and the closed form
of the free release derived below.  None of them uses the module's internals.

Reviewer's numbers for the shipped rig, "a 0.219 Nm hold cannot be released below ~0.30 W even
with zero delay (0.42 W at 5 ms, 0.52 W at 10 ms reaction)": frictionless, with the 0.5 ms current
lag the bound is 0.292 / 0.405 / 0.516 W (without the lag 0.281 / 0.394 / 0.505 W).  The 0 ms
(~0.30) and 10 ms (0.52) figures are reproduced to their rounding; the 5 ms figure is not: 0.405,
about 4 % below 0.42 (0.42 needs a 5.7 ms reaction with the lag).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm
from scipy.optimize import minimize

from sea_hil.config.loading import load_config
from sea_hil.safety.release_bound import ReleaseModel, largest_feasible_hold, release_bound

CFG = load_config()
LAGGED = ReleaseModel.from_rig(CFG.rig)
INSTANT = ReleaseModel.from_rig(CFG.rig, current_lag=False)
P_MAX = CFG.controller.safety.power_max  # 0.25 W (Sec. IV)
HOLD = 0.219  # Nm, the reviewer's hold
DELAYS = (0.0, 5e-3, 10e-3)


# ------------------------------------------------------------------ independent models


def _simulate(model: ReleaseModel, tau0: float, commands: list[tuple[float, float]], t_end: float,
              max_step: float = 2e-5, dt: float = 2e-6):
    """solve_ivp of B theta_dd = a - tau, M q_dd = tau, T a_dot = u - a (a = u without lag).

    ``commands``: (start time, commanded torque) pairs, the first at t = 0.  Starts held still at
    spring torque tau0 with the applied torque tau0.  Returns t, tau, q_dot and the states on a
    grid of step ``dt`` (s).
    """
    k, M, B, T = model.stiffness, model.load_inertia, model.motor_inertia, model.current_lag
    starts = [c[0] for c in commands] + [t_end]
    x = np.array([0.0, tau0 / k, 0.0, 0.0, tau0])
    ts, ys = [], []
    for (t0, u), t1 in zip(commands, starts[1:], strict=True):
        if t1 <= t0:
            continue

        def rhs(_t, y, u=u):
            q, th, qd, thd, a = y
            tau = k * (th - q)
            applied = a if T > 0.0 else u
            return [qd, thd, tau / M, (applied - tau) / B, (u - a) / T if T > 0.0 else 0.0]

        sol = solve_ivp(rhs, (t0, t1), x, method="DOP853", rtol=1e-12, atol=1e-14, max_step=max_step,
                        dense_output=True)
        grid = np.linspace(t0, t1, max(3, round((t1 - t0) / dt) + 1))
        ts.append(grid)
        ys.append(sol.sol(grid))
        x = sol.y[:, -1]
    t = np.concatenate(ts)
    y = np.concatenate(ys, axis=1)
    tau = k * (y[1] - y[0])
    return t, tau, y[2], y


def _free_release(model: ReleaseModel, tau0: float, t):
    """Closed form with the motor torque held at tau0 for ever (no controller).

    Total momentum grows as tau0 t; the deflection obeys tau_dd + w^2 tau = w^2 alpha tau0 with
    w^2 = k (1/B + 1/M), alpha = M / (M + B), from tau(0) = tau0, tau_dot(0) = 0, so
    tau = tau0 (alpha + (1 - alpha) cos(w t)) and M q_dot = int tau dt.  P = tau q_dot grows
    without bound (q_dot ~ tau0 t / (M + B)): the free release has no finite peak.
    """
    M, B, k = model.load_inertia, model.motor_inertia, model.stiffness
    w = math.sqrt(k * (1 / B + 1 / M))
    alpha = M / (M + B)
    tau = tau0 * (alpha + (1 - alpha) * np.cos(w * t))
    q_dot = tau0 / M * (alpha * t + (1 - alpha) * np.sin(w * t) / w)
    return tau, q_dot


def _plant(model: ReleaseModel):
    """Continuous (A, b) of the state (q, theta, q_dot, theta_dot, a) (no a without the lag)."""
    k, M, B, T = model.stiffness, model.load_inertia, model.motor_inertia, model.current_lag
    n = 5 if T > 0.0 else 4
    A = np.zeros((n, n))
    b = np.zeros(n)
    A[0, 2] = A[1, 3] = 1.0
    A[2, 0], A[2, 1] = -k / M, k / M
    A[3, 0], A[3, 1] = k / B, -k / B
    if T > 0.0:
        A[3, 4] = 1.0 / B
        A[4, 4], b[4] = -1.0 / T, 1.0 / T
    else:
        b[3] = 1.0 / B
    return A, b


def _zoh(A, b, h):
    n = len(b)
    Z = np.zeros((n + 1, n + 1))
    Z[:n, :n], Z[:n, n] = A * h, b * h
    E = expm(Z)
    return E[:n, :n], E[:n, n]


class _Affine:
    """States on a time grid as an affine function of N piecewise-constant commands after d."""

    def __init__(self, model: ReleaseModel, tau0: float, delay: float, edges, sub: int) -> None:
        A, b = _plant(model)
        n, k = len(b), model.stiffness
        N = len(edges) - 1
        x = np.zeros(n)
        x[1] = tau0 / k
        if n == 5:
            x[4] = tau0
        times, free, sens = [], [], []
        if delay > 0.0:  # the hold: command tau0, nothing to choose
            for t in np.linspace(0.0, delay, 41)[1:]:
                F, g = _zoh(A, b, t)
                times.append(t)
                free.append(F @ x + g * tau0)
                sens.append(np.zeros((n, N)))
            F, g = _zoh(A, b, delay)
            x = F @ x + g * tau0
        G = np.zeros((n, N))
        for i in range(N):
            h = (edges[i + 1] - edges[i]) / sub
            F, g = _zoh(A, b, h)
            for j in range(sub):
                x, G = F @ x, F @ G
                G[:, i] += g
                times.append(edges[i] + (j + 1) * h)
                free.append(x.copy())
                sens.append(G.copy())
        self.t = np.array(times)
        X, S = np.array(free), np.array(sens)
        self.tau, self.g_tau = k * (X[:, 1] - X[:, 0]), k * (S[:, 1] - S[:, 0])
        self.qd, self.g_qd = X[:, 2], S[:, 2]
        # terminal rest, torque-free: tau = tau_dot = q_dot = 0 (and a = 0): P = 0 for ever after
        rows = [self.g_tau[-1], k * (S[-1, 3] - S[-1, 2]), S[-1, 2]] + ([S[-1, 4]] if n == 5 else [])
        rhs = [self.tau[-1], k * (X[-1, 3] - X[-1, 2]), X[-1, 2]] + ([X[-1, 4]] if n == 5 else [])
        self.rest_rows, self.rest_rhs = np.array(rows), np.array(rhs)

    def power(self, u):
        return (self.tau + self.g_tau @ u) * (self.qd + self.g_qd @ u)

    def power_jac(self, u):
        tau, qd = self.tau + self.g_tau @ u, self.qd + self.g_qd @ u
        return self.g_tau * qd[:, None] + self.g_qd * tau[:, None]


def _minimax(sys: _Affine, bounds, starts, rest: bool):
    """min s s.t. P(t_j; u) <= s on the grid (the epigraph of the bilinear P), SLSQP from each start.

    Returns the lowest grid peak over the feasible results and its control.
    """
    m = len(sys.t)
    cons = [{"type": "ineq", "fun": lambda z: z[-1] - sys.power(z[:-1]),
             "jac": lambda z: np.hstack([-sys.power_jac(z[:-1]), np.ones((m, 1))])}]
    if rest:
        cons.append({"type": "eq", "fun": lambda z: sys.rest_rows @ z[:-1] + sys.rest_rhs,
                     "jac": lambda z: np.hstack([sys.rest_rows, np.zeros((len(sys.rest_rhs), 1))])})
    best, best_u = math.inf, None
    for u0 in starts:
        z0 = np.append(u0, max(float(sys.power(u0).max()), 0.0))
        res = minimize(lambda z: z[-1], z0, jac=lambda z: np.eye(len(z))[-1], method="SLSQP",
                       bounds=[*bounds, (None, None)], constraints=cons,
                       options={"maxiter": 400, "ftol": 1e-12})
        u = np.clip(res.x[:-1], [lo for lo, _ in bounds], [hi for _, hi in bounds])
        feasible = not rest or np.max(np.abs(sys.rest_rows @ u + sys.rest_rhs)) < 1e-6
        peak = float(sys.power(u).max())
        if feasible and peak < best:
            best, best_u = peak, u
    return best, best_u


# ------------------------------------------------------------------ the trajectory is what it says


@pytest.mark.parametrize("model", [LAGGED, INSTANT], ids=["lag", "no-lag"])
@pytest.mark.parametrize("delay", DELAYS)
def test_full_braking_simulated_independently_has_the_reported_peak(model, delay):
    b = release_bound(model, HOLD, delay)
    t, tau, q_dot, _ = _simulate(model, HOLD, [(0.0, HOLD), (delay, -model.torque_max)], b.null_time + 5e-3)
    null = t[np.argmax(tau <= 0.0)]
    assert null == pytest.approx(b.null_time, abs=3e-6)
    before = t <= b.null_time
    p = tau * q_dot
    i = int(np.argmax(np.where(before, p, -np.inf)))
    assert p[i] == pytest.approx(b.peak_power, rel=1e-6)
    assert t[i] == pytest.approx(b.peak_time, abs=5e-5)
    assert np.all(p[before] >= -1e-9)  # power flows into the load all the way to the null
    # energy to the load until the null: the integral of P, and the load's kinetic energy there
    energy = float(np.sum(0.5 * (p[1:] + p[:-1]) * np.diff(t), where=before[1:]))
    assert energy == pytest.approx(b.energy_to_load, rel=1e-4)
    assert b.proven


def test_free_release_closed_form_matches_the_ode():
    t, tau, q_dot, _ = _simulate(LAGGED, HOLD, [(0.0, HOLD)], 0.25, max_step=1e-4, dt=1e-5)
    tau_c, q_dot_c = _free_release(LAGGED, HOLD, t)
    assert np.max(np.abs(tau - tau_c)) < 1e-9
    assert np.max(np.abs(q_dot - q_dot_c)) < 1e-7


# ------------------------------------------------------------------ brute force: no control does better


@pytest.mark.parametrize(("model", "hold", "delay"), [
    (LAGGED, HOLD, 0.0),
    (LAGGED, HOLD, 5e-3),
    (INSTANT, HOLD, 10e-3),
    (replace(LAGGED, torque_max=0.5, current_lag=2e-3), 0.4, 2e-3),  # weak, slow motor, large hold
])
def test_no_piecewise_constant_control_releases_below_the_bound(model, hold, delay):
    # The lower bound itself: any control's peak on [0, null*] already reaches it. 30 free command
    # segments on [d, null*], P on 240 grid points; the bang-bang control is in the set.
    b = release_bound(model, hold, delay)
    n = 30
    sys = _Affine(model, hold, delay, np.linspace(delay, b.null_time, n + 1), sub=8)
    tm = model.torque_max
    rng = np.random.default_rng(7)
    starts = [np.full(n, -tm), np.zeros(n), np.full(n, hold)] + [rng.uniform(-tm, tm, n) for _ in range(5)]
    best, u = _minimax(sys, [(-tm, tm)] * n, starts, rest=False)
    assert best >= b.peak_power * (1 - 1e-4)
    assert best <= b.peak_power * (1 + 1e-4)  # and it is found: full braking
    before_peak = np.linspace(delay, b.null_time, n + 1)[1:] <= b.peak_time
    assert np.all(u[before_peak] <= -0.99 * tm)


@pytest.mark.parametrize("delay", [0.0, 5e-3])
def test_the_bound_is_attained_over_all_time_ending_at_rest(delay):
    # Over t >= 0: 30 segments up to null*, 40 more over 0.25 s, ending at rest with no torque
    # (tau = tau_dot = q_dot = a = 0, so P = 0 for ever after). The best found has the bound's peak.
    b = release_bound(LAGGED, HOLD, delay)
    n1, n2 = 30, 40
    edges = np.concatenate([np.linspace(delay, b.null_time, n1 + 1),
                            np.linspace(b.null_time, b.null_time + 0.25, n2 + 1)[1:]])
    sys = _Affine(LAGGED, HOLD, delay, edges, sub=6)
    tm = LAGGED.torque_max
    rng = np.random.default_rng(3)
    starts = [np.concatenate([np.full(n1, -tm), np.zeros(n2)])] + [rng.uniform(-tm, tm, n1 + n2)
                                                                   for _ in range(3)]
    best, u = _minimax(sys, [(-tm, tm)] * (n1 + n2), starts, rest=True)
    assert best >= b.peak_power * (1 - 1e-4)
    assert best <= b.peak_power * (1 + 2e-3)
    # ... and, checked by the ODE, that control stays within the peak to the end, where it rests
    commands = [(0.0, HOLD)] + [(float(e), float(c)) for e, c in zip(edges[:-1], u, strict=True)]
    _, tau, q_dot, _ = _simulate(LAGGED, HOLD, commands, float(edges[-1]), max_step=1e-4, dt=1e-5)
    assert np.max(tau * q_dot) <= b.peak_power * (1 + 3e-3)
    assert abs(q_dot[-1]) < 1e-3 and abs(tau[-1]) < 1e-4


def test_full_braking_until_the_null_is_not_the_minimax_control_at_zero_delay():
    # After full braking to the null the flywheel runs backwards fast: whatever follows, the
    # spring overshoots, reverses the load and releases more than the pre-null peak again. The
    # minimax control brakes fully only until the peak (previous test).
    b = release_bound(LAGGED, HOLD, 0.0)
    n1, n2 = 30, 40
    edges = np.concatenate([np.linspace(0.0, b.null_time, n1 + 1),
                            np.linspace(b.null_time, b.null_time + 0.25, n2 + 1)[1:]])
    sys = _Affine(LAGGED, HOLD, 0.0, edges, sub=6)
    tm = LAGGED.torque_max
    rng = np.random.default_rng(5)
    starts = [np.concatenate([np.full(n1, -tm), rng.uniform(-tm, tm, n2)]) for _ in range(3)]
    best, _ = _minimax(sys, [(-tm, -tm)] * n1 + [(-tm, tm)] * n2, starts, rest=True)
    assert best > 1.1 * b.peak_power


# ------------------------------------------------------------------ monotonicity and limits


def test_bound_increases_with_hold_and_delay_and_lag_and_decreases_with_torque_max():
    holds = np.linspace(0.01, LAGGED.torque_max, 25)
    for delay in DELAYS:
        p = [release_bound(LAGGED, h, delay).peak_power for h in holds]
        assert np.all(np.diff(p) > 0)
    delays = np.linspace(0.0, 0.06, 61)
    p = np.array([release_bound(LAGGED, HOLD, d).peak_power for d in delays])
    assert np.all(np.diff(p) >= -1e-12 * p[1:])  # a later controller can only wait: never lower
    assert np.all(np.diff(p[delays <= 0.03]) > 0)
    lags = [0.0, 2e-4, 5e-4, 2e-3, 1e-2]
    p = [release_bound(replace(LAGGED, current_lag=T), HOLD, 5e-3).peak_power for T in lags]
    assert np.all(np.diff(p) > 0)
    tms = [0.25, 0.5, 1.1325, 2.0, 5.0, 20.0]
    p = [release_bound(replace(LAGGED, torque_max=tm), HOLD, 5e-3).peak_power for tm in tms]
    assert np.all(np.diff(p) < 0)


def test_sign_of_the_hold_does_not_matter_and_zero_hold_releases_nothing():
    assert release_bound(LAGGED, -HOLD, 5e-3) == release_bound(LAGGED, HOLD, 5e-3)
    zero = release_bound(LAGGED, 0.0, 10e-3)
    assert zero.peak_power == zero.energy_to_load == 0.0
    small = release_bound(LAGGED, 1e-6, 0.0).peak_power
    assert 0.0 < small < 1e-9


def test_unbounded_motor_torque_releases_with_vanishing_power():
    # d = 0, T = 0: null after ~sqrt(2 tau0 / (alpha tau_max)) / w, so P ~ tau0^2 t_null / M
    # falls as tau_max^(-1/2).
    p = {f: release_bound(replace(INSTANT, torque_max=f * INSTANT.torque_max), HOLD, 0.0).peak_power
         for f in (1.0, 1e3, 1e5, 1e7)}
    assert p[1e7] < 1e-3 * p[1.0]
    slope = math.log(p[1e7] / p[1e5]) / math.log(1e2)
    assert slope == pytest.approx(-0.5, abs=0.01)


def test_with_a_long_delay_the_bound_approaches_the_free_release():
    # The free release (motor held at tau0) has no finite peak: P grows ~ linearly. The bound is
    # squeezed between the free release's running peak up to d (nothing can act before) and up
    # to the null (full braking keeps tau and q_dot below the free ones), and their ratio -> 1.
    w = LAGGED.omega
    ratios = []
    for periods in (2.95, 10.95, 50.95):  # d just before a maximum of tau: braking matters
        d = periods * 2 * math.pi / w
        b = release_bound(LAGGED, HOLD, d)
        assert b.proven
        t = np.linspace(0.0, b.null_time, 400_000)
        tau, q_dot = _free_release(LAGGED, HOLD, t)
        p = tau * q_dot
        lower, upper = p[t <= d].max(), p.max()
        assert lower * (1 - 1e-6) <= b.peak_power <= upper * (1 + 1e-6)
        ratios.append(b.peak_power / lower)
    assert ratios[0] > ratios[1] > ratios[2] >= 1.0 and ratios[2] < 1.002


def test_free_phase_null_when_the_flywheel_is_heavier_than_the_load():
    # B > M: with the motor still holding, tau = tau0 (alpha + (1 - alpha) cos wt) reaches 0
    # during a long delay; then nothing after d matters for the bound.
    model = ReleaseModel(load_inertia=1e-3, motor_inertia=3e-3, stiffness=0.5, torque_max=1.0)
    w, alpha = model.omega, 0.25
    t_null = math.acos(-alpha / (1 - alpha)) / w
    b = release_bound(model, 0.5, 0.3)
    assert b.null_time == pytest.approx(t_null, rel=1e-9)
    t = np.linspace(0.0, t_null, 200_001)
    tau, q_dot = _free_release(model, 0.5, t)
    assert b.peak_power == pytest.approx(float(np.max(tau * q_dot)), rel=1e-8)
    assert b.proven


# ------------------------------------------------------------------ the paper's power limit


@pytest.mark.parametrize("delay", DELAYS)
def test_largest_feasible_hold_meets_the_power_limit(delay):
    h = largest_feasible_hold(LAGGED, P_MAX, delay)
    assert 0.0 < h < HOLD
    assert release_bound(LAGGED, h, delay).peak_power == pytest.approx(P_MAX, rel=1e-9)
    assert release_bound(LAGGED, h * 1.001, delay).peak_power > P_MAX
    assert h < largest_feasible_hold(INSTANT, P_MAX, delay)  # the lag costs hold torque


def test_largest_feasible_hold_shrinks_with_delay_and_saturates_at_the_motor_limit():
    holds = [largest_feasible_hold(LAGGED, P_MAX, d) for d in DELAYS]
    assert holds[0] > holds[1] > holds[2]
    assert largest_feasible_hold(LAGGED, 1e6, 0.0) == LAGGED.torque_max
    assert largest_feasible_hold(LAGGED, 0.0, 0.0) == 0.0


def test_reviewer_numbers_for_the_shipped_rig():
    # See the module docstring of this file: ~0.30 W at 0 ms and 0.52 W at 10 ms are reproduced
    # (frictionless, with the 0.5 ms current lag); 0.42 W at 5 ms is not (0.405 W).
    p = [release_bound(LAGGED, HOLD, d).peak_power for d in DELAYS]
    assert 0.29 <= p[0] <= 0.30
    assert 0.40 <= p[1] <= 0.41
    assert p[2] == pytest.approx(0.52, abs=0.005)
    p0 = [release_bound(INSTANT, HOLD, d).peak_power for d in DELAYS]
    assert all(a < b for a, b in zip(p0, p, strict=True))
    assert LAGGED.torque_max == pytest.approx(10.0 * 0.0302 * 3.75)


def test_rejects_what_the_motor_cannot_hold_and_bad_parameters():
    with pytest.raises(ValueError):
        release_bound(LAGGED, 1.2, 0.0)
    with pytest.raises(ValueError):
        release_bound(LAGGED, HOLD, -1e-3)
    with pytest.raises(ValueError):
        replace(LAGGED, stiffness=0.0)
    with pytest.raises(ValueError):
        largest_feasible_hold(LAGGED, -1.0, 0.0)
