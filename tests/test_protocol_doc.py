"""firmware_protocol/PROTOCOL.md cannot go stale: its tables and example bytes are re-derived here."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from sea_hil.config.loading import load_config
from sea_hil.protocol.codec import Codec
from sea_hil.protocol.examples import example_cycle
from sea_hil.protocol.frames import Payload, Received
from sea_hil.protocol.units import EncoderScale
from sea_hil.resources import DBC_PATH

DOC = DBC_PATH.parent / "PROTOCOL.md"
CODEC = Codec()


def table(name: str) -> list[list[str]]:
    """Body rows of the table between ``<!-- name:begin -->`` and ``<!-- name:end -->``."""
    text = DOC.read_text(encoding="utf-8")
    match = re.search(rf"<!-- {name}:begin -->\n(.*?)<!-- {name}:end -->", text, re.DOTALL)
    assert match, f"{DOC.name}: section {name} missing"
    rows = [[c.strip() for c in line.strip().strip("|").split("|")]
            for line in match.group(1).splitlines() if line.startswith("|")]
    return rows[2:]  # header and separator


def examples() -> dict[str, Payload]:
    return dict(example_cycle(CODEC, EncoderScale.from_rig(load_config().rig)))


def hex_bytes(cell: str) -> bytes:
    return bytes.fromhex(cell.strip("`"))


def check_row(row: list[str]) -> None:
    label, axis, counter, fid, data = row[:5]
    msg = Codec(axis=int(axis)).encode(examples()[label], int(counter))
    assert fid == f"0x{msg.arbitration_id:03X}", f"{label}: ID"
    assert hex_bytes(data) == bytes(msg.data), (
        f"{label} (axis {axis}, counter {counter}): doc {data}, encoder gives "
        f"{msg.data.hex(' ').upper()} -- update PROTOCOL.md from `sea-hil frames`")
    assert isinstance(Codec(axis=int(axis)).decode(msg), Received)


def test_cycle_examples_are_exactly_sea_hil_frames() -> None:
    rows = table("examples:cycle")
    assert [r[0] for r in rows] == list(examples()), "one row per example_cycle frame, in order"
    for row in rows:
        assert (row[1], row[2]) == ("0", "0"), "sea-hil frames uses axis 0 and counter 0"
        check_row(row)


@pytest.mark.parametrize("row", table("examples:e2e"), ids=lambda r: f"{r[0]}-{r[1]}-{r[2]}")
def test_e2e_examples_re_encode(row: list[str]) -> None:
    check_row(row)


@pytest.mark.parametrize("row", table("crc"), ids=lambda r: r[0])
def test_worked_crc(row: list[str]) -> None:
    label, crc_input, crc = row
    msg = CODEC.encode(examples()[label], 0)
    assert hex_bytes(crc_input) == msg.arbitration_id.to_bytes(2, "little") + bytes(msg.data[1:])
    assert int(crc, 16) == msg.data[0]


def test_frame_table_matches_dbc() -> None:
    rows = {r[0]: r for r in table("frames")}
    assert set(rows) == {m.name for m in CODEC.db.messages}
    for m in CODEC.db.messages:
        _, fid, senders, receivers, rate, _purpose = rows[m.name]
        assert fid == f"0x{m.frame_id:03X}", m.name
        assert {s.strip() for s in senders.split(",")} == set(m.senders), m.name
        assert {s.strip() for s in receivers.split(",")} == set(m.receivers), m.name
        if m.cycle_time:
            assert rate == f"{m.cycle_time} ms", m.name


def test_signal_table_matches_dbc() -> None:
    documented = {(r[0], r[1]): r for r in table("signals")}
    expected = set()
    for m in CODEC.db.messages:
        frame = next((f"{group}*" for group in ("Heartbeat", "Emergency") if m.name.startswith(group)),
                     m.name)
        for s in m.signals:
            if s.name in ("CRC", "AliveCounter"):
                assert (s.start, s.length) == ((0, 8) if s.name == "CRC" else (8, 4)), f"{m.name}.{s.name}"
                continue
            expected.add((frame, s.name))
            assert (frame, s.name) in documented, f"{frame}.{s.name} missing from PROTOCOL.md"
            _, _, bits, typ, scale, unit, _range = documented[(frame, s.name)]
            assert bits == f"{s.start}..{s.start + s.length - 1}", f"{frame}.{s.name}"
            assert typ == f"{'int' if s.is_signed else 'uint'}{s.length}", f"{frame}.{s.name}"
            assert float(scale) == s.scale and unit == (s.unit or ""), f"{frame}.{s.name}"
            assert s.byte_order == "little_endian" and s.offset == 0, f"{frame}.{s.name}"
    assert set(documented) == expected, "PROTOCOL.md documents signals the DBC does not have"


def test_version_and_defaults_quoted_match_sources() -> None:
    text = DOC.read_text(encoding="utf-8")
    major, minor = CODEC.version
    assert text.startswith(f"# sea-hil rig protocol {major}.{minor}\n")
    config = load_config()
    period_ms = config.rig.period * 1e3
    assert f"{period_ms:g} ms at {config.rig.control_rate:g} Hz" in text
    assert f"{config.supervisor.feedback_deadline * period_ms:g} ms" in text
    timeout = config.rig.amplifier.command_timeout
    assert f"{timeout * 1e3:g} ms = {round(timeout / config.rig.period)} cycles" in text
    assert f"default {config.rig.amplifier.host_heartbeat_timeout:g} s" in text
    assert f"`supervisor.max_missed_samples` ({config.supervisor.max_missed_samples})" in text
    heartbeat_ms = CODEC.cycle_time("HeartbeatHost") * 1e3
    assert f"({config.supervisor.heartbeat_timeout_periods:g}) x {heartbeat_ms:g} ms" in text
    assert "check(\"123456789\") = 0x4B" in text


def test_doc_links_exist() -> None:
    for rel in ("sea_rig.dbc", "c/sea_rig.h", "c/sea_rig.c", "c/sea_rig_e2e.h", "c/sea_rig_e2e.c"):
        assert (DOC.parent / rel).exists(), rel
    assert Path(DOC.parent.parent / "tools" / "gen_c_codec.py").exists()
