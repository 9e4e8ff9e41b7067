"""Storage (5), port powers and the eq. (2) classifier: conservative, dissipative, active."""

import dataclasses
import math
import random

import pytest

from sea_hil.config.loading import load_config
from sea_hil.safety.energy_monitor import (
    ACTIVE,
    CONSERVATIVE,
    DISSIPATIVE,
    PASSIVE,
    STRICTLY_DISSIPATIVE,
    EnergyMonitor,
    LimitMonitor,
    storage,
)

CFG = load_config()
B, k, h = CFG.rig.plant.motor_inertia, CFG.rig.plant.spring_stiffness, CFG.rig.period


def _run(theta_of, q_of, tau_m_of, n=400):
    mon = EnergyMonitor(CFG.rig, CFG.controller.monitor)
    out = None
    for i in range(n):
        t = i * h
        th, q = theta_of(t), q_of(t)
        out = mon.update(th, q, k * (th - q), tau_m_of(t - h), True)
    return out, mon


def test_storage_eq5():
    assert storage(B, k, 2.0, 0.5) == 0.5 * B * 4 + 0.5 * k * 0.25


def test_ideal_spring_is_conservative():
    # load held (q = 0), flywheel driven on the ideal spring by exactly tau_m = B theta_dd + k theta:
    # all the work supplied at the control port is stored in V (5).
    w = 2 * math.pi * 1.0
    out, _ = _run(lambda t: 0.5 * math.sin(w * t), lambda t: 0.0,
                  lambda t: (k - B * w * w) * 0.5 * math.sin(w * (t + h / 2)), n=2000)
    assert out == CONSERVATIVE


def test_motor_friction_is_dissipative():
    # flywheel pushed at constant speed against viscous friction: work goes in, storage stays put
    out, _ = _run(lambda t: 3.0 * t, lambda t: 3.0 * t, lambda t: 0.05)
    assert out == DISSIPATIVE


def test_injected_energy_is_active():
    # deflection grows while no work is supplied at either port (q fixed, tau_m = 0)
    out, mon = _run(lambda t: 0.2 * t, lambda t: 0.0, lambda t: 0.0)
    assert out == ACTIVE and mon.balance() > CFG.controller.monitor.tolerance


MON = CFG.controller.monitor
N_WINDOW = round(MON.window / h)


def test_work_integrals_are_the_position_increments_times_the_torques():
    # dE_con = tau_m,applied (theta[n] - theta[n-1]); dE_act = (tau[n] + tau[n-1]) / 2 (q[n] - q[n-1])
    mon = EnergyMonitor(CFG.rig, MON)
    mon.update(0.0, 0.0, 0.1, 0.7, True)  # the first sample only sets the start
    assert (mon.E_con, mon.E_act) == (0.0, 0.0)
    mon.update(0.02, 0.01, 0.3, 0.5, True)
    assert mon.E_con == pytest.approx(0.5 * 0.02)
    assert mon.E_act == pytest.approx(0.5 * (0.3 + 0.1) * 0.01)
    mon.update(0.01, 0.03, -0.2, -0.4, True)
    assert mon.E_con == pytest.approx(0.5 * 0.02 + -0.4 * -0.01)
    assert mon.E_act == pytest.approx(0.5 * 0.4 * 0.01 + 0.5 * (-0.2 + 0.3) * 0.02)


def test_a_bridged_gap_is_accounted_with_the_mean_applied_torque():
    mon = EnergyMonitor(CFG.rig, MON)
    mon.update(0.0, 0.0, 0.0, 0.0, True)
    mon.update(7.0, -3.0, 2.0, 0.2, False)  # missing: its positions are not used, nothing accounted yet
    assert (mon.E_con, mon.E_act) == (0.0, 0.0)
    mon.update(0.03, 0.0, 0.0, 0.6, True)  # closes the gap: mean of 0.2 and 0.6 over 0.03 rad
    assert mon.E_con == pytest.approx(0.4 * 0.03)
    mon.update(0.04, 0.0, 0.0, 1.0, True)  # the sum starts again after a valid sample
    assert mon.E_con == pytest.approx(0.4 * 0.03 + 1.0 * 0.01)


