"""sea-hil inspect / recover / plot / export / replay on synthetic logs."""

from __future__ import annotations

import base64
import csv
import json
import os
import re
import uuid
from datetime import datetime
from pathlib import Path
from typing import Any

import can
import cantools
import numpy as np
import pytest
from synthetic_log import write_synthetic_log

from sea_hil.cli import main
from sea_hil.errors import LogError
from sea_hil.log.export import CSV_COLUMNS, export, load_frames
from sea_hil.log.inspect import analyse
from sea_hil.log.plot import STOP_COLOR, figures, plot_log
from sea_hil.log.reader import Log, read_arrays, read_topic
from sea_hil.log.replay import replay_frames
from sea_hil.resources import DBC_PATH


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


# ------------------------------------------------------------------ lockstep logs


@pytest.fixture(scope="module")
def lockstep(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Real lockstep runs: the paper's first pull and release (the 4.5 s release's power spike), and
    a free release that ends in a category 0 stop (the load encoder jumps at 1 s)."""
    d = tmp_path_factory.mktemp("lockstep")
    release = d / "release.mcap"
    assert main(["run", "--lockstep", "--quiet", "--scenario", "paper-pull-release", "--duration", "5",
                 "--log", str(release)]) == 0
    scenario = d / "jump.yaml"
    scenario.write_text("description: free release, then the load encoder jumps\nduration: 2.0\n"
                        "initial_state: {q: 1.5, theta: 0.75}\nfaults:\n"
                        "  - {kind: encoder_jump, node: encoder, encoder: load, counts: 400, at: 1.0, "
                        "duration: 0}\n")
    stop = d / "stop.mcap"
    main(["run", "--lockstep", "--quiet", "--scenario", str(scenario), "--log", str(stop)])
    return {"release": release, "stop": stop}


# --------------------------------------------------------------------------- plot


def test_plot_writes_the_paper_figures(logs, tmp_path: Path) -> None:
    paths = plot_log(logs["clean"], tmp_path)
    assert [p.name for p in paths] == ["clean_positions_torques.png", "clean_energy_power.png",
                                      "clean_impedance.png"]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000
    assert main(["plot", str(logs["off"]), "-o", str(tmp_path)]) == 0
    assert (tmp_path / "off_energy_power.png").exists()


def _drawn(path: Path) -> list[tuple[str, Any]]:
    figs = figures(path)
    for _name, fig in figs:
        fig.canvas.draw()  # the layout as saved (no bbox_inches: the canvas is the PNG)
    return figs


def _close(figs: list[tuple[str, Any]]) -> None:
    import matplotlib.pyplot as plt

    for _name, fig in figs:
        plt.close(fig)


def _stop(path: Path) -> dict[str, Any]:
    """The supervisor's first stop record (a stop reason, not the end of the run)."""
    log = Log(path)
    t0 = log.time_range()[0]  # type: ignore[index]
    rec = next(r for r in log.messages("/safety/supervisor")
               if r["changed"] and r["state"] in ("STOPPING", "SAFE") and r["reason"] != "END_OF_RUN")
    return {**rec, "t_plot": (rec["_log_time_ns"] - t0) / 1e9}


def test_plot_legends_never_cover_the_data(lockstep) -> None:
    """Every legend lies outside its axes; the release's power spike is not under any legend."""
    log = Log(lockstep["release"])
    t0 = log.time_range()[0]  # type: ignore[index]
    energy = log.arrays("/safety/energy")
    k = int(np.nanargmax(energy["P_act"]))
    spike = ((energy["_log_time_ns"][k] - t0) / 1e9, float(energy["P_act"][k]))
    figs = _drawn(lockstep["release"])
    try:
        legends = 0
        for name, fig in figs:
            renderer = fig.canvas.get_renderer()
            for ax in fig.axes:
                legend = ax.get_legend()
                if legend is None:
                    continue
                legends += 1
                box = legend.get_window_extent(renderer)
                assert not box.overlaps(ax.get_window_extent(renderer)), (name, ax.get_ylabel())
                assert fig.bbox.contains(box.x0, box.y0) and fig.bbox.contains(box.x1, box.y1), name
                if name == "energy_power" and ax.get_ylabel().startswith("power"):
                    x, y = ax.transData.transform(spike)
                    assert ax.get_window_extent(renderer).contains(x, y)  # the spike is drawn ...
                    assert not any(other.get_legend().get_window_extent(renderer).contains(x, y)
                                   for other in fig.axes if other.get_legend())  # ... and visible
        assert legends == 6
    finally:
        _close(figs)


