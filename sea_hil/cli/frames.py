"""``sea-hil frames``: one control cycle of the rig protocol, encoded and decoded again.

Useful to a firmware engineer as byte-level reference (the examples in
firmware_protocol/PROTOCOL.md are checked against this output by the tests).
"""

from __future__ import annotations

import argparse

from sea_hil.cli.common import add_config_args, config_from_args
from sea_hil.cli.terminal import print_out
from sea_hil.protocol.codec import Codec
from sea_hil.protocol.examples import example_cycle
from sea_hil.protocol.frames import Received
from sea_hil.protocol.units import EncoderScale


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
        lines.append(f"  {what:<20} 0x{msg.arbitration_id:03X} [{msg.dlc}] {msg.data.hex(' ').upper()}  "
                     f"{back.payload}")
    print_out("\n".join(lines))
    return 0
