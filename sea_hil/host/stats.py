"""What a run did, in numbers: per-cycle timing records and the run summary.

:class:`RunStats` accumulates per cycle without building anything per cycle (preallocated
``array`` storage, running peaks); :meth:`RunStats.summary` turns it into a :class:`RunSummary`.
"""

from __future__ import annotations

from array import array
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from sea_hil.control.controller import ControlOutput


class CycleTiming(NamedTuple):
    """Timing of one cycle in s (the /loop/timing record): ``scheduled`` is clock time, the rest
    relative to it.

    ``compute`` is CPU time from feedback to command (the clock's ``perf``: perf_counter, real
    even in lockstep, except in a reproducible lockstep log, where it is 0); ``overrun`` means
    the command went out after the next cycle was due.
    """

    cycle: int
    scheduled: float
    lateness: float
    feedback_arrival: float  # NaN when feedback was missing
    compute: float
    send: float
    overrun: bool
    missed_feedback: bool


@dataclass
class RunSummary:
    """What a run did; returned by :meth:`sea_hil.host.driver.Driver.run`."""

    #: control cycles run, the controlled stop's included
    cycles: int = 0
    #: of them, cycles of the controlled stop at the end (STOPPING: no policy, the spring unloads)
    stop_cycles: int = 0
    final_state: str = ""
    reason: str = ""
    reason_text: str = ""
    stop_category: int | None = None
    fault: bool = False
    overruns: int = 0
    #: cycles whose sample-to-command latency left the range the stability check verified
    host_timing_out: int = 0
    missed_feedback: int = 0
    rejected_frames: dict[str, int] = field(default_factory=dict)
    lateness: dict[str, float] = field(default_factory=dict)
    compute: dict[str, float] = field(default_factory=dict)
    peaks: dict[str, float] = field(default_factory=dict)
    realtime_report: list[str] = field(default_factory=list)
    transitions: list[tuple[float, str, str, str]] = field(default_factory=list)


def percentiles(values: array | np.ndarray) -> dict[str, float]:
    """p50/p99/p99.9/max of a series (s); empty -> {}."""
    data = np.asarray(values, dtype=float)
    if data.size == 0:
        return {}
    p50, p99, p999 = np.percentile(data, [50, 99, 99.9])
    return {"p50": float(p50), "p99": float(p99), "p99.9": float(p999), "max": float(data.max())}


class RunStats:
    """Counts, timing series and peaks of the cycles run so far."""

    def __init__(self) -> None:
        self.cycles = 0
        self.stop_cycles = 0
        self.overruns = 0
        self.missed_feedback = 0
        self.lateness = array("d")
        self.compute = array("d")
        self.peak_E_p = self.peak_P_act = self.peak_tau = self.peak_current = 0.0

    def add(self, timing: CycleTiming, output: ControlOutput) -> None:
        """One cycle's timing and output."""
        self.cycles += 1
        self.overruns += timing.overrun
        self.missed_feedback += timing.missed_feedback
        self.lateness.append(timing.lateness)
        self.compute.append(timing.compute)
        if output.E_p > self.peak_E_p:
            self.peak_E_p = output.E_p
        if output.P_act > self.peak_P_act:
            self.peak_P_act = output.P_act
        if abs(output.tau) > self.peak_tau:
            self.peak_tau = abs(output.tau)
        if abs(output.current) > self.peak_current:
            self.peak_current = abs(output.current)

    def fill(self, summary: RunSummary) -> RunSummary:
        """``summary`` with this run's counts, percentiles and peaks."""
        summary.cycles = self.cycles
        summary.stop_cycles = self.stop_cycles
        summary.overruns = self.overruns
        summary.missed_feedback = self.missed_feedback
        summary.lateness = percentiles(self.lateness)
        summary.compute = percentiles(self.compute)
        summary.peaks = {"E_p": self.peak_E_p, "P_act": self.peak_P_act, "tau": self.peak_tau,
                         "current": self.peak_current}
        return summary
