"""``sea-hil sim``: run the virtual rig alone on any python-can bus until Ctrl-C / SIGTERM.

The bus is ``--bus``, else rig.yaml's ``bus``; while that says ``virtual`` (a process-local
bus no other process could reach) the rig serves ``bus.development_bus`` instead (UDP
multicast on an interface-local IPv6 group, by default), and says so.

The scenario (its world time, the load's motion, the fault schedule) starts at a host's first
Sync after bring-up, and starts again when a new host configures the rig.  Real time by default
(the plant follows ``time.monotonic``); ``--lockstep`` advances the plant exactly one period per
valid Sync instead (the host drives simulated time; the firmware's heartbeats and watchdogs still
run on the wall clock, so ``sea-hil run --bus`` brings it up as any rig).  ``--duration`` stops
after that many seconds of wall-clock time (default: until interrupted).  On exit the amplifier is
switched off and the bus is shut down.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import threading
import time

from sea_hil.cli.common import (
    add_bus_arg,
    add_config_args,
    add_live_args,
    add_scenario_arg,
    announce_live,
    config_from_args,
    live_from_args,
    parse_bus,
    parse_bus_options,
    seconds,
)
from sea_hil.cli.terminal import StatusLine
from sea_hil.config.loading import load_scenario
from sea_hil.control.controller import resolve_held
from sea_hil.errors import RigError
from sea_hil.host.bus import BusSpec
from sea_hil.host.signals import stop_on_signals
from sea_hil.log.writer import McapLogger
from sea_hil.resources import CONFIG_DIR
from sea_hil.rig.plant import Truth
from sea_hil.rig.virtual_rig import VirtualRig

DEFAULT_SCENARIO = "free-release"
#: python-can interfaces that carry frames between processes without a CAN controller's timing
DEVELOPMENT_INTERFACES = frozenset({"udp_multicast", "remote", "virtual"})
STATUS_INTERVAL = 0.25  # s between status-line updates


def configure_parser(parser: argparse.ArgumentParser) -> None:
    add_config_args(parser)
    add_scenario_arg(parser, default=DEFAULT_SCENARIO)
    add_bus_arg(parser, "python-can bus, e.g. socketcan:vcan0, virtual:sea-hil, remote:ws://127.0.0.1:54701/ "
                        "(default: rig.yaml's bus section)")
    parser.add_argument("--lockstep", action="store_true",
                        help="advance the plant exactly one control period per valid Sync")
    parser.add_argument("--duration", type=seconds, default=None, metavar="S",
                        help="stop after S seconds of wall-clock time (default: until Ctrl-C / SIGTERM)")
    parser.add_argument("--quiet", action="store_true", help="no status line, events only")
    add_live_args(parser)


def _status(rig: VirtualRig) -> str:
    tr = rig.truth
    if tr is None:
        return "waiting for Sync ..."
    return (f"t {tr.t:6.2f} s q {tr.q:+5.2f} rad tau {tr.tau:+6.3f} Nm i {tr.current:+5.2f} A "
            f"{rig.amp_state.name:<8} faults {int(rig.faults):#04x} rejected {rig.rejected_commands}")


def run(args: argparse.Namespace) -> int:
    config = config_from_args(args)
    config_dir = getattr(args, "config_dir", CONFIG_DIR)
    # a "held" start: the hold torque of the law in this config (a host with another law differs)
    scenario = resolve_held(load_scenario(args.scenario or DEFAULT_SCENARIO, config_dir), config)
    bus_config = config.rig.bus
    note = ""
    if args.bus:
        spec = parse_bus(args.bus, args.bus_options)
    elif bus_config.interface == "virtual":
        spec = parse_bus(bus_config.development_bus, args.bus_options)
        note = ("rig.yaml's bus is 'virtual' (process-local, no other process could reach it): "
                "serving bus.development_bus")
    else:
        spec = BusSpec(bus_config.interface, bus_config.channel, parse_bus_options(args.bus_options))
    line = StatusLine(sys.stdout)

    live_settings = live_from_args(args)
    live = None
    if live_settings is not None:  # the rig's ground truth and events, served live (no file)
        live = McapLogger(None, live=live_settings, metadata={"sea-hil": {"scenario": scenario.name}})
        live.start()
        announce_live(live.live_url)

    def on_event(t: float, level: str, text: str) -> None:
        line.print(f"[{t:9.3f} s] {level:<7} {text}")
        if live is not None:
            live.event(time.time_ns(), level.upper(), text, name="virtual-rig")

    def on_truth(truth: Truth) -> None:
        if live is not None:
            live.log("/sim/truth", time.time_ns(), truth)

    bus = spec.open(config.rig.bus.bitrate)
    try:  # the firmware (heartbeats, watchdogs) runs on the wall clock in both modes
        rig = VirtualRig(bus, config, scenario, lockstep=args.lockstep, clock=time.monotonic,
                         on_event=on_event, on_truth=on_truth)
    except BaseException:
        bus.shutdown()
        if live is not None:
            live.close()
        raise
    if note:
        line.print(f"sea-hil sim: {note}")
    line.print(f"sea-hil sim: scenario {scenario.name!r} on {spec} "
               f"({'lockstep' if args.lockstep else 'real time'}), axis {bus_config.axis}; it starts "
               "at a host's first Sync; Ctrl-C to stop")
    line.print(f"sea-hil sim: connect with `{connect_hint(spec, args, scenario.name)}`")
    t_end = None if args.duration is None else time.monotonic() + args.duration
    with contextlib.ExitStack() as cleanup:
        request = cleanup.enter_context(stop_on_signals())  # SIGINT / SIGTERM: stop, tidy up, exit 0
        cleanup.callback(line.end)
        if live is not None:
            cleanup.callback(live.close)
        cleanup.callback(bus.shutdown)
        cleanup.callback(rig.stop)  # first: amplifier off while the bus is still open
        _serve(rig, args, line, request.stop, t_end)
    if rig.failure is not None:
        raise RigError(f"the firmware thread failed: {rig.failure!r} (amplifier off, bus closed)")
    line.print("sea-hil sim: stopped (amplifier off, bus closed)")
    return 0 if request.signal is None else 128 + request.signal  # 130 SIGINT, 143 SIGTERM


def connect_hint(spec: BusSpec, args: argparse.Namespace, scenario: str) -> str:
    """The host command that matches this rig: its bus, the development profile where the bus is a
    development bus (its timing is not a CAN bus's), the same scenario and the same law."""
    parts = ["sea-hil run", f"--bus {spec.interface}:{spec.channel}"]
    parts += [f"--bus-option {o}" for o in args.bus_options]
    if spec.interface in DEVELOPMENT_INTERFACES:
        parts.append("--profile development-bus")
    parts += [f"--profile {p}" for p in getattr(args, "profiles", []) if p != "development-bus"]
    parts.append(f"--scenario {scenario}")
    return " ".join(parts)


def _serve(rig: VirtualRig, args: argparse.Namespace, line: StatusLine, stop: threading.Event,
           t_end: float | None) -> None:
    """Serve the bus until ``stop``, ``t_end`` (monotonic s) or a dead firmware thread."""
    if not args.lockstep:
        rig.start()
    next_status = 0.0
    while not stop.is_set():
        now = time.monotonic()
        if t_end is not None and now >= t_end:
            return
        if args.lockstep:
            rig.pump(timeout=0.05)  # host-driven time: wait for frames, handle all of them
        else:
            stop.wait(0.05)
            if rig.failure is not None:
                return
        if not args.quiet and now >= next_status:
            line.update(_status(rig))
            next_status = now + STATUS_INTERVAL
