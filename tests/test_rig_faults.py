"""Real-rig faults the virtual rig injects, and the stop the host reaches for each (lockstep).

Each case runs the whole system (host, supervisor, virtual rig) on a sine-tracking scenario (the
motor works all the time) with the fault from ``AT`` on, and checks the stop's reason, its
category, that it comes within the stated bound after the fault, and that torque is off one
period after the decision.  The faults the host cannot see (below what its checks can resolve)
are asserted to stay harmless: the energy and power limits still hold on the rig's ground truth.
docs/scenarios.md lists the same cases with their detection times.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sea_hil.config.loading import load_config, scenario_from_mapping
from sea_hil.config.model import Config
from sea_hil.config.scenario import FaultKind
from sea_hil.log.reader import LOG_TIME, Log
from sea_hil.protocol.units import EncoderScale
from sea_hil.session import RunOptions, run_session

AT = 0.5  # s, when each fault starts
HEARTBEAT_PERIOD = 0.1  # s, the DBC's GenMsgCycleTime of the nodes' heartbeats


def tracking(faults: list[dict], duration: float = 2.0, **extra) -> object:
    """A 0.5 rad, 1 Hz sine of q* from a displaced start: torque flows all the time."""
    return scenario_from_mapping("fault", {
        "duration": duration, "initial_state": {"q": 0.5, "theta": 0.25},
        "reference": {"sine_amplitude": 0.5, "sine_frequency": 1.0},
        "faults": faults, **extra})


def run(tmp_path: Path, scenario, config: Config | None = None):
    config = config or load_config()
    result = run_session(config, scenario, RunOptions(log_path=tmp_path / "run.mcap", log_epoch=0.0))
    assert result.log_path is not None
    return config, result, Log(result.log_path)


def stop_time(log: Log) -> float:
    for rec in log.messages("/safety/supervisor"):
        if rec["state"] == "SAFE" and rec["changed"]:
            return rec[LOG_TIME] * 1e-9
    raise AssertionError("the supervisor never reached SAFE")


def assert_torque_off_after(config: Config, log: Log, t: float) -> None:
    truth = log.arrays("/sim/truth")
    after = truth[LOG_TIME] * 1e-9 >= t + config.rig.period - 1e-9
    assert after.any() and np.all(truth["tau_m"][after] == 0.0)


# name -> (fault, reasons, stop within s after AT)
CAUGHT = {
    "motor wired backwards": ({"kind": "motor_sign_flip"}, {"MOMENTUM_MISMATCH"}, 0.1),
    "broken spring (k x 0.01)": ({"kind": "broken_spring", "factor": 0.01}, {"MOMENTUM_MISMATCH"}, 0.5),
    "second encoder board answering as ENCODER": (
        {"kind": "duplicate_node", "node": "encoder"}, {"DUPLICATE_NODE"}, 0.03),
    # the second amplifier's DISABLED status may be the one taken first: a stop in one cycle
    "second amplifier answering as AMPLIFIER": (
        {"kind": "duplicate_node", "node": "amplifier"}, {"DUPLICATE_NODE", "AMPLIFIER_NOT_ENABLED"}, 0.03),
    "the rig's clock 5 % fast": ({"kind": "clock_drift", "rate": 0.05}, {"NODE_STATE"}, 2.5),
    "the rig's clock 5 % slow": ({"kind": "clock_drift", "rate": -0.05}, {"NODE_STATE"}, 2.5),
    "encoder board reboots (heartbeat BOOT)": (
        {"kind": "heartbeat", "node": "encoder", "state": "boot"}, {"NODE_STATE"}, HEARTBEAT_PERIOD + 0.01),
    "amplifier heartbeat reports FAULT": (
        {"kind": "heartbeat", "node": "amplifier", "state": "fault"}, {"NODE_STATE"},
        HEARTBEAT_PERIOD + 0.01),
    "amplifier reports another protocol version": (
        {"kind": "heartbeat", "node": "amplifier", "version_major": 9}, {"NODE_STATE"},
        HEARTBEAT_PERIOD + 0.01),
    "50 CAN error frames in 0.5 s": (
        {"kind": "error_frames", "count": 50, "duration": 0.5}, {"BUS_ERROR"}, 0.15),
    "AmpStatus 3 ms late": (
        {"kind": "delay", "node": "amplifier", "delay": 0.003}, {"FEEDBACK_LOST"}, 0.025),
    "AmpStatus 20 ms late": (
        {"kind": "delay", "node": "amplifier", "delay": 0.020}, {"FEEDBACK_LOST"}, 0.025),
}


@pytest.mark.parametrize("name", CAUGHT)
def test_a_real_rig_fault_reaches_the_right_stop_in_time(tmp_path, name):
    fault, reasons, within = CAUGHT[name]
    duration = 4.0 if fault["kind"] == "clock_drift" else 2.0
    config, result, log = run(tmp_path, tracking([{**fault, "at": AT}], duration))
    s = result.summary
    assert s.reason in reasons, (s.reason, s.reason_text)
    assert s.stop_category == 0 and s.final_state == "SAFE"
    t = stop_time(log)
    assert AT <= t <= AT + within, (t, s.reason_text)
    assert_torque_off_after(config, log, t)


def test_an_amplifier_fault_whose_emergency_is_lost_still_stops_the_run(tmp_path):
    # The amplifier trips and every frame it sends from then on is lost (Emergency, AmpStatus,
    # heartbeats): before, a run shorter than the heartbeat timeout ended "normally".
    faults = [{"kind": "drop", "node": "amplifier", "at": AT},
              {"kind": "amplifier_fault", "node": "amplifier", "fault": "internal", "at": AT}]
    config, result, log = run(tmp_path, tracking(faults, duration=AT + 0.2))
    s = result.summary
    assert s.reason == "FEEDBACK_LOST" and "AmpStatus" in s.reason_text, (s.reason, s.reason_text)
    # max_missed_samples bridged, the next miss stops; log time runs ~half a period behind plant time
    assert stop_time(log) <= AT + (config.supervisor.max_missed_samples + 3) * config.rig.period


def test_one_error_frame_does_not_stop_a_run_but_is_counted(tmp_path):
    _, result, _ = run(tmp_path, tracking([{"kind": "error_frames", "count": 1, "at": AT}]))
    assert result.summary.reason == "END_OF_RUN", result.summary.reason_text
    assert result.summary.rejected_frames.get("not_classic_data") == 1


def test_a_slight_clock_drift_is_tolerated(tmp_path):
    _, result, _ = run(tmp_path, tracking([{"kind": "clock_drift", "rate": 0.005, "at": AT}], 4.0))
    assert result.summary.reason == "END_OF_RUN", result.summary.reason_text


def test_a_babble_at_the_lowest_priority_id_does_not_cost_feedback(tmp_path):
    # ~45 foreign frames per cycle (the bus's frame rate) at ID 0x7FF: they lose arbitration to
    # every rig frame and the host filters them out; it must still find its feedback each cycle.
    fault = {"kind": "babble", "node": "encoder", "frame_id": 0x7FF, "count": 10_000, "at": AT}
    _, result, _ = run(tmp_path, tracking([fault]))
    assert result.summary.reason == "END_OF_RUN", result.summary.reason_text
    assert result.summary.missed_feedback == 0


@pytest.mark.parametrize("direction", [+1, -1])
def test_encoder_counts_wrap_at_the_20_bit_boundary_without_a_step(tmp_path, direction):
    # Counts are sent modulo 2^20: a load moving below 0 wraps from 0 to 2^20 - 1 and back.  The
    # host's unwrapping must give a continuous angle in both directions (no implausible step).
    scenario = scenario_from_mapping("wrap", {
        "duration": 2.0, "initial_state": {"q": 0.3 * direction, "theta": 0.15 * direction},
        "reference": {"sine_amplitude": 0.5, "sine_frequency": 1.0}})
    config, result, log = run(tmp_path, scenario)
    assert result.summary.reason == "END_OF_RUN", result.summary.reason_text
    raw = log.arrays("/can/decoded/EncoderFeedback")["LoadCounts"].astype(np.int64)
    modulo = 1 << 20
    wraps = np.abs(np.diff(raw)) > modulo // 2
    assert wraps.sum() >= 2, "the load counts crossed the 20-bit boundary both ways"
    q = log.arrays("/sea/state")["q"]
    step = EncoderScale.from_rig(config.rig).rad_per_load_count
    assert np.max(np.abs(np.diff(q))) < 50 * step, "the host's angle has no jump at the wraps"


# Faults below what the host can resolve: they must leave the limits intact (true values).
UNSEEN = {
    "current sensor reads 0.3 A high": {"kind": "current_offset", "offset": 0.3},
    "current sensor reads 1 A high": {"kind": "current_offset", "offset": 1.0},
    "torque constant -50 %": {"kind": "torque_constant", "factor": 0.5},
}


@pytest.mark.parametrize("name", UNSEEN)
def test_a_fault_below_detection_leaves_the_energy_and_power_limits_intact(tmp_path, name):
    config, result, log = run(tmp_path, tracking([{**UNSEEN[name], "at": AT}]))
    # 1 A (0.11 Nm at the flywheel) is at the edge of the momentum check: it may see it, and stop
    assert result.summary.reason in ("END_OF_RUN", "MOMENTUM_MISMATCH"), result.summary.reason_text
    truth = log.arrays("/sim/truth")
    safety = config.controller.safety
    k = config.rig.plant.spring_stiffness
    after = truth[LOG_TIME] * 1e-9 > AT
    spring_energy = truth["tau"][after] ** 2 / (2.0 * k)
    assert spring_energy.max() <= safety.energy_max
    assert truth["P_act"][after].max() <= safety.power_max * (1.0 + config.supervisor.energy_margin)


def test_every_fault_kind_is_described_and_documented() -> None:
    from sea_hil.rig.faults import DESCRIPTIONS

    assert set(DESCRIPTIONS) == set(FaultKind), "one DESCRIPTIONS entry per fault kind"
    doc = (Path(__file__).resolve().parent.parent / "docs" / "scenarios.md").read_text(encoding="utf-8")
    missing = [k.value for k in FaultKind if f"| `{k.value}` |" not in doc]
    assert not missing, f"docs/scenarios.md's fault table lacks {missing}"
