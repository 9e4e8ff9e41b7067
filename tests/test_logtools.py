"""sea-hil inspect / recover / plot / export / replay on synthetic logs."""

from __future__ import annotations

import base64
import json
import uuid
from pathlib import Path

import can
import numpy as np
import pytest
from synthetic_log import write_synthetic_log

from sea_hil.cli import main
from sea_hil.log.export import load_frames
from sea_hil.log.inspect import analyse
from sea_hil.log.plot import plot_log
from sea_hil.log.reader import read_arrays, read_topic
from sea_hil.log.replay import replay_frames


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("logs")
    return {
        "clean": write_synthetic_log(d / "clean.mcap", 300, stop_at=250).path,
        "gap": write_synthetic_log(d / "gap.mcap", 300, drop_rx_cycles={100, 101}).path,
        "explained": write_synthetic_log(d / "explained.mcap", 300, drop_rx_cycles={100, 101},
                                         explain_drops=True).path,
        "off": write_synthetic_log(d / "off.mcap", 200, modulation=False).path,
    }


# ------------------------------------------------------------------------- inspect


def test_inspect_clean_log(logs, capsys) -> None:
    assert main(["inspect", str(logs["clean"])]) == 0
    out = capsys.readouterr().out
    assert "COMPLETE" in out and "EncoderFeedback" in out and "RUN -> STOPPING" in out
    rep = analyse(logs["clean"])
    assert rep.complete and rep.counter_gaps == [] and rep.e2e_failures == {}
    rates = {f["name"]: f["rate_hz"] for f in rep.frames}
    assert rates["Sync"] == pytest.approx(200.0) and rates["HeartbeatHost"] == pytest.approx(10.0)
    stop = rep.transitions[-1]
    assert stop["to"] == "STOPPING" and stop["stop_category"] == 1 and stop["reason"] == "ENERGY_LIMIT"
    assert rep.peaks["E_p"] > 0 and rep.peaks["abs_tau"] > 0 and "true_P_act" in rep.peaks


