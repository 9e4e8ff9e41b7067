"""``sea-hil run``: a scenario with the safety controller and supervisor.

With no ``--bus`` it starts the built-in virtual rig in-process (lockstep by
default: deterministic and faster than real time).  With ``--bus`` it expects the
rig -- real hardware or ``sea-hil sim`` -- on that bus and runs in real time.
Exit code: 0 for a normal end (or a stop caused by a fault the scenario injects
on purpose), 1 for a safety stop, 3 for a failed bring-up.
"""

from __future__ import annotations

import argparse
import sys
from datetime import datetime
from pathlib import Path
from typing import TextIO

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
from sea_hil.host.clock import RealtimeSettings
from sea_hil.host.driver import Driver
from sea_hil.host.stats import RunSummary
from sea_hil.resources import CONFIG_DIR
from sea_hil.session import RunOptions, RunResult, run_session

SAFETY_OVERRIDES = {
    "on": ["controller.safety.modulation=on"],
    "off": ["controller.safety.modulation=off"],
    "dissipative": ["controller.safety.modulation=on", "controller.safety.energy_max=0",
                    "controller.safety.power_max=0"],
}


def configure_parser(parser: argparse.ArgumentParser) -> None:
    add_config_args(parser)
    add_scenario_arg(parser, default="paper-pull-release")
    add_bus_arg(parser, "rig bus, e.g. socketcan:can0 or remote:ws://127.0.0.1:54701/ "
                        "(default: start the built-in virtual rig in-process)")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--lockstep", dest="lockstep", action="store_true", default=None,
                      help="simulated time (default with the in-process rig)")
    mode.add_argument("--realtime", dest="lockstep", action="store_false",
                      help="wall-clock time (always with --bus)")
    parser.add_argument("--rate", type=float, help="control rate in Hz (overrides rig.control_rate)")
    parser.add_argument("--duration", type=float, help="s, simulated in lockstep (default: the scenario's)")
    parser.add_argument("--safety", choices=sorted(SAFETY_OVERRIDES), default=None,
                        help="energy-based modulation: on, off, or strictly dissipative")
    parser.add_argument("--log", type=Path, default=None,
                        help="MCAP log path (default runs/<time>-<scenario>.mcap)")
    parser.add_argument("--no-log", action="store_true", help="do not write an MCAP log")
    parser.add_argument("--log-epoch", type=float, default=None, metavar="S",
                        help="lockstep: start the log's time line at S s since the Unix epoch "
                             "(default: the run's wall-clock start); fixed, two runs write identical files")
    add_live_args(parser)
    parser.add_argument("--fifo-priority", type=int, default=None,
                        help="SCHED_FIFO priority when permitted")
    parser.add_argument("--cpu", type=int, default=None, help="pin the control thread to this CPU")
    parser.add_argument("--quiet", action="store_true", help="no live status line")


def overrides_from_args(args: argparse.Namespace) -> list[str]:
    """``--rate`` and ``--safety`` as config overrides (applied after ``--set``)."""
    extra = list(args.overrides)
    if getattr(args, "rate", None):
        extra.append(f"rig.control_rate={args.rate}")
    if getattr(args, "safety", None):
        extra += SAFETY_OVERRIDES[args.safety]
    return extra


class StatusLine:
    """The live one-line status (called from the status thread, never the control thread)."""

    def __init__(self) -> None:
        self._reported = False  # the real-time settings were printed once

    def __call__(self, driver: Driver) -> None:
        if driver.last_output is not None and driver.realtime_report and not self._reported:
            self._reported = True
            sys.stderr.write("\r" + "".join(f"  real-time: {line}\n" for line in driver.realtime_report))
        out = driver.last_output
        sup = driver.supervisor
        if out is None:
            text = f"  {sup.state.value:<9} bring-up ..."
        else:
            text = (f"  t {out.t:7.2f} s  {sup.state.value:<9} q {out.q:+6.2f} rad  E_p {out.E_p:6.3f} J  "
                    f"P_act {out.P_act:+6.2f} W  K {out.K:5.3f}  D {out.D:6.4f}")
        sys.stderr.write("\r" + text.ljust(100))
        sys.stderr.flush()


def print_summary(result: RunResult, file: TextIO = sys.stdout) -> None:
    """A summary table of the run."""
    s: RunSummary = result.summary
    category = "" if s.stop_category is None else f", category {s.stop_category}"
    rows = [
        ("cycles", f"{s.cycles}"),
        ("final state", f"{s.final_state} ({s.reason}{category})"),
        ("reason", s.reason_text or "-"),
        ("peak E_p", f"{s.peaks.get('E_p', 0.0):.3f} J"),
        ("peak P_act", f"{s.peaks.get('P_act', 0.0):.3f} W"),
        ("peak |tau|", f"{s.peaks.get('tau', 0.0):.3f} Nm"),
        ("peak |current|", f"{s.peaks.get('current', 0.0):.3f} A"),
        ("overruns", f"{s.overruns}"),
        ("missed feedback", f"{s.missed_feedback}"),
        ("rejected frames", ", ".join(f"{k} {v}" for k, v in s.rejected_frames.items()) or "0"),
    ]
    for name, stats in (("lateness", s.lateness), ("compute", s.compute)):
        if stats:
            rows.append((name, "  ".join(f"{k} {v * 1e6:.0f} us" for k, v in stats.items())))
    rows += [("real-time", line) for line in s.realtime_report]
    if result.bringup_error:
        rows.append(("bring-up", f"FAILED: {result.bringup_error}"))
    if result.dropped_log_records:
        rows.append(("log", f"{result.dropped_log_records} records dropped (queue full)"))
    if result.log_path is not None:
        rows.append(("log", str(result.log_path)))
    width = max(len(r[0]) for r in rows)
    for name, value in rows:
        print(f"  {name:<{width}}  {value}", file=file)


def default_log_path(scenario: str, out_dir: Path = Path("runs")) -> Path:
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    return out_dir / f"{stamp}-{scenario}.mcap"


def run(args: argparse.Namespace) -> int:
    args.overrides = overrides_from_args(args)
    config = config_from_args(args)
    scenario = load_scenario(args.scenario, args.config_dir if args.config_dir else CONFIG_DIR)
    bus = parse_bus(args.bus) if args.bus else None
    lockstep = (bus is None) if args.lockstep is None else args.lockstep
    if bus is not None and lockstep:
        print("sea-hil run: --lockstep needs the in-process rig; with --bus the run is real time",
              file=sys.stderr)
        return 2
    log_path = None if args.no_log else (args.log or default_log_path(scenario.name))
    if log_path is not None:
        log_path.parent.mkdir(parents=True, exist_ok=True)
    options = RunOptions(
        duration=args.duration, lockstep=lockstep, bus=bus, log_path=log_path,
        realtime=RealtimeSettings(fifo_priority=args.fifo_priority, cpu=args.cpu),
        status=None if args.quiet else StatusLine(), log_epoch=args.log_epoch,
        live=live_from_args(args), on_live=announce_live)
    mode = "lockstep" if lockstep else "real time"
    where = "built-in virtual rig" if bus is None else f"{bus[0]}:{bus[1]}"
    print(f"sea-hil run: scenario {scenario.name}, {where}, {mode}, {config.rig.control_rate:g} Hz, "
          f"modulation {config.controller.safety.modulation.value}", file=sys.stderr)
    result = run_session(config, scenario, options)
    if not args.quiet:
        sys.stderr.write("\n")
    print_summary(result)
    if result.bringup_error:
        return 3
    return 0 if result.ok else 1
