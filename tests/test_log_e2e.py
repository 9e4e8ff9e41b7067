"""Issue 6: the MCAP log of a lockstep run, checked end to end against independent sources.

One run of the paper's scenario (3 s, lockstep) is logged once (module fixture) while every
frame either side puts on the shared in-process channel is recorded independently (the channel's
delivery is wrapped). The log is then read with the official ``mcap`` reader, validated against the JSON
schemas stored in it, decoded again with cantools straight from the DBC, and inspected with
``sea-hil inspect``.
"""

from __future__ import annotations

import base64
import collections
import hashlib
import json
from pathlib import Path

import cantools
import jsonschema
import pytest
import yaml
from mcap.reader import make_reader

from sea_hil import __version__
from sea_hil.cli import main as sea_hil_main
from sea_hil.config.loading import load_config
from sea_hil.config.model import Config
from sea_hil.host.lockstep import InProcessChannel
from sea_hil.log.contract import value_schema
from sea_hil.session import RunOptions, RunResult, run_session

DBC_FILE = Path(__file__).resolve().parents[1] / "firmware_protocol" / "sea_rig.dbc"
DURATION = 3.0  # s of simulated time
PER_CYCLE_TOPICS = ("/sea/state", "/safety/impedance", "/safety/energy", "/loop/timing")


class LoggedRun:
    def __init__(self, config: Config, result: RunResult, on_bus: list[tuple[int, bytes]]) -> None:
        self.config = config
        self.result = result
        self.on_bus = on_bus
        assert result.log_path is not None
        self.path: Path = result.log_path
        self.topics: dict[str, list[dict]] = collections.defaultdict(list)
        self.log_times: dict[str, list[int]] = collections.defaultdict(list)
        self.schemas: dict[str, tuple[str, str, bytes]] = {}  # topic -> (name, encoding, data)
        with open(self.path, "rb") as f:  # the official reader, not sea-hil's own
            reader = make_reader(f)
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                self.topics[channel.topic].append(json.loads(message.data))
                self.log_times[channel.topic].append(message.log_time)
                assert schema is not None, channel.topic
                self.schemas[channel.topic] = (schema.name, schema.encoding, schema.data)
            f.seek(0)
            self.metadata = {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}
            f.seek(0)
            self.attachments = {a.name: (a.media_type, bytes(a.data))
                                for a in make_reader(f).iter_attachments()}


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> LoggedRun:
    from sea_hil.config.loading import load_scenario

    on_bus: list[tuple[int, bytes]] = []
    original_deliver = InProcessChannel._deliver

    def recording_deliver(self, sender, msg):
        on_bus.append((msg.arbitration_id, bytes(msg.data)))
        return original_deliver(self, sender, msg)

    config = load_config()
    path = tmp_path_factory.mktemp("log-e2e") / "paper.mcap"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(InProcessChannel, "_deliver", recording_deliver)
        result = run_session(config, load_scenario("paper-pull-release"),
                             RunOptions(duration=DURATION, log_path=path))
    assert result.ok and not result.bringup_error, (result.summary.reason, result.bringup_error)
    assert result.dropped_log_records == 0
    return LoggedRun(config, result, on_bus)


def test_every_frame_on_the_bus_is_logged_exactly_once(run: LoggedRun):
    logged = collections.Counter(
        (rec["id"], bytes.fromhex(rec["data_hex"])) for topic in ("/can/rx", "/can/tx")
        for rec in run.topics[topic])
    on_bus = collections.Counter(run.on_bus)
    assert sum(on_bus.values()) > 4 * run.result.summary.cycles, "the bus was really recorded"
    missing = on_bus - logged
    extra = logged - on_bus
    assert not missing, f"{sum(missing.values())} frames on the bus are not in the log: {list(missing)[:5]}"
    assert not extra, f"{sum(extra.values())} logged frames were never on the bus: {list(extra)[:5]}"
    # The post-stop observation (Syncs with torque off after the stop) is on the bus and logged.
    n_post = round(run.config.supervisor.post_stop_observation / run.config.rig.period)
    syncs = [r for r in run.topics["/can/tx"] if r["name"] == "Sync"]
    assert len(syncs) >= run.result.summary.cycles + n_post


def test_raw_and_decoded_frame_fields_agree(run: LoggedRun):
    for topic in ("/can/rx", "/can/tx"):
        for rec in run.topics[topic]:
            data = base64.b64decode(rec["data"])
            assert data.hex() == rec["data_hex"] and rec["dlc"] == len(data) == 8
            assert rec["id_hex"] == f"0x{rec['id']:03X}"


