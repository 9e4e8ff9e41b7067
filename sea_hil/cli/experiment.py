"""``sea-hil experiment paper``: the paper's Sec. IV experiment on the virtual rig, with a report.

The experiment itself (runs, analysis, report) is :mod:`sea_hil.experiments.paper`.
"""

from __future__ import annotations

import argparse
import sys
from datetime import datetime
from pathlib import Path

from sea_hil.cli.common import add_config_args, config_from_args
from sea_hil.config.loading import load_scenario
from sea_hil.experiments.paper import CASES, SHORT_DURATION, Case, Metrics, analyse, claims, write_report
from sea_hil.host.driver import Driver
from sea_hil.resources import layout_path
from sea_hil.session import RunOptions, RunResult, run_session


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
    base_overrides = list(args.overrides)
    results: dict[str, tuple[Case, RunResult, Metrics, list[Path]]] = {}
    config = None
    for i, case in enumerate(CASES, 1):
        args.overrides = [*base_overrides, f"controller.safety.modulation={case.modulation}"]
        config = config_from_args(args)
        scenario = load_scenario(case.scenario, args.config_dir)
        duration = SHORT_DURATION if args.short else scenario.duration

        def progress(driver: Driver, i: int = i, case: Case = case, duration: float = duration) -> None:
            out_ = driver.last_output
            t = out_.t if out_ is not None else 0.0
            sys.stderr.write(f"\r  run {i}/{len(CASES)} {case.title:<34} t {t:6.2f} / {duration:.1f} s"
                             f"  {driver.supervisor.state.value:<8}")
            sys.stderr.flush()

        result = run_session(config, scenario, RunOptions(
            duration=duration, lockstep=True, log_path=out / f"paper-{case.key}.mcap",
            status=None if args.quiet else progress))
        if not args.quiet:
            progress_done = f"\r  run {i}/{len(CASES)} {case.title:<34} done: {result.summary.cycles} cycles"
            sys.stderr.write(progress_done.ljust(80) + "\n")
        if not result.ok or result.log_path is None:
            why = result.bringup_error or f"{result.summary.reason} {result.summary.reason_text}"
            print(f"sea-hil experiment: run '{case.key}' failed: {why}", file=sys.stderr)
            return 1
        metrics = analyse(result.log_path, config, scenario)
        figures = plot_log(result.log_path, out / f"figures-{case.key}")
        results[case.key] = (case, result, metrics, figures)
    assert config is not None
    report = write_report(out, config, results, args.short)
    m_off, m_on = results["off"][2], results["on"][2]
    print(f"\nsea-hil experiment paper: done. Peak E_p off {m_off.E_p_peak:.3f} J / "
          f"on {m_on.E_p_peak:.3f} J; "
          f"peak P_act (true) off {m_off.P_act_true_peak:.2f} W / on {m_on.P_act_true_peak:.2f} W.")
    for text, ok, numbers in claims(m_off, m_on, config):
        print(f"  [{'ok' if ok else '!!'}] {text}: {numbers}")
    print(f"\n  report : {report}")
    for case, result, _m, _f in results.values():
        print(f"  log    : {result.log_path}  ({case.title})")
    print(f"  layout : {layout_path()}  (Foxglove: open the .mcap, then Layout -> Import from file)")
    print(f"  inspect: sea-hil inspect {results['on'][1].log_path}")
    return 0
