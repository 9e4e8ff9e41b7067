"""sea-hil benchmarks: real-time loop timing vs. floors, lockstep throughput + profile, bus load.

    .venv/bin/python tools/bench.py            # full run (~4-5 min): 30 s real-time runs
    .venv/bin/python tools/bench.py --quick    # smoke run: 3 s real-time runs

Writes ``<out>/bench.json`` and ``<out>/bench.md`` (default ``runs/bench/``).  Not a test: it
never fails on numbers, it reports them (and says when a run did not complete).
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import platform
import re
import shutil
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_busload import bus_load
from bench_profile import profiled, summarise

from sea_hil.config.loading import load_config, load_scenario
from sea_hil.config.model import Config
from sea_hil.host.clock import RealTimeClock
from sea_hil.host.stats import percentiles
from sea_hil.session import RunOptions, RunResult, run_session

RATES = (200.0, 1000.0)
SCENARIO = "paper-pull-release"
#: no per-rate config: the stability check's margin is a rate-independent decay rate
RATE_OVERRIDES: dict[float, list[str]] = {}
KEYS = ("p50", "p99", "p99.9", "max")
CYCLICTEST_HIST_US = 20_000  # histogram range of cyclictest (us); later samples are overflows


@dataclass(frozen=True)
class Variant:
    """One real-time run configuration."""

    name: str
    log: bool
    overrides: tuple[str, ...] = ()


VARIANTS = (
    Variant("as configured, full log", log=True),
    Variant("as configured, no log", log=False),
)
#: at 1 kHz also with the host's timing watchdogs at the wall-clock values they have at 200 Hz
#: (stall 15 ms, 10 ms of bridged feedback, 25 ms of overruns)
WATCHDOGS_200HZ = ("supervisor.stall_timeout_periods=15", "supervisor.max_missed_samples=10",
                   "supervisor.max_consecutive_overruns=25")
#: measurement only (a virtual rig, nothing moves): timing watchdogs out of the way, so the loop's
#: timing is measured over the full 30 s even where the shipped watchdogs would stop the run
MEASURE_ONLY = ("supervisor.stall_timeout_periods=100", "supervisor.max_missed_samples=100",
                "supervisor.max_consecutive_overruns=10000", "rig.amplifier.command_timeout=1.0",
                "supervisor.stop_active_behaviour=false")
EXTRA_1K = (Variant("200 Hz watchdog times, full log", log=True, overrides=WATCHDOGS_200HZ),
            Variant("200 Hz watchdog times, no log", log=False, overrides=WATCHDOGS_200HZ),
            Variant("timing watchdogs relaxed (measurement only), full log", log=True,
                    overrides=MEASURE_ONLY),
            Variant("timing watchdogs relaxed (measurement only), no log", log=False,
                    overrides=MEASURE_ONLY))


@dataclass
class Results:
    machine: dict[str, Any] = field(default_factory=dict)
    realtime: list[dict[str, Any]] = field(default_factory=list)
    floor: list[dict[str, Any]] = field(default_factory=list)
    cyclictest: list[dict[str, Any]] = field(default_factory=list)
    lockstep: dict[str, Any] = field(default_factory=dict)
    lockstep_process: dict[str, Any] = field(default_factory=dict)
    profile: dict[str, Any] = field(default_factory=dict)
    bus: dict[str, Any] = field(default_factory=dict)


# ----------------------------------------------------------------------------- machine

def _cpu_model() -> str:
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return platform.processor()
    match = re.search(r"^model name\s*:\s*(.+)$", text, re.MULTILINE)
    return match.group(1).strip() if match else platform.processor()


def machine_info() -> dict[str, Any]:
    return {
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "nproc": os.cpu_count(),
        "cpu": _cpu_model(),
        "kernel": platform.release(),
        "python": platform.python_version(),
        "loadavg_start": list(os.getloadavg()),
    }


# ---------------------------------------------------------------------------- real time

def rate_config(rate: float, extra: tuple[str, ...] = ()) -> Config:
    return load_config(overrides=[f"rig.control_rate={rate:g}", *RATE_OVERRIDES.get(rate, []), *extra])


def _ms(stats: dict[str, float]) -> dict[str, float]:
    return {k: stats[k] * 1e3 for k in KEYS if k in stats}


def fresh(log: Path | None) -> None:
    """Remove a previous benchmark's log: nothing in sea-hil overwrites one (these are scratch)."""
    if log is not None:
        log.unlink(missing_ok=True)


