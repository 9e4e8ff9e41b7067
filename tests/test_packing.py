"""The compiled packer against its oracle, cantools, for every signal of every DBC message."""

from __future__ import annotations

import cantools
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sea_hil.errors import ProtocolError
from sea_hil.protocol.packing import MessagePacker
from sea_hil.resources import DBC_PATH

DB = cantools.database.load_file(str(DBC_PATH))  # the oracle loads the DBC itself
MESSAGES = {m.name: m for m in DB.messages}


def _raw_values(message: cantools.database.Message) -> st.SearchStrategy[dict[str, int]]:
    fields = {}
    for sig in message.signals:
        lo = -(1 << (sig.length - 1)) if sig.is_signed else 0
        hi = (1 << (sig.length - 1)) - 1 if sig.is_signed else (1 << sig.length) - 1
        fields[sig.name] = st.integers(lo, hi)
    return st.fixed_dictionaries(fields)


def assert_packs_as_cantools(message: cantools.database.can.Message, data: st.DataObject) -> MessagePacker:
    """Random raw values of every signal: the packer's bytes and values are cantools' own."""
    packer = MessagePacker(message)
    raw = data.draw(_raw_values(message))
    scaled = message.decode(message.encode(raw, scaling=False, strict=False), decode_choices=False)
    payload = message.encode(scaled, strict=False)
    assert packer.encode(scaled) == payload
    assert packer.decode(payload) == message.decode(payload, decode_choices=False)
    return packer


@pytest.mark.parametrize("name", sorted(MESSAGES))
@settings(max_examples=150, deadline=None)
@given(data=st.data())
def test_packer_encodes_and_decodes_as_cantools_does(name: str, data: st.DataObject) -> None:
    message = MESSAGES[name]
    packer = assert_packs_as_cantools(message, data)
    some_bytes = data.draw(st.binary(min_size=message.length, max_size=message.length))
    assert packer.decode(some_bytes) == message.decode(some_bytes, decode_choices=False)


def test_out_of_range_values_raise_as_cantools_does() -> None:
    message = MESSAGES["AmpCommand"]
    values = {"CRC": 0, "AliveCounter": 0, "Enable": 1, "CurrentSetpoint": 40.0, "SyncEcho": 0}
    with pytest.raises(OverflowError):
        message.encode(values, strict=False)
    with pytest.raises(OverflowError, match="CurrentSetpoint"):
        MessagePacker(message).encode(values)
    with pytest.raises(OverflowError, match="AliveCounter"):
        MessagePacker(message).encode({**values, "CurrentSetpoint": 1.0, "AliveCounter": 16})


def test_signals_the_packer_cannot_pack_are_refused_by_name() -> None:
    db = cantools.database.load_string(
        'VERSION ""\nBU_: A\nBO_ 1 M: 8 A\n SG_ Big : 7|16@0+ (1,0) [0|65535] "" A\n', "dbc")
    with pytest.raises(ProtocolError, match=r"M\.Big"):
        MessagePacker(db.get_message_by_name("M"))


#: a DBC of its own with what the rig's DBC does not happen to use: an offset, an integer scale
#: (cantools' LinearIntegerConversion), a signed scaled signal, a value table and an offset on an
#: unscaled signal
OTHER = cantools.database.load_string(
    'VERSION ""\nBU_: A\nBO_ 1 M: 8 A\n'
    ' SG_ Offset : 0|12@1+ (0.5,-100) [-100|1947.5] "" A\n'
    ' SG_ Twice : 12|8@1+ (2,10) [10|520] "" A\n'
    ' SG_ Signed : 20|12@1- (0.25,3) [-509|514.75] "" A\n'
    ' SG_ Mode : 32|4@1+ (1,0) [0|15] "" A\n'
    ' SG_ Shift : 36|4@1+ (1,1) [1|16] "" A\n'
    'VAL_ 1 Mode 0 "OFF" 1 "ON" 7 "FAULT" ;\n', "dbc")


@settings(max_examples=200, deadline=None)
@given(data=st.data())
def test_offsets_integer_scales_and_value_tables_pack_as_cantools_does(data: st.DataObject) -> None:
    assert_packs_as_cantools(OTHER.get_message_by_name("M"), data)


def test_value_tables_are_the_dbcs() -> None:
    assert MessagePacker(OTHER.get_message_by_name("M")).choices == {"Mode": {0: "OFF", 1: "ON", 7: "FAULT"}}
    for message in DB.messages:
        want = {s.name: {int(k): str(v) for k, v in s.choices.items()} for s in message.signals if s.choices}
        assert MessagePacker(message).choices == want


def test_signed_and_unsigned_raw_ranges_are_exact() -> None:
    # one raw step beyond either end raises (it would wrap to the other end of the signal)
    message = OTHER.get_message_by_name("M")
    packer = MessagePacker(message)
    ok = {"Offset": -100.0, "Twice": 10, "Signed": 514.75, "Mode": 15, "Shift": 16}
    assert packer.encode(ok) == message.encode(ok, strict=False)
    assert packer.encode({**ok, "Signed": -509.0}) == message.encode({**ok, "Signed": -509.0}, strict=False)
    for name, value in (("Signed", 515.0), ("Signed", -509.25), ("Offset", 1948.0), ("Offset", -100.5),
                        ("Mode", 16), ("Twice", 522)):
        with pytest.raises(OverflowError, match=name):
            packer.encode({**ok, name: value})