def test_a_missing_first_sample_does_not_start_the_integrals():
    mon = EnergyMonitor(CFG.rig, MON)
    assert mon.update(5.0, 5.0, 1.0, 3.0, False) == PASSIVE
    mon.update(0.0, 0.0, 0.0, 0.0, True)  # the start
    mon.update(0.01, 0.0, 0.0, 0.5, True)
    assert mon.E_con == pytest.approx(0.5 * 0.01)  # only the torque acting after the start


def test_at_rest_is_passive_and_reset_forgets():
    mon = EnergyMonitor(CFG.rig, MON)
    verdicts = {mon.update(0.1, 0.1, 0.0, 0.0, True) for _ in range(50)}
    assert verdicts == {PASSIVE} and mon.balance() == 0.0
    _, active = _run(lambda t: 0.2 * t, lambda t: 0.0, lambda t: 0.0)
    active.reset()
    assert (active.E_con, active.E_act, active.balance()) == (0.0, 0.0, 0.0)
    assert active.update(0.0, 0.0, 0.0, 0.0, True) == PASSIVE


def test_a_load_pushed_into_the_actuator_is_strictly_dissipative():
    # the load drives the actuator at constant speed against a constant deflection (P_act =
    # tau q_dot < 0: nothing released at the actuation port) and the motor brakes the flywheel
    # with exactly that torque: everything the load puts in leaves through the control port
    v, d = 0.5, 0.2
    out, mon = _run(lambda t: v * t - d, lambda t: v * t, lambda t: -k * d, n=250)
    assert out == STRICTLY_DISSIPATIVE
    assert abs(mon.balance()) <= MON.tolerance


def test_active_needs_a_quarter_window_and_leaves_with_the_window():
    # energy from nowhere (the deflection grows, no work at either port) for 0.1 s, then held
    mon = EnergyMonitor(CFG.rig, MON)
    verdicts = []
    for i in range(3 * N_WINDOW):
        theta = 3.0 * min(i, 20) * h
        verdicts.append(mon.update(theta, 0.0, k * theta, 0.0, True))
    assert verdicts.index(ACTIVE) == N_WINDOW // 4, "judged on a quarter window, not on fewer samples"
    assert ACTIVE not in verdicts[N_WINDOW + 25:], "the active episode has left the sliding window"


def test_the_window_tolerance_grows_with_the_energy_exchanged():
    # a balance off by 3 % of a large exchange is within the relative tolerance; the same error
    # with nothing exchanged is not
    assert MON.relative_tolerance > 0.03
    mon = EnergyMonitor(CFG.rig, MON)
    w = 2 * math.pi * 1.0
    amp = 2.0
    verdicts = []
    for i in range(2 * N_WINDOW):
        t = i * h
        th = amp * math.sin(w * t)
        # 3 % more motor torque than the ideal spring needs: the balance drifts by ~3 % of the work
        u = 0.97 * (k - B * w * w) * amp * math.sin(w * (t - h / 2))
        verdicts.append(mon.update(th, 0.0, k * th, u, True))
    assert ACTIVE not in verdicts[N_WINDOW:]


def test_measured_intervals_set_the_speed_of_the_storage():
    # dt given: the midpoint speed is d_theta / dt, so the storage of a flywheel coasting at
    # 1 rad/s sampled every 2 h is B / 2, not B * 2 (what dividing by h would give)
    mon = EnergyMonitor(CFG.rig, MON)
    mon.update(0.0, 0.0, 0.0, 0.0, True, dt=2 * h)
    for i in range(1, 40):
        mon.update(2 * h * i, 2 * h * i, 0.0, 0.0, True, dt=2 * h)
    assert mon._ring_v[(mon._head - 1) % (N_WINDOW + 1)] == pytest.approx(0.5 * B * 1.0)
    assert mon.balance() == pytest.approx(0.0, abs=1e-12)  # coasting: nothing in, nothing lost


