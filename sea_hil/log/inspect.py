"""``sea-hil inspect LOG``: what is in a log, what happened, and is anything missing.

Exit code 0 if the log is complete, 1 if it is not (truncated file, logger drops, records the
writer could not write, a per-cycle topic with fewer records than the cycles the host ran,
unexplained alive-counter gaps, undecodable messages), 2 if the file cannot be read at all.

A gap in a frame ID's alive counter is *explained* when the log says why: a ``/log`` event at or
before the gap (up to 1 s after it) that mentions a fault injection, a drop or lost frames
(:data:`EXPLAIN_WORDS`), or the logger's own drop counter for that topic.
"""

from __future__ import annotations

import base64
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sea_hil.log.contract import LOG_TOPIC, RX_TOPIC, TX_TOPIC
from sea_hil.log.reader import LOG_TIME, Log
from sea_hil.protocol.dbc import axis_bits, load_dbc
from sea_hil.protocol.e2e import COUNTER_MODULO, COUNTER_SIGNAL, counter_advance
from sea_hil.resources import DBC_PATH

EXPLAIN_WORDS = re.compile(r"inject|drop|lost|loss|gap|corrupt|fault|stale|e2e", re.IGNORECASE)
E2E_OK = frozenset({"", "ok", "initial"})
PER_CYCLE_TOPICS = ("/sea/state", "/safety/impedance", "/safety/energy", "/loop/timing")
EXPLAIN_AFTER_NS = 1_000_000_000


@dataclass
class CounterGap:
    direction: str
    id: int
    name: str | None
    time_s: float
    expected: int
    seen: int
    missing: int
    explained_by: str | None


@dataclass
class Report:
    path: str
    complete: bool = True
    problems: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    file_complete: bool = True
    read_error: str | None = None
    duration_s: float = 0.0
    start_ns: int = 0
    topics: dict[str, int] = field(default_factory=dict)
    frames: list[dict[str, Any]] = field(default_factory=list)
    e2e_failures: dict[str, int] = field(default_factory=dict)
    missed_feedback: int = 0
    overruns: int = 0
    transitions: list[dict[str, Any]] = field(default_factory=list)
    peaks: dict[str, float | None] = field(default_factory=dict)
    counter_gaps: list[CounterGap] = field(default_factory=list)
    repeated_counters: int = 0
    logger: dict[str, Any] = field(default_factory=dict)
    errors: list[dict[str, Any]] = field(default_factory=list)

    def fail(self, text: str) -> None:
        self.complete = False
        self.problems.append(text)


def _peak(values: list[Any], absolute: bool = False) -> float | None:
    nums = [abs(v) if absolute else v for v in values if isinstance(v, int | float) and math.isfinite(v)]
    return max(nums) if nums else None