def realtime_run(rate: float, duration: float, variant: Variant, out: Path) -> dict[str, Any]:
    """One in-process real-time run; lateness/compute in ms."""
    config = rate_config(rate, variant.overrides)
    scenario = load_scenario(SCENARIO)
    log_path = out / f"rt_{rate:g}hz_{re.sub(r'[^a-z0-9]+', '-', variant.name)}.mcap" if variant.log else None
    fresh(log_path)
    t0 = time.perf_counter()
    result = run_session(config, scenario, RunOptions(duration=duration, lockstep=False, log_path=log_path))
    wall = time.perf_counter() - t0
    expected = max(1, round(duration * rate))
    s = result.summary
    return {
        "rate_hz": rate, "variant": variant.name, "logging": variant.log,
        "overrides": list(variant.overrides),
        "duration_s": duration, "wall_s": wall, "cycles": s.cycles, "expected_cycles": expected,
        "completed": s.reason == "END_OF_RUN" and s.cycles >= expected,
        "stop_reason": s.reason, "stop_text": s.reason_text, "bringup_error": result.bringup_error,
        "overruns": s.overruns, "missed_feedback": s.missed_feedback,
        "lateness_ms": _ms(s.lateness), "compute_ms": _ms(s.compute),
        "dropped_log_records": result.dropped_log_records,
        "log": str(result.log_path) if result.log_path else None,
    }


def python_floor(rate: float, duration: float) -> dict[str, Any]:
    """A bare loop sleeping to t0 + k*period with sea-hil's RealTimeClock; lateness in ms."""
    clock = RealTimeClock()
    period = 1.0 / rate
    n = max(1, round(duration * rate))
    lateness = np.empty(n)
    t0 = clock.now() + period
    for k in range(n):
        scheduled = t0 + k * period
        clock.sleep_until(scheduled)
        lateness[k] = clock.now() - scheduled
    return {"rate_hz": rate, "cycles": n, "lateness_ms": _ms(percentiles(lateness))}


def _hist_percentiles(hist: list[tuple[int, int]], overflows: int, max_us: float) -> dict[str, float]:
    """p50/p99/p99.9 from cyclictest's 1-us histogram; overflows count as the max."""
    total = sum(c for _, c in hist) + overflows
    out: dict[str, float] = {}
    for key, q in (("p50", 0.5), ("p99", 0.99), ("p99.9", 0.999)):
        rank = math.ceil(q * total)
        seen = 0
        value = max_us
        for us, count in hist:
            seen += count
            if seen >= rank:
                value = float(us)
                break
        out[key] = value / 1e3
    out["max"] = max_us / 1e3
    return out


def parse_cyclictest(text: str) -> dict[str, Any]:
    hist = [(int(a), int(b)) for a, b in re.findall(r"^(\d{6})\s+(\d+)\s*$", text, re.MULTILINE)]
    hist = [(us, c) for us, c in hist if c > 0]

    def field_(name: str) -> int:
        match = re.search(rf"^# {name}:\s*(\d+)", text, re.MULTILINE)
        return int(match.group(1)) if match else 0

    max_us = float(field_("Max Latencies"))
    overflows = field_("Histogram Overflows")
    return {"samples": sum(c for _, c in hist) + overflows, "overflows": overflows,
            "min_ms": field_("Min Latencies") / 1e3, "avg_ms": field_("Avg Latencies") / 1e3,
            "lateness_ms": _hist_percentiles(hist, overflows, max_us)}


