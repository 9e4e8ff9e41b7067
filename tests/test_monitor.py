"""Storage (5), port powers and the eq. (2) classifier: conservative, dissipative, active."""

import math

from sea_hil.config.loading import load_config
from sea_hil.safety.energy_monitor import ACTIVE, CONSERVATIVE, DISSIPATIVE, EnergyMonitor, storage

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