def test_round_trip_changes_widen_the_tolerance_only_by_what_they_can_explain():
    # each period's storage may be off by B v^2 |r[n] - r[n-1]| / h (the sampling moments moved by
    # the change of the measured round trip); the balance uses the storage of the window's two ends
    v = 20.0
    rng = random.Random(3)
    rts = [rng.uniform(0.25e-3, 2.5e-3) for _ in range(3 * N_WINDOW)]
    for n_samples in (3, N_WINDOW - 3, N_WINDOW + 1, 2 * N_WINDOW + 7):  # few, filling, full, wrapped
        mon = EnergyMonitor(CFG.rig, MON)
        for i in range(n_samples):
            mon.update(v * i * h, v * i * h, 0.0, 0.0, True, round_trip=rts[i])
        count = min(n_samples - 1, N_WINDOW + 1)
        newest, oldest = n_samples - 1, n_samples - count
        moved = abs(rts[newest] - rts[newest - 1]) + abs(rts[oldest] - rts[oldest - 1])
        assert mon._storage_error() == pytest.approx(B * v * v * moved / h, rel=1e-9)
    one = EnergyMonitor(CFG.rig, MON)  # a single period: no balance, no storage error
    for i in range(2):
        one.update(v * i * h, v * i * h, 0.0, 0.0, True, round_trip=rts[i])
    assert one._storage_error() == 0.0
    still = EnergyMonitor(CFG.rig, MON)
    for i in range(N_WINDOW):
        still.update(v * i * h, v * i * h, 0.0, 0.0, True, round_trip=1e-3)
    assert still._storage_error() == 0.0
    assert EnergyMonitor(CFG.rig, MON)._storage_error() == 0.0


def test_torque_steps_widen_the_tolerance_by_the_timing_uncertainty():
    mon = EnergyMonitor(CFG.rig, MON)
    v = 10.0
    mon.update(0.0, 0.0, 0.0, 0.0, True)
    mon.update(v * h, v * h, 0.0, 0.0, True, torque_step=0.5)
    assert mon._err == pytest.approx(0.5 * v * CFG.rig.bus.timing_uncertainty)
    mon.update(2 * v * h, 2 * v * h, 0.0, 0.0, True, torque_step=-0.5, round_trip=1e-3)
    assert mon._err == pytest.approx(0.5 * v * CFG.rig.bus.timing_uncertainty
                                     + 0.5 * v * (CFG.rig.bus.timing_uncertainty + 1e-3))


# ------------------------------------------------------------------ LimitMonitor

P_MAX = 0.25


def test_power_excess_is_the_energy_above_p_max_over_the_window():
    lim = LimitMonitor(h, 0.05, P_MAX)  # 10 cycles
    lim.update(1.0, 0.0)
    assert lim.power_excess == pytest.approx((1.0 - P_MAX) * h)
    lim.update(0.1, 0.0)  # below the limit adds nothing (never negative)
    assert lim.power_excess == pytest.approx((1.0 - P_MAX) * h)
    for _ in range(8):
        lim.update(P_MAX, 0.0)  # exactly the limit: no excess
    assert lim.power_excess == pytest.approx((1.0 - P_MAX) * h)
    lim.update(0.0, 0.0)  # the excess leaves the 10-cycle window
    assert lim.power_excess == 0.0
    for _ in range(30):
        lim.update(2.0, 0.0)
    assert lim.power_excess == pytest.approx(10 * (2.0 - P_MAX) * h)


