"""SafetyController.step: record, stop mode, bridging, saturation."""

from sea_hil.config import load_config
from sea_hil.controller import SafetyController, Sample


def test_step_record_and_stop():
    ctrl = SafetyController(load_config())
    out = ctrl.step(Sample(0.0, 0, 0))
    assert out.mode == "passive" and out.current == 0.0 and not out.bridged
    out = ctrl.step(Sample(0.005, 0, 200), stop=True)  # load at +0.63 rad
    assert (out.K, out.D, out.mode) == (0.0, 0.04, "stop")
    out = ctrl.step(Sample(0.01, 0, 200, valid=False))
    assert out.bridged


def test_regulation_pulls_back():
    ctrl = SafetyController(load_config(overrides=["controller.safety.modulation=off"]))
    ctrl.step(Sample(0.0, 0, 200))
    out = ctrl.step(Sample(0.005, 0, 200))
    assert out.tau_ref < 0 and out.current < 0  # q > 0 -> restoring torque
    assert out.K_nominal == out.K
