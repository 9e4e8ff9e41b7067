"""``sea-hil replay LOG --bus INTERFACE:CHANNEL``: send a recorded rig's frames back onto a bus.

Refused (exit 2) for host frames or a non-virtual bus unless ``--i-understand-this-moves-hardware``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sea_hil.cli.common import parse_bus
from sea_hil.errors import ConfigError
from sea_hil.host.bus import open_bus
from sea_hil.log.export import load_frames
from sea_hil.log.replay import HARDWARE_FLAG, refusal, replay_frames


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", type=Path, help="MCAP log")
    parser.add_argument("--bus", required=True, metavar="INTERFACE:CHANNEL",
                        help="bus to send on, e.g. virtual:sea-hil (others need " + HARDWARE_FLAG + ")")
    parser.add_argument("--speed", type=float, default=1.0,
                        help="time scale: 1 = recorded timing, 2 = twice as fast, 0 = no waiting")
    parser.add_argument("--include-host-frames", action="store_true",
                        help="also send the host's frames (/can/tx); needs " + HARDWARE_FLAG)
    parser.add_argument(HARDWARE_FLAG, dest="confirmed", action="store_true",
                        help="allow a non-virtual bus and host frames: this can move real hardware")


def run(args: argparse.Namespace) -> int:
    interface, channel = parse_bus(args.bus)
    why = refusal(interface, args.include_host_frames, args.confirmed)
    if why is not None:
        print(f"sea-hil replay: {why}", file=sys.stderr)
        return 2
    if args.speed < 0:
        raise ConfigError("--speed", str(args.speed), "must be >= 0 (0 = no waiting)")
    frames = load_frames(args.log, rx=True, tx=args.include_host_frames)
    with open_bus(interface, channel) as bus:
        n = replay_frames(frames, bus, speed=args.speed)
    print(f"replayed {n} frames onto {interface}:{channel}")
    return 0