def test_plot_state_labels_are_inside_the_figure_and_apart(lockstep, logs) -> None:
    for path in (lockstep["release"], lockstep["stop"], logs["clean"]):
        states = {r["state"] for r in read_topic(path, "/safety/supervisor")}
        figs = _drawn(path)
        try:
            for name, fig in figs:
                renderer = fig.canvas.get_renderer()
                labels = [t for t in fig.axes[0].texts
                          if t.get_gid() in ("sea-hil-transition", "sea-hil-stop")]
                assert {t.get_text().split(":")[0] for t in labels} == states, (path.name, name)
                boxes = [t.get_window_extent(renderer) for t in labels]
                for b in boxes:
                    assert fig.bbox.x0 <= b.x0 and b.x1 <= fig.bbox.x1
                    assert fig.bbox.y0 <= b.y0 and b.y1 <= fig.bbox.y1
                    assert b.y0 >= fig.axes[0].get_window_extent(renderer).y1  # above the data
                for i, a in enumerate(boxes):
                    assert not any(a.overlaps(b) for b in boxes[i + 1:]), (path.name, name)
        finally:
            _close(figs)


@pytest.mark.parametrize("which", ["stop", "clean"])
def test_plot_marks_a_safety_stop_with_its_category_and_reason(lockstep, logs, which) -> None:
    """The cat. 0 stop of a lockstep run (encoder jump) and the cat. 1 stop of the synthetic log."""
    path = lockstep["stop"] if which == "stop" else logs["clean"]
    stop = _stop(path)
    figs = _drawn(path)
    try:
        for name, fig in figs:
            renderer = fig.canvas.get_renderer()
            [label] = [t for t in fig.axes[0].texts if t.get_gid() == "sea-hil-stop"]
            assert stop["reason"] in label.get_text() and f"cat. {stop['stop_category']}" in label.get_text()
            [note] = [t for ax in fig.axes for t in ax.texts if t.get_gid() == "sea-hil-stop-note"]
            assert stop["reason_text"] in note.get_text().replace("\n", " ")
            box = note.get_window_extent(renderer)
            assert fig.bbox.y0 <= box.y0 and box.x1 <= fig.bbox.x1, name  # not cut off the figure
            for ax in fig.axes:  # a solid, red, thick line at the stop in every axis
                xs = [line for line in ax.get_lines()
                      if line.get_color() == STOP_COLOR and line.get_linestyle() == "-"]
                assert any(np.allclose(line.get_xdata(), stop["t_plot"]) and line.get_linewidth() >= 1.5
                           for line in xs), (name, ax.get_ylabel())
    finally:
        _close(figs)


def test_plot_marks_no_stop_on_a_normal_end(lockstep) -> None:
    figs = _drawn(lockstep["release"])
    try:
        for _name, fig in figs:
            assert not [t for ax in fig.axes for t in ax.texts
                        if t.get_gid() in ("sea-hil-stop", "sea-hil-stop-note")]
            assert not [line for ax in fig.axes for line in ax.get_lines() if line.get_color() == STOP_COLOR]
    finally:
        _close(figs)


# ------------------------------------------------------------------------- export

TOLERANCE = {".asc": 1e-5, ".blf": 1e-5, ".log": 1e-6}


