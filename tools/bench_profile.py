"""cProfile of the control thread of a lockstep run, grouped by subsystem.

``run_session`` runs the loop on its own thread (``sea-hil-control``); cProfile profiles only
the thread that enables it, so a ``threading.setprofile`` hook enables the profiler as the
first thing that thread does.  The MCAP writer thread is not profiled: only the enqueue on
the control thread counts as logging here.
"""

from __future__ import annotations

import cProfile
import pstats
import sys
import threading
from collections.abc import Callable
from typing import Any

CONTROL_THREAD = "sea-hil-control"

#: (group, path fragments); the first match wins, so the order matters
GROUPS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("codec", ("sea_hil/protocol/", "/cantools/", "/crc/", "/bitstruct/")),
    ("controller", ("sea_hil/control/", "sea_hil/safety/energy_monitor.py",
                    "sea_hil/safety/plausibility.py")),
    ("rig", ("sea_hil/rig/",)),
    ("logging", ("sea_hil/log/",)),
    ("bus", ("/can/", "copy.py", "queue.py", "threading.py", "sea_hil/host/lockstep.py")),
    ("supervisor", ("sea_hil/safety/supervisor.py",)),
    ("driver", ("sea_hil/host/",)),
    ("numpy", ("/numpy/",)),
)


def group_of(filename: str) -> str:
    if filename.startswith("~") or filename.startswith("<"):
        return "builtins"  # C functions: attributed below to their caller's group when possible
    for name, fragments in GROUPS:
        if any(f in filename for f in fragments):
            return name
    return "other"


def profiled(target: Callable[[], Any]) -> tuple[Any, pstats.Stats]:
    """Run ``target`` with the control thread under cProfile; return its result and the stats."""
    profiler = cProfile.Profile()

    def hook(frame: Any, event: str, arg: Any) -> None:
        sys.setprofile(None)  # one shot per thread
        if threading.current_thread().name == CONTROL_THREAD:
            profiler.enable()

    threading.setprofile(hook)
    try:
        result = target()
    finally:
        threading.setprofile(None)  # type: ignore[arg-type]
    return result, pstats.Stats(profiler)


def _label(func: tuple[str, int, str]) -> str:
    filename, line, name = func
    for marker in ("site-packages/", "/work/main/", "lib/python3.11/"):
        if marker in filename:
            filename = filename.split(marker, 1)[1]
    return f"{filename}:{line}({name})" if line else f"{filename}({name})"


def _caller_group(callers: dict[Any, Any]) -> str:
    """Group of the caller that spent most time in a C function (``~`` entries)."""
    if not callers:
        return "builtins"
    best = max(callers.items(), key=lambda kv: kv[1][2])  # (cc, nc, tt, ct)
    return group_of(best[0][0])


def summarise(stats: pstats.Stats, cycles: int, top: int = 10) -> dict[str, Any]:
    """Own time per group (a partition of the thread's time) and the top functions by own time."""
    raw: dict[Any, Any] = stats.stats  # type: ignore[attr-defined]
    groups: dict[str, float] = {}
    rows = []
    for func, (_cc, nc, tt, ct, callers) in raw.items():
        group = group_of(func[0])
        if group == "builtins":
            group = _caller_group(callers)
        groups[group] = groups.get(group, 0.0) + tt
        rows.append({"function": _label(func), "group": group, "calls": nc, "own_s": tt, "cum_s": ct})
    total = sum(groups.values()) or 1.0
    rows.sort(key=lambda r: r["own_s"], reverse=True)
    for r in rows:
        r["own_us_per_cycle"] = r["own_s"] / max(cycles, 1) * 1e6
    return {
        "total_s": total,
        "cycles": cycles,
        "groups": {g: {"own_s": t, "share": t / total, "us_per_cycle": t / max(cycles, 1) * 1e6}
                   for g, t in sorted(groups.items(), key=lambda kv: -kv[1])},
        "top_own": rows[:top],
        "entry_points": _entry_points(rows, cycles),
    }


def _entry_points(rows: list[dict[str, Any]], cycles: int) -> list[dict[str, Any]]:
    """Inclusive time of the entry point of each subsystem on the control thread."""
    wanted = ("sea_hil/host/", "sea_hil/control/", "sea_hil/safety/", "sea_hil/rig/",
              "sea_hil/protocol/", "sea_hil/log/", "can/interfaces/virtual.py")
    names = ("(_step)", "(step)", "(pump)", "(make)", "(receive)", "(log)", "(log_frame)", "(send)",
             "(_recv_internal)")
    out = [dict(function=r["function"], cum_s=r["cum_s"], calls=r["calls"],
                cum_us_per_cycle=r["cum_s"] / max(cycles, 1) * 1e6)
           for r in rows if any(w in r["function"] for w in wanted)
           and any(r["function"].endswith(n) for n in names)]
    out.sort(key=lambda r: r["cum_s"], reverse=True)
    return out
