"""``sea-hil sim``: run the virtual rig alone on any python-can bus until Ctrl-C / SIGTERM.

Real time by default (the firmware thread follows ``time.monotonic``); ``--lockstep`` instead
advances the plant one period per valid Sync as fast as Syncs arrive (the host drives time).
``--duration`` stops after that many seconds of wall-clock time (default: run until interrupted).
On exit the amplifier is switched off and the bus is shut down.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from types import FrameType

from sea_hil.cli.common import (
    add_bus_arg,
    add_config_args,
    add_live_args,
    add_scenario_arg,
    announce_live,
    config_from_args,
    live_from_args,
    parse_bus,
)
from sea_hil.config.loading import load_scenario
from sea_hil.host.bus import open_bus
from sea_hil.log.writer import McapLogger
from sea_hil.resources import CONFIG_DIR
from sea_hil.rig.plant import Truth
from sea_hil.rig.virtual_rig import VirtualRig

DEFAULT_SCENARIO = "free-release"
STATUS_INTERVAL = 0.25  # s between status-line updates


def configure_parser(parser: argparse.ArgumentParser) -> None:
    add_config_args(parser)
    add_scenario_arg(parser, default=DEFAULT_SCENARIO)
    add_bus_arg(parser, "python-can bus, e.g. socketcan:vcan0, virtual:sea-hil, remote:ws://127.0.0.1:54701/ "
                        "(default: rig.yaml's bus section)")
    parser.add_argument("--lockstep", action="store_true",
                        help="advance the plant exactly one control period per valid Sync")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="stop after S seconds of wall-clock time (default: until Ctrl-C / SIGTERM)")
    parser.add_argument("--quiet", action="store_true", help="no status line, events only")
    add_live_args(parser)


def _status(rig: VirtualRig) -> str:
    tr = rig.truth
    if tr is None:
        return "waiting for Sync ..."
    return (f"t {tr.t:8.3f} s  q {tr.q:+7.3f} rad  theta {tr.theta:+7.3f} rad  tau {tr.tau:+6.3f} Nm  "
            f"i {tr.current:+6.3f} A  amp {rig.amp_state.name:<8} faults {int(rig.faults):#04x}  "
            f"rejected {rig.rejected_commands}")


def run(args: argparse.Namespace) -> int:
    config = config_from_args(args)
    config_dir = getattr(args, "config_dir", CONFIG_DIR)
    scenario = load_scenario(args.scenario or DEFAULT_SCENARIO, config_dir)
    if args.bus:
        interface, channel = parse_bus(args.bus)
    else:
        interface, channel = config.rig.bus.interface, config.rig.bus.channel
    if args.duration is not None and args.duration <= 0.0:
        print("sea-hil sim: --duration must be > 0 s", file=sys.stderr)
        return 2
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, on_signal)
    lines_open = False

    live_settings = live_from_args(args)
    live = None
    if live_settings is not None:  # the rig's ground truth and events, served live (no file)
        live = McapLogger(None, live=live_settings, metadata={"sea-hil": {"scenario": scenario.name}})
        live.start()
        announce_live(live.live_url)

    def on_event(t: float, level: str, text: str) -> None:
        nonlocal lines_open
        print(("\r\033[K" if lines_open else "") + f"[{t:9.3f} s] {level:<7} {text}", flush=True)
        lines_open = False
        if live is not None:
            live.event(time.time_ns(), level.upper(), text, name="virtual-rig")

    def on_truth(truth: Truth) -> None:
        if live is not None:
            live.log("/sim/truth", time.time_ns(), truth)

    bus = open_bus(interface, channel, config.rig.bus.bitrate)
    rig = VirtualRig(bus, config, scenario, lockstep=args.lockstep,
                     clock=time.monotonic if not args.lockstep else None, on_event=on_event,
                     on_truth=on_truth)
    print(f"sea-hil sim: scenario {scenario.name!r} on {interface}:{channel} "
          f"({'lockstep' if args.lockstep else 'real time'}), axis {config.rig.bus.axis}; Ctrl-C to stop",
          flush=True)
    t_end = None if args.duration is None else time.monotonic() + args.duration
    try:
        if not args.lockstep:
            rig.start()
        next_status = 0.0
        while not stop.is_set():
            now = time.monotonic()
            if t_end is not None and now >= t_end:
                break
            if args.lockstep:
                rig.pump(timeout=0.05)  # host-driven time: wait for frames, handle all of them
            else:
                stop.wait(0.05)
            if not args.quiet and now >= next_status:
                print("\r\033[K" + _status(rig), end="", flush=True)
                lines_open = True
                next_status = now + STATUS_INTERVAL
    except KeyboardInterrupt:
        pass
    finally:
        rig.stop()
        bus.shutdown()
        if live is not None:
            live.close()
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        if lines_open:
            print()
    print("sea-hil sim: stopped (amplifier off, bus closed)")
    return 0
