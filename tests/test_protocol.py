"""sea_hil.protocol against the DBC, an independent parser (canmatrix) and the E2E rules."""

from __future__ import annotations

import dataclasses
import math
from decimal import Decimal

import can
import canmatrix
import canmatrix.formats
import pytest
from crc import Calculator, Crc8
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from sea_hil.config.loading import load_config
from sea_hil.errors import ProtocolError
from sea_hil.protocol.codec import Codec, Endpoint
from sea_hil.protocol.e2e import CounterMonitor, crc8_sae_j1850, e2e_crc
from sea_hil.protocol.examples import example_cycle
from sea_hil.protocol.frames import (
    EMERGENCY_NAMES,
    Ack,
    AckedMessage,
    AckResult,
    AmpCommand,
    AmpFault,
    AmpState,
    AmpStatus,
    Configure,
    CounterVerdict,
    Emergency,
    EncoderFeedback,
    ErrorCode,
    FaultReset,
    Heartbeat,
    Node,
    NodeState,
    Payload,
    Received,
    Rejected,
    RejectReason,
    Sync,
    dbc_name,
)
from sea_hil.protocol.units import CountUnwrapper, EncoderScale
from sea_hil.resources import DBC_PATH

CODEC = Codec()
MODULO = CODEC.counts_modulo
SETTINGS = settings(max_examples=200, deadline=None)


def reference_crc8(data: bytes) -> int:
    """Bitwise CRC-8/SAE-J1850, written from the catalogue entry (independent of the crc library)."""
    crc = 0xFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF




def lsb(message: str, signal: str) -> float:
    return CODEC.message(message).get_signal_by_name(signal).scale


def phys(message: str, signal: str) -> st.SearchStrategy[float]:
    """Floats over the DBC's physical range of a scaled signal."""
    s = CODEC.message(message).get_signal_by_name(signal)
    return st.floats(float(s.minimum), float(s.maximum), allow_nan=False)


def raw_range(message: str, signal: str) -> st.SearchStrategy[int]:
    s = CODEC.message(message).get_signal_by_name(signal)
    return st.integers(0, (1 << s.length) - 1)


#: float field of each payload type -> DBC signal it travels in (for the half-LSB check)
FLOAT_SIGNALS = {
    (AmpCommand, "current"): ("AmpCommand", "CurrentSetpoint"),
    (AmpStatus, "current"): ("AmpStatus", "MeasuredCurrent"),
    (AmpStatus, "bus_voltage"): ("AmpStatus", "BusVoltage"),
    (Heartbeat, "uptime"): ("HeartbeatHost", "Uptime"),
    (Configure, "command_timeout"): ("Configure", "CommandTimeout"),
    (Configure, "current_limit"): ("Configure", "CurrentLimit"),
    (Configure, "host_heartbeat_timeout"): ("Configure", "HostHeartbeatTimeout"),
}

counts = st.integers(-MODULO, MODULO - 1)  # both the plain range and wrapped negatives
echo = raw_range("EncoderFeedback", "SyncEcho")
PAYLOADS: dict[str, st.SearchStrategy[Payload]] = {
    "Sync": st.builds(Sync, cycle=raw_range("Sync", "CycleCounter")),
    "EncoderFeedback": st.builds(
        EncoderFeedback, sync_echo=echo, motor_counts=counts, load_counts=counts,
        motor_error=st.booleans(), load_error=st.booleans(),
        motor_index_seen=st.booleans(), load_index_seen=st.booleans()),
    "AmpCommand": st.builds(AmpCommand, current=phys("AmpCommand", "CurrentSetpoint"),
                            enable=st.booleans(), sync_echo=echo),
    "AmpStatus": st.builds(
        AmpStatus, state=st.sampled_from(AmpState), current=phys("AmpStatus", "MeasuredCurrent"),
        faults=st.integers(0, 255).map(AmpFault),
        rejected_commands=raw_range("AmpStatus", "RejectedCommands"), sync_echo=echo,
        bus_voltage=phys("AmpStatus", "BusVoltage")),
    # Uptime stops one LSB short of the top: see test_heartbeat_uptime_top_value_round_trips.
    "Heartbeat": st.builds(
        Heartbeat, node=st.sampled_from(Node), state=st.sampled_from(NodeState),
        version_major=st.integers(0, 255), version_minor=st.integers(0, 255),
        uptime=st.floats(0.0, 4294967.2949)),
    "Configure": st.builds(
        Configure, command_timeout=phys("Configure", "CommandTimeout"),
        current_limit=phys("Configure", "CurrentLimit"),
        host_heartbeat_timeout=phys("Configure", "HostHeartbeatTimeout")),
    "FaultReset": st.just(FaultReset()),
    "Ack": st.builds(Ack, acked=st.sampled_from(AckedMessage), result=st.sampled_from(AckResult),
                     acked_counter=st.integers(0, 15)),
    "Emergency": st.builds(
        Emergency, node=st.sampled_from(sorted(EMERGENCY_NAMES)), error_code=st.sampled_from(ErrorCode),
        faults=st.integers(0, 255).map(AmpFault), active=st.booleans()),
}
any_payload = st.one_of(*PAYLOADS.values())


