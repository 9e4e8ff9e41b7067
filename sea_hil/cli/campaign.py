"""``sea-hil experiment campaign``: the safety layer attacked by policy families, judged on the truth.

Draws ``--episodes`` episodes from ``--seed`` (families x scenarios x laws x rig variations, see
:mod:`sea_hil.experiments.campaign`), runs them on ``--executor`` (local processes, ``--jobs``; or a
Dask cluster), shows a progress line, shrinks each failing episode to a minimal policy and writes
its reproducer with an MCAP log, and writes the report (``report.md``, ``campaign.json``,
``campaign.png``).  Exit code 0 when no episode broke a guarantee, 1 when one did (named on
stderr), 130/143 when stopped by the operator (the episodes done are reported).
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sea_hil.cli.common import output_folder
from sea_hil.cli.terminal import StatusLine, wrapped_printer
from sea_hil.errors import ConfigError
from sea_hil.host.signals import stop_on_signals

if TYPE_CHECKING:
    from sea_hil.experiments.campaign.episode import EpisodeResult
    from sea_hil.experiments.campaign.runner import Campaign, Settings

EXIT_VIOLATED = 1
#: ``--quick``: the CI campaign (a minute on two cores)
QUICK_EPISODES = 120
#: the default number of episodes (the campaign's done criterion)
EPISODES = 10_000
#: simulated seconds per episode
DURATION = 5.0
#: failing episodes shrunk and written out at most (the rest are listed)
MAX_REPRODUCERS = 5


def add_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("campaign")
    group.add_argument("--episodes", type=int, default=None, metavar="N",
                       help=f"episodes (default {EPISODES}, --quick {QUICK_EPISODES})")
    group.add_argument("--seed", type=int, default=None, metavar="S", help="the campaign's seed (default 1)")
    group.add_argument("--families", default=None, metavar="A,B",
                       help="comma-separated policy families (default all: see "
                            "sea_hil.experiments.campaign.families)")
    group.add_argument("--executor", default=None, metavar="KIND",
                       help="local (default: processes of this machine), dask (a local Dask cluster) "
                            "or dask:tcp://HOST:PORT (an existing one)")
    group.add_argument("--duration", type=float, default=None, metavar="S",
                       help=f"simulated seconds per episode (default {DURATION:g})")


def _families(text: str | None) -> tuple[str, ...]:
    from sea_hil.experiments.campaign.families import FAMILIES

    if text is None:
        return tuple(FAMILIES)
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    unknown = [n for n in names if n not in FAMILIES]
    if unknown or not names:
        raise ConfigError("command line", "--families", f"unknown {', '.join(unknown) or '(none)'}; "
                                                        f"known: {', '.join(FAMILIES)}")
    return names


def settings_of(args: argparse.Namespace) -> Settings:
    """The campaign's settings from the command line (ConfigError naming a bad option)."""
    from sea_hil.experiments.campaign.runner import LAWS, RATES, SCENARIOS, Settings

    episodes = args.episodes if args.episodes is not None else (QUICK_EPISODES if args.quick else EPISODES)
    if episodes < 1:
        raise ConfigError("command line", "--episodes", f"must be >= 1, not {episodes}")
    duration = DURATION if args.duration is None else args.duration
    if not 0.1 <= duration <= 60.0:
        raise ConfigError("command line", "--duration", f"{duration!r} s: allowed [0.1, 60] s")
    return Settings(seed=1 if args.seed is None else args.seed, episodes=episodes, duration=duration,
                    families=_families(args.families), laws=LAWS, rates=RATES, scenarios=SCENARIOS,
                    config_dir=str(args.config_dir), overrides=tuple(args.overrides))


def _command(args: argparse.Namespace, settings: Settings) -> str:
    parts = ["sea-hil experiment campaign", f"--seed {settings.seed}", f"--episodes {settings.episodes}"]
    if args.families:
        parts.append(f"--families {args.families}")
    if args.duration is not None:
        parts.append(f"--duration {args.duration:g}")
    parts += [f"--set {o}" for o in settings.overrides]
    return " ".join(parts)


