"""Storage (5), port powers and the eq. (2) classifier: conservative, dissipative, active."""

import math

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
    mon.update(0.0, 0.0, 0.0, 0.2, False)  # missing: not accounted yet
    assert mon.E_con == 0.0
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
    # the same late-sample error: blamed on timing when the round trip changed by that much
    # (tests/test_monitor_timing.py runs the closed loop); here the allowance itself
    mon = EnergyMonitor(CFG.rig, MON)
    v = 20.0
    for i in range(N_WINDOW):
        rt = 2.5e-3 if i % 2 else 0.25e-3
        mon.update(v * i * h, v * i * h, 0.0, 0.0, True, round_trip=rt)
    still = EnergyMonitor(CFG.rig, MON)
    for i in range(N_WINDOW):
        still.update(v * i * h, v * i * h, 0.0, 0.0, True, round_trip=1e-3)
    # both ends' storage error B v^2 |d rt| / h is in the tolerance of the jittered run only
    assert mon._storage_error() == pytest.approx(2 * B * v * v * 2.25e-3 / h, rel=1e-6)
    assert still._storage_error() == 0.0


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