def assert_same_payload(sent: Payload, got: Payload) -> None:
    """Equal field by field; scaled floats within half an LSB; counts modulo 2^20."""
    assert type(got) is type(sent)
    for f in dataclasses.fields(sent):
        a, b = getattr(sent, f.name), getattr(got, f.name)
        if (type(sent), f.name) in FLOAT_SIGNALS:
            half = lsb(*FLOAT_SIGNALS[(type(sent), f.name)]) / 2
            assert abs(a - b) <= half * (1 + 1e-9), f"{f.name}: sent {a}, got {b}"
        elif f.name.endswith("_counts"):
            assert b == a % MODULO, f.name
        elif f.name in ("sync_echo", "rejected_commands"):
            assert b == a % 256, f.name
        else:
            assert b == a, f.name


# ------------------------------------------------------------------ round trips


def test_every_dbc_message_has_a_strategy() -> None:
    per_node = {m.name for m in CODEC.db.messages if m.name.startswith(("Heartbeat", "Emergency"))}
    assert {*PAYLOADS, *per_node} - {"Heartbeat", "Emergency"} == {m.name for m in CODEC.db.messages}


@pytest.mark.parametrize("name", PAYLOADS)
@SETTINGS
@given(data=st.data(), counter=st.integers(0, 1000))
def test_round_trip(name: str, data: st.DataObject, counter: int) -> None:
    payload = data.draw(PAYLOADS[name])
    msg = CODEC.encode(payload, counter)
    assert msg.arbitration_id == CODEC.frame_id(dbc_name(payload))
    assert not msg.is_extended_id and msg.dlc == 8 and len(msg.data) == 8
    assert msg.data[1] & 0x0F == counter % 16, "alive counter in bits 8..11"
    expected_crc = reference_crc8(msg.arbitration_id.to_bytes(2, "little") + bytes(msg.data[1:]))
    assert msg.data[0] == expected_crc, "CRC in byte 0"
    got = CODEC.decode(msg)
    assert isinstance(got, Received), got
    assert got.counter == counter % 16
    assert_same_payload(payload, got.payload)


def test_heartbeat_uptime_top_value_round_trips() -> None:
    top = Heartbeat(Node.HOST, NodeState.OPERATIONAL, 1, 0, 4294967.295)
    got = CODEC.decode(CODEC.encode(top, 0))
    assert isinstance(got, Received)
    assert got.payload.uptime == pytest.approx(4294967.295)


@pytest.mark.parametrize("axis", [1, 15])
def test_axis_is_in_the_low_id_bits_and_in_the_crc(axis: int) -> None:
    codec = Codec(axis=axis)
    msg = codec.encode(Sync(7), 0)
    assert msg.arbitration_id == CODEC.frame_id("Sync") + axis
    assert isinstance(codec.decode(msg), Received)
    moved = can.Message(arbitration_id=CODEC.frame_id("Sync"), data=msg.data, is_extended_id=False)
    assert codec.decode(moved).reason is RejectReason.WRONG_AXIS
    assert CODEC.decode(moved).reason is RejectReason.BAD_CRC, "the ID is covered by the CRC"


# ------------------------------------------------------------- independent parser


CANMATRIX = canmatrix.formats.loadp_flat(str(DBC_PATH))


def test_canmatrix_reads_the_same_database() -> None:
    assert CANMATRIX.attributes["ProtocolVersionMajor"] == str(CODEC.version[0])
    assert CANMATRIX.attributes["AxisFieldBits"] == str(CODEC.axis_bits)
    assert {f.arbitration_id.id for f in CANMATRIX.frames} == set(CODEC.frame_ids())