@pytest.mark.parametrize("ext", [".asc", ".blf", ".log"])
def test_export_round_trip(logs, tmp_path: Path, ext: str) -> None:
    """python-can's own readers read every frame back: ID, data, DLC, time and direction."""
    out = tmp_path / f"frames{ext}"
    assert main(["export", str(logs["clean"]), str(out)]) == 0
    original = load_frames(logs["clean"])
    back = list(can.LogReader(str(out)))
    assert len(back) == len(original) > 0
    t0, b0 = original[0].timestamp, back[0].timestamp
    for o, b in zip(original, back, strict=True):
        assert (b.arbitration_id, bytes(b.data), b.dlc) == (o.arbitration_id, bytes(o.data), o.dlc)
        assert (b.timestamp - b0) == pytest.approx(o.timestamp - t0, abs=TOLERANCE[ext])
        assert b.is_rx == o.is_rx
    assert {m.is_rx for m in original} == {True, False}
    ts = [m.timestamp for m in original]
    assert ts == sorted(ts)


def _csv_rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        assert tuple(reader.fieldnames or ()) == CSV_COLUMNS
        return list(reader)


def test_export_csv_has_hex_data_and_the_direction(logs, tmp_path: Path) -> None:
    """Each row is one logged frame: the log's own records (base64 there) as hex, with rx/tx."""
    out = tmp_path / "frames.csv"
    assert main(["export", str(logs["clean"]), str(out)]) == 0
    rows = _csv_rows(out)
    logged = [(r["_log_time_ns"], d, r) for d in ("rx", "tx") for r in read_topic(logs["clean"], f"/can/{d}")]
    assert len(rows) == len(logged) > 0
    assert sorted((int(r["id"], 16), bytes.fromhex(r["data"]), r["direction"]) for r in rows) == sorted(
        (rec["id"], base64.b64decode(rec["data"]), d) for _t, d, rec in logged)
    by_key = {(rec["_log_time_ns"], d, rec["id"]): rec for _t, d, rec in logged}
    for row in rows:
        assert re.fullmatch(r"0x[0-9A-F]+", row["id"]) and re.fullmatch(r"([0-9a-f]{2})*", row["data"])
        sec, ns = row["timestamp"].split(".")
        rec = by_key[(int(sec) * 10**9 + int(ns), row["direction"], int(row["id"], 16))]
        assert bytes.fromhex(row["data"]) == base64.b64decode(rec["data"])
        assert int(row["dlc"]) == rec["dlc"] == len(bytes.fromhex(row["data"]))
        assert row["name"] == rec["name"] and row["e2e"] == rec["e2e"]
        assert (row["extended"], row["remote"], row["error"]) == ("0", "0", "0")
    assert {r["direction"] for r in rows} == {"rx", "tx"}
    names = {r["name"] for r in rows if r["direction"] == "tx"}
    assert {"Sync", "AmpCommand", "HeartbeatHost"} <= names  # the host's frames are tx
    assert "EncoderFeedback" in {r["name"] for r in rows if r["direction"] == "rx"}


def _read_export(path: Path) -> list[tuple[int, bytes]]:
    """(id, data) in file order, read by python-can's reader (the csv module for .csv)."""
    if path.suffix == ".csv":
        return [(int(r["id"], 16), bytes.fromhex(r["data"])) for r in _csv_rows(path)]
    return [(m.arbitration_id, bytes(m.data)) for m in can.LogReader(str(path))]


