"""The driver end to end against the in-process virtual rig, in lockstep (simulated time).

Every watchdog and every fault-injection kind of the virtual rig must end in the right stop
category with the right reason, cut torque within one period of the decision, and shut down
cleanly. Runs are short (a few simulated seconds) and deterministic.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sea_hil.config.laws import LAWS
from sea_hil.config.loading import load_config, load_scenario, scenario_from_mapping
from sea_hil.config.model import Config
from sea_hil.log.reader import LOG_TIME, Log
from sea_hil.session import RunOptions, run_session

FAULT_AT = 0.5  # s, when each injected fault starts
DURATION = 1.5  # s of simulated time per run

#: the paper's law (eqs. 16-19): the shipped default is release-aware
PAPER_LAW = LAWS["on"]


def base_scenario(faults=(), duration=DURATION, q0=1.0):
    """The load starts displaced (free release), so the controller works while the fault hits."""
    return scenario_from_mapping("test", {
        "duration": duration,
        "initial_state": {"q": q0, "theta": q0 / 2},
        "faults": list(faults),
    })


def run(tmp_path: Path, scenario, config: Config | None = None, duration=None):
    # the paper's law: the displaced start (q0 1 rad, 0.28 Nm) is beyond what the release-aware
    # law can release within P_max (its hold cap, 0.153 Nm), and these tests are about faults
    config = config or load_config(overrides=PAPER_LAW)
    # log_epoch 0: log times are the simulated time (and the log reproducible)
    result = run_session(config, scenario, RunOptions(duration=duration, log_path=tmp_path / "run.mcap",
                                                      log_epoch=0.0))
    assert result.log_path is not None and result.log_path.exists(), "the log is always closed and renamed"
    return config, result, Log(result.log_path)


def decision_time(log: Log, state: str) -> float:
    """First time (s, log time) the supervisor entered ``state``."""
    for rec in log.messages("/safety/supervisor"):
        if rec["state"] == state and rec["changed"]:
            return rec[LOG_TIME] * 1e-9
    raise AssertionError(f"supervisor never entered {state}")


def assert_torque_off_within_one_period(config: Config, log: Log, t_decision: float) -> None:
    truth = log.arrays("/sim/truth")
    t = truth[LOG_TIME] * 1e-9
    after = t >= t_decision + config.rig.period - 1e-9
    assert after.any(), "the rig must keep reporting after the stop"
    assert np.all(truth["tau_m"][after] == 0.0), "motor torque must be off one period after the decision"


def test_clean_bringup_run_and_shutdown(tmp_path):
    config, result, log = run(tmp_path, base_scenario())
    s = result.summary
    assert result.ok and not result.bringup_error
    assert s.final_state == "SAFE" and s.reason == "END_OF_RUN" and not s.fault
    # the end is a controlled stop: the load is at rest and the spring unloaded, so it takes a cycle
    assert s.cycles == round(DURATION / config.rig.period) + 1 and s.stop_category == 1
    assert s.missed_feedback == 0 and s.overruns == 0 and not s.rejected_frames
    states = [st for _, st, _, _ in s.transitions]
    assert states == ["BRINGUP", "RUNNING", "STOPPING", "SAFE"]
    assert "controlled stop complete" in s.reason_text
    # The last command the host sent disables the amplifier.
    tx = log.messages("/can/decoded/AmpCommand")
    assert tx[-1]["Enable"] in ("DISABLE", 0)
    assert any(rec["Enable"] in ("ENABLE", 1) for rec in tx)
    # Configure was acknowledged before the first enabled command.
    acks = log.messages("/can/decoded/Ack")
    assert acks and acks[0]["AckedMessage"] == "CONFIGURE" and acks[0]["Result"] == "ACCEPTED"


def test_one_message_per_cycle_on_the_cycle_topics(tmp_path):
    _, result, log = run(tmp_path, base_scenario())
    n = result.summary.cycles
    for topic in ("/sea/state", "/safety/impedance", "/safety/energy", "/loop/timing"):
        assert len(log.messages(topic)) == n, topic


def test_lockstep_runs_are_deterministic(tmp_path):
    frames = []
    for i in range(2):
        d = tmp_path / str(i)
        d.mkdir()
        _, _, log = run(d, base_scenario())
        frames.append([(m["id"], m["data_hex"], m[LOG_TIME]) for m in log.messages("/can/rx")]
                      + [(m["id"], m["data_hex"], m[LOG_TIME]) for m in log.messages("/can/tx")])
    assert frames[0] == frames[1]


@pytest.mark.parametrize(("node", "frame_id"), [("encoder", "0x710"), ("amplifier", "0x720")])
def test_bringup_fails_with_the_missing_node_named(tmp_path, node, frame_id):
    config = load_config(overrides=PAPER_LAW)
    scenario = base_scenario([{"kind": "silent", "node": node, "at": 0.0}])
    result = run_session(config, scenario, RunOptions(log_path=tmp_path / "run.mcap"))
    assert result.bringup_error and not result.ok
    err = result.bringup_error
    assert node.upper() in err and frame_id in err.upper().replace("0X", "0x") and "waited" in err
    waited = float(err.split("waited ")[1].split(" s")[0])
    assert waited >= config.supervisor.bringup_timeout - config.rig.period


def test_a_host_heartbeat_lost_during_bringup_is_reset_and_the_run_comes_up(tmp_path, monkeypatch):
    # A host stalled for longer than the amplifier's host-heartbeat timeout just before enabling
    # (torque still off; a scheduling hiccup of the host machine): the amplifier latches
    # HOST_HEARTBEAT_LOST, bring-up resets it and enables; the run proceeds as usual.
    from sea_hil.host import bringup

    config = load_config(overrides=PAPER_LAW)
    stall = config.rig.amplifier.host_heartbeat_timeout + 0.1
    original = bringup.BringUp.__init__

    def stalled_before_enable(self, *args, **kwargs):
        original(self, *args, **kwargs)
        self.before_enable = lambda: self.clock.sleep_until(self.clock.now() + stall)

    monkeypatch.setattr(bringup.BringUp, "__init__", stalled_before_enable)
    result = run_session(config, base_scenario([]), RunOptions(duration=0.2, log_path=tmp_path / "run.mcap"))
    assert not result.bringup_error, result.bringup_error
    assert result.summary.reason == "END_OF_RUN"
    texts = [m["message"] for m in Log(result.log_path).messages("/log")]
    assert any("HOST_HEARTBEAT_LOST" in t and "during bring-up" in t for t in texts), texts


# fault kind -> (scenario fault entry, acceptable reasons, stop category); a lost AmpStatus stream
# stops like lost feedback (max_missed_samples), long before its node's heartbeat times out
FAULTS = {
    "drop encoder frames": ({"kind": "drop", "node": "encoder"}, {"FEEDBACK_LOST"}, 0),
    "delay encoder frames past the deadline": (
        {"kind": "delay", "node": "encoder", "delay": 0.02}, {"FEEDBACK_LOST"}, 0),
    "corrupt encoder CRC": ({"kind": "corrupt_crc", "node": "encoder"}, {"FEEDBACK_LOST"}, 0),
    "freeze encoder counter": ({"kind": "freeze_counter", "node": "encoder"}, {"FEEDBACK_LOST"}, 0),
    "encoder silent": ({"kind": "silent", "node": "encoder"}, {"FEEDBACK_LOST", "HEARTBEAT_LOST"}, 0),
    "load encoder jump": ({"kind": "encoder_jump", "node": "encoder", "encoder": "load", "counts": 500},
                          {"IMPLAUSIBLE_ENCODER_STEP"}, 0),
    "motor encoder jump": ({"kind": "encoder_jump", "node": "encoder", "encoder": "motor", "counts": -3000},
                           {"IMPLAUSIBLE_ENCODER_STEP"}, 0),
    "motor encoder stuck": ({"kind": "encoder_stuck", "node": "encoder", "encoder": "motor"},
                            {"MOMENTUM_MISMATCH"}, 0),
    "babbling node floods the bus at ID 0": ({"kind": "babble", "node": "encoder", "count": 1000},
                                             {"FEEDBACK_LOST"}, 0),
    "amplifier silent": ({"kind": "silent", "node": "amplifier"}, {"FEEDBACK_LOST"}, 0),
    "drop amplifier frames": ({"kind": "drop", "node": "amplifier"}, {"FEEDBACK_LOST"}, 0),
    "corrupt amplifier CRC": ({"kind": "corrupt_crc", "node": "amplifier"}, {"FEEDBACK_LOST"}, 0),
    "freeze amplifier counter": ({"kind": "freeze_counter", "node": "amplifier"}, {"FEEDBACK_LOST"}, 0),
    "amplifier internal fault": ({"kind": "amplifier_fault", "node": "amplifier", "fault": "internal"},
                                 {"EMERGENCY", "AMPLIFIER_FAULT"}, 0),
    "amplifier overtemperature": (
        {"kind": "amplifier_fault", "node": "amplifier", "fault": "overtemperature"},
        {"EMERGENCY", "AMPLIFIER_FAULT"}, 0),
}


@pytest.mark.parametrize("name", FAULTS)
def test_fault_injection_reaches_the_right_stop(tmp_path, name):
    entry, reasons, category = FAULTS[name]
    scenario = base_scenario([{**entry, "at": FAULT_AT}])
    config, result, log = run(tmp_path, scenario)
    s = result.summary
    assert s.reason in reasons, (s.reason, s.reason_text)
    assert s.stop_category == category and s.final_state == "SAFE" and s.fault
    assert result.ok, "a stop caused by a fault the scenario injects on purpose is an expected outcome"
    t_safe = decision_time(log, "SAFE")
    assert t_safe >= FAULT_AT, "no stop before the fault"
    assert_torque_off_within_one_period(config, log, t_safe)
    events = [m["message"] for m in log.messages("/log")]
    assert any("inject" in e.lower() for e in events), "the log shows the cause"
    assert any(s.reason in e for e in events), "... and the effect"


def test_stuck_load_encoder_is_caught_by_the_momentum_check_while_the_hand_pulls(tmp_path):
    """A stuck load encoder gives a spring torque the flywheel does not feel (eq. 3)."""
    import yaml

    from sea_hil.resources import CONFIG_DIR

    data = yaml.safe_load((CONFIG_DIR / "scenarios" / "paper-pull-release.yaml").read_text())
    data.update(duration=3.0, faults=[{"kind": "encoder_stuck", "node": "encoder", "encoder": "load",
                                       "at": 1.5}])
    config, result, log = run(tmp_path, scenario_from_mapping("stuck-load", data))
    s = result.summary
    assert s.reason == "MOMENTUM_MISMATCH" and s.stop_category == 0, (s.reason, s.reason_text)
    t_safe = decision_time(log, "SAFE")
    assert 1.5 <= t_safe <= 1.5 + 0.25, "caught within a quarter second of the fault"
    assert_torque_off_within_one_period(config, log, t_safe)


def test_feedback_loss_bridges_max_missed_samples_then_stops(tmp_path):
    config = load_config(overrides=PAPER_LAW)
    period = config.rig.period
    n = config.supervisor.max_missed_samples
    # A burst exactly max_missed_samples long is bridged ...
    scenario = base_scenario([{"kind": "drop", "node": "encoder", "at": FAULT_AT,
                               "duration": (n - 0.5) * period}])
    _, result, log = run(tmp_path, scenario, config)
    assert result.summary.reason == "END_OF_RUN" and result.summary.missed_feedback == n
    bridged = [m for m in log.messages("/sea/state") if m.get("bridged")]
    assert len(bridged) == n
    # ... one more is a category 0 stop.
    scenario = base_scenario([{"kind": "drop", "node": "encoder", "at": FAULT_AT,
                               "duration": (n + 0.5) * period}])
    (tmp_path / "b").mkdir()
    _, result, _ = run(tmp_path / "b", scenario, config)
    assert result.summary.reason == "FEEDBACK_LOST" and result.summary.stop_category == 0


def test_injected_active_behaviour_runs_a_strictly_dissipative_stop_then_torque_off(tmp_path, monkeypatch):

    from sea_hil.control import controller as controller_module

    original = controller_module.SafetyController.step

    def step(self, sample, *, stop=False):
        out = original(self, sample, stop=stop)
        return out._replace(active=True) if sample.t >= FAULT_AT and not stop else out

    monkeypatch.setattr(controller_module.SafetyController, "step", step)
    # a hand drags the load through the stop, so it is not at rest: the damping phase lasts its
    # full category1_duration
    scenario = scenario_from_mapping("dragged", {
        "duration": 3.0, "initial_state": {"q": 0.0},
        "hand": {"stiffness": 20.0, "damping": 0.2,
                 "grabs": [{"start": 0.0, "target": 5.0, "reach_time": 2.5, "release": 2.9}]}})
    config, result, log = run(tmp_path, scenario)
    s = result.summary
    assert s.reason == "ACTIVE_BEHAVIOUR" and s.stop_category == 1 and s.final_state == "SAFE"
    assert not result.ok, "a stop the user did not inject on purpose is a failed run"
    t_stop = decision_time(log, "STOPPING")
    t_safe = decision_time(log, "SAFE")
    assert t_safe - t_stop == pytest.approx(config.supervisor.category1_duration, abs=2 * config.rig.period)
    imp = log.arrays("/safety/impedance")
    t = imp[LOG_TIME] * 1e-9
    stopping = (t > t_stop + config.rig.period) & (t < t_safe)
    assert stopping.any()
    assert np.all(imp["K"][stopping] == 0.0), "category 1: K = 0"
    assert np.all(imp["D"][stopping] == config.supervisor.category1_damping)
    truth = log.arrays("/sim/truth")
    tt = truth[LOG_TIME] * 1e-9
    # Strictly dissipative at the port once the stop mode has taken effect (one period of transport
    # delay plus the spring's settling): the actuator must not push the load.
    settled = (tt > t_stop + 0.1) & (tt < t_safe)
    assert truth["P_act"][settled].max() < 0.05
    assert_torque_off_within_one_period(config, log, t_safe)


def test_paper_scenario_runs_without_a_stop_with_modulation_off_and_on(tmp_path):
    scenario = load_scenario("paper-pull-release")
    for mode in ("off", "on"):
        d = tmp_path / mode
        d.mkdir()
        config = load_config(overrides=[f"controller.safety.modulation={mode}"])
        _, result, _ = run(d, scenario, config)
        assert result.summary.reason == "END_OF_RUN", (mode, result.summary.reason_text)