def _shrink_failures(campaign: Campaign, out: Path, say: Any) -> list[dict[str, Any]]:
    """Each failing episode (up to MAX_REPRODUCERS) shrunk, written as a reproducer with its log."""
    from sea_hil.experiments.campaign.shrink import shrink, write_reproducer

    s = campaign.settings
    written: list[dict[str, Any]] = []
    for result in campaign.failures[:MAX_REPRODUCERS]:
        guarantee = result.violations[0].guarantee if result.violations else "integrity"
        say(f"  shrinking episode {result.spec.index} ({result.spec.family}, {guarantee}) ...")
        shrunk = shrink(result, guarantee, s.config_dir, s.overrides)
        entry: dict[str, Any] = {"index": result.spec.index, "family": result.spec.family,
                                 "guarantee": guarantee}
        if shrunk is None:
            entry["note"] = "its recorded run does not break the guarantee again"
        else:
            script, log = write_reproducer(shrunk, out / "failures", s.config_dir, s.overrides)
            entry.update(script=str(script), log=str(log), calls=shrunk.calls, runs=shrunk.runs)
        written.append(entry)
    return written


def run(args: argparse.Namespace) -> int:
    """``sea-hil experiment campaign`` (see the module docstring)."""
    from sea_hil.experiments.campaign.report import summary_lines, write_report
    from sea_hil.experiments.campaign.runner import run_campaign

    settings = settings_of(args)
    if args.jobs is not None and args.jobs < 1:
        raise ConfigError("command line", "--jobs", f"must be >= 1, not {args.jobs}")
    out: Path = args.out or Path("runs") / f"campaign-{datetime.now().strftime('%Y%m%d-%H%M%S')}"
    output_folder(out, "--out")
    say = wrapped_printer(indent="       ")
    line = StatusLine()
    kind = args.executor or "local"
    if not args.quiet:
        line.print(f"sea-hil experiment campaign: {settings.episodes} episodes of {settings.duration:g} s, "
                   f"seed {settings.seed}, {kind}, jobs {args.jobs or 'all CPUs'}")
    started = time.monotonic()
    broken = [0]

    def progress(done: int, total: int, r: EpisodeResult) -> None:
        broken[0] += 0 if r.passed or r.skipped else 1
        if not args.quiet:
            elapsed = time.monotonic() - started
            eta = elapsed / done * (total - done)
            line.update(f"  campaign {done}/{total}  broken {broken[0]}  {elapsed:.0f} s, ~{eta:.0f} s to go")

    with stop_on_signals() as request:
        campaign = run_campaign(settings, executor_kind=kind, jobs=args.jobs, progress=progress,
                                stopped=request.stop.is_set)
    line.end()
    failures = _shrink_failures(campaign, out, say) if campaign.failures and not campaign.interrupted else []
    paths = write_report(campaign, out, failures, _command(args, settings))
    print()
    for text in summary_lines(campaign):
        say("  " + text)
    print()
    for name in ("markdown", "json", "figure"):
        say(f"  {name:<8}: {paths[name]}")
    for f in failures:
        if f.get("script"):
            say(f"  failure : {f['script']} ({f['guarantee']}, {f['calls']} call(s))")
    if campaign.interrupted:
        print("sea-hil experiment campaign: stopped by the operator; the report holds the episodes done",
              file=sys.stderr)
        return 128 + (request.signal or signal.SIGINT)
    if campaign.failures:
        first = campaign.failures[0]
        what = ", ".join(v.guarantee for v in first.violations) or first.error
        print(f"sea-hil experiment campaign: {len(campaign.failures)} episode(s) broke a guarantee, first "
              f"{first.spec.label}: {what}", file=sys.stderr)
        return EXIT_VIOLATED
    return 0
