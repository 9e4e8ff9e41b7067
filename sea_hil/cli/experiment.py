"""``sea-hil experiment paper|envelope|campaign``: whole experiments on the virtual rig, with a report.

``paper``: the paper's Sec. IV experiment (:mod:`sea_hil.experiments.paper`), with a quick release
envelope in its report by default (``--envelope quick|full|none``).  Exit code 0 when every claim
of the paper checked holds, 1 when one does not (named on stderr) or a run failed: CI's
``make run`` catches a broken reproduction.

``envelope``: the release envelope (:mod:`sea_hil.experiments.envelope`): peak released power vs
hold deflection per law, next to the physical bound.  It reports and does not judge: exit code 0
(1 only when a run fails to come up).  ``--point Q0 --law NAME [--phase P]`` runs one point again
with its full MCAP log.

``campaign``: the safety campaign (:mod:`sea_hil.cli.campaign`): policy families against every
guarantee of the safety layer, judged on the virtual rig's true state; exit code 1 when an episode
broke one.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from collections.abc import Callable
from datetime import datetime
from pathlib import Path

from sea_hil.cli.campaign import add_arguments as campaign_arguments
from sea_hil.cli.common import add_config_args, output_folder
from sea_hil.cli.terminal import StatusLine, wrapped_printer
from sea_hil.config.loading import load_config
from sea_hil.errors import ConfigError
from sea_hil.experiments import envelope as env_mod
from sea_hil.experiments import paper_run
from sea_hil.experiments.paper import (
    SHORT_DURATION,
    claims,
    failed,
    settings_line,
)
from sea_hil.experiments.paper_report import EnvelopeReport, write_report
from sea_hil.host.driver import Driver
from sea_hil.host.signals import stop_on_signals
from sea_hil.log.writer import rename_no_overwrite
from sea_hil.resources import CONFIG_DIR, layout_path
from sea_hil.session import RunResult

EXIT_CLAIM_FAILED = 1


#: what --envelope of `experiment paper` selects
ENVELOPES = {"quick": env_mod.QUICK, "full": env_mod.FULL}
#: options of one experiment only (dest -> the experiment)
ONLY = {"short": "paper", "envelope": "paper", "point": "envelope", "law": "envelope", "phase": "envelope",
        "episodes": "campaign", "seed": "campaign", "families": "campaign", "executor": "campaign",
        "duration": "campaign"}


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("name", choices=["paper", "envelope", "campaign"], help="the experiment to run")
    add_config_args(parser)
    parser.add_argument("--out", type=Path, default=None,
                        help="output directory (default runs/<experiment>-<time>)")
    parser.add_argument("--quiet", action="store_true", help="no progress line")
    paper = parser.add_argument_group("paper")
    paper.add_argument("--short", action="store_true", default=None,
                       help=f"shortened runs ({SHORT_DURATION:g} s simulated: first pull and release)")
    paper.add_argument("--envelope", choices=["quick", "full", "none"], default=None,
                       help="the release envelope in the report (default quick)")
    env = parser.add_argument_group("envelope (and the paper report's envelope)")
    env.add_argument("--jobs", type=int, default=None, metavar="N",
                     help="worker processes (default: the number of CPUs)")
    env.add_argument("--points", type=int, default=None, metavar="N",
                     help=f"hold deflections per law (default {env_mod.FULL.points}, "
                          f"--quick {env_mod.QUICK.points})")
    env.add_argument("--laws", default=None, metavar="A,B",
                     help=f"comma-separated laws (default all: {','.join(env_mod.LAWS)})")
    env.add_argument("--quick", action="store_true", default=None,
                     help=f"a coarse envelope: {env_mod.QUICK.points} points, {env_mod.QUICK.phases} "
                          "release phases")
    env.add_argument("--point", default=None, metavar="Q0",
                     help="run one hold deflection (rad, or q_s) again with its MCAP log (needs --law)")
    env.add_argument("--law", default=None, metavar="NAME", help="the law of --point")
    env.add_argument("--phase", type=float, default=None, metavar="P",
                     help="release phase of --point, fraction of a period in [0, 1) "
                          "(default: the worst of the sweep's phases)")
    campaign_arguments(parser)


def _check_options(args: argparse.Namespace) -> None:
    for dest, only in ONLY.items():
        if getattr(args, dest) is not None and args.name != only:
            raise ConfigError("command line", f"--{dest}", f"only for `sea-hil experiment {only}`")
    if args.quick is not None and args.name == "paper":
        raise ConfigError("command line", "--quick", "only for `sea-hil experiment envelope` or `campaign`")
    if args.jobs is not None and args.jobs < 1:
        raise ConfigError("command line", "--jobs", f"must be >= 1, not {args.jobs}")
    if args.points is not None and args.points < 3:
        raise ConfigError("command line", "--points", f"must be >= 3, not {args.points}")
    if args.name == "envelope":
        if (args.point is None) != (args.law is None):
            raise ConfigError("command line", "--point/--law", "give both (one point of one law) or neither")
        if args.phase is not None and args.point is None:
            raise ConfigError("command line", "--phase", "only with --point")
        if args.phase is not None and not 0.0 <= args.phase < 1.0:
            raise ConfigError("command line", "--phase", f"must be in [0, 1), not {args.phase}")


def _laws(args: argparse.Namespace) -> list[str] | None:
    if args.laws is None:
        return None
    names = [n.strip() for n in args.laws.split(",") if n.strip()]
    unknown = [n for n in names if n not in env_mod.LAWS]
    if unknown or not names:
        raise ConfigError("command line", "--laws", f"unknown law(s) {', '.join(unknown) or '(none)'}; "
                                                    f"known: {', '.join(env_mod.LAWS)}")
    return names


def _sweep(args: argparse.Namespace, settings: env_mod.SweepSettings, line: StatusLine,
           command: str) -> tuple[env_mod.Envelope, int | None]:
    """The envelope with a progress line, and the signal of an operator stop (None: no stop)."""
    started = time.monotonic()

    def progress(done: int, total: int, r: env_mod.PointResult) -> None:
        if not args.quiet:
            line.update(f"  envelope {done}/{total}  {r.law}  q0 {r.target:.3f} rad  peak "
                        f"{r.worst.peak_power:.3f} W  {time.monotonic() - started:.0f} s")

    with stop_on_signals() as request:
        env = env_mod.run_envelope(args.config_dir, list(args.overrides), settings, laws=_laws(args),
                                   jobs=args.jobs, progress=progress, stop=request, command=command)
    line.end()
    return env, (request.signal or signal.SIGINT) if env.interrupted else None


def _envelope_command(args: argparse.Namespace, quick: bool) -> str:
    """The ``sea-hil experiment envelope`` command that runs the same sweep (for the reports)."""
    parts = ["sea-hil experiment envelope", "--quick" if quick else ""]
    parts += [f"--{k} {getattr(args, k)}" for k in ("points", "laws") if getattr(args, k) is not None]
    if Path(args.config_dir) != Path(CONFIG_DIR):
        parts.append(f"--config-dir {args.config_dir}")
    parts += [f"--set {o}" for o in args.overrides]
    return " ".join(p for p in parts if p)


def run_envelope(args: argparse.Namespace) -> int:
    """``sea-hil experiment envelope``: the sweep, or one point with its log."""
    settings = env_mod.with_points(env_mod.QUICK if args.quick else env_mod.FULL, args.points)
    out: Path = args.out or Path("runs") / f"envelope-{datetime.now().strftime('%Y%m%d-%H%M%S')}"
    say = wrapped_printer(indent="       ")
    if args.point is not None:
        return _rerun(args, settings, out, say)
    line = StatusLine()
    command = _envelope_command(args, bool(args.quick))
    if not args.quiet:
        line.print(f"sea-hil experiment envelope: {settings.points} points x {settings.phases} release "
                   f"phases per law, jobs {args.jobs or 'all CPUs'}")
    env, stopped = _sweep(args, settings, line, command)
    if stopped is not None:
        print("sea-hil experiment: envelope stopped by the operator; no report", file=sys.stderr)
        return 128 + stopped
    paths = env_mod.write_outputs(env, out)
    print()
    say(f"sea-hil experiment envelope: done in {env.wall_s:.1f} s ({env.jobs} jobs).")
    for text in env_mod.summary_lines(env):
        say("  " + text.replace("**", ""))
    print()
    for kind in ("markdown", "json", "figure"):
        say(f"  {kind:<8}: {paths[kind]}")
    failed = [r for r in env.results for p in r.phases if p.end == "BRINGUP_FAILED"]
    if failed:
        print(f"sea-hil experiment envelope: {len(failed)} point(s) did not come up: "
              f"{failed[0].worst.end_text}", file=sys.stderr)
        return EXIT_CLAIM_FAILED
    return 0


def _rerun(args: argparse.Namespace, settings: env_mod.SweepSettings, out: Path,
           say: Callable[[str], None]) -> int:
    """``--point Q0 --law NAME [--phase P]``: one point again, with its full MCAP log."""
    base = load_config(args.config_dir, list(args.overrides))
    text = str(args.point).strip().lower()
    if text in ("q_s", "qs"):
        q0 = env_mod.switching_deflection(base)
    else:
        try:
            q0 = float(text)
        except ValueError:
            raise ConfigError("command line", "--point",
                              f"a deflection in rad or q_s, not {args.point!r}") from None
    if not (math.isfinite(q0) and q0 > 0.0):
        raise ConfigError("command line", "--point", f"must be a deflection > 0 rad, not {args.point!r}")
    if args.law not in env_mod.LAWS:
        raise ConfigError("command line", "--law",
                          f"unknown law {args.law!r}; known: {', '.join(env_mod.LAWS)}")
    [status] = env_mod.law_status(args.config_dir, list(args.overrides), [args.law])
    if not status.available:
        raise ConfigError("command line", "--law", f"{args.law} is not available: {status.reason}")
    output_folder(out, "--out")
    log_path = out / f"envelope-{args.law}-q{q0:.4f}.mcap.tmp"  # named by its phase once known
    with stop_on_signals() as request:
        run, bound, tried = env_mod.rerun_point(args.config_dir, list(args.overrides), args.law, q0,
                                                args.phase, settings, log_path, stop=request)
    named = out / f"envelope-{args.law}-q{q0:.4f}-phase{run.phase:g}.mcap"
    rename_no_overwrite(log_path, named)
    log_path = named
    if request.signal is not None:
        print(f"sea-hil experiment: stopped by the operator (log {log_path})", file=sys.stderr)
        return 128 + request.signal
    if tried:
        say("phases tried: " + ", ".join(f"{p.phase:g}: {p.peak_power:.4f} W" for p in tried)
            + f"; logged the worst, {run.phase:g}")
    say(f"{args.law} at target {q0!r} rad, release phase {run.phase:g}: hold {run.hold_deflection:.4f} rad, "
        f"{run.hold_torque:.4f} Nm; peak true P_act {run.peak_power:.4f} W at +{run.peak_time * 1e3:.1f} ms "
        f"(measured {run.peak_power_measured:.4f} W); energy {run.energy * 1e3:.2f} mJ; "
        f"{run.time_above:.3f} s above P_max; bound {bound.peak_power:.4f} W; ended {run.end}")
    say(f"log    : {log_path}")
    say(f"inspect: sea-hil inspect {log_path}")
    say(f"layout : {layout_path()}  (Foxglove: open the .mcap, then Layout -> Import from file)")
    return 0 if run.end != "BRINGUP_FAILED" else EXIT_CLAIM_FAILED


def run(args: argparse.Namespace) -> int:
    _check_options(args)
    if args.name == "envelope":
        return run_envelope(args)
    if args.name == "campaign":
        from sea_hil.cli.campaign import run as run_campaign

        return run_campaign(args)
    return run_paper(args)


def run_paper(args: argparse.Namespace) -> int:
    """``sea-hil experiment paper``: the runs, their claims, the envelope, the report."""
    out: Path = args.out or Path("runs") / f"paper-{datetime.now().strftime('%Y%m%d-%H%M%S')}"
    output_folder(out, "--out")
    overrides = list(args.overrides)
    note = wrapped_printer(stream=sys.stderr)
    if any(o.split("=", 1)[0].strip() == "controller.safety.modulation" for o in overrides):
        note("sea-hil experiment: note: controller.safety.modulation is set per run by the experiment; "
             "the --set of it is replaced")
    # every run's configuration first: a bad --set (or an unstable gain set) fails before any run
    planned = paper_run.plan(args.config_dir, overrides, bool(args.short))
    titles = [p.title for p in planned]
    width = max(map(len, titles))
    if not args.quiet:
        note(f"sea-hil experiment paper: {settings_line([(p.case.key, p.config) for p in planned])}; "
             "overrides: " + (" ".join(f"--set {o}" for o in overrides) if overrides else "none"))
    line = StatusLine()
    number = {p.case.key: i for i, p in enumerate(planned, 1)}

    def progress(p: paper_run.Planned, driver: Driver) -> None:
        out_ = driver.last_output
        t = out_.t if out_ is not None else 0.0
        line.update(f"  run {number[p.case.key]}/{len(planned)} {p.title:<{width}}  t {t:6.2f} / "
                    f"{p.duration:.1f} s  {driver.state.value}")

    def done(p: paper_run.Planned, result: RunResult) -> None:
        if not args.quiet:
            line.print(f"  run {number[p.case.key]}/{len(planned)} {p.title:<{width}}  done: "
                       f"{result.summary.cycles} cycles")

    ran = paper_run.run_cases(planned, out, progress=None if args.quiet else progress, done=done)
    if ran.stopped_by is not None:  # Ctrl-C / SIGTERM: this run's log is finished, no report
        line.end()
        where = ran.last.log_path if ran.last is not None else None
        print(f"sea-hil experiment: stopped by the operator during run "
              f"'{planned[len(ran.runs)].case.key}' (log {where}); no report", file=sys.stderr)
        return 128 + ran.stopped_by
    if ran.failed:
        print(f"sea-hil experiment: {ran.failed}", file=sys.stderr)
        return EXIT_CLAIM_FAILED
    runs = ran.runs
    by_key = {r.case.key: r for r in runs}
    verdicts = claims(by_key["off"].metrics, by_key["on"].metrics, by_key["on"].config)
    envelope: EnvelopeReport | None = None
    choice = args.envelope or "quick"
    if choice != "none":
        settings = env_mod.with_points(ENVELOPES[choice], args.points)
        env, stopped = _sweep(args, settings, line, _envelope_command(args, choice == "quick"))
        if stopped is not None:
            print("sea-hil experiment: stopped by the operator during the envelope; no report",
                  file=sys.stderr)
            return 128 + stopped
        if not args.quiet:
            line.print(f"  envelope ({choice}) done: {len(env.results)} points in {env.wall_s:.1f} s")
        envelope = EnvelopeReport(env, env_mod.write_outputs(env, out / "envelope"))
    report = write_report(out, runs, verdicts, short=bool(args.short), overrides=overrides,
                          config_dir=args.config_dir, envelope=envelope)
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
    if envelope is not None:
        say(f"  envelope: {envelope.paths['markdown']}")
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
