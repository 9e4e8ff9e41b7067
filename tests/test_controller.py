"""SafetyController.step: record, stop mode, bridging, saturation."""

import pytest

from sea_hil.config.loading import load_config
from sea_hil.control.controller import SafetyController, Sample


def test_step_record_and_stop():
    ctrl = SafetyController(load_config())
    out = ctrl.step(Sample(0.0, 0, 0))
    assert out.mode == "passive" and out.current == 0.0 and not out.bridged
    out = ctrl.step(Sample(0.005, 0, 200), stop=True)  # load at +0.63 rad
    assert (out.K, out.D, out.mode) == (0.0, load_config().supervisor.category1_damping, "stop")
    out = ctrl.step(Sample(0.01, 0, 200, valid=False))
    assert out.bridged


def test_regulation_pulls_back():
    ctrl = SafetyController(load_config(overrides=["controller.safety.modulation=off"]))
    # Load 200 counts out with the spring relaxed (theta = q: 200 * 3.75 motor counts).
    ctrl.step(Sample(0.0, 750, 200))
    out = ctrl.step(Sample(0.005, 750, 200))
    assert out.tau == pytest.approx(0.0, abs=1e-12)
    assert out.tau_ref < 0 and out.current < 0  # q > 0 -> restoring torque: motor winds the spring back
    assert out.K_nominal == out.K
