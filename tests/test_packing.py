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


@pytest.mark.parametrize("name", sorted(MESSAGES))
@settings(max_examples=150, deadline=None)
@given(data=st.data())
def test_packer_encodes_and_decodes_as_cantools_does(name: str, data: st.DataObject) -> None:
    message = MESSAGES[name]
    packer = MessagePacker(message)
    raw = data.draw(_raw_values(message))
    scaled = message.decode(message.encode(raw, scaling=False, strict=False), decode_choices=False)
    payload = message.encode(scaled, strict=False)
    assert packer.encode(scaled) == payload
    assert packer.decode(payload) == message.decode(payload, decode_choices=False)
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
