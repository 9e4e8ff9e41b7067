"""The paper experiment in real time beside 0, 1, 2 and 3 CPU-bound processes: what a busy machine does.

A benchmark, not a test (wall-clock timing depends on the machine): for each load level it starts
that many CPU-bound processes (each a bounded busy loop, stopped when the level is done), runs the
paper's ``paper-pull-release`` scenario in real time on the in-process virtual rig ``--runs`` times
(law ``--law``, default on), and reports per level: how the runs ended (END_OF_RUN or the stop
reason), the host's lateness (p50 / p99 / max over all cycles), the cycles whose
sample-to-command latency left the range the stability check verified (``rig.bus.command_latency``),
and the true peak energy of the load and the spring (``M q_dot^2 / 2 + tau^2 / 2k``) and the true peak
power ``P_act`` of each run, from the virtual rig's ground truth.  Markdown on stdout
(docs/performance.md, "A busy machine")::

    python tools/bench_cpu_load.py                # 0-3 processes, 5 runs each, 7 s runs
    python tools/bench_cpu_load.py --levels 0,3 --runs 2 --duration 3
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
from dataclasses import dataclass

from test_busy import burn  # tools/test_busy.py: the same CPU-bound load

from sea_hil.config.loading import load_config, load_scenario
from sea_hil.rig.plant import Truth
from sea_hil.session import RunOptions, run_session

#: s a load process runs at most (a bounded loop: it ends even if the benchmark is killed)
LOAD_LIMIT = 3600.0


@dataclass
class Run:
    """One real-time run: how it ended and what the rig really did."""

    ended: str  # END_OF_RUN or the stop's reason
    lateness: dict[str, float]  # s: p50, p99, p99.9, max over the run's cycles
    out_of_range: int  # cycles beyond the latency the stability check verified
    energy: float  # J, true peak M q_dot^2 / 2 + tau^2 / 2k
    power: float  # W, true peak P_act


def run_level(processes: int, runs: int, duration: float, law: str) -> list[Run]:
    """``runs`` real-time runs beside ``processes`` CPU-bound processes."""
    config = load_config(overrides=[f"controller.safety.modulation={law}"])
    scenario = load_scenario("paper-pull-release")
    M, k = config.rig.plant.load_inertia, config.rig.plant.spring_stiffness
    stop = multiprocessing.Event()
    workers = [multiprocessing.Process(target=burn, args=(stop, LOAD_LIMIT), daemon=True)
               for _ in range(processes)]
    for w in workers:
        w.start()
    out = []
    try:
        for _ in range(runs):
            truth: list[Truth] = []
            result = run_session(config, scenario, RunOptions(duration=duration, lockstep=False,
                                                              on_truth=truth.append))
            s = result.summary
            out.append(Run(
                ended=s.reason or f"did not run: {result.bringup_error}",
                lateness=s.lateness, out_of_range=s.host_timing_out,
                energy=max((0.5 * M * tr.q_dot ** 2 + 0.5 * tr.tau ** 2 / k for tr in truth), default=0.0),
                power=max((tr.P_act for tr in truth), default=0.0)))
    finally:
        stop.set()
        for w in workers:
            w.join(timeout=5.0)
    return out


def _ms(values: list[float]) -> str:
    finite = [v for v in values if math.isfinite(v)]
    return f"{max(finite) * 1e3:.1f}" if finite else "-"


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    parser.add_argument("--levels", default="0,1,2,3", help="CPU-bound processes per level, e.g. 0,1,2,3")
    parser.add_argument("--runs", type=int, default=5, help="runs per level")
    parser.add_argument("--duration", type=float, default=7.0, help="s per run")
    parser.add_argument("--law", default="on", choices=["off", "on", "release_aware"])
    args = parser.parse_args()
    levels = [int(x) for x in args.levels.split(",")]
    print(f"paper-pull-release in real time, law {args.law}, {args.runs} runs of {args.duration:g} s per "
          f"level, {multiprocessing.cpu_count()} CPUs\n")
    print("| CPU-bound processes | how the runs ended | lateness p50 / p99 / max (ms, worst run) | "
          "cycles beyond the verified latency (per run) | true peak energy (J, per run) | "
          "true peak P_act (W, per run) |")
    print("|---|---|---|---|---|---|")
    for n in levels:
        runs = run_level(n, args.runs, args.duration, args.law)
        ended = [r.ended for r in runs]
        ends = ", ".join(f"{e} x{ended.count(e)}" for e in sorted(set(ended)))
        late = " / ".join(_ms([r.lateness.get(p, math.nan) for r in runs]) for p in ("p50", "p99", "max"))
        print(f"| {n} | {ends} | {late} | {' '.join(str(r.out_of_range) for r in runs)} | "
              f"{' '.join(f'{r.energy:.3f}' for r in runs)} | {' '.join(f'{r.power:.2f}' for r in runs)} |",
              flush=True)


if __name__ == "__main__":
    main()
