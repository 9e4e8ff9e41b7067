"""Running a campaign: episodes drawn from a seed, run on an executor, gathered in index order.

:func:`run_campaign` draws :class:`~sea_hil.experiments.campaign.episode.EpisodeSpec` s from the
campaign's seed (:func:`~sea_hil.experiments.campaign.episode.draw_specs`), runs them in chunks on
an executor and returns a :class:`Campaign` with every result sorted by episode index, so the
results do not depend on the executor, the number of jobs or the order the chunks finish in.

Executors (``--executor``):

* ``local`` -- worker processes of this machine (:class:`concurrent.futures.ProcessPoolExecutor`,
  forkserver; ``--jobs``, default the number of CPUs); ``jobs = 1`` runs in this process;
* ``dask`` -- Dask distributed: ``dask`` starts a :class:`distributed.LocalCluster` of ``--jobs``
  worker processes on 127.0.0.1, ``dask:tcp://HOST:PORT`` uses the scheduler of an existing
  cluster (its workers need sea-hil installed).  The same chunks through
  ``Client.get_executor()``, so the results are identical to ``local``.

Episodes run without a log and without recording the policy's calls (the cheapest path); a
failing one is run again in the parent with its trace recorded, shrunk and written out with its
log (:mod:`sea_hil.experiments.campaign.shrink`).
"""

from __future__ import annotations

import concurrent.futures
import gc
import math
import multiprocessing
import os
import signal
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

from sea_hil.config.loading import load_config
from sea_hil.errors import ConfigError
from sea_hil.experiments.campaign.episode import EpisodeResult, EpisodeSpec, draw_specs, run_episode
from sea_hil.experiments.campaign.families import FAMILIES
from sea_hil.resources import CONFIG_DIR

#: laws judged by default (modulation off has no limits to judge; it may be asked for)
LAWS = ("on", "release-aware", "dissipative")
#: control rates and their weights in the draw: most episodes at the paper's 200 Hz (an episode
#: at 1 kHz costs five times one at 200 Hz)
RATES = ((200, 0.8), (500, 0.15), (1000, 0.05))
#: the worlds: the API's free load and the shipped scenarios with a hand, a wall, a pulse
SCENARIOS = ("free", "free-release", "paper-pull-release", "collision", "impulse")
#: episodes per task handed to a worker (fewer round trips; a chunk runs in order)
CHUNK = 25


@dataclass(frozen=True)
class Settings:
    """What a campaign runs (its results depend on these and on the configuration only)."""

    seed: int = 1
    episodes: int = 10_000  # sea_hil.cli.campaign.EPISODES
    duration: float = 5.0
    families: tuple[str, ...] = tuple(FAMILIES)
    laws: tuple[str, ...] = LAWS
    rates: tuple[tuple[int, float], ...] = RATES
    scenarios: tuple[str, ...] = SCENARIOS
    config_dir: str = str(CONFIG_DIR)
    overrides: tuple[str, ...] = ()


@dataclass
class Campaign:
    """The results of a campaign, in episode order, and what it took."""

    settings: Settings
    results: list[EpisodeResult] = field(default_factory=list)
    executor: str = "local"
    jobs: int = 1
    wall_s: float = 0.0
    interrupted: bool = False

    @property
    def failures(self) -> list[EpisodeResult]:
        return [r for r in self.results if not r.skipped and not r.passed]


def _run_chunk(specs: Sequence[EpisodeSpec], config_dir: str,
               overrides: tuple[str, ...]) -> list[EpisodeResult]:
    """One task: its episodes in order, no log, no trace (a worker's whole job).  The cycle
    collector is off while an episode runs (its per-cycle objects hold no cycles; ~8 % of the time)
    and sweeps the young generations after each."""
    results = []
    enabled = gc.isenabled()
    gc.disable()
    try:
        for spec in specs:
            results.append(run_episode(spec, config_dir, overrides, record=False))
            gc.collect(1)
    finally:
        if enabled:
            gc.enable()
    return results


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextmanager
def executor(kind: str, jobs: int) -> Iterator[concurrent.futures.Executor]:
    """A :class:`concurrent.futures.Executor` of ``kind`` (``local``, ``dask``, ``dask:ADDRESS``)."""
    if kind == "local":
        methods = multiprocessing.get_all_start_methods()
        ctx = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
        if ctx.get_start_method() == "forkserver":
            ctx.set_forkserver_preload([__name__])
        with concurrent.futures.ProcessPoolExecutor(max_workers=jobs, mp_context=ctx,
                                                    initializer=_ignore_sigint) as pool:
            yield pool
        return
    if kind == "dask" or kind.startswith("dask:"):
        try:
            from distributed import Client, LocalCluster
        except ImportError:  # pragma: no cover - the campaign extra is installed in CI
            raise ConfigError("--executor", kind,
                              "needs Dask distributed: pip install 'sea-hil[campaign]'") from None
        address = kind.partition(":")[2]
        if address:
            client = Client(address)
            try:
                yield client.get_executor()
            finally:
                client.close()
            return
        with LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True, host="127.0.0.1",
                          dashboard_address=None, silence_logs=40) as cluster, Client(cluster) as client:
            yield client.get_executor()
        return
    raise ConfigError("--executor", kind, "expected local, dask or dask:tcp://HOST:PORT")


def run_campaign(settings: Settings, *, executor_kind: str = "local", jobs: int | None = None,
                 progress: Callable[[int, int, EpisodeResult], None] | None = None,
                 stopped: Callable[[], bool] | None = None) -> Campaign:
    """Run the episodes of ``settings`` (see the module docstring); ``progress(done, total, result)``
    after each episode, ``stopped()`` asked between chunks (an operator stop: no new chunk starts)."""
    start = time.monotonic()
    latency = load_config(settings.config_dir, list(settings.overrides)).rig.bus.command_latency
    specs = draw_specs(settings.seed, settings.episodes, settings.families, settings.laws, settings.rates,
                       settings.scenarios, settings.duration, latency=latency)
    jobs = max(1, min(jobs or os.cpu_count() or 1, math.ceil(len(specs) / CHUNK) or 1))
    campaign = Campaign(settings, executor=executor_kind, jobs=jobs)
    results: list[EpisodeResult] = []

    def done(chunk: list[EpisodeResult]) -> None:
        for r in chunk:
            results.append(r)
            if progress is not None:
                progress(len(results), len(specs), r)

    chunks = [specs[i:i + CHUNK] for i in range(0, len(specs), CHUNK)]
    args = (settings.config_dir, settings.overrides)
    if jobs == 1 and executor_kind == "local":
        for chunk in chunks:
            if stopped is not None and stopped():
                break
            done(_run_chunk(chunk, *args))
    else:
        with executor(executor_kind, jobs) as pool:
            pending: set[concurrent.futures.Future[Any]] = set()
            queue = list(reversed(chunks))
            try:
                while queue or pending:
                    while queue and len(pending) < 2 * jobs and not (stopped is not None and stopped()):
                        pending.add(pool.submit(_run_chunk, queue.pop(), *args))
                    if not pending:
                        break
                    finished, pending = concurrent.futures.wait(
                        pending, timeout=0.2, return_when=concurrent.futures.FIRST_COMPLETED)
                    for fut in finished:
                        done(fut.result())
                    if stopped is not None and stopped():
                        queue.clear()
            finally:
                for fut in pending:
                    fut.cancel()
    campaign.interrupted = len(results) < len(specs)
    campaign.results = sorted(results, key=lambda r: r.spec.index)
    campaign.wall_s = time.monotonic() - start
    return campaign