def test_an_excursion_delivers_what_p_act_integrates_to_against_what_was_available_at_its_start():
    lim = LimitMonitor(h, 0.05, P_MAX)
    lim.update(-0.3, 5.0)  # absorbing: no excursion
    assert (lim.delivered, lim.available) == (0.0, 0.0)
    lim.update(0.4, 0.2)  # the excursion begins: what the load could receive now
    lim.update(0.6, 0.1)  # later values of the available energy do not count
    assert lim.delivered == pytest.approx((0.4 + 0.6) * h)
    assert lim.available == 0.2
    lim.update(0.5, 0.1, reference_power=2.0)  # a moving reference puts work in during it
    assert lim.available == pytest.approx(0.2 + 2.0 * h)
    lim.update(0.5, 0.1, reference_power=-2.0)  # ... only where positive
    assert lim.available == pytest.approx(0.2 + 2.0 * h)
    lim.update(0.0, 0.7)  # the excursion ends
    assert lim.delivered == 0.0
    lim.update(0.1, 0.7)  # a new one starts from what is available then
    assert (lim.delivered, lim.available) == (pytest.approx(0.1 * h), 0.7)
    lim.reset()
    assert (lim.delivered, lim.available, lim.power_excess) == (0.0, 0.0, 0.0)


def test_a_deflected_spring_at_rest_is_passive():
    mon = EnergyMonitor(CFG.rig, MON)
    assert {mon.update(0.5, 0.0, k * 0.5, k * 0.5, True) for _ in range(N_WINDOW)} == {PASSIVE}
    assert mon.balance() == pytest.approx(0.0, abs=1e-15)


def test_balance_is_the_storage_change_minus_the_supplied_work():
    # theta = a n with the load fixed and a constant motor torque u: midpoint storages
    # V_m = B (a/h)^2 / 2 + k ((m - 1/2) a)^2 / 2, supplied u a per period, shifted half a period at
    # both ends: b = V_new - V_old - (count - 1) u a
    a, u = 0.01, 0.02
    for n_samples in (2, 3, 4, N_WINDOW, 3 * N_WINDOW + 5):
        mon = EnergyMonitor(CFG.rig, MON)
        for n in range(n_samples):
            mon.update(a * n, 0.0, k * a * n, u, True)
        count = min(n_samples - 1, N_WINDOW + 1)
        if count < 2:
            assert mon.balance() == 0.0, "no balance on fewer than two periods"
            continue
        new, old = n_samples - 1, n_samples - count

        def V(m):
            return 0.5 * k * ((m - 0.5) * a) ** 2  # + the same kinetic term at both ends

        assert mon.balance() == pytest.approx(V(new) - V(old) - (count - 1) * u * a, rel=1e-9, abs=1e-15)


def test_the_window_forgets_what_was_released_absorbed_and_exchanged():
    # a load moving at constant speed against a constant deflection -d, the motor holding the
    # flywheel's balance (u = tau): releasing (q_dot < 0) for 0.5 s, absorbing (q_dot > 0) for
    # 1.5 s, releasing again for 0.4 s, then at rest; each verdict needs the window's contents
    v, d = 0.5, 0.2
    u = -k * d
    mon = EnergyMonitor(CFG.rig, MON)
    q = 0.0
    verdicts = {}
    for n in range(round(4.0 / h)):
        t = n * h
        speed = -v if t < 0.5 else v if t < 2.0 else -v if t < 2.4 else 0.0
        if n:
            q += speed * h
        verdicts[n] = mon.update(q - d, q, -k * d, u, True)
    assert verdicts[round(0.9 / h)] != STRICTLY_DISSIPATIVE, "released and absorbed in the window"
    assert verdicts[round(1.99 / h)] == STRICTLY_DISSIPATIVE, "the release has left the window"
    assert verdicts[round(2.3 / h)] != STRICTLY_DISSIPATIVE, "released again"
    assert verdicts[max(verdicts)] == PASSIVE, "the absorbed and exchanged energy have left the window"
    assert ACTIVE not in verdicts.values()


