"""``sea-hil frames``: one control cycle of the rig protocol, encoded and decoded again.

Useful to a firmware engineer as byte-level reference (the examples in
firmware_protocol/PROTOCOL.md are checked against this output by the tests).
"""

from __future__ import annotations

import argparse
import dataclasses
import enum
import textwrap

from sea_hil.cli.common import add_config_args, config_from_args
from sea_hil.cli.terminal import print_out
from sea_hil.protocol.codec import Codec
from sea_hil.protocol.examples import example_cycle
from sea_hil.protocol.frames import Received
from sea_hil.protocol.units import EncoderScale

#: columns of the output (a terminal's usual width plus the hex bytes)
WIDTH = 100


def configure_parser(parser: argparse.ArgumentParser) -> None:
    add_config_args(parser)
    parser.add_argument("--cycle", type=int, default=1, help="Sync cycle counter to use")


def run(args: argparse.Namespace) -> int:
    config = config_from_args(args)
    codec = Codec(axis=config.rig.bus.axis)
    scale = EncoderScale.from_rig(config.rig)
    lines = [f"sea-hil protocol {codec.version[0]}.{codec.version[1]}, axis {codec.axis}, "
             f"DBC sha256 {codec.sha256[:16]}..."]
    for what, payload in example_cycle(codec, scale, args.cycle):
        msg = codec.encode(payload, counter=0)
        back = codec.decode(msg)
        assert isinstance(back, Received), back
        head = f"  {what:<20} 0x{msg.arbitration_id:03X} [{msg.dlc}] {msg.data.hex(' ').upper()}  "
        lines += textwrap.wrap(describe(back.payload), WIDTH, initial_indent=head,
                               subsequent_indent=" " * len(head))
    lines += ["", "bytes: byte 0 is the E2E CRC-8/SAE-J1850 over the frame ID and bytes 1-7; the low "
              "nibble of byte 1 is the alive counter (0 here: each sender counts per frame ID); the "
              "rest is the payload of firmware_protocol/sea_rig.dbc (PROTOCOL.md)"]
    print_out("\n".join(textwrap.fill(line, WIDTH, subsequent_indent="    ") if len(line) > WIDTH else line
                        for line in lines))
    return 0


def describe(payload: object) -> str:
    """``Sync: cycle 1`` -- a payload's name and its fields in SI units, enums by name."""
    fields = getattr(payload, "_fields", None)
    if fields is None and dataclasses.is_dataclass(payload):
        fields = [f.name for f in dataclasses.fields(payload)]
    parts = []
    for name in fields or ():
        value = getattr(payload, name)
        if isinstance(value, enum.Flag) and not value:
            text = "none"
        elif isinstance(value, enum.Enum):
            text = str(value.name)
        elif isinstance(value, float):
            text = f"{value:g}"
        else:
            text = str(value)
        parts.append(f"{name} {text}")
    return f"{type(payload).__name__}: " + (", ".join(parts) if parts else "no fields")
