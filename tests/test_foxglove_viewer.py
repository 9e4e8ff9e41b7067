"""Logs and layout as the Foxglove/Lichtblick viewer reads them (issue 10).

The viewer's rules are ported in :mod:`sea_hil.log.viewer_rules` from Lichtblick's
``packages/mcap-support/src/parseJsonSchema.ts`` / ``parseChannel.ts`` (JSON schemas) and
``packages/message-path/src/grammar.ne`` (message paths).  The first tests pin the port to the
parser's behaviour (including the alert a user saw: ``Unsupported type ["number","null"] for t``);
the rest apply it to every schema sea-hil can write, to a fresh log, and to the shipped layout.
"""

from __future__ import annotations

import json
import re
import time
from pathlib import Path

import cantools
import pytest
from mcap.reader import make_reader

from sea_hil.config.loading import load_config, load_scenario
from sea_hil.log.contract import PERMISSIVE, TOPICS, decoded_topic_spec, nullable
from sea_hil.log.viewer_rules import (
    PLOTTABLE_TYPES,
    ViewerRuleError,
    channel_error,
    field_kind,
    field_schema,
    parse_message_path,
    schema_error,
)
from sea_hil.resources import DBC_PATH
from sea_hil.session import RunOptions, run_session

ROOT = Path(__file__).resolve().parents[1]
LAYOUT = ROOT / "configs" / "foxglove" / "sea-hil.json"
DOC = ROOT / "docs" / "foxglove.md"


# ------------------------------------------------------------------- the port of the parser


def _obj(**props: dict) -> dict:
    return {"type": "object", "properties": props}


@pytest.mark.parametrize(("schema", "error"), [
    (_obj(t={"type": ["number", "null"]}), 'Unsupported type ["number","null"] for t'),
    (_obj(code={"type": ["string", "integer", "null"]}),
     'Unsupported type ["string","integer","null"] for code'),
    (_obj(x={"type": "null"}), 'Unsupported type "null" for x'),
    (_obj(x={"description": "no type"}), "Unsupported type undefined for x"),
    (_obj(a=_obj(b={"type": ["number", "null"]})), 'Unsupported type ["number","null"] for a.b'),
    (_obj(u={"type": "object", "additionalProperties": {"type": "string"}}), "Cannot convert undefined"),
    (_obj(e={"oneOf": [{"const": 1}, {"const": "two"}]}),
     "Unsupported type for e: oneOf alternatives must have number values"),
    (_obj(d={"type": "string", "contentEncoding": "base16"}), 'Unsupported contentEncoding "base16" in d'),
    (_obj(a={"type": "array", "items": {"type": ["number", "null"]}}),
     'Unsupported type ["number","null"] for array item a'),
    (_obj(a={"type": "array", "items": {"type": "string", "contentEncoding": "base64"}}),
     'Unsupported contentEncoding "base64" for array item a'),
    ({"type": "array", "items": {"type": "number"}},
     'Expected "type": "object" for schema <schema>, got "array"'),
])
def test_the_port_refuses_what_the_viewer_refuses(schema: dict, error: str) -> None:
    got = schema_error(schema)
    assert got is not None and got.startswith(error), got


def test_the_port_accepts_what_the_viewer_accepts() -> None:
    schema = _obj(
        b={"type": "boolean"}, s={"type": "string"}, raw={"type": "string", "contentEncoding": "base64"},
        n={"type": "number"}, i={"type": "integer"}, o=_obj(x={"type": "number"}), empty=_obj(),
        level={"oneOf": [{"title": "INFO", "const": 2}, {"title": "ERROR", "const": 4}]},
        arr={"type": "array", "items": {"type": "number"}},
        objs={"type": "array", "items": _obj(v={"type": "integer"})})
    assert schema_error(schema) is None
    assert channel_error("json", "jsonschema", b"") is None  # an empty schema: any JSON
    assert "expected jsonschema" in str(channel_error("json", "protobuf", b"{}"))


@pytest.mark.parametrize(("path", "topic", "fields"), [
    ("/sea/state.q", "/sea/state", ("q",)),
    ("/can/decoded/AmpStatus.State", "/can/decoded/AmpStatus", ("State",)),
    ("/log", "/log", ()),
    ("/a/b.arr[0].x", "/a/b", ("arr", "x")),
    ("/a.items[1:3]{id==2}.v", "/a", ("items", "v")),
    ("/a.x.@derivative", "/a", ("x",)),
])
def test_message_paths_parse_as_the_grammar_says(path: str, topic: str, fields: tuple) -> None:
    parsed = parse_message_path(path)
    assert (parsed.topic, parsed.fields) == (topic, fields)


