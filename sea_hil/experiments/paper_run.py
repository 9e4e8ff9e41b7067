"""The runs of the paper's Sec. IV experiment: each :data:`~sea_hil.experiments.paper.CASES` entry
on the virtual rig in lockstep, its log analysed and plotted (the shell around
:mod:`sea_hil.experiments.paper`, whose analysis and claims are pure; ``sea-hil experiment paper``
prints around it).

Every case's configuration is loaded and checked before any run, so that a bad ``--set`` or an
unstable gain set fails before the first log is written.  An operator stop (SIGINT, SIGTERM)
ends the current run with its log finished and no further runs.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from sea_hil.config.loading import load_config, load_scenario
from sea_hil.config.model import Config
from sea_hil.config.scenario import Scenario
from sea_hil.control.stability import check_stability
from sea_hil.experiments.paper import CASES, SHORT_DURATION, Case, analyse, case_title
from sea_hil.experiments.paper_report import RunReport
from sea_hil.host.driver import Driver
from sea_hil.host.signals import stop_on_signals
from sea_hil.session import RunOptions, RunResult, run_session


@dataclass(frozen=True)
class Planned:
    """One case with the configuration, scenario, title and duration (s) it runs with."""

    case: Case
    config: Config
    scenario: Scenario
    title: str
    duration: float


@dataclass
class PaperRuns:
    """What the runs gave: the reports of the runs that finished, and why they stopped early."""

    runs: list[RunReport] = field(default_factory=list)
    stopped_by: int | None = None  # the signal of an operator stop
    failed: str = ""  # a run that did not end as it should: which and why
    last: RunResult | None = None  # the last run's result


def plan(config_dir: Path | str, overrides: Sequence[str], short: bool) -> list[Planned]:
    """Every case's configuration (checked for stability), scenario, title and duration."""
    planned = []
    for case in CASES:
        config = load_config(config_dir, [*overrides, *case.run_overrides()])
        check_stability(config)
        scenario = load_scenario(case.scenario, config_dir)
        planned.append(Planned(case, config, scenario, case_title(case, config),
                               SHORT_DURATION if short else scenario.duration))
    return planned


def run_cases(planned: Sequence[Planned], out: Path, *,
              progress: Callable[[Planned, Driver], None] | None = None,
              done: Callable[[Planned, RunResult], None] | None = None) -> PaperRuns:
    """Run the planned cases in order into ``out`` (``paper-<key>.mcap``, ``figures-<key>/``).

    ``progress(planned, driver)`` is called from a status thread while a run runs; ``done`` after
    each run.  Stops at an operator stop or at the first run that does not end normally.
    """
    from sea_hil.log.plot import plot_log

    result = PaperRuns()
    for p in planned:
        status = None if progress is None else (lambda driver, p=p: progress(p, driver))
        with stop_on_signals() as request:
            run = run_session(p.config, p.scenario, RunOptions(
                duration=p.duration, lockstep=True, log_path=out / f"paper-{p.case.key}.mcap",
                status=status, stop=request))
        result.last = run
        if request.signal is not None:  # this run's log is finished; no further runs
            result.stopped_by = request.signal
            return result
        if done is not None:
            done(p, run)
        if not run.ok or run.log_path is None:
            why = run.bringup_error or f"{run.summary.reason} {run.summary.reason_text}"
            result.failed = f"run '{p.case.key}' ({p.title}) failed: {why}"
            return result
        metrics = analyse(run.log_path, p.config, p.scenario)
        figures = plot_log(run.log_path, out / f"figures-{p.case.key}")
        result.runs.append(RunReport(p.case, p.config, p.scenario, metrics, run.log_path,
                                     run.summary.cycles, figures))
    return result
