"""Eq. (9), feed-forward (11)/(14)/(15), current conversion and clamping."""

import pytest

from sea_hil.config.loading import load_config
from sea_hil.control.torque_loop import TorqueController

CFG = load_config()
P = CFG.rig.plant
k, B, M = P.spring_stiffness, P.motor_inertia, P.load_inertia


def test_eq9():
    tc = TorqueController(CFG.rig, CFG.controller)
    tc.kp, tc.kd, tc.ff_scale = 2.0, 0.1, 1.0
    assert tc.motor_torque(0.5, 0.2, 1.0, 0.5, 0.3) == pytest.approx(2 * 0.3 + 0.1 * 0.5 + 0.3)


def test_cascaded_with_K_equal_k_reduces_to_eq14_and_eq15():
    tc = TorqueController(CFG.rig, CFG.controller)
    D, e, ed, edd, eddd, qr_dd, qr_4 = 0.04, 0.3, -0.2, 1.5, -4.0, 2.0, 7.0
    q_dd = qr_dd - edd
    tau_ref = k * e + D * ed + M * qr_dd
    ff = tc.feedforward(k, D, tau_ref, edd, eddd, q_dd, qr_dd, qr_4)
    eq14 = B / k * (D * eddd + M * qr_4) + B * qr_dd + tau_ref
    assert ff == pytest.approx(eq14)
    tc.intrinsic = True
    assert tc.feedforward(k, D, tau_ref, edd, eddd, q_dd, qr_dd, qr_4) == pytest.approx(eq14)
    q, qd, qddd = 0.4, 1.0, 3.0  # regulation: eq. (15)
    tau_ref = -k * q - D * qd
    eq15 = -B / k * D * qddd - D * qd - k * q
    assert tc.feedforward(k, D, tau_ref, 0.0, -qddd, 0.0, 0.0, 0.0) == pytest.approx(eq15)


def test_eq11_hand_value():
    tc = TorqueController(CFG.rig, CFG.controller)
    K, D, edd, eddd, q_dd, qr_dd, qr_4, tau_ref = 0.2755, 0.04, 1.0, 2.0, -0.5, 0.5, 3.0, 0.1
    want = B * q_dd + B / k * (K * edd + D * eddd + M * qr_4) + tau_ref
    assert tc.feedforward(K, D, tau_ref, edd, eddd, q_dd, qr_dd, qr_4) == pytest.approx(want)


def test_current_and_clamp():
    tc = TorqueController(CFG.rig, CFG.controller)
    per_amp = P.belt_ratio * CFG.rig.amplifier.torque_constant  # Nm at the flywheel per A
    limit = CFG.rig.amplifier.current_limit
    assert tc.current(0.1) == (pytest.approx(0.1 / per_amp), 0.1, False)
    i, tau_m, sat = tc.current(5.0)
    assert (i, sat) == (limit, True) and tau_m == pytest.approx(limit * per_amp)


def test_negative_saturation_applies_the_limit_and_says_so():
    # The applied torque and the saturated flag feed the momentum check and the energy monitor:
    # a clamped negative request must report the torque the motor really gets, and that it was cut.
    tc = TorqueController(CFG.rig, CFG.controller)
    per_amp = P.belt_ratio * CFG.rig.amplifier.torque_constant
    limit = CFG.rig.amplifier.current_limit
    i, tau_m, sat = tc.current(-5.0)
    assert (i, sat) == (-limit, True)
    assert tau_m == pytest.approx(-limit * per_amp)
    i, tau_m, sat = tc.current(-0.1)  # within the limit: passed through, not saturated
    assert (i, tau_m, sat) == (pytest.approx(-0.1 / per_amp), -0.1, False)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_a_request_of_exactly_the_limit_is_not_saturated(sign):
    # saturation means the request was cut; at exactly the limit nothing is cut
    tc = TorqueController(CFG.rig, CFG.controller)
    tc.amps_per_nm = tc.nm_per_amp = 1.0  # exact arithmetic at the boundary
    assert tc.current(sign * tc.i_max) == (sign * tc.i_max, sign * tc.i_max, False)


def test_intrinsic_feedforward_needs_no_load_acceleration():
    # (14) has no q_ddot and no K: only the cascaded law uses the estimated load acceleration
    tc = TorqueController(CFG.rig, CFG.controller)
    tc.intrinsic = True
    D, edd, eddd, qr_dd, qr_4, tau_ref = 0.04, 1.5, -4.0, 2.0, 7.0, 0.3
    eq14 = B / k * (D * eddd + M * qr_4) + B * qr_dd + tau_ref
    for K, q_dd in ((k, 0.0), (0.1, 50.0), (0.0, -30.0)):
        assert tc.feedforward(K, D, tau_ref, edd, eddd, q_dd, qr_dd, qr_4) == pytest.approx(eq14)


def test_command_rate_term_includes_the_reference_jerk():
    # tau*_dot = K e_dot + D e_ddot + M q*^(3), then eq. (9)
    tc = TorqueController(CFG.rig, CFG.controller)
    tc.kp, tc.kd, tc.ff_scale = 2.0, 0.1, 0.0
    K, D, e, ed, edd, qr_dd, qr_ddd = 0.3, 0.05, 0.2, -0.4, 1.0, 3.0, 40.0
    tau, tau_dot = 0.01, 0.2
    tau_ref, _, tau_m = tc.command(K, D, e, ed, edd, 0.0, 0.0, tau, tau_dot, qr_dd, qr_ddd, 0.0, M)
    assert tau_ref == pytest.approx(K * e + D * ed + M * qr_dd)
    want = 2.0 * (tau_ref - tau) + 0.1 * (K * ed + D * edd + M * qr_ddd - tau_dot)
    assert tau_m == pytest.approx(want)