@pytest.mark.parametrize("path", ["sea/state.q", "/sea/state.q r", "/a.b[x]", "/a..b"])
def test_message_paths_the_grammar_rejects(path: str) -> None:
    with pytest.raises(ViewerRuleError):
        parse_message_path(path)


# ----------------------------------------------------------------- every schema sea-hil writes


def _every_spec():
    db = cantools.database.load_file(str(DBC_PATH))
    specs = [(topic, spec) for topic, spec in TOPICS.items()] + [("<other topics>", PERMISSIVE)]
    specs += [(f"/can/decoded/{m.name}", decoded_topic_spec(m)) for m in db.messages]
    return specs


@pytest.mark.parametrize(("topic", "spec"), _every_spec(), ids=lambda v: v if isinstance(v, str) else "")
def test_every_schema_the_logger_can_write_is_accepted_by_the_viewer(topic, spec) -> None:
    assert schema_error(spec.schema, spec.schema_name) is None
    assert channel_error("json", "jsonschema", json.dumps(spec.schema).encode()) is None
    # "may be null" lives in the description, never in the type
    for name, field in spec.schema["properties"].items():
        kind = field.get("type")
        assert kind is None or isinstance(kind, str), (topic, name, kind)


def test_value_table_signals_are_strings_and_reason_code_an_integer() -> None:
    db = cantools.database.load_file(str(DBC_PATH))
    for m in db.messages:
        props = decoded_topic_spec(m).schema["properties"]
        for sig in m.signals:
            if sig.choices:
                assert props[sig.name]["type"] == "string"
                assert props[f"{sig.name}_value"]["type"] == "number"
    assert TOPICS["/safety/supervisor"].schema["properties"]["reason_code"]["type"] == "integer"


# ------------------------------------------------------------------------------ a fresh log