def cyclictest(rate: float, duration: float) -> dict[str, Any]:
    """cyclictest at the control period (clock_nanosleep, one thread, default priority)."""
    exe = shutil.which("cyclictest")
    interval_us = round(1e6 / rate)
    loops = max(1, round(duration * rate))
    cmd = [exe or "cyclictest", "-q", "-i", str(interval_us), "-l", str(loops), "-h", str(CYCLICTEST_HIST_US)]
    base = {"rate_hz": rate, "command": " ".join(cmd[1:])}
    if exe is None:
        return {**base, "error": "cyclictest not installed (Debian: apt-get install -y rt-tests)"}
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=duration * 2 + 30, check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return {**base, "error": f"cyclictest did not run: {exc!r}"}
    if proc.returncode != 0 or "# Max Latencies" not in proc.stdout:
        return {**base, "error": f"cyclictest exit {proc.returncode}: {(proc.stderr or proc.stdout)[-500:]}"}
    notes = [ln for ln in proc.stdout.splitlines() if ln.startswith("# /dev") or "WARN" in ln]
    return {**base, **parse_cyclictest(proc.stdout), "notes": notes}


# ----------------------------------------------------------------------------- lockstep

def lockstep_run(duration: float, out: Path, profile: bool) -> tuple[RunResult, float]:
    config = rate_config(200.0)
    scenario = load_scenario(SCENARIO)
    log_path = out / ("lockstep_profile.mcap" if profile else "lockstep.mcap")
    fresh(log_path)
    t0 = time.perf_counter()
    result = run_session(config, scenario, RunOptions(duration=duration, lockstep=True, log_path=log_path))
    return result, time.perf_counter() - t0


def lockstep_throughput(duration: float, out: Path) -> dict[str, Any]:
    result, wall = lockstep_run(duration, out, profile=False)
    cycles = result.summary.cycles
    return {"rate_hz": 200.0, "sim_s": duration, "wall_s": wall, "cycles": cycles,
            "cycles_per_s": cycles / wall, "x_realtime": cycles / wall / 200.0,
            "stop_reason": result.summary.reason, "dropped_log_records": result.dropped_log_records,
            "note": "wall time includes bring-up, post-stop observation and log close (drain + finish)"}


def lockstep_process(duration: float, out: Path, repeats: int = 3) -> dict[str, Any]:
    """Whole ``sea-hil run --lockstep`` processes (start-up, run, log close): best of ``repeats``."""
    results: dict[str, Any] = {"scenario": "free-release", "sim_s": duration, "repeats": repeats}
    for label in ("full_log", "no_log"):
        walls = []
        for i in range(repeats):
            log = out / f"lockstep_process-{i}.mcap"
            fresh(log)
            extra = ["--log", str(log)] if label == "full_log" else ["--no-log"]
            t0 = time.perf_counter()
            proc = subprocess.run([sys.executable, "-m", "sea_hil", "run", "--lockstep", "--scenario",
                                   "free-release", "--duration", str(duration), "--quiet", *extra],
                                  capture_output=True, text=True, timeout=600)
            walls.append(time.perf_counter() - t0)
            if proc.returncode != 0:
                results[label] = {"error": proc.stderr[-500:]}
                break
        else:
            best = min(walls)
            results[label] = {"wall_s": best, "x_realtime": duration / best, "walls": walls}
    return results


def lockstep_profile(duration: float, out: Path) -> dict[str, Any]:
    holder: dict[str, RunResult] = {}

    def target() -> None:
        holder["result"], _ = lockstep_run(duration, out, profile=True)

    _, stats = profiled(target)
    return summarise(stats, holder["result"].summary.cycles)


# ------------------------------------------------------------------------------ report

def ratios(rt: dict[str, Any], floor: dict[str, Any] | None) -> dict[str, float | None]:
    if floor is None or "lateness_ms" not in floor:
        return {}
    a, b = rt["lateness_ms"], floor["lateness_ms"]
    return {k: (a[k] / b[k] if b.get(k) and k in a else None) for k in KEYS}


def _f(value: Any, fmt: str = ".3f") -> str:
    return "-" if value is None else format(value, fmt)


def _stats_cells(stats: dict[str, float]) -> str:
    return " | ".join(_f(stats.get(k)) for k in KEYS)


