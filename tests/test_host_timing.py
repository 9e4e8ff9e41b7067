"""The loop's timing against the range its stability was verified for (HOST_TIMING), in lockstep.

``check-config`` proves the closed loop stable for sample-to-command latencies up to
``rig.bus.command_latency``; the supervisor stops a run whose measured latency leaves that range
(``supervisor.host_timing_cycles`` of the last twice as many cycles) with a controlled stop of its
own reason.  Lockstep runs inject the latency exactly (``open_rig(command_delay=...)``: the rig
applies each command that long after its sample, and the host measures it so).
"""

from __future__ import annotations

from pathlib import Path

import sea_hil
from sea_hil.config.loading import load_config
from sea_hil.log.reader import Log
from sea_hil.rig.plant import Truth


def run(command_delay: float, log: Path | None = None) -> tuple[sea_hil.Summary, list[Truth]]:
    truth: list[Truth] = []
    with sea_hil.open_rig(scenario="paper-pull-release", command_delay=command_delay, log=log,
                          on_truth=truth.append) as rig:
        summary = rig.run(lambda state, t: None, duration=2.0)
    return summary, truth


def test_a_run_at_the_edge_of_the_verified_latency_runs_to_its_end():
    verified = load_config().rig.bus.command_latency
    summary, _ = run(verified)
    assert summary.ended == "END_OF_RUN", summary.reason_text


def test_a_latency_beyond_the_verified_range_stops_the_run_before_anything_moves(tmp_path: Path):
    config = load_config()
    verified, n = config.rig.bus.command_latency, config.supervisor.host_timing_cycles
    summary, truth = run(1.6 * verified, tmp_path / "late.mcap")
    assert summary.ended == "HOST_TIMING" and summary.stop_category == 1, summary.reason_text
    assert f"{1.6 * verified * 1e3:.2f} ms" in summary.reason_text
    assert f"rig.bus.command_latency {verified * 1e3:.2f} ms" in summary.reason_text
    # stopped host_timing_cycles cycles after the first command's latency was measured (the second
    # cycle), then the controlled stop
    assert summary.cycles - summary.stop_cycles <= n + 1
    assert max(abs(tr.P_act) for tr in truth) < 1e-3  # the load never moved
    log = Log(tmp_path / "late.mcap")
    final = log.messages("/safety/supervisor")[-1]
    assert final["state"] == "SAFE" and final["reason"] == "HOST_TIMING"
