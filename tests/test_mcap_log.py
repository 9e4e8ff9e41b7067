"""McapLogger: every frame once, schemas valid, decoded = cantools, drops counted, crash recovery."""

from __future__ import annotations

import base64
import json
import os
import signal
import subprocess
import sys
from collections import Counter
from pathlib import Path

import can
import cantools
import jsonschema
import pytest
from mcap.reader import make_reader
from synthetic_log import write_synthetic_log

from sea_hil import __version__
from sea_hil.log.contract import STATS_METADATA, to_jsonable, value_schema
from sea_hil.log.inspect import analyse
from sea_hil.log.reader import Log
from sea_hil.log.recover import recover
from sea_hil.log.writer import McapLogger
from sea_hil.protocol.codec import Codec
from sea_hil.protocol.frames import AmpState
from sea_hil.resources import DBC_PATH

CYCLES = 300
PER_CYCLE = ("/sea/state", "/safety/impedance", "/safety/energy", "/loop/timing", "/sim/truth")


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory):
    return write_synthetic_log(tmp_path_factory.mktemp("log") / "run.mcap", CYCLES, stop_at=250)


def test_file_is_renamed_and_opens_with_the_mcap_reader(run) -> None:
    assert run.path.exists() and not Path(str(run.path) + ".part").exists()
    with open(run.path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == run.logger.written
        n = sum(1 for _ in reader.iter_messages())
    assert n == run.logger.written
    assert run.logger.dropped == 0


def test_every_frame_appears_exactly_once(run) -> None:
    log = Log(run.path)
    logged = Counter()
    for direction in ("rx", "tx"):
        for rec in log.messages(f"/can/{direction}"):
            logged[(direction, rec["id"], base64.b64decode(rec["data"]), rec["_log_time_ns"])] += 1
            assert bytes.fromhex(rec["data_hex"]) == base64.b64decode(rec["data"])
    sent = Counter(run.frames)
    assert logged == sent
    assert max(logged.values()) == 1


def test_per_cycle_topics_have_one_message_per_cycle(run) -> None:
    log = Log(run.path)
    for topic in PER_CYCLE:
        assert len(log.messages(topic)) == CYCLES, topic
    state = log.messages("/sea/state")[7]
    assert set(state) >= {"q", "q_dot", "theta", "theta_dot", "tau", "tau_ref", "tau_m", "current", "q_ref"}
    assert "K" not in state  # projected: the shared ControlOutput only contributes /sea/state fields
    imp = log.messages("/safety/impedance")[7]
    assert set(imp) >= {"K", "D", "K_nominal", "D_bar", "energy_limited", "power_limited", "mode"}
    energy = log.messages("/safety/energy")
    assert set(energy[7]) >= {"E_p", "V", "P_act", "P_con", "E_act", "E_con", "behaviour"}
    assert energy[5]["energy_max"] is None and energy[6]["energy_max"] == 0.25  # NaN -> null
    timing = log.messages("/loop/timing")[7]
    assert set(timing) >= {"scheduled", "lateness", "feedback_arrival", "compute", "send", "overrun",
                           "missed_feedback"}


def test_all_messages_validate_against_their_schemas(run) -> None:
    with open(run.path, "rb") as f:
        reader = make_reader(f)
        validators: dict[int, jsonschema.protocols.Validator] = {}
        seen_topics = set()
        for schema, channel, message in reader.iter_messages():
            assert schema is not None and schema.encoding == "jsonschema"
            assert channel.message_encoding == "json"
            if schema.id not in validators:
                body = value_schema(json.loads(schema.data))  # "May be null" fields accept null
                cls = jsonschema.validators.validator_for(body, default=jsonschema.Draft202012Validator)
                cls.check_schema(body)
                validators[schema.id] = cls(body)
            validators[schema.id].validate(json.loads(message.data))
            seen_topics.add(channel.topic)
    assert {"/can/rx", "/can/tx", "/log", "/safety/supervisor", *PER_CYCLE} <= seen_topics


def test_log_is_foxglove_log(run) -> None:
    with open(run.path, "rb") as f:
        reader = make_reader(f)
        for schema, _ch, message in reader.iter_messages(topics=["/log"]):
            assert schema.name == "foxglove.Log"
            obj = json.loads(message.data)
            assert set(obj) == {"timestamp", "level", "message", "name", "file", "line"}
            assert obj["level"] in (1, 2, 3, 4, 5)
            assert obj["timestamp"]["sec"] * 10**9 + obj["timestamp"]["nsec"] == message.log_time


def test_decoded_topics_equal_an_independent_cantools_decode(run) -> None:
    db = cantools.database.load_file(str(DBC_PATH))
    log = Log(run.path)
    expected: dict[str, list[dict]] = {}
    for direction in ("rx", "tx"):
        for rec in log.messages(f"/can/{direction}"):
            m = db.get_message_by_frame_id(rec["id"])
            sig = m.decode(base64.b64decode(rec["data"]), decode_choices=True)
            expected.setdefault(m.name, []).append(
                {k: (str(v) if isinstance(v, cantools.database.namedsignalvalue.NamedSignalValue) else v)
                 for k, v in sig.items()})
    for name, exp in expected.items():
        got = log.messages(f"/can/decoded/{name}")
        assert len(got) == len(exp), name
        for g, e in zip(got, exp, strict=True):
            assert {k: g[k] for k in e} == pytest.approx(e)
            units = {s.name: s.unit for s in db.get_message_by_name(name).signals if s.unit}
            assert g.get("units", {}) == units
    assert log.messages("/can/decoded/AmpStatus")[0]["State"] == "ENABLED"
    assert log.messages("/can/decoded/AmpStatus")[0]["e2e"] == "ok"


def test_metadata_and_attachments(run) -> None:
    log = Log(run.path)
    meta = log.metadata["sea-hil"]
    assert meta["version"] == __version__
    assert meta["dbc_sha256"] == Codec().sha256
    assert meta["interface"] == "virtual" and meta["rate_hz"] == "200"
    assert "git_revision" in meta
    assert log.metadata[STATS_METADATA]["dropped"] == "0"
    names = {a.name: a for a in log.scan.attachments}
    assert names["sea_rig.dbc"].data == DBC_PATH.read_bytes()
    assert names["config.yaml"].media_type == "application/yaml"


def test_queue_overflow_drops_are_counted_and_reported(tmp_path: Path) -> None:
    lg = McapLogger(tmp_path / "small.mcap", queue_size=10)
    # not started yet: nothing drains, so the queue fills deterministically
    results = [lg.log("/sea/state", i, {"q": float(i)}) for i in range(100)]
    assert results.count(True) == 10 and results.count(False) == 90
    assert lg.log_frame("rx", can.Message(arbitration_id=1, data=b"\0" * 8), 100) is False
    assert lg.event(101, "INFO", "also dropped") is False
    assert lg.dropped == 92
    path = lg.close()
    log = Log(path)
    assert len(log.messages("/sea/state")) == 10
    stats = log.stats
    assert stats is not None and stats["dropped"] == "92"
    assert json.loads(stats["dropped_by_topic"]) == {"/sea/state": 90, "/can/rx": 1, "/log": 1}
    warnings = [e for e in log.messages("/log") if e["level"] == 3]
    assert warnings and "92" in warnings[0]["message"]
    rep = analyse(path)
    assert not rep.complete and any("dropped 92" in p for p in rep.problems)


def test_close_is_idempotent_and_bad_records_do_not_stop_the_log(tmp_path: Path) -> None:
    lg = McapLogger(tmp_path / "x.mcap")
    lg.start()
    assert lg.log("/sea/state", 1, object()) is True  # not a dict/dataclass: reported, not fatal
    lg.log("/sea/state", 2, {"q": float("inf"), "arr": [1.0, float("nan")]})
    lg.log("/custom/topic", 3, {"anything": "goes"})
    p1 = lg.close()
    assert lg.close() == p1
    log = Log(p1)
    assert log.messages("/sea/state")[0]["q"] is None
    assert log.messages("/sea/state")[0]["arr"] == [1.0, None]
    assert log.messages("/custom/topic")[0]["anything"] == "goes"
    assert any("not logged" in e["message"] for e in log.messages("/log"))


def test_to_jsonable_enums_and_nonfinite() -> None:
    assert to_jsonable(AmpState.ENABLED) == "ENABLED"
    assert to_jsonable({"a": float("-inf"), "b": (1, 2)}) == {"a": None, "b": [1, 2]}


CHILD = r"""
import sys, time
from pathlib import Path
from sea_hil.log.writer import McapLogger
lg = McapLogger(Path(sys.argv[1]), flush_interval=0.05)
lg.start()
seq, reported, deadline = 0, -1, time.monotonic() + 20
while time.monotonic() < deadline:
    for _ in range(50):
        lg.log("/seq", 1_000_000 * seq, {"seq": seq})
        seq += 1
    if lg.flushed != reported:
        reported = lg.flushed
        print(reported, seq, flush=True)
    time.sleep(0.001)
"""


@pytest.mark.slow
def test_kill_9_then_recover_returns_everything_up_to_the_last_flushed_chunk(tmp_path: Path) -> None:
    path = tmp_path / "crash.mcap"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(path)], stdout=subprocess.PIPE, text=True,
                             env=env)
    flushed = enqueued = 0
    flushes = 0
    try:
        assert child.stdout is not None
        for line in child.stdout:
            flushed, enqueued = map(int, line.split())
            flushes += 1
            if flushes >= 4 and flushed > 0:
                break
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=10)
    assert flushes >= 4 and flushed > 0, "child never flushed"
    part = Path(str(path) + ".part")
    assert part.exists() and not path.exists()

    rep = analyse(part)  # inspect copes with the crashed file
    assert not rep.complete and not rep.file_complete

    result = recover(part)
    assert result.output == path and not result.source_complete
    log = Log(path)
    assert log.complete
    seqs = [m["seq"] for m in log.messages("/seq")]
    assert seqs == list(range(len(seqs)))  # a prefix, no holes
    assert len(seqs) >= flushed  # everything flushed before the kill survived
    assert log.recovery is not None and log.recovery["messages"] == str(len(seqs))
    assert {a.name for a in log.scan.attachments} == {"sea_rig.dbc"}
    assert "sea-hil" in log.metadata
    with open(path, "rb") as f:
        assert sum(1 for _ in make_reader(f).iter_messages()) == len(seqs)
    print(f"kill -9: {len(seqs)} of {enqueued}+ enqueued messages recovered (last flush report: {flushed})")


def test_recover_refuses_to_overwrite(tmp_path: Path) -> None:
    run = write_synthetic_log(tmp_path / "r.mcap", 20)
    from sea_hil.errors import LogError

    taken = tmp_path / "taken.mcap"
    taken.write_bytes(b"keep me")
    with pytest.raises(LogError, match="exists"):
        recover(run.path, taken)
    assert taken.read_bytes() == b"keep me"
    out = recover(run.path, tmp_path / "copy.mcap")
    assert out.source_complete and out.messages == run.logger.written

