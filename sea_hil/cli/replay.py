"""``sea-hil replay LOG --bus INTERFACE:CHANNEL``: send a recorded rig's frames back onto a bus.

Refused (exit 2) for host frames or a non-virtual bus unless ``--i-understand-this-moves-hardware``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sea_hil.cli.common import add_bus_arg, non_negative, parse_bus
from sea_hil.errors import ConfigError
from sea_hil.log.export import load_frames
from sea_hil.log.replay import HARDWARE_FLAG, refusal, replay_frames


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", type=Path, help="MCAP log")
    add_bus_arg(parser, "bus to send on: udp_multicast:ff11::5ea (a host in another process hears it) "
                        "or virtual:NAME; any other bus needs " + HARDWARE_FLAG, required=True)
    parser.add_argument("--speed", type=non_negative, default=1.0,
                        help="time scale: 1 = recorded timing, 2 = twice as fast, 0 = no waiting")
    parser.add_argument("--include-host-frames", action="store_true",
                        help="also send the host's frames (/can/tx); needs " + HARDWARE_FLAG)
    parser.add_argument(HARDWARE_FLAG, dest="confirmed", action="store_true",
                        help="allow any bus and host frames: this can move real hardware")


def run(args: argparse.Namespace) -> int:
    spec = parse_bus(args.bus, args.bus_options)
    why = refusal(spec.interface, args.include_host_frames, args.confirmed, spec.channel)
    if why is not None:
        print(f"sea-hil replay: {why}", file=sys.stderr)
        return 2
    if args.speed < 0:
        raise ConfigError("--speed", str(args.speed), "must be >= 0 (0 = no waiting)")
    frames = load_frames(args.log, rx=True, tx=args.include_host_frames)
    with spec.open() as bus:
        n = replay_frames(frames, bus, speed=args.speed)
    print(f"replayed {n} frames onto {spec}")
    return 0
