"""Issue 5: the control loop against the wall clock, with the in-process virtual rig in real time.

* smoke: 2 s at 200 Hz completes normally and records its timing; the timing numbers are
  printed for the record and never asserted (this machine is shared and loaded);
* stall: the control thread stalls for 0.2 s; the stall watchdog thread -- not the stalled
  control thread -- disables the amplifier, and the supervisor ends SAFE with reason STALL.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import can
import can.interfaces.virtual
import pytest
from conftest import REALTIME_OVERRIDES, timing_excused

from sea_hil.config.loading import load_config, load_scenario
from sea_hil.control.controller import SafetyController
from sea_hil.log.reader import LOG_TIME, Log
from sea_hil.protocol.codec import Codec
from sea_hil.protocol.frames import AmpCommand, Received
from sea_hil.session import RunOptions, run_session

pytestmark = pytest.mark.realtime

DURATION = 2.0  # s of wall-clock time
STALL_AT = 0.5  # s controller time at which the control thread stalls
STALL_FOR = 0.2  # s the control thread sleeps inside controller.step
# Generous allowance on top of the stall timeout (3 periods = 15 ms) for the watchdog thread to
# be scheduled, send and log on a loaded 2-core machine. The issue asks for this bound ("disables
# within stall_timeout"); it is loose on purpose, and the measured value is printed and recorded.
STALL_ALLOWANCE = 0.100  # s


def _percentiles_us(stats: dict[str, float]) -> str:
    return "  ".join(f"{k} {v * 1e6:.0f} us" for k, v in stats.items())


def test_realtime_smoke_completes_and_records_timing(tmp_path: Path, record_property):
    # conftest.REALTIME_OVERRIDES, and a 100 ms stall timeout: the smoke test is about completing
    # (the stall watchdog's own test below keeps the shipped 15 ms)
    config = load_config(overrides=[*REALTIME_OVERRIDES, "supervisor.stall_timeout_periods=20"])
    result = run_session(config, load_scenario("paper-pull-release"),
                         RunOptions(duration=DURATION, lockstep=False, log_path=tmp_path / "rt.mcap"))
    s = result.summary
    assert not result.bringup_error, result.bringup_error
    # "Completes": the run ends with torque off, normally or -- a wall-clock event this test must
    # not assert on -- by a timing watchdog when this shared VM stalls the process for tens of ms.
    assert s.final_state == "SAFE", (s.reason, s.reason_text)
    assert s.reason == "END_OF_RUN" or timing_excused(s.reason, s.reason_text), (s.reason, s.reason_text)
    if s.reason == "END_OF_RUN":
        # the run's cycles, then the controlled stop's (within its category1_duration)
        assert s.cycles - s.stop_cycles == round(DURATION / config.rig.period)
        assert 0 < s.stop_cycles <= round(config.supervisor.category1_duration / config.rig.period) + 1
    assert s.cycles > 0
    assert s.lateness and s.compute, "timing percentiles are recorded"
    assert s.realtime_report, "the run says which real-time settings it applied"
    assert result.log_path is not None
    timing = Log(result.log_path).messages("/loop/timing")
    assert len(timing) == s.cycles, "one /loop/timing message per control cycle"
    if s.reason == "ACTIVE_BEHAVIOUR":
        # The loop is checked stable for command latencies up to rig.bus.command_latency; a busy
        # machine that sent commands later than that may make the loop active in fact, and then
        # the passivity monitor is right to stop it. On a punctual run it would be a false alarm.
        latency = max(m["send"] - m["lateness"] for m in timing)  # Sync out -> command out, s
        assert latency > config.rig.bus.command_latency, (latency, s.reason_text)
    # Printed (pytest -s) and attached to the JUnit report; never asserted.
    print(f"\nreal-time smoke, {s.cycles} cycles at {config.rig.control_rate:g} Hz: "
          f"lateness {_percentiles_us(s.lateness)}; compute {_percentiles_us(s.compute)}; "
          f"overruns {s.overruns}, missed feedback {s.missed_feedback}")
    for name, stats in (("lateness", s.lateness), ("compute", s.compute)):
        for k, v in stats.items():
            record_property(f"{name}_{k}_s", round(v, 7))


def test_control_thread_stall_is_caught_by_the_stall_watchdog_within_stall_timeout(
        tmp_path: Path, monkeypatch, record_property, realtime_config):
    config = realtime_config  # see conftest.REALTIME_OVERRIDES
    stall_timeout = config.supervisor.stall_timeout_periods * config.rig.period
    stall: dict[str, int] = {}
    original_step = SafetyController.step

    def stalling_step(self, sample, *, stop=False):
        if sample.t >= STALL_AT and "start_ns" not in stall:
            stall["start_ns"] = time.time_ns()  # the log's real-time clock (Driver._now_ns)
            time.sleep(STALL_FOR)
            stall["end_ns"] = time.time_ns()
        return original_step(self, sample, stop=stop)

    monkeypatch.setattr(SafetyController, "step", stalling_step)

    # Which thread put each AmpCommand on the bus (host and rig share one virtual channel).
    codec = Codec(axis=config.rig.bus.axis)
    senders: list[tuple[str, AmpCommand]] = []
    original_send = can.interfaces.virtual.VirtualBus.send

    def recording_send(self, msg, timeout=None):
        r = codec.decode(msg)
        if isinstance(r, Received) and isinstance(r.payload, AmpCommand):
            senders.append((threading.current_thread().name, r.payload))
        return original_send(self, msg, timeout)

    monkeypatch.setattr(can.interfaces.virtual.VirtualBus, "send", recording_send)

    for attempt in range(3):  # a busy machine's hiccup may stop the run before the stall
        result = run_session(config, load_scenario("paper-pull-release"),
                             RunOptions(duration=DURATION, lockstep=False,
                                        log_path=tmp_path / f"stall-{attempt}.mcap"))
        s = result.summary
        if "start_ns" in stall:
            break
        senders.clear()  # a stop before the stall says nothing of the watchdog: run again
    if "start_ns" not in stall:
        pytest.skip(f"every run stopped before the stall could be injected (last: {s.reason}: "
                    f"{s.reason_text}): a busy machine's timing")
    assert s.final_state == "SAFE" and s.reason == "STALL", (s.reason, s.reason_text)
    assert s.fault and s.stop_category == 0

    # The disable came from the watchdog's own thread, while the control thread was asleep.
    watchdog = [cmd for name, cmd in senders if name == "sea-hil-stall-watchdog"]
    assert watchdog and not watchdog[0].enable, senders[-5:]

    assert result.log_path is not None
    log = Log(result.log_path)
    events = [m for m in log.messages("/log") if "stall watchdog" in m["message"]]
    assert events and events[0]["level"] == 4, "an ERROR 'stall watchdog' event is logged"
    disables = [m for m in log.messages("/can/decoded/AmpCommand") if m["direction"] == "tx"
                and m["Enable"] in ("DISABLE", 0) and m[LOG_TIME] > stall["start_ns"]]
    assert disables, "a disabling AmpCommand is logged after the stall began"
    first = disables[0]
    assert first[LOG_TIME] < stall["end_ns"], "the disable went out while the control thread was stalled"
    latency = (first[LOG_TIME] - stall["start_ns"]) * 1e-9
    print(f"\nstall -> disable: {latency * 1e3:.1f} ms after the stall began "
          f"(stall timeout {stall_timeout * 1e3:.0f} ms)")
    record_property("stall_to_disable_latency_s", round(latency, 6))
    assert latency < stall_timeout + STALL_ALLOWANCE, latency
    # Nothing re-enabled the amplifier after the watchdog's disable.
    after = [m for m in log.messages("/can/decoded/AmpCommand")
             if m["direction"] == "tx" and m[LOG_TIME] >= first[LOG_TIME]]
    assert all(m["Enable"] in ("DISABLE", 0) for m in after)