def markdown(res: Results) -> str:
    m = res.machine
    lines = [
        "# sea-hil benchmark", "",
        f"{m['date']}: {m['cpu']}, nproc {m['nproc']}, kernel {m['kernel']}, Python {m['python']}, "
        f"load average at start {', '.join(f'{x:.2f}' for x in m['loadavg_start'])}, "
        f"at end {', '.join(f'{x:.2f}' for x in m.get('loadavg_end', []))}", "",
        "## Real-time loop timing (ms), in-process virtual rig", "",
        "| rate | variant | cycles / expected | stop | overruns | missed fb | lateness p50 | p99 | p99.9 "
        "| max | compute p50 | p99 | p99.9 | max |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in res.realtime:
        lines.append(f"| {r['rate_hz']:g} Hz | {r['variant']} | {r['cycles']} / {r['expected_cycles']} | "
                     f"{r['stop_reason'] or r['bringup_error']} | {r['overruns']} | {r['missed_feedback']} | "
                     f"{_stats_cells(r['lateness_ms'])} | {_stats_cells(r['compute_ms'])} |")
    lines += ["", "## Floors: lateness (ms)", "", "| rate | floor | samples | p50 | p99 | p99.9 | max |",
              "|---|---|---|---|---|---|---|"]
    for f in res.floor:
        lines.append(f"| {f['rate_hz']:g} Hz | Python RealTimeClock loop | {f['cycles']} | "
                     f"{_stats_cells(f['lateness_ms'])} |")
    for c in res.cyclictest:
        if "error" in c:
            lines.append(f"| {c['rate_hz']:g} Hz | cyclictest | - | {c['error']} | | | |")
        else:
            lines.append(f"| {c['rate_hz']:g} Hz | cyclictest `{c['command']}` | {c['samples']} | "
                         f"{_stats_cells(c['lateness_ms'])} |")
    lines += ["", "## sea-hil lateness / floor", "",
              "| rate | variant | run complete | vs | p50 | p99 | p99.9 | max |",
              "|---|---|---|---|---|---|---|---|"]
    for r in res.realtime:
        for name, floors in (("Python floor", res.floor), ("cyclictest", res.cyclictest)):
            fl = next((f for f in floors if f["rate_hz"] == r["rate_hz"]), None)
            q = ratios(r, fl)
            if q:
                done = "yes" if r["completed"] else f"no ({r['cycles']} cycles)"
                lines.append(f"| {r['rate_hz']:g} Hz | {r['variant']} | {done} | {name} | "
                             + " | ".join(_f(q[k], ".1f") for k in KEYS) + " |")
    ls = res.lockstep
    lines += ["", "## Lockstep throughput (200 Hz, full MCAP logging)", "",
              f"{ls['cycles']} cycles ({ls['sim_s']:g} s simulated) in {ls['wall_s']:.2f} s wall: "
              f"**{ls['cycles_per_s']:.0f} cycles/s = {ls['x_realtime']:.2f}x real time** "
              f"(stop {ls['stop_reason']}, dropped log records {ls['dropped_log_records']}; {ls['note']})."]
    lp = res.lockstep_process
    if lp:
        lines += ["", f"## Lockstep, whole process ({lp['sim_s']:g} s simulated, `{lp['scenario']}`, "
                      f"best of {lp['repeats']})", "", "| log | wall s | x real time |", "|---|---|---|"]
        for label in ("full_log", "no_log"):
            r = lp.get(label, {})
            if "error" in r:
                lines.append(f"| {label} | failed: {r['error']} | |")
            elif r:
                lines.append(f"| {label.replace('_', ' ')} | {r['wall_s']:.2f} | {r['x_realtime']:.1f} |")
    lines += _profile_md(res.profile) + _bus_md(res.bus)
    return "\n".join(lines) + "\n"


def _profile_md(p: dict[str, Any]) -> list[str]:
    lines = ["", "## Where the time goes (cProfile, control thread, lockstep)", "",
             f"{p['total_s']:.2f} s profiled over {p['cycles']} cycles "
             f"({p['total_s'] / max(p['cycles'], 1) * 1e6:.0f} us/cycle under the profiler). "
             "Own time per group (C functions attributed to their caller's group). The MCAP writer thread "
             "is not profiled (cProfile sees only the calling thread): `logging` is the enqueue on the "
             "control thread.", "", "| group | own s | share | us/cycle |", "|---|---|---|---|"]
    for g, v in p["groups"].items():
        lines.append(f"| {g} | {v['own_s']:.3f} | {v['share']:.1%} | {v['us_per_cycle']:.1f} |")
    lines += ["", "Top 10 functions by own time:", "", "| function | group | calls | own s | cum s |",
              "|---|---|---|---|---|"]
    for r in p["top_own"]:
        lines.append(f"| `{r['function']}` | {r['group']} | {r['calls']} | {r['own_s']:.3f} "
                     f"| {r['cum_s']:.3f} |")
    lines += ["", "Entry points (inclusive time):", "", "| function | calls | cum s | us/cycle |",
              "|---|---|---|---|"]
    for r in p["entry_points"][:12]:
        lines.append(f"| `{r['function']}` | {r['calls']} | {r['cum_s']:.3f} | {r['cum_us_per_cycle']:.1f} |")
    return lines


def _bus_md(b: dict[str, Any]) -> list[str]:
    fb = b["frame_bits_8_bytes"]
    lines = ["", f"## Bus load, one axis at {b['bitrate'] / 1e6:g} Mbit/s", "",
             f"Per cycle: {', '.join(b['per_cycle_frames'])}; plus {b['heartbeat_frames_per_s']:g} "
             f"heartbeat frames/s ({', '.join(b['heartbeat_frames'])}) amortised. 8-byte frame: "
             f"{fb['nominal']} bits nominal, +{fb['stuff_worst']} worst-case stuff bits = {fb['worst']}. "
             f"Addressing limit: {b['axis_field_bits']}-bit axis field = "
             f"{b['addressing_limit_axes']} axes.", "",
             "| rate | frames/cycle | bits/cycle nominal | worst | utilisation nominal | worst | "
             "max axes 100 % | 80 % | 70 % |", "|---|---|---|---|---|---|---|---|---|"]
    for r in b["rates"]:
        ax = r["max_axes"]
        lines.append(f"| {r['rate_hz']:g} Hz | {r['frames_per_cycle']:.3f} | "
                     f"{r['bits_per_cycle_nominal']:.1f} | {r['bits_per_cycle_worst']:.1f} | "
                     f"{r['utilisation_nominal']:.1%} | "
                     f"{r['utilisation_worst']:.1%} | {ax['100%']} | {ax['80%']} | {ax['70%']} |")
    return lines


# -------------------------------------------------------------------------------- main

def _step(label: str, fn: Callable[[], Any]) -> Any:
    print(f"[bench] {label} ...", flush=True)
    t0 = time.perf_counter()
    value = fn()
    print(f"[bench] {label}: {time.perf_counter() - t0:.1f} s", flush=True)
    return value


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="3 s real-time runs, short lockstep (smoke run)")
    ap.add_argument("--out", type=Path, default=Path("runs/bench"), help="output directory")
    args = ap.parse_args(argv)
    rt_s, ls_s = (3.0, 5.0) if args.quick else (30.0, 30.0)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    res = Results(machine=machine_info())
    for rate in RATES:
        for v in VARIANTS + (EXTRA_1K if rate == 1000.0 else ()):
            res.realtime.append(_step(f"real time {rate:g} Hz, {v.name}",
                                      lambda r=rate, v=v: realtime_run(r, rt_s, v, out)))
        res.floor.append(_step(f"Python floor {rate:g} Hz", lambda r=rate: python_floor(r, rt_s)))
        res.cyclictest.append(_step(f"cyclictest {rate:g} Hz", lambda r=rate: cyclictest(r, rt_s)))
    res.lockstep = _step("lockstep throughput", lambda: lockstep_throughput(ls_s, out))
    res.lockstep_process = _step("lockstep, whole process",
                                 lambda: lockstep_process(10.0 if args.quick else 60.0, out))
    res.profile = _step("lockstep profile", lambda: lockstep_profile(min(ls_s, 10.0), out))
    res.bus = bus_load(RATES, float(rate_config(200.0).rig.bus.bitrate))
    res.machine["loadavg_end"] = list(os.getloadavg())
    (out / "bench.json").write_text(json.dumps(res.__dict__, indent=2, default=str))
    md = markdown(res)
    (out / "bench.md").write_text(md)
    print(md)
    print(f"[bench] wrote {out / 'bench.json'} and {out / 'bench.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