def test_every_message_validates_against_the_schema_stored_for_its_channel(run: LoggedRun):
    assert set(PER_CYCLE_TOPICS) <= set(run.topics)
    for topic, messages in run.topics.items():
        name, encoding, data = run.schemas[topic]
        assert encoding == "jsonschema", topic
        schema = value_schema(json.loads(data))  # fields that say "May be null" accept null
        cls = jsonschema.validators.validator_for(schema)
        cls.check_schema(schema)
        validator = cls(schema)
        for i, obj in enumerate(messages):
            errors = list(validator.iter_errors(obj))
            assert not errors, f"{topic} message {i} vs schema {name}: {errors[0].message}"


def test_per_cycle_topics_have_one_message_per_control_cycle(run: LoggedRun):
    cycles = run.result.summary.cycles
    # the run's cycles, then those of its controlled stop (the load at rest: a few)
    assert round(DURATION / run.config.rig.period) < cycles < round((DURATION + 0.5) / run.config.rig.period)
    for topic in PER_CYCLE_TOPICS:
        assert len(run.topics[topic]) == cycles, topic
    timing_cycles = [r["cycle"] for r in run.topics["/loop/timing"]]
    assert timing_cycles == sorted(set(timing_cycles)), "one record per cycle, in order, no repeats"


def test_decoded_topics_equal_an_independent_cantools_decode_of_the_raw_bytes(run: LoggedRun):
    db = cantools.database.load_file(str(DBC_FILE))
    axis = run.config.rig.bus.axis
    # The k-th raw frame of a DBC message in one direction is the k-th record on its decoded topic.
    raw: dict[tuple[str, str], list[dict]] = collections.defaultdict(list)
    for direction in ("rx", "tx"):
        for rec in run.topics[f"/can/{direction}"]:
            message = db.get_message_by_frame_id(rec["id"] - axis)
            assert rec["name"] == message.name
            raw[(message.name, direction)].append(rec)
    decoded: dict[tuple[str, str], list[dict]] = collections.defaultdict(list)
    for topic, records in run.topics.items():
        if topic.startswith("/can/decoded/"):
            for rec in records:
                decoded[(topic.removeprefix("/can/decoded/"), rec["direction"])].append(rec)
    assert set(decoded) == set(raw)
    assert ("AmpStatus", "rx") in raw and ("EncoderFeedback", "rx") in raw and ("AmpCommand", "tx") in raw
    checked = 0
    for key, frames in raw.items():
        assert len(decoded[key]) == len(frames), key
        message = db.get_message_by_name(key[0])
        for frame, rec in zip(frames, decoded[key], strict=True):
            assert rec["id"] == frame["id"] and rec["e2e"] == frame["e2e"] and rec["axis"] == axis
            signals = message.decode(base64.b64decode(frame["data"]), decode_choices=True, scaling=True)
            for name, value in signals.items():
                if isinstance(value, cantools.database.namedsignalvalue.NamedSignalValue):
                    assert rec[name] == value.name and rec[f"{name}_value"] == value.value, (key, name)
                else:
                    assert rec[name] == pytest.approx(value, abs=1e-9), (key, name)
                checked += 1
    assert checked > 1000


def test_metadata_names_version_dbc_and_rate_and_attaches_dbc_and_config(run: LoggedRun):
    meta = run.metadata["sea-hil"]
    dbc_bytes = DBC_FILE.read_bytes()
    assert meta["version"] == __version__
    assert meta["dbc_sha256"] == hashlib.sha256(dbc_bytes).hexdigest()
    assert float(meta["rate_hz"]) == run.config.rig.control_rate
    assert meta["time_mode"] == "lockstep" and meta["scenario"] == "paper-pull-release"
    assert run.attachments["sea_rig.dbc"][1] == dbc_bytes
    media, config_yaml = run.attachments["config.yaml"]
    assert media == "application/yaml"
    config = yaml.safe_load(config_yaml)
    assert isinstance(config, dict) and config, "the attached config is a YAML mapping"
    stats = run.metadata["sea-hil.log_stats"]
    assert stats["dropped"] == "0"
    assert int(stats["written"]) == sum(len(v) for v in run.topics.values())


def test_sea_hil_inspect_reports_the_log_complete_with_the_supervisor_transitions(run: LoggedRun, capsys):
    rc = sea_hil_main(["inspect", str(run.path)])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "COMPLETE" in out and "INCOMPLETE" not in out and "PROBLEM" not in out, out
    transitions = out.split("supervisor transitions:")[1]
    states = [state for _, state, _, _ in run.result.summary.transitions]
    assert states == ["BRINGUP", "RUNNING", "STOPPING", "SAFE"]
    for state in states[1:]:
        assert f"-> {state}" in transitions, transitions
    assert "END_OF_RUN" in transitions or "end of run" in transitions, transitions