def test_inspect_json(logs, capsys) -> None:
    assert main(["inspect", "--json", str(logs["clean"])]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["complete"] is True and data["topics"]["/sea/state"] == 300


def test_inspect_flags_an_unexplained_counter_gap(logs) -> None:
    rep = analyse(logs["gap"])
    assert not rep.complete
    [gap] = rep.counter_gaps
    assert gap.name == "EncoderFeedback" and gap.missing == 2 and gap.explained_by is None
    assert rep.missed_feedback == 2
    assert main(["inspect", str(logs["gap"])]) == 1


def test_inspect_accepts_a_gap_the_log_explains(logs) -> None:
    rep = analyse(logs["explained"])
    assert rep.complete, rep.problems
    assert "fault injection" in (rep.counter_gaps[0].explained_by or "")


def test_inspect_and_recover_on_a_truncated_file(tmp_path: Path, logs) -> None:
    data = logs["clean"].read_bytes()
    part = tmp_path / "cut.mcap.part"
    part.write_bytes(data[: len(data) // 2])
    assert main(["inspect", str(part)]) == 1
    assert main(["recover", str(part)]) == 0
    out = tmp_path / "cut.mcap"
    rep = analyse(out)
    assert rep.file_complete and not rep.complete  # readable, but says it was recovered
    assert main(["recover", str(part)]) == 2  # output exists: not overwritten
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file at all")
    assert main(["inspect", str(bad)]) == 2


# ------------------------------------------------------------------------ readers


def test_read_topic_and_arrays(logs) -> None:
    recs = read_topic(logs["clean"], "/safety/energy")
    assert len(recs) == 300 and "_log_time_ns" in recs[0]
    arr = read_arrays(logs["clean"], "/safety/energy")
    assert arr["E_p"].shape == (300,) and np.isnan(arr["energy_max"][5]) and arr["energy_max"][6] == 0.25
    assert arr["_log_time_ns"].dtype == np.int64


# --------------------------------------------------------------------------- plot


def test_plot_writes_the_paper_figures(logs, tmp_path: Path) -> None:
    paths = plot_log(logs["clean"], tmp_path)
    assert [p.name for p in paths] == ["clean_positions_torques.png", "clean_energy_power.png",
                                      "clean_impedance.png"]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000
    assert main(["plot", str(logs["off"]), "-o", str(tmp_path)]) == 0
    assert (tmp_path / "off_energy_power.png").exists()


# ------------------------------------------------------------------------- export

TOLERANCE = {".asc": 1e-5, ".blf": 1e-5, ".log": 1e-6, ".csv": 1e-6}


@pytest.mark.parametrize("ext", [".asc", ".blf", ".log", ".csv"])
def test_export_round_trip(logs, tmp_path: Path, ext: str) -> None:
    out = tmp_path / f"frames{ext}"
    assert main(["export", str(logs["clean"]), str(out)]) == 0
    original = load_frames(logs["clean"])
    back = list(can.LogReader(str(out)))
    assert len(back) == len(original) > 0
    t0, b0 = original[0].timestamp, back[0].timestamp
    for o, b in zip(original, back, strict=True):
        assert (b.arbitration_id, bytes(b.data), b.dlc) == (o.arbitration_id, bytes(o.data), o.dlc)
        assert (b.timestamp - b0) == pytest.approx(o.timestamp - t0, abs=TOLERANCE[ext])
        if ext in (".asc", ".blf"):
            assert b.is_rx == o.is_rx
    assert {m.is_rx for m in original} == {True, False}
    ts = [m.timestamp for m in original]
    assert ts == sorted(ts)


def test_export_rejects_unknown_extension(logs, tmp_path: Path) -> None:
    assert main(["export", str(logs["clean"]), str(tmp_path / "x.txt")]) == 2


# ------------------------------------------------------------------------- replay


def test_replay_refuses_a_real_bus_without_the_flag(logs, capsys) -> None:
    assert main(["replay", str(logs["clean"]), "--bus", "socketcan:can0"]) == 2
    assert "--i-understand-this-moves-hardware" in capsys.readouterr().err


def test_replay_refuses_host_frames_without_the_flag(logs, capsys) -> None:
    ch = f"replay-{uuid.uuid4().hex[:8]}"
    assert main(["replay", str(logs["clean"]), "--bus", f"virtual:{ch}", "--include-host-frames"]) == 2
    assert "moves-hardware" in capsys.readouterr().err
    assert main(["replay", str(logs["clean"]), "--bus", "nocolon"]) == 2


def test_replay_onto_a_virtual_bus_delivers_the_rig_frames_in_order(logs) -> None:
    ch = f"replay-{uuid.uuid4().hex[:8]}"
    with can.Bus(interface="virtual", channel=ch) as rx:
        assert main(["replay", str(logs["clean"]), "--bus", f"virtual:{ch}", "--speed", "0"]) == 0
        got = []
        while (m := rx.recv(timeout=0)) is not None:
            got.append((m.arbitration_id, bytes(m.data)))
    expected = [(r["id"], base64.b64decode(r["data"])) for r in read_topic(logs["clean"], "/can/rx")]
    assert got == expected and len(got) > 0


def test_replay_keeps_recorded_timing_with_a_fake_clock(logs) -> None:
    frames = load_frames(logs["clean"], tx=False)[:50]
    now = [0.0]
    waits: list[float] = []

    def sleep(dt: float) -> None:
        waits.append(dt)
        now[0] += dt

    class Sink:
        def __init__(self) -> None:
            self.sent: list[can.Message] = []

        def send(self, m: can.Message) -> None:
            self.sent.append(m)

    sink = Sink()
    assert replay_frames(frames, sink, speed=2.0, sleep=sleep, clock=lambda: now[0]) == 50  # type: ignore[arg-type]
    assert now[0] == pytest.approx((frames[-1].timestamp - frames[0].timestamp) / 2.0)
    assert len(sink.sent) == 50