@SETTINGS
@given(payload=any_payload, counter=st.integers(0, 15))
def test_canmatrix_decodes_our_frames_to_the_same_values(payload: Payload, counter: int) -> None:
    msg = CODEC.encode(payload, counter)
    theirs = CANMATRIX.frame_by_id(canmatrix.ArbitrationId(msg.arbitration_id)).decode(bytes(msg.data))
    ours = CODEC.message(msg.arbitration_id).decode(bytes(msg.data), decode_choices=False)
    assert set(theirs) == set(ours)
    for name, value in ours.items():
        assert theirs[name].phys_value == Decimal(str(value)).quantize(theirs[name].phys_value), name
    assert int(theirs["AliveCounter"].raw_value) == counter
    assert int(theirs["CRC"].raw_value) == msg.data[0]


# --------------------------------------------------------------------------- CRC

CATALOGUE_CRC8 = Calculator(Crc8.SAEJ1850)


def test_crc_check_value() -> None:
    assert crc8_sae_j1850(b"123456789") == 0x4B
    assert reference_crc8(b"123456789") == 0x4B


@SETTINGS
@given(data=st.binary(max_size=16))
def test_crc_library_matches_reference(data: bytes) -> None:
    """autosar-e2e's C CRC = a bitwise reference = the `crc` package's catalogue CRC-8/SAE-J1850."""
    assert crc8_sae_j1850(data) == reference_crc8(data) == CATALOGUE_CRC8.checksum(data)


def few_examples() -> list[can.Message]:
    """The bring-up + one-cycle examples, and two more of every frame type."""
    rig = load_config().rig
    frames = [CODEC.encode(p, 0) for _, p in example_cycle(CODEC, EncoderScale.from_rig(rig))]
    extra: list[Payload] = [
        Sync(0), Sync(0xFFFFFFFF),
        EncoderFeedback(0, 0, 0), EncoderFeedback(255, MODULO - 1, MODULO - 1, True, True, True, True),
        AmpCommand(0.0, False), AmpCommand(-32.768, True, 255),
        AmpStatus(AmpState.DISABLED, 0.0),
        AmpStatus(AmpState.FAULT, 32.767, AmpFault(0xFF), 255, 255, 51.0),
        Heartbeat(Node.ENCODER, NodeState.BOOT, 0, 0),
        Heartbeat(Node.AMPLIFIER, NodeState.FAULT, 255, 255, 9.0),
        Configure(1.0, 32.767, 10.0), FaultReset(),
        Ack(AckedMessage.FAULT_RESET, AckResult.CAUSE_ACTIVE, 15),
        Ack(AckedMessage.CONFIGURE, AckResult.WRONG_STATE, 3),
        Emergency(Node.AMPLIFIER, ErrorCode.OVERCURRENT, AmpFault.OVERCURRENT),
        Emergency(Node.ENCODER, ErrorCode.LOAD_ENCODER_ERROR, active=False),
    ]
    return frames + [CODEC.encode(p, i) for i, p in enumerate(extra)]