@pytest.fixture(scope="module")
def fresh_logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Short lockstep runs with modulation on and off (off writes null energy/power limits)."""
    out = {}
    for modulation in ("on", "off"):
        config = load_config(overrides=[f"controller.safety.modulation={modulation}"])
        path = tmp_path_factory.mktemp("fox") / f"{modulation}.mcap"
        result = run_session(config, load_scenario("paper-pull-release"),
                             RunOptions(duration=1.0, log_path=path))
        assert result.log_path is not None
        out[modulation] = result.log_path
    return out


def _channels(path: Path):
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    for channel in summary.channels.values():
        yield channel, summary.schemas[channel.schema_id]


def test_the_viewer_accepts_every_channel_of_a_fresh_log(fresh_logs: dict[str, Path]) -> None:
    for path in fresh_logs.values():
        channels = list(_channels(path))
        assert len(channels) >= 18
        dropped = {c.topic: channel_error(c.message_encoding, s.encoding, s.data) for c, s in channels}
        assert not {t: e for t, e in dropped.items() if e}, dropped


def test_nulls_appear_only_in_fields_that_say_they_may_be_null(fresh_logs: dict[str, Path]) -> None:
    seen_null = set()
    for path in fresh_logs.values():
        schemas = {c.id: json.loads(s.data) for c, s in _channels(path)}
        with open(path, "rb") as f:
            for _schema, channel, message in make_reader(f).iter_messages():
                props = schemas[channel.id]["properties"]
                for name, value in json.loads(message.data).items():
                    if value is None:
                        assert name in props and nullable(props[name]), (channel.topic, name)
                        seen_null.add((channel.topic, name))
    assert ("/safety/energy", "energy_max") in seen_null  # modulation off: no limit in force


def test_a_lockstep_log_sits_at_the_runs_wall_clock_start(fresh_logs: dict[str, Path]) -> None:
    with open(fresh_logs["on"], "rb") as f:
        stats = make_reader(f).get_summary().statistics  # type: ignore[union-attr]
    now = time.time_ns()
    assert now - 3600e9 < stats.message_start_time <= now  # not 1970-01-01
    with open(fresh_logs["on"], "rb") as f:
        for _s, _channel, message in make_reader(f).iter_messages(topics=["/can/tx"]):
            assert abs(message.publish_time - message.log_time) < 5e6  # frame time on the same line
            break


def test_a_fixed_log_epoch_makes_lockstep_logs_bit_identical(tmp_path: Path) -> None:
    config = load_config()
    files = []
    for i in range(2):
        result = run_session(config, load_scenario("free-release"),
                             RunOptions(duration=1.5, log_path=tmp_path / f"{i}.mcap", log_epoch=1.7e9))
        assert result.log_path is not None
        files.append(result.log_path.read_bytes())
    assert files[0] == files[1]
    with open(tmp_path / "0.mcap", "rb") as f:
        assert make_reader(f).get_summary().statistics.message_start_time >= 1.7e18  # type: ignore[union-attr]


# ------------------------------------------------------------------------------- the layout


def _leaves(node) -> list[str]:
    return [node] if isinstance(node, str) else _leaves(node["first"]) + _leaves(node["second"])


def test_the_layout_imports_as_the_viewer_validates_it() -> None:
    layout = json.loads(LAYOUT.read_text(encoding="utf-8"))
    # validateLayoutData: these keys with these kinds
    assert isinstance(layout["configById"], dict) and isinstance(layout["globalVariables"], dict)
    assert isinstance(layout["playbackConfig"]["speed"], int | float)
    assert sorted(_leaves(layout["layout"])) == sorted(layout["configById"])
    for pid, cfg in layout["configById"].items():
        # the viewers read the title from these keys; "title" alone shows the panel's type name
        title = cfg.get("foxglovePanelTitle")
        assert title and cfg.get("lichtblickPanelTitle") == title, pid
        if cfg.get("showLegend"):
            assert cfg.get("legendDisplay") != "floating", f"{pid}: a floating legend covers the plot"


def test_every_layout_path_names_a_logged_topic_and_a_field_of_its_schema(fresh_logs) -> None:
    layout = json.loads(LAYOUT.read_text(encoding="utf-8"))
    schemas = {c.topic: json.loads(s.data) for c, s in _channels(fresh_logs["on"])}
    kinds = {pid.split("!")[0] for pid in layout["configById"]}
    assert {"Plot", "StateTransitions", "RosOut", "RawMessages"} <= kinds
    checked = 0
    for pid, cfg in layout["configById"].items():
        panel = pid.split("!")[0]
        paths = [p["value"] for p in cfg.get("paths", [])]
        paths += [cfg[key] for key in ("topicPath", "topicToRender") if key in cfg]
        for text in paths:
            path = parse_message_path(text)
            assert path.topic in schemas, f"{pid}: {text}: topic not in a fresh log"
            if path.fields:
                field = field_schema(schemas[path.topic], path.fields)
                assert field is not None, f"{pid}: {text}: no such field in the schema"
                if panel == "Plot":
                    assert field_kind(field) in PLOTTABLE_TYPES, f"{pid}: {text}: not numeric"
            checked += 1
    assert checked >= 30


# ------------------------------------------------------------------------------ the docs


def _doc_rows() -> dict[str, set[str]]:
    """docs/foxglove.md's contract table: topic cell -> the field names it lists."""
    rows: dict[str, set[str]] = {}
    in_table = False
    for line in DOC.read_text(encoding="utf-8").splitlines():
        if line.startswith("| topic | schema | fields |"):
            in_table = True
            continue
        if in_table and not line.startswith("|"):
            break
        if in_table and not line.startswith("|---"):
            topic_cell, _schema, fields = (c.strip() for c in line.strip("|").split("|")[:3])
            names = {m.group(1) for m in re.finditer(r"`([A-Za-z_][A-Za-z0-9_]*)", fields)}
            for topic in re.findall(r"`([^`]+)`", topic_cell):
                rows[topic] = names
    return rows


def test_the_documented_field_tables_match_the_schemas() -> None:
    rows = _doc_rows()
    for topic, spec in TOPICS.items():
        assert topic in rows, f"docs/foxglove.md has no row for {topic}"
        assert rows[topic] == set(spec.schema["properties"]), topic
    decoded = rows["/can/decoded/<DbcName>"]
    db = cantools.database.load_file(str(DBC_PATH))
    fixed = set(decoded_topic_spec(db.get_message_by_name("AmpStatus")).schema["properties"])
    fixed -= {s.name for s in db.get_message_by_name("AmpStatus").signals}
    fixed -= {f"{s.name}_value" for s in db.get_message_by_name("AmpStatus").signals}
    assert fixed <= decoded, fixed - decoded