@pytest.mark.parametrize("window", [0.001, 0.002])
def test_windows_shorter_than_two_periods_still_work(window):
    # a window below one period is one slot, not none
    mon = EnergyMonitor(CFG.rig, dataclasses.replace(MON, window=window))
    for n in range(10):
        mon.update(0.01 * n, 0.0, k * 0.01 * n, 0.0, True)
    # one period per window: the balance spans the last two midpoints (energy from nowhere)
    assert mon.balance() == pytest.approx(0.5 * k * ((8.5 * 0.01) ** 2 - (7.5 * 0.01) ** 2))
    lim = LimitMonitor(h, window, P_MAX)
    lim.update(1.0, 0.0)
    assert lim.power_excess == pytest.approx((1.0 - P_MAX) * h)
    lim.update(0.0, 0.0)
    assert lim.power_excess == 0.0


def test_dt_of_zero_means_unknown():
    a = EnergyMonitor(CFG.rig, MON)
    b = EnergyMonitor(CFG.rig, MON)
    for n in range(20):
        a.update(0.01 * n, 0.0, k * 0.01 * n, 0.1, True, dt=0.0)
        b.update(0.01 * n, 0.0, k * 0.01 * n, 0.1, True)
    assert a.balance() == b.balance() != 0.0


def test_power_excess_starts_afresh_after_a_reset_and_never_goes_negative():
    lim = LimitMonitor(h, 0.015, P_MAX)  # 3 cycles
    for p in (2.0, 2.0, 2.0):
        lim.update(p, 0.0)
    lim.reset()
    lim.update(1.0, 0.0)
    assert lim.power_excess == pytest.approx((1.0 - P_MAX) * h)
    for _ in range(3):
        lim.update(0.0, 0.0)
    assert lim.power_excess == 0.0  # what was before the reset is not subtracted again
    for p in (0.45, 0.45, 0.3, 1.1, 2.3, 0.0, 0.0, 0.0):  # sums that round below zero
        lim.update(p, 0.0)
        assert lim.power_excess >= 0.0
    assert lim.power_excess == 0.0


def test_release_and_absorption_are_judged_separately():
    # strictly dissipative = nothing released beyond the tolerance while more than it is absorbed;
    # the absorbed energy is not netted against a (tolerated) release in the same window
    d, v = 0.5, 0.1
    kd = k * d
    released, absorbed = 0.0045, 0.009  # J, both within one window
    tol = MON.tolerance + MON.relative_tolerance * (released + absorbed)
    assert released <= tol < absorbed and absorbed - released <= tol
    t_rel, t_abs = released / (kd * v), absorbed / (kd * v)
    assert t_rel + t_abs < MON.window
    mon = EnergyMonitor(CFG.rig, MON)
    q, out = 0.0, None
    for n in range(round((t_rel + t_abs) / h) + 1):
        t = n * h
        if n:
            q += (-v if t <= t_rel + 1e-12 else v) * h
        out = mon.update(q - d, q, -kd, -kd, True)
    assert out == STRICTLY_DISSIPATIVE


def test_at_rest_with_no_tolerance_at_all_is_passive():
    # every verdict but passive needs more than the tolerance: at exact rest with tolerance 0
    # nothing is more than 0
    exact = dataclasses.replace(MON, tolerance=0.0, relative_tolerance=0.0)
    mon = EnergyMonitor(CFG.rig, exact)
    assert {mon.update(0.3, 0.1, k * 0.2, k * 0.2, True) for _ in range(N_WINDOW)} == {PASSIVE}


def test_without_tolerance_strictly_dissipative_is_nothing_released_at_all():
    # the paper's definition: P_act <= 0 at the port; exact binary positions make every work sum
    # exact, so nothing is released and the balance closes to 0
    exact = dataclasses.replace(MON, tolerance=0.0, relative_tolerance=0.0)
    mon = EnergyMonitor(CFG.rig, exact)
    step, d = 2.0 ** -9, 0.25  # rad per period, deflection
    tau = k * -d
    out = None
    for n in range(N_WINDOW):
        q = n * step
        out = mon.update(q - d, q, k * ((q - d) - q), tau, True)
    assert out == STRICTLY_DISSIPATIVE and mon.balance() == 0.0