@pytest.mark.parametrize("msg", few_examples(), ids=lambda m: f"0x{m.arbitration_id:03X}-{m.data.hex()}")
def test_every_single_bit_flip_is_detected(msg: can.Message) -> None:
    assert isinstance(CODEC.decode(msg), Received)
    for bit in range(64):
        data = bytearray(msg.data)
        data[bit // 8] ^= 1 << (bit % 8)
        flipped = can.Message(arbitration_id=msg.arbitration_id, data=data, is_extended_id=False)
        got = CODEC.decode(flipped)
        assert isinstance(got, Rejected) and got.reason is RejectReason.BAD_CRC, f"bit {bit}: {got}"


# ---------------------------------------------------------------------- bad frames


def frame(fid: int, data: bytes, **kw: object) -> can.Message:
    return can.Message(arbitration_id=fid, data=data, is_extended_id=kw.pop("is_extended_id", False), **kw)


def with_valid_crc(fid: int, data: bytes) -> bytes:
    out = bytearray(data)
    out[0] = e2e_crc(fid, out)
    return bytes(out)


def reason(msg: can.Message) -> RejectReason | None:
    got = CODEC.decode(msg)
    return got.reason if isinstance(got, Rejected) else None


GOOD = CODEC.encode(AmpStatus(AmpState.ENABLED, 1.0), 0)


@pytest.mark.parametrize("fid", [0x000, 0x123, 0x7FF, 0x400])
def test_unknown_id(fid: int) -> None:
    assert reason(frame(fid, with_valid_crc(fid, bytes(8)))) is RejectReason.UNKNOWN_ID


def test_wrong_axis() -> None:
    other = Codec(axis=2).encode(AmpStatus(AmpState.ENABLED, 1.0), 0)
    assert reason(other) is RejectReason.WRONG_AXIS


@pytest.mark.parametrize("length,dlc", [(7, 7), (7, 8), (8, 7), (0, 0)])
def test_wrong_length(length: int, dlc: int) -> None:
    msg = frame(GOOD.arbitration_id, bytes(GOOD.data[:length]), dlc=dlc)
    assert reason(msg) is RejectReason.WRONG_LENGTH


@pytest.mark.parametrize("kind", ["is_extended_id", "is_remote_frame", "is_error_frame", "is_fd"])
def test_not_classic_data_frames(kind: str) -> None:
    msg = frame(GOOD.arbitration_id, bytes(GOOD.data), **{kind: True})
    assert reason(msg) is RejectReason.NOT_CLASSIC_DATA


def test_bad_crc() -> None:
    data = bytearray(GOOD.data)
    data[0] ^= 0xFF
    assert reason(frame(GOOD.arbitration_id, bytes(data))) is RejectReason.BAD_CRC


@pytest.mark.parametrize("message,signal,value", [
    ("AmpStatus", "State", 3),
    ("HeartbeatEncoder", "NodeState", 7),
    ("EmergencyAmplifier", "NodeId", 5),
    ("EmergencyEncoder", "ErrorCode", 0x99),
    ("Ack", "AckedMessage", 0),
    ("Ack", "Result", 9),
])
def test_value_outside_value_table_is_undecodable(message: str, signal: str, value: int) -> None:
    msg_def = CODEC.message(message)
    sig = {s.name: 0 for s in msg_def.signals}
    sig.update({"AckedMessage": 1, signal: value})
    fid = CODEC.frame_id(message)
    data = with_valid_crc(fid, msg_def.encode(sig, strict=False, scaling=False))
    got = CODEC.decode(frame(fid, data))
    assert isinstance(got, Rejected) and got.reason is RejectReason.UNDECODABLE, got
    assert got.name == message


def test_endpoint_counter_rules() -> None:
    host, amp = Endpoint(CODEC), Endpoint(CODEC, max_delta=3)
    frames = [host.make(AmpCommand(0.1 * i, True, i)) for i in range(16)]
    assert isinstance(amp.receive(frames[0]), Received)
    assert amp.last_verdict is CounterVerdict.INITIAL
    assert isinstance(amp.receive(frames[1]), Received) and amp.last_verdict is CounterVerdict.OK
    assert amp.receive(frames[1]).reason is RejectReason.REPEATED_COUNTER
    lost = amp.receive(frames[4])  # 2 and 3 lost
    assert isinstance(lost, Received) and amp.last_verdict is CounterVerdict.OK_SOME_LOST
    assert amp.receive(frames[9]).reason is RejectReason.WRONG_SEQUENCE
    assert isinstance(amp.receive(frames[5]), Received), "a rejected frame does not move the counter"
    assert amp.last_verdict is CounterVerdict.OK
    assert amp.receive(frames[12]).reason is RejectReason.WRONG_SEQUENCE
    assert isinstance(amp.receive(frames[13]), Received), "two in a row of a new sequence: resynchronised"
    assert amp.last_verdict is CounterVerdict.OK_SOME_LOST


@SETTINGS
@given(last=st.integers(0, 15), replayed=st.integers(0, 15))
def test_a_replayed_frame_never_rejects_the_next_genuine_one(last: int, replayed: int) -> None:
    # a replayed (or stray) frame that the counter check rejects, between two genuine frames of a
    # sequence: the genuine frame after it is accepted (the stop's disable must not be the frame
    # that is dropped).  A replay 1..max_delta ahead is indistinguishable from lost frames and is
    # accepted (AUTOSAR's MaxDeltaCounter); the CRC and the contents' checks are what remain.
    monitor = CounterMonitor()
    monitor.check(0x310, last)
    verdict = monitor.check(0x310, replayed)
    assume(verdict in (CounterVerdict.REPEATED, CounterVerdict.WRONG_SEQUENCE))
    assert monitor.check(0x310, (last + 1) % 16) is CounterVerdict.OK


def test_a_restarted_sender_is_followed_after_two_frames() -> None:
    monitor = CounterMonitor()
    for c in (0, 1, 2):
        monitor.check(0x310, c)
    assert monitor.check(0x310, 9) is CounterVerdict.WRONG_SEQUENCE  # the new sequence's first
    assert monitor.check(0x310, 10) is CounterVerdict.OK_SOME_LOST  # its second: followed
    assert monitor.check(0x310, 11) is CounterVerdict.OK
    assert monitor.check(0x310, 9) is CounterVerdict.WRONG_SEQUENCE
    assert monitor.check(0x310, 3) is CounterVerdict.WRONG_SEQUENCE, "not one step on from the candidate"


@SETTINGS
@given(max_delta=st.integers(1, 15), last=st.integers(0, 15), delta=st.integers(0, 15))
def test_counter_monitor_classifies_by_delta(max_delta: int, last: int, delta: int) -> None:
    monitor = CounterMonitor(max_delta)
    assert monitor.check(0x100, last) is CounterVerdict.INITIAL
    verdict = monitor.check(0x100, (last + delta) % 16)
    if delta == 0:
        assert verdict is CounterVerdict.REPEATED
    elif delta == 1:
        assert verdict is CounterVerdict.OK
    elif delta <= max_delta:
        assert verdict is CounterVerdict.OK_SOME_LOST
    else:
        assert verdict is CounterVerdict.WRONG_SEQUENCE
    assert monitor.check(0x101, last) is CounterVerdict.INITIAL, "counters are per frame ID"


def test_counter_monitor_rejects_bad_max_delta() -> None:
    for bad in (0, 16):
        with pytest.raises(ValueError, match="max_delta"):
            CounterMonitor(bad)


AXIS_CODECS = {axis: Codec(axis=axis) for axis in (0, 1, 15)}


@settings(max_examples=400, deadline=None)
@given(fid=st.integers(0, 0x7FF), data=st.binary(min_size=0, max_size=8), fix_crc=st.booleans(),
       extended=st.booleans(), axis=st.sampled_from(sorted(AXIS_CODECS)))
def test_decoder_never_raises(fid: int, data: bytes, fix_crc: bool, extended: bool, axis: int) -> None:
    if fix_crc and len(data) == 8:
        data = with_valid_crc(fid, data)
    got = AXIS_CODECS[axis].decode(frame(fid, data, is_extended_id=extended))
    assert isinstance(got, Received | Rejected)


@SETTINGS
@given(base=st.sampled_from(sorted(m.frame_id for m in CODEC.db.messages)),
       data=st.binary(min_size=7, max_size=7))
def test_decoder_never_raises_on_known_ids_with_valid_crc(base: int, data: bytes) -> None:
    got = CODEC.decode(frame(base, with_valid_crc(base, b"\0" + data)))
    assert isinstance(got, Received) or got.reason is RejectReason.UNDECODABLE


# ------------------------------------------------------------------ counts <-> rad


def test_unwrap_across_zero_and_top_both_directions() -> None:
    up = CountUnwrapper(MODULO)
    assert [up.update(r) for r in (MODULO - 2, MODULO - 1, 0, 3)] == [-2, -1, 0, 3]
    down = CountUnwrapper(MODULO)
    assert [down.update(r) for r in (2, 0, MODULO - 1, MODULO - 5)] == [2, 0, -1, -5]
    high = CountUnwrapper(MODULO)  # around +2^20 rather than 0
    true = [MODULO // 2 - 1, MODULO - 2, MODULO + 4, MODULO - 3]  # steps 2^19 - 1, +6, -7
    values = [high.update(t % MODULO) for t in true]
    assert [v - values[0] for v in values] == [t - true[0] for t in true]


@SETTINGS
@given(start=st.integers(-(1 << 24), 1 << 24),
       steps=st.lists(st.integers(-(MODULO // 2) + 1, MODULO // 2 - 1), max_size=30))
def test_unwrap_follows_any_walk_with_small_steps(start: int, steps: list[int]) -> None:
    unwrapper = CountUnwrapper(MODULO)
    first = unwrapper.update(start % MODULO)
    assert -(MODULO // 2) <= first < MODULO // 2
    true = start
    for step in steps:
        true += step
        assert unwrapper.update(true % MODULO) - first == true - start


def test_encoder_scale_belt_ratio_from_rig_config() -> None:
    rig = load_config().rig
    scale = EncoderScale.from_rig(rig)
    finer = scale.rad_per_load_count / scale.rad_per_motor_count
    expected = rig.plant.belt_ratio * rig.encoders.motor_counts_per_rev / rig.encoders.load_counts_per_rev
    assert finer == pytest.approx(expected)
    table2 = EncoderScale(2000, 2000, 60 / 16)
    assert table2.rad_per_load_count / table2.rad_per_motor_count == pytest.approx(3.75)
    assert table2.motor_counts(2 * math.pi + 1e-9) == 7500, "one flywheel turn = 3.75 motor turns"
    assert table2.load_counts(2 * math.pi + 1e-9) == 2000


@SETTINGS
@given(n=st.integers(-(1 << 22), 1 << 22), frac=st.floats(1e-6, 1 - 1e-6))
def test_encoder_scale_floor_semantics(n: int, frac: float) -> None:
    scale = EncoderScale(2000, 2000, 3.75)
    assert scale.motor_counts((n + frac) * scale.rad_per_motor_count) == n
    assert scale.load_counts((n + frac) * scale.rad_per_load_count) == n
    assert scale.theta(n) == pytest.approx(n * scale.rad_per_motor_count)


def test_encoder_scale_count_edges_round_trip() -> None:
    scale = EncoderScale(2000, 2000, 3.75)
    assert all(scale.motor_counts(scale.theta(n)) == n for n in range(-5000, 5000))
    assert all(scale.load_counts(scale.q(n)) == n for n in range(-5000, 5000))


def test_unwrap_half_the_modulo_is_one_convention() -> None:
    # [-2^19, 2^19): a first sample and a step of exactly half the modulo land on the same side
    for raw in (MODULO // 2 - 1, MODULO // 2, MODULO // 2 + 1):
        first = CountUnwrapper(MODULO)
        stepped = CountUnwrapper(MODULO)
        stepped.update(0)
        assert first.update(raw) == stepped.update(raw)
    assert CountUnwrapper(MODULO).update(MODULO // 2) == -(MODULO // 2)
    assert CountUnwrapper(MODULO).value == 0, "a fresh unwrapper reports count 0"


def test_default_max_delta_is_the_protocols() -> None:
    # PROTOCOL.md: max_delta = 3 (host and nodes)
    for monitor in (CounterMonitor(), Endpoint(CODEC).monitor):
        monitor.check(0x100, 0)
        assert monitor.check(0x100, 3) is CounterVerdict.OK_SOME_LOST
        assert monitor.check(0x100, 7) is CounterVerdict.WRONG_SEQUENCE


def test_counter_monitor_reset_forgets_one_id_or_all() -> None:
    monitor = CounterMonitor()
    for fid in (0x100, 0x101):
        monitor.check(fid, 5)
    monitor.reset(0x100)
    assert monitor.check(0x100, 5) is CounterVerdict.INITIAL  # forgotten: accepted again
    assert monitor.check(0x101, 5) is CounterVerdict.REPEATED  # kept
    monitor.reset()
    assert monitor.check(0x101, 5) is CounterVerdict.INITIAL
    monitor.reset(0x7FF)  # an ID never seen: nothing to forget


# ------------------------------------------------------------------ a DBC the codec must refuse


def _dbc_variant(tmp_path, old: str, new: str, count: int = 1):
    text = DBC_PATH.read_text()
    assert text.count(old) >= count, old
    path = tmp_path / "variant.dbc"
    path.write_text(text.replace(old, new))
    return path


def test_a_dbc_without_the_protocol_attributes_is_refused(tmp_path) -> None:
    path = _dbc_variant(tmp_path, 'BA_ "AxisFieldBits" 4;\n', "")
    with pytest.raises(ProtocolError, match="missing database attribute"):
        Codec(dbc_path=path)


def test_a_frame_id_in_the_axis_bits_is_refused(tmp_path) -> None:
    path = _dbc_variant(tmp_path, " 800 ", " 801 ", count=4)
    with pytest.raises(ProtocolError, match="Ack: DBC frame ID 0x321 uses axis bits"):
        Codec(dbc_path=path)


def test_a_frame_of_other_than_8_bytes_is_refused(tmp_path) -> None:
    path = _dbc_variant(tmp_path, "BO_ 800 Ack: 8 AMPLIFIER", "BO_ 800 Ack: 4 AMPLIFIER")
    with pytest.raises(ProtocolError, match="Ack: expected 8 data bytes, DBC says 4"):
        Codec(dbc_path=path)


@pytest.mark.parametrize("axis", [-1, 16])
def test_an_axis_outside_the_axis_bits_is_refused(axis: int) -> None:
    with pytest.raises(ProtocolError, match=r"axis .* out of range \[0, 15\]"):
        Codec(axis=axis)


def test_a_heartbeat_without_its_period_is_refused(tmp_path) -> None:
    path = _dbc_variant(tmp_path, 'BA_ "GenMsgCycleTime" BO_ 1808 100;\n', "")
    with pytest.raises(ProtocolError, match="HeartbeatEncoder has no GenMsgCycleTime"):
        Codec(dbc_path=path)


def test_a_dbc_missing_a_message_is_refused(tmp_path) -> None:
    path = _dbc_variant(tmp_path, "BO_ 800 Ack:", "BO_ 800 Acknowledge:")
    with pytest.raises(ProtocolError, match="message Ack missing"):
        Codec(dbc_path=path)


@pytest.mark.parametrize("axis", [1, 15])
def test_heartbeats_of_an_axis_are_decoded_as_its_nodes(axis: int) -> None:
    codec = AXIS_CODECS[axis]
    for node in (Node.HOST, Node.ENCODER, Node.AMPLIFIER):
        hb = Heartbeat(node, NodeState.OPERATIONAL, 1, 0, 2.5)
        msg = codec.encode(hb, 3)
        assert msg.arbitration_id == CODEC.frame_id(hb.dbc_name) + axis == codec.frame_id(hb.dbc_name)
        got = codec.decode(msg)
        assert isinstance(got, Received) and got.payload == hb


def test_metadata_from_the_dbc() -> None:
    import hashlib

    assert CODEC.sync_echo(0x1234) == 0x34 and CODEC.sync_echo(256) == 0 and CODEC.sync_echo(257) == 1
    assert CODEC.rejected_modulo == 256 and MODULO == 1 << 20  # PROTOCOL.md: uint8, 20-bit counts
    assert CODEC.sha256 == hashlib.sha256(DBC_PATH.read_bytes()).hexdigest()
    assert CODEC.cycle_time("HeartbeatHost") == 0.1 and CODEC.cycle_time("Ack") is None
    assert all(CODEC.heartbeat_period(n) == 0.1 for n in (Node.HOST, Node.ENCODER, Node.AMPLIFIER))
    assert CODEC.encode(Sync(5), 0).timestamp == 0.0


def test_alive_counters_start_at_0_per_message_and_wrap_at_16() -> None:
    # PROTOCOL.md's worked example: the first Sync carries counter 0
    from sea_hil.protocol.e2e import CounterSource

    source = CounterSource()
    assert [source.next("Sync") for _ in range(17)] == [*range(16), 0]
    assert source.next("AmpCommand") == 0, "one sequence per message"


def test_alive_counters_can_start_anywhere_mod_16() -> None:
    # PROTOCOL.md: "starting anywhere" (a restarted node need not begin at 0)
    from sea_hil.protocol.e2e import CounterSource

    source = CounterSource()
    source.start_at(21)
    assert [source.next("Sync") for _ in range(3)] == [5, 6, 7]
    assert source.next("AmpCommand") == 5


def test_endpoint_passes_rejections_through_and_starts_without_a_verdict() -> None:
    ep = Endpoint(CODEC)
    assert ep.last_verdict is None
    msg = ep.make(Sync(3))
    assert msg.timestamp == 0.0
    bad = bytearray(msg.data)
    bad[0] ^= 0xFF
    got = ep.receive(frame(msg.arbitration_id, bytes(bad)))
    assert isinstance(got, Rejected) and got.reason is RejectReason.BAD_CRC
    assert ep.last_verdict is None, "a rejected frame does not reach the counter check"
    assert isinstance(ep.receive(msg), Received) and ep.last_verdict is CounterVerdict.INITIAL


def test_signals_and_packers_by_name_or_frame_id() -> None:
    msg = CODEC.encode(AmpCommand(1.25, True, 9), 4)
    signals = CODEC.decode_signals(msg)
    assert (signals["CurrentSetpoint"], signals["Enable"], signals["SyncEcho"], signals["AliveCounter"]) == (
        1.25, 1, 9, 4)
    assert CODEC.packer("AmpCommand") is CODEC.packer(CODEC.frame_id("AmpCommand"))