def analyse(path: Path | str, dbc_path: Path | str = DBC_PATH) -> Report:
    """Inspect one log (raises :class:`LogError` if it is not MCAP at all)."""
    log = Log(path)
    rep = Report(str(path))
    rng = log.time_range()
    rep.start_ns = rng[0] if rng else 0
    rep.duration_s = (rng[1] - rng[0]) / 1e9 if rng else 0.0
    rep.topics = {t: len(v) for t, v in sorted(log.by_topic.items())}

    # -- file and logger
    rep.file_complete = log.complete
    rep.read_error = log.scan.error
    if not log.complete:
        rep.fail(f"file not finished ({log.scan.error or 'no footer'}); "
                 f"{len(log.scan.messages)} messages in {log.scan.chunks} complete chunks are readable; "
                 "run 'sea-hil recover' to rebuild it")
    if log.recovery:
        rep.notes.append(f"recovered from a crashed run: {json.dumps(log.recovery, sort_keys=True)}")
        rep.fail("log was recovered after a crash: data after the last flushed chunk is lost")
    stats = log.stats
    dropped_by_topic: dict[str, int] = {}
    if stats is None:
        if log.complete:
            rep.fail("the logger's close record (sea-hil.log_stats) is missing")
    else:
        dropped = int(stats.get("dropped", "0"))
        dropped_by_topic = json.loads(stats.get("dropped_by_topic", "{}") or "{}")
        rep.logger = {"written": int(stats.get("written", "0")), "dropped": dropped,
                      "dropped_by_topic": dropped_by_topic}
        if dropped:
            rep.fail(f"logger dropped {dropped} records (queue full, or not sendable to the writer): "
                     f"{json.dumps(dropped_by_topic)}")
        unwritable = int(stats.get("unwritable", "0"))
        if unwritable:
            rep.fail(f"the writer could not write {unwritable} records: "
                     f"{stats.get('unwritable_by_topic', '')}")
        rep.logger["unwritable"] = unwritable
    total = sum(rep.topics.values())
    if stats is not None and log.complete and rep.logger["written"] != total:
        rep.fail(f"logger says it wrote {rep.logger['written']} messages, file holds {total}")

    # -- events
    events = log.messages(LOG_TOPIC)
    rep.errors = [{"time_s": (e[LOG_TIME] - rep.start_ns) / 1e9, "level": e.get("level"),
                   "name": e.get("name"), "message": e.get("message")}
                  for e in events if isinstance(e.get("level"), int) and e["level"] >= 3]
    explain = [(e[LOG_TIME], str(e.get("message", ""))) for e in events
               if EXPLAIN_WORDS.search(str(e.get("message", "")))]

    # -- frames: rates, E2E, alive counters
    db = load_dbc(dbc_path)
    bits = axis_bits(db, dbc_path)
    by_base = {m.frame_id: m for m in db.messages}
    for direction, topic in (("rx", RX_TOPIC), ("tx", TX_TOPIC)):
        frames = log.messages(topic)
        per_id: dict[int, list[dict[str, Any]]] = {}
        for f in frames:
            per_id.setdefault(int(f["id"]), []).append(f)
            e2e = str(f.get("e2e", ""))
            if e2e not in E2E_OK:
                key = f"{direction} {f.get('name') or f['id_hex']}: {e2e}"
                rep.e2e_failures[key] = rep.e2e_failures.get(key, 0) + 1
        for fid, fs in sorted(per_id.items()):
            msg_def = by_base.get(fid & ~((1 << bits) - 1))
            t0, t1 = fs[0][LOG_TIME], fs[-1][LOG_TIME]
            rate = (len(fs) - 1) / ((t1 - t0) / 1e9) if len(fs) > 1 and t1 > t0 else None
            rep.frames.append({"direction": direction, "id": fid, "name": msg_def.name if msg_def else None,
                               "count": len(fs), "rate_hz": rate})
            if msg_def is None or "AliveCounter" not in [s.name for s in msg_def.signals]:
                continue
            _check_counters(rep, direction, fid, msg_def, fs, explain, dropped_by_topic.get(topic, 0))
    unexplained = [g for g in rep.counter_gaps if g.explained_by is None]
    if unexplained:
        lost = sum(g.missing for g in unexplained)
        rep.fail(f"{len(unexplained)} unexplained alive-counter gaps ({lost} frames missing), first: "
                 f"{unexplained[0].direction} {unexplained[0].name} at {unexplained[0].time_s:.3f} s")

    # -- timing
    timing = log.messages("/loop/timing")
    rep.missed_feedback = sum(1 for r in timing if r.get("missed_feedback"))
    rep.overruns = sum(1 for r in timing if r.get("overrun"))
    counts = {t: rep.topics.get(t, 0) for t in PER_CYCLE_TOPICS}
    cycles = int(stats["cycles"]) if stats is not None and stats.get("cycles", "").isdigit() else None
    if cycles is not None:
        rep.logger["cycles"] = cycles
        short = {t: n for t, n in counts.items() if n < cycles}
        if short:
            rep.fail(f"the host ran {cycles} cycles, but per-cycle topics hold fewer records: "
                     + ", ".join(f"{t} {n}" for t, n in short.items()))
    elif len(set(counts.values())) > 1:
        rep.notes.append(f"per-cycle topics differ in count: {counts}")

    # -- supervisor transitions
    last = None
    for r in log.messages("/safety/supervisor"):
        if r.get("state") != last:
            rep.transitions.append({"time_s": (r[LOG_TIME] - rep.start_ns) / 1e9, "from": last,
                                    "to": r.get("state"), "reason_code": r.get("reason_code"),
                                    "reason": r.get("reason") or r.get("reason_code"),
                                    "reason_text": r.get("reason_text"),
                                    "stop_category": r.get("stop_category")})
            last = r.get("state")

    # -- peaks
    energy = log.messages("/safety/energy")
    state = log.messages("/sea/state")
    truth = log.messages("/sim/truth")
    rep.peaks = {"E_p": _peak([r.get("E_p") for r in energy]),
                 "P_act": _peak([r.get("P_act") for r in energy]),
                 "abs_tau": _peak([r.get("tau") for r in state], absolute=True)}
    if truth:
        rep.peaks["true_P_act"] = _peak([r.get("P_act") for r in truth])
    if log.bad_messages:
        rep.fail(f"{len(log.bad_messages)} messages are not valid JSON, first: {log.bad_messages[0]}")
    return rep


