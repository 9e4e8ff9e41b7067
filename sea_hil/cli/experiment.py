"""``sea-hil experiment paper``: the paper's Sec. IV experiment on the virtual rig, with a report.

The experiment itself (runs, analysis, report) is :mod:`sea_hil.experiments.paper`.  Exit code 0
when every claim of the paper checked holds, 1 when one does not (named on stderr) or a run
failed: CI's ``make run`` catches a broken reproduction.
"""

from __future__ import annotations

import argparse
import sys
from datetime import datetime
from pathlib import Path

from sea_hil.cli.common import add_config_args
from sea_hil.cli.terminal import StatusLine, wrapped_printer
from sea_hil.config.loading import load_config, load_scenario
from sea_hil.control.stability import check_stability
from sea_hil.experiments.paper import (
    CASES,
    SHORT_DURATION,
    RunReport,
    analyse,
    case_title,
    claims,
    failed,
    settings_line,
    write_report,
)
from sea_hil.host.driver import Driver
from sea_hil.host.signals import stop_on_signals
from sea_hil.resources import layout_path
from sea_hil.session import RunOptions, run_session

EXIT_CLAIM_FAILED = 1


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("name", choices=["paper"], help="the experiment to run")
    add_config_args(parser)
    parser.add_argument("--out", type=Path, default=None, help="output directory (default runs/paper-<time>)")
    parser.add_argument("--short", action="store_true",
                        help=f"shortened runs ({SHORT_DURATION:g} s simulated: first pull and release)")
    parser.add_argument("--quiet", action="store_true", help="no progress line")


def run(args: argparse.Namespace) -> int:
    from sea_hil.log.plot import plot_log

    out: Path = args.out or Path("runs") / f"paper-{datetime.now().strftime('%Y%m%d-%H%M%S')}"
    out.mkdir(parents=True, exist_ok=True)
    overrides = list(args.overrides)
    note = wrapped_printer(stream=sys.stderr)
    if any(o.split("=", 1)[0].strip() == "controller.safety.modulation" for o in overrides):
        note("sea-hil experiment: note: controller.safety.modulation is set per run by the experiment; "
             "the --set of it is replaced")
    # every run's configuration first: a bad --set (or an unstable gain set) fails before any run
    configs = [load_config(args.config_dir, [*overrides, *case.run_overrides()]) for case in CASES]
    for config in configs:
        check_stability(config)
    scenarios = [load_scenario(case.scenario, args.config_dir) for case in CASES]
    titles = [case_title(case, config) for case, config in zip(CASES, configs, strict=True)]
    width = max(map(len, titles))
    keys = [case.key for case in CASES]
    if not args.quiet:
        note(f"sea-hil experiment paper: {settings_line(list(zip(keys, configs, strict=True)))}; overrides: "
             + (" ".join(f"--set {o}" for o in overrides) if overrides else "none"))
    runs: list[RunReport] = []
    plan = list(zip(CASES, configs, scenarios, titles, strict=True))
    line = StatusLine()
    for i, (case, config, scenario, title) in enumerate(plan, 1):
        duration = SHORT_DURATION if args.short else scenario.duration

        def progress(driver: Driver, i: int = i, title: str = title, duration: float = duration) -> None:
            out_ = driver.last_output
            t = out_.t if out_ is not None else 0.0
            line.update(f"  run {i}/{len(CASES)} {title:<{width}}  t {t:6.2f} / {duration:.1f} s"
                        f"  {driver.supervisor.state.value}")

        with stop_on_signals() as request:
            result = run_session(config, scenario, RunOptions(
                duration=duration, lockstep=True, log_path=out / f"paper-{case.key}.mcap",
                status=None if args.quiet else progress, stop=request))
        if request.signal is not None:  # Ctrl-C / SIGTERM: this run's log is finished, no report
            line.end()
            print(f"sea-hil experiment: stopped by the operator during run '{case.key}' (log "
                  f"{result.log_path}); no report", file=sys.stderr)
            return 128 + request.signal
        if not args.quiet:
            line.print(f"  run {i}/{len(CASES)} {title:<{width}}  done: {result.summary.cycles} cycles")
        if not result.ok or result.log_path is None:
            why = result.bringup_error or f"{result.summary.reason} {result.summary.reason_text}"
            print(f"sea-hil experiment: run '{case.key}' ({title}) failed: {why}", file=sys.stderr)
            return EXIT_CLAIM_FAILED
        metrics = analyse(result.log_path, config, scenario)
        figures = plot_log(result.log_path, out / f"figures-{case.key}")
        runs.append(RunReport(case, config, scenario, metrics, result.log_path, result.summary.cycles,
                              figures))
    by_key = {r.case.key: r for r in runs}
    verdicts = claims(by_key["off"].metrics, by_key["on"].metrics, by_key["on"].config)
    report = write_report(out, runs, verdicts, short=args.short, overrides=overrides,
                          config_dir=args.config_dir)
    m_off, m_on = by_key["off"].metrics, by_key["on"].metrics
    say = wrapped_printer(indent="       ")
    print()
    say(f"sea-hil experiment paper: done. Peak E_p off {m_off.E_p_peak:.3f} J / on {m_on.E_p_peak:.3f} J; "
        f"peak P_act (true) off {m_off.P_act_true_peak:.2f} W / on {m_on.P_act_true_peak:.2f} W.")
    say(f"  in force: {settings_line([(r.case.key, r.config) for r in runs])}")
    say("  overrides: " + (" ".join(f"--set {o}" for o in overrides) if overrides else "none"))
    for c in verdicts:
        say(f"  [{'ok' if c.holds else '!!'}] {c.text}: {c.numbers}")
        if not c.holds:
            say(f"       does NOT hold: {c.why_not}")
    print()
    say(f"  report : {report}")
    for r, title in zip(runs, titles, strict=True):
        say(f"  log    : {r.log_path}  ({title})")
    say(f"  layout : {layout_path()}  (Foxglove: open the .mcap, then Layout -> Import from file)")
    say(f"  inspect: sea-hil inspect {by_key['on'].log_path}")
    bad = failed(verdicts)
    if bad:
        print(f"sea-hil experiment paper: {len(bad)} of {len(verdicts)} claims of the paper do NOT hold: "
              + "; ".join(f"{c.key} ({c.text}: {c.why_not})" for c in bad), file=sys.stderr)
        return EXIT_CLAIM_FAILED
    return 0
