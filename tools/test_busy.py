"""The test suite on a busy machine: what ``make test-busy`` runs.

Beside the whole suite (``pytest -q``), for as long as it runs: ``--burners`` CPU-bound processes
(3 by default) and a second copy of the wall-clock tests (``pytest -m realtime``) in a loop, the
load under which a developer's machine runs CI (other suites with real-time work beside it).
Every background process is bounded (``--limit`` s at most) and stopped when the suite ends.
Exit code: the suite's.  The background copies' results are reported, not judged: they compete
for the same machine on purpose.

    python tools/test_busy.py                 # 3 burners + the wall-clock tests in a loop
    python tools/test_busy.py --burners 6 -- tests/test_realtime.py   # pytest arguments after --
"""

from __future__ import annotations

import argparse
import multiprocessing
import multiprocessing.synchronize
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: s any background process runs at most (the loops end even if this script is killed)
LIMIT = 3600.0


def burn(stop: multiprocessing.synchronize.Event, limit: float) -> None:
    """A CPU-bound loop until ``stop`` is set or ``limit`` s have passed (tools/bench_cpu_load.py
    uses it too)."""
    end = time.monotonic() + limit
    x = 0
    while not stop.is_set() and time.monotonic() < end:
        for _ in range(100_000):
            x = (x * 1103515245 + 12345) & 0x7FFFFFFF


def _wallclock_loop(stop: multiprocessing.synchronize.Event, limit: float,
                    results: multiprocessing.Queue[int]) -> None:
    """The wall-clock tests again and again (each run's exit code into ``results``)."""
    end = time.monotonic() + limit
    while not stop.is_set() and time.monotonic() < end:
        proc = subprocess.Popen([sys.executable, "-m", "pytest", "-q", "-m", "realtime", "-p",
                                 "no:cacheprovider", "-x", "--no-header"], cwd=ROOT,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        while proc.poll() is None:
            if stop.wait(0.5) or time.monotonic() >= end:
                proc.terminate()
                try:
                    proc.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    proc.kill()
                return
        results.put(proc.returncode)


def main() -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    parser.add_argument("--burners", type=int, default=3, help="CPU-bound processes beside the suite")
    parser.add_argument("--no-wallclock-loop", action="store_true",
                        help="no second copy of the wall-clock tests beside the suite")
    parser.add_argument("--limit", type=float, default=LIMIT,
                        help="s, the longest any background process runs")
    parser.add_argument("pytest_args", nargs="*", help="arguments for the suite's pytest (after --)")
    args = parser.parse_args()
    stop = multiprocessing.Event()
    results: multiprocessing.Queue[int] = multiprocessing.Queue()
    background = [multiprocessing.Process(target=burn, args=(stop, args.limit), daemon=True)
                  for _ in range(args.burners)]
    if not args.no_wallclock_loop:
        background.append(multiprocessing.Process(target=_wallclock_loop, args=(stop, args.limit, results),
                                                  daemon=True))
    for p in background:
        p.start()
    t0 = time.monotonic()
    try:
        rc = subprocess.call([sys.executable, "-m", "pytest", "-q", *args.pytest_args], cwd=ROOT)
    finally:
        stop.set()
        for p in background:
            p.join(timeout=30)
            if p.is_alive():
                p.terminate()
    loops = []
    while not results.empty():
        loops.append(results.get())
    print(f"test-busy: suite exit {rc} in {time.monotonic() - t0:.0f} s beside {args.burners} CPU-bound "
          f"process(es)" + ("" if args.no_wallclock_loop else
                            f" and {len(loops)} finished background run(s) of the wall-clock tests "
                            f"({loops.count(0)} passed)"))
    return rc


if __name__ == "__main__":
    sys.exit(main())