@pytest.mark.parametrize("ext", [".asc", ".blf", ".log", ".csv"])
def test_export_puts_each_reply_after_the_sync_that_caused_it(lockstep, tmp_path: Path, ext: str) -> None:
    """Lockstep: Sync(k) and its replies share one log time; on the bus Sync(k) comes first, then
    EncoderFeedback and AmpStatus with SyncEcho = k mod 256, then the AmpCommand of cycle k."""
    out = tmp_path / f"frames{ext}"
    assert main(["export", str(lockstep["release"]), str(out)]) == 0
    db = cantools.database.load_file(str(DBC_PATH))
    ids = {m.frame_id: m for m in db.messages}
    last_sync = None
    checked = 0
    for fid, data in _read_export(out):
        msg = ids.get(fid)
        if msg is None:
            continue
        sig = msg.decode(data, decode_choices=False)
        if msg.name == "Sync":
            last_sync = int(sig["CycleCounter"])
        elif msg.name == "AmpCommand" and last_sync is None:
            continue  # bring-up: the amplifier is disabled before the first Sync
        elif msg.name in ("EncoderFeedback", "AmpStatus", "AmpCommand"):
            assert last_sync is not None, f"{msg.name} before any Sync"
            assert int(sig["SyncEcho"]) == last_sync % 256, (msg.name, sig["SyncEcho"], last_sync)
            checked += 1
    assert checked > 3 * 900  # every cycle of the 5 s run (3 frames per cycle)


def test_asc_and_blf_start_at_the_log_start(lockstep, tmp_path: Path) -> None:
    """The ASC header date and trigger block, and the BLF start, are the log's own start (its
    first message; a lockstep log's wall-clock start), and frames read back with absolute times
    sit at their log times."""
    log = Log(lockstep["release"])
    start_ns = log.time_range()[0]  # type: ignore[index]
    first = load_frames(log)[0]
    asc, blf = tmp_path / "f.asc", tmp_path / "f.blf"
    assert export(lockstep["release"], asc) > 0 and export(lockstep["release"], blf) > 0
    header = asc.read_text().splitlines()
    date = re.fullmatch(r"date \w+ (.+)", header[0])  # the weekday, then what python-can parses
    trigger = next(re.fullmatch(r"Begin Triggerblock \w+ (.+)", h) for h in header
                   if h.startswith("Begin Triggerblock"))
    assert date is not None and trigger is not None
    for text in (date.group(1), trigger.group(1)):
        parsed = can.io.asc.ASCReader._datetime_to_timestamp(text)  # python-can's own parser (local time)
        assert parsed == pytest.approx(start_ns / 1e9, abs=1e-3), text
    assert datetime.fromtimestamp(start_ns / 1e9).year > 2000
    back = next(iter(can.ASCReader(str(asc), relative_timestamp=False)))
    assert back.timestamp == pytest.approx(first.timestamp, abs=2e-6)
    reader = can.BLFReader(str(blf))
    assert reader.start_timestamp == pytest.approx(start_ns / 1e9, abs=1e-3)
    assert next(iter(reader)).timestamp == pytest.approx(first.timestamp, abs=2e-6)


def test_export_never_writes_over_its_input(logs, tmp_path: Path, capsys) -> None:
    src = tmp_path / "run.log"  # an MCAP named like a can-utils log
    src.write_bytes(logs["clean"].read_bytes())
    before = src.read_bytes()
    assert main(["export", str(src), str(src)]) == 2
    err = capsys.readouterr().err
    assert "log error" in err and err.count(str(src)) == 2
    with pytest.raises(LogError, match="input"):
        export(src, tmp_path / "." / "run.log")
    link = tmp_path / "link.log"
    os.symlink(src, link)
    with pytest.raises(LogError) as exc:
        export(src, link)
    assert str(src) in str(exc.value) and str(link) in str(exc.value)
    assert src.read_bytes() == before


def test_export_refuses_a_directory_as_output(logs, tmp_path: Path, capsys) -> None:
    folder = tmp_path / "frames.asc"
    folder.mkdir()
    assert main(["export", str(logs["clean"]), str(folder)]) == 2
    assert "directory" in capsys.readouterr().err
    with pytest.raises(LogError, match="directory"):
        export(logs["clean"], tmp_path)
    assert list(folder.iterdir()) == []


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
