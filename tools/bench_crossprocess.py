"""Cross-process runs without SocketCAN: how often a run completes, and the bus's round trip.

For each transport (python-can's ``udp_multicast`` on an interface-local IPv6 group, and
``remote``: a python-can-remote websocket server on 127.0.0.1) and each profile (the shipped
watchdogs, ``--profile development-bus``), it starts ``sea-hil sim`` once and then ``--runs``
runs of ``sea-hil run --bus ... --duration S`` against it, one after the other, exactly as the
README's recipe does by hand.  From each run's exit code and MCAP log it reports: completed
runs, the stop reasons, missed feedback per minute, and the Sync -> feedback round trip (p50,
p99, max) measured by the host.

Not a test (it measures wall-clock behaviour of this machine): results go to
``<out>/crossprocess.json`` and ``<out>/crossprocess.md`` for docs/performance.md.

    .venv/bin/python tools/bench_crossprocess.py --runs 10 --duration 30
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sea_hil.log.reader import Log

UDP_BUS = "udp_multicast:ff11::5ea"
#: its own UDP port: on Linux every multicast group joined on a port reaches every socket bound
#: to that port, so a bench on the default port would hear (and disturb) any other sea-hil there
UDP_PORT = "port=43219"
PROFILES = {"shipped": (), "development-bus": ("--profile", "development-bus")}


def sea_hil(*args: str) -> list[str]:
    script = Path(sys.executable).with_name("sea-hil")
    return [str(script), *args] if script.exists() else [sys.executable, "-m", "sea_hil", *args]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class RunResult:
    exit_code: int
    reason: str
    cycles: int
    missed_feedback: int
    round_trip_ms: dict[str, float]


@dataclass
class Batch:
    transport: str
    profile: str
    rate: float
    duration: float
    runs: list[RunResult] = field(default_factory=list)

    def summary(self) -> dict[str, Any]:
        done = [r for r in self.runs if r.reason == "END_OF_RUN"]
        minutes = sum(r.cycles for r in self.runs) / self.rate / 60.0
        reasons: dict[str, int] = {}
        for r in self.runs:
            reasons[r.reason] = reasons.get(r.reason, 0) + 1
        trips = [r.round_trip_ms for r in self.runs if r.round_trip_ms]
        return {
            "completed": len(done), "runs": len(self.runs), "reasons": reasons,
            "missed_per_minute": sum(r.missed_feedback for r in self.runs) / minutes if minutes else None,
            "round_trip_ms": {k: float(np.median([t[k] for t in trips])) for k in ("p50", "p99")}
            | {"max": max(t["max"] for t in trips)} if trips else {},
        }


def round_trip_ms(log: Log) -> dict[str, float]:
    """Sync -> feedback of every cycle with feedback: arrival minus the Sync's lateness (ms)."""
    t = log.arrays("/loop/timing")
    if "feedback_arrival" not in t:
        return {}
    rt = (t["feedback_arrival"] - t["lateness"])[~np.isnan(t["feedback_arrival"])] * 1e3
    if rt.size == 0:
        return {}
    return {"p50": float(np.percentile(rt, 50)), "p99": float(np.percentile(rt, 99)), "max": float(rt.max())}


def one_run(bus: list[str], profile: tuple[str, ...], rate: float, duration: float, path: Path) -> RunResult:
    cmd = sea_hil("run", *bus, "--duration", str(duration), "--rate", str(rate), "--quiet",
                  "--log", str(path), *profile)
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=duration + 120)
    if not path.exists():
        return RunResult(proc.returncode, f"no log ({proc.stderr.strip().splitlines()[-1:]})", 0, 0, {})
    log = Log(path)
    sup = log.messages("/safety/supervisor")
    reason = sup[-1]["reason"] if sup else "?"
    timing = log.arrays("/loop/timing")
    if "cycle" not in timing:  # stopped before the first cycle
        return RunResult(proc.returncode, reason, 0, 0, {})
    return RunResult(proc.returncode, reason, int(timing["cycle"].size),
                     int(np.sum(timing["missed_feedback"])), round_trip_ms(log))


def start(args: list[str], out: Path, name: str) -> subprocess.Popen[bytes]:
    with open(out / f"{name}.out", "wb") as f:
        return subprocess.Popen(args, stdout=f, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                start_new_session=True)


def stop(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def batch(transport: str, profile: str, runs: int, duration: float, rate: float, out: Path) -> Batch:
    result = Batch(transport, profile, rate, duration)
    procs: list[subprocess.Popen[bytes]] = []
    try:
        if transport == "remote":
            port = free_port()
            procs.append(start([sys.executable, "-m", "can_remote", "-i", "virtual", "-c", "rig",
                                "-H", "127.0.0.1", "-p", str(port)], out, f"server-{profile}"))
            time.sleep(2.0)
            bus = ["--bus", f"remote:ws://127.0.0.1:{port}/"]
        else:
            bus = ["--bus", UDP_BUS, "--bus-option", UDP_PORT]
        procs.append(start(sea_hil("sim", *bus, "--quiet"), out, f"sim-{transport}-{profile}"))
        time.sleep(2.0)
        for i in range(runs):
            path = out / f"{transport}-{profile}-{rate:g}-{i}.mcap"
            r = one_run(bus, PROFILES[profile], rate, duration, path)
            print(f"  {transport:13} {profile:15} {rate:6g} Hz run {i + 1}/{runs}: exit {r.exit_code} "
                  f"{r.reason}, missed {r.missed_feedback}, round trip {r.round_trip_ms}", flush=True)
            result.runs.append(r)
    finally:
        for p in reversed(procs):
            stop(p)
    return result


def markdown(batches: list[Batch]) -> str:
    lines = ["| transport | profile | rate | completed | stops | missed feedback / min | "
             "round trip p50 / p99 / max (ms) |", "|---|---|---|---|---|---|---|"]
    for b in batches:
        s = b.summary()
        stops = ", ".join(f"{k} {v}" for k, v in s["reasons"].items() if k != "END_OF_RUN") or "-"
        rt = s["round_trip_ms"]
        rts = f"{rt['p50']:.2f} / {rt['p99']:.2f} / {rt['max']:.1f}" if rt else "-"
        lines.append(f"| {b.transport} | {b.profile} | {b.rate:g} Hz | {s['completed']} of {s['runs']} "
                     f"({b.duration:g} s each) | {stops} | {s['missed_per_minute']:.1f} | {rts} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--transport", action="append", choices=("udp_multicast", "remote"))
    p.add_argument("--profile", action="append", choices=sorted(PROFILES))
    p.add_argument("--rate", action="append", type=float, help="control rate(s) in Hz (default 200)")
    p.add_argument("--runs", type=int, default=10)
    p.add_argument("--duration", type=float, default=30.0, help="s per run")
    p.add_argument("--out", type=Path, default=Path("runs/bench-crossprocess"))
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    batches = [batch(t, prof, args.runs, args.duration, rate, args.out)
               for t in (args.transport or ["udp_multicast", "remote"])
               for prof in (args.profile or ["shipped", "development-bus"])
               for rate in (args.rate or [200.0])]
    (args.out / "crossprocess.json").write_text(json.dumps(
        [asdict(b) | {"summary": b.summary()} for b in batches], indent=2))
    table = markdown(batches)
    (args.out / "crossprocess.md").write_text(table)
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
