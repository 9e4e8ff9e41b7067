"""``sea-hil run``: a scenario with the safety controller and supervisor.

With no ``--bus`` it starts the built-in virtual rig in-process (lockstep by
default: deterministic and faster than real time).  With ``--bus`` it expects the
rig -- real hardware or ``sea-hil sim`` -- on that bus and runs in real time.
Exit code: 0 for a normal end (or a stop caused by a fault the scenario injects
on purpose), 1 for a safety stop, 3 for a failed bring-up.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import textwrap
from datetime import datetime
from pathlib import Path
from typing import TextIO

from sea_hil.cli import EXIT_BRINGUP, EXIT_OK, EXIT_SAFETY_STOP
from sea_hil.cli.common import (
    SAFETY_OVERRIDES,
    add_bus_arg,
    add_config_args,
    add_live_args,
    add_scenario_arg,
    announce_live,
    config_from_args,
    hertz,
    live_from_args,
    non_negative,
    output_file,
    overrides_from_args,
    parse_bus,
    parse_bus_options,
    seconds,
)
from sea_hil.cli.terminal import COLUMNS, StatusLine
from sea_hil.config.loading import load_scenario
from sea_hil.config.model import Config
from sea_hil.control.release import release_feasibility
from sea_hil.errors import ConfigError
from sea_hil.host.bus import BusSpec
from sea_hil.host.clock import RealtimeSettings
from sea_hil.host.driver import Driver
from sea_hil.host.signals import stop_on_signals
from sea_hil.host.stats import RunSummary
from sea_hil.resources import CONFIG_DIR
from sea_hil.safety.supervisor import Reason
from sea_hil.session import RunOptions, RunResult, run_session


def configure_parser(parser: argparse.ArgumentParser) -> None:
    add_config_args(parser)
    add_scenario_arg(parser, default="paper-pull-release")
    add_bus_arg(parser, "rig bus, e.g. socketcan:can0 or udp_multicast:ff11::5ea (default: rig.yaml's "
                        "bus; its 'virtual' interface starts the built-in virtual rig in-process)")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--lockstep", dest="lockstep", action="store_true", default=None,
                      help="simulated time (default with the in-process rig)")
    mode.add_argument("--realtime", dest="lockstep", action="store_false",
                      help="wall-clock time (always with --bus)")
    parser.add_argument("--rate", type=hertz, help="control rate in Hz (overrides rig.control_rate)")
    parser.add_argument("--duration", type=seconds,
                        help="s, simulated in lockstep (default: the scenario's)")
    parser.add_argument("--safety", choices=sorted(SAFETY_OVERRIDES), default=None,
                        help="energy-based modulation: on (the paper's eqs. 16-19), off, release-aware "
                             "(the paper's law, a hold-torque cap and a release reflex), or strictly "
                             "dissipative")
    parser.add_argument("--log", type=Path, default=None,
                        help="MCAP log path (default runs/<time>-<scenario>.mcap)")
    parser.add_argument("--no-log", action="store_true", help="do not write an MCAP log")
    parser.add_argument("--log-epoch", type=non_negative, default=None, metavar="S",
                        help="lockstep: start the log's time line at S s since the Unix epoch "
                             "(default: the run's wall-clock start); fixed, two runs write identical files")
    add_live_args(parser)
    parser.add_argument("--fifo-priority", type=int, default=None,
                        help="SCHED_FIFO priority when permitted")
    parser.add_argument("--cpu", type=int, default=None, help="pin the control thread to this CPU")
    parser.add_argument("--quiet", action="store_true", help="no live status line")


def status_text(driver: Driver) -> str:
    """One status line: time, state, q, E_p, P_act, K, D (SI units)."""
    out = driver.last_output
    state = driver.state.value
    if out is None:
        return f"{state} bring-up ..."
    return (f"{out.t:.2f} s {state} q {out.q:+.2f} rad E_p {out.E_p:.3f} J "
            f"P {out.P_act:+.2f} W K {out.K:.2f} Nm/rad D {out.D:.3f} Nms/rad")


class RunStatus:
    """The run's live status (called from the status thread, never the control thread); the
    real-time settings once the loop runs."""

    def __init__(self, line: StatusLine | None = None) -> None:
        self.line = line or StatusLine()
        self._reported = False

    def __call__(self, driver: Driver) -> None:
        if driver.last_output is not None and driver.realtime_report and not self._reported:
            self._reported = True
            for text in driver.realtime_report:
                self.line.print(f"real-time: {text}")
        self.line.update(status_text(driver))

    def end(self) -> None:
        self.line.end()


def describe_end(s: RunSummary) -> str:
    """How the run ended, in words: a normal end is no stop; stops name their category."""
    if s.reason == Reason.END_OF_RUN.name:
        return "end of run, torque off"
    if s.reason == Reason.USER_STOP.name:
        return f"operator stop (category {s.stop_category}), torque off"
    if s.stop_category is not None:
        return f"category {s.stop_category} stop: {s.reason}, torque off"
    return f"{s.final_state} ({s.reason})" if s.reason else "did not run"


def print_summary(result: RunResult, file: TextIO | None = None) -> None:
    """A summary table of the run (within :data:`COLUMNS` columns) on ``file`` (default: stdout at
    the time of the call)."""
    file = sys.stdout if file is None else file
    s: RunSummary = result.summary
    current = s.peaks.get("current", 0.0)  # A
    rows = [
        ("ended", describe_end(s)),
        ("reason", s.reason_text or "-"),
        ("cycles", f"{s.cycles - s.stop_cycles}"
                   + (f" + {s.stop_cycles} of the controlled stop" if s.stop_cycles else "")),
        ("peak E_p", f"{s.peaks.get('E_p', 0.0):.3f} J"),
        ("peak P_act", f"{s.peaks.get('P_act', 0.0):.3f} W"),
        ("peak |tau|", f"{s.peaks.get('tau', 0.0):.3f} Nm"),
        ("peak |current|", f"{current:.3f} A" + (
            f" = {current * result.torque_per_amp:.3f} Nm of motor torque (the spring's tau plus the "
            "flywheel's acceleration)" if result.torque_per_amp > 0.0 else "")),
        ("missed feedback", f"{s.missed_feedback}"),
        ("rejected frames", ", ".join(f"{k} {v}" for k, v in s.rejected_frames.items()) or "0"),
    ]
    if result.lockstep:  # wall-clock lateness means nothing in simulated time
        speed = result.simulated_s / result.wall_s if result.wall_s > 0 else 0.0
        rows.append(("time", f"{result.simulated_s:.2f} s simulated in {result.wall_s:.2f} s "
                             f"({speed:.1f}x real time)"))
    else:
        rows.append(("overruns", f"{s.overruns}"))
        rows.append(("host timing", f"{s.host_timing_out} cycle(s) beyond the latency check-config verified"))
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
        for i, line in enumerate(textwrap.wrap(value, COLUMNS - width - 4) or [""]):
            print(f"  {name if i == 0 else '':<{width}}  {line}", file=file)


def default_log_path(scenario: str, out_dir: Path = Path("runs")) -> Path:
    """``runs/<time>-<scenario>.mcap``, unique: milliseconds and the process ID in the time stamp,
    and a counter if that name is taken; the scenario name is made a safe file name first (a name
    such as ``../../x`` stays inside ``out_dir``).  The writer creates the file exclusively."""
    now = datetime.now()
    stem = f"{now:%Y%m%d-%H%M%S}.{now.microsecond // 1000:03d}-{os.getpid()}-{safe_file_name(scenario)}"
    path = out_dir / f"{stem}.mcap"
    n = 1
    while path.exists() or path.with_name(path.name + ".part").exists():
        n += 1
        path = out_dir / f"{stem}-{n}.mcap"
    return path


def safe_file_name(name: str) -> str:
    """``name`` as one file name: letters, digits, ``-``, ``_`` and ``.`` only, no leading dot."""
    cleaned = re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._") or "run"
    return cleaned[:80]


def choose_bus(args: argparse.Namespace, config: Config) -> BusSpec | None:
    """The rig's bus: ``--bus``, else rig.yaml's ``bus`` section; None = the built-in virtual rig.

    One rule for ``run`` and ``sim``: rig.yaml's ``virtual`` interface means the simulation
    (in-process); any other configured interface is a real bus, never silently simulated.
    """
    if args.bus:
        return parse_bus(args.bus, args.bus_options)
    bus = config.rig.bus
    if bus.interface == "virtual":
        if args.bus_options:
            raise ConfigError("--bus-option", " ".join(args.bus_options),
                              "needs --bus (the built-in virtual rig has no bus to pass it to)")
        return None
    return BusSpec(bus.interface, bus.channel, parse_bus_options(args.bus_options))


def run(args: argparse.Namespace) -> int:
    args.overrides = overrides_from_args(args)
    config = config_from_args(args)
    scenario = load_scenario(args.scenario, args.config_dir if args.config_dir else CONFIG_DIR)
    bus = choose_bus(args, config)
    lockstep = (bus is None) if args.lockstep is None else args.lockstep
    if bus is not None and lockstep:
        raise ConfigError("--lockstep", str(bus),
                          "lockstep needs the built-in virtual rig; a run on a bus is real time")
    log_path = None if args.no_log else output_file(args.log or default_log_path(scenario.name), "--log")
    status = None if args.quiet else RunStatus()
    mode = "lockstep" if lockstep else "real time"
    where = "built-in virtual rig" if bus is None else str(bus)
    print(textwrap.fill(f"sea-hil run: {scenario.name}, {where}, {mode}, {config.rig.control_rate:g} Hz, "
                        f"modulation {config.controller.safety.modulation.value}", COLUMNS,
                        subsequent_indent="    "), file=sys.stderr)
    if bus is not None:
        print(textwrap.fill(
            f"note: on a bus the rig's world (the load, a hand, a wall, injected faults) is the rig's own; "
            f"this run's scenario {scenario.name!r} gives the duration and the reference. A virtual rig "
            f"serving another scenario runs another experiment: start it with `sea-hil sim --scenario "
            f"{scenario.name}`", COLUMNS, subsequent_indent="    "), file=sys.stderr)
    feasibility = release_feasibility(config)
    if feasibility.infeasible_hold:
        print(textwrap.fill(
            f"warning: this law holds up to {feasibility.law_hold:.3f} Nm; an unexpected release of that "
            f"peaks at {feasibility.law_bound:.2f} W or more, above P_max = {feasibility.power_max:g} W, "
            "whatever the controller (`sea-hil check-config`; --safety release-aware stays within it)",
            COLUMNS, subsequent_indent="    "), file=sys.stderr)
    with stop_on_signals() as request:
        options = RunOptions(
            duration=args.duration, lockstep=lockstep, bus=bus, log_path=log_path,
            realtime=RealtimeSettings(fifo_priority=args.fifo_priority, cpu=args.cpu),
            status=status, log_epoch=args.log_epoch, live=live_from_args(args), on_live=announce_live,
            stop=request)
        result = run_session(config, scenario, options)
    if status is not None:
        status.end()
    print_summary(result)
    if result.bringup_error:
        return EXIT_BRINGUP
    if request.signal is not None and result.summary.reason == Reason.USER_STOP.name:
        return 128 + request.signal  # the shell's convention: 130 for SIGINT, 143 for SIGTERM
    return EXIT_OK if result.ok else EXIT_SAFETY_STOP