def _check_counters(rep: Report, direction: str, fid: int, msg_def: Any, frames: list[dict[str, Any]],
                    explain: list[tuple[int, str]], topic_drops: int) -> None:
    last: int | None = None
    for f in frames:
        if f.get("is_error") or f.get("is_remote"):
            continue
        data = base64.b64decode(f["data"])
        if len(data) != msg_def.length:
            continue
        try:
            counter = int(msg_def.decode(data, decode_choices=False)[COUNTER_SIGNAL])
        except Exception:
            continue
        if last is not None:
            delta = counter_advance(last, counter)
            if delta == 0:
                rep.repeated_counters += 1
            elif delta > 1:
                t = f[LOG_TIME]
                why = next((text for et, text in explain if et <= t + EXPLAIN_AFTER_NS), None)
                if why is None and topic_drops:
                    why = f"logger dropped {topic_drops} records on this topic"
                rep.counter_gaps.append(CounterGap(direction, fid, msg_def.name, (t - rep.start_ns) / 1e9,
                                                   (last + 1) % COUNTER_MODULO, counter, delta - 1, why))
        last = counter


def format_report(rep: Report) -> str:
    """Human-readable text of a :class:`Report`."""
    out = [f"{rep.path}: {'COMPLETE' if rep.complete else 'INCOMPLETE'}",
           f"  duration {rep.duration_s:.3f} s, {sum(rep.topics.values())} messages"]
    for p in rep.problems:
        out.append(f"  PROBLEM: {p}")
    for n in rep.notes:
        out.append(f"  note: {n}")
    out.append("topics:")
    out += [f"  {t:40s} {n:8d}" for t, n in rep.topics.items()]
    out.append("frames:")
    for f in rep.frames:
        rate = f"{f['rate_hz']:8.2f} Hz" if f["rate_hz"] else "       - Hz"
        out.append(f"  {f['direction']} 0x{f['id']:03X} {f['name'] or '?':20s} {f['count']:8d} {rate}")
    out.append(f"E2E failures: {sum(rep.e2e_failures.values())}")
    out += [f"  {k}: {v}" for k, v in sorted(rep.e2e_failures.items())]
    out.append(f"alive-counter gaps: {len(rep.counter_gaps)}, repeated counters: {rep.repeated_counters}")
    for g in rep.counter_gaps[:20]:
        why = f"explained: {g.explained_by}" if g.explained_by else "UNEXPLAINED"
        out.append(f"  {g.time_s:10.3f} s {g.direction} {g.name}: expected {g.expected}, got {g.seen} "
                   f"({g.missing} missing) -- {why}")
    if len(rep.counter_gaps) > 20:
        out.append(f"  ... {len(rep.counter_gaps) - 20} more")
    out.append(f"missed feedback: {rep.missed_feedback}, overruns: {rep.overruns}")
    out.append("supervisor transitions:")
    for t in rep.transitions:
        cat = f" (stop category {t['stop_category']})" if t.get("stop_category") is not None else ""
        out.append(f"  {t['time_s']:10.3f} s {t['from']} -> {t['to']}{cat}: "
                   f"[{t['reason']}] {t['reason_text'] or ''}")
    peaks = (f"{k} = {'-' if v is None else f'{v:.4g}'}" for k, v in rep.peaks.items())
    out.append("peaks: " + ", ".join(peaks))
    if rep.errors:
        out.append(f"warnings/errors on /log: {len(rep.errors)}")
        for e in rep.errors[:20]:
            out.append(f"  {e['time_s']:10.3f} s level {e['level']} {e['name']}: {e['message']}")
    if rep.logger:
        out.append(f"logger: written {rep.logger['written']}, dropped {rep.logger['dropped']}")
    return "\n".join(out)
