"""Clocks for the control loop: real time (monotonic, sleep-then-spin) or lockstep.

Both expose ``now()`` in s, ``sleep_until(t)``, ``wall_ns()`` for log records, ``perf()`` for
compute times and ``command_delay()``: the host code is the same in both time bases.  The
control loop computes absolute deadlines ``t0 + k * period`` (no drift) and sleeps to each.
"""

from __future__ import annotations

import gc
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field


class RealTimeClock:
    """``time.monotonic`` with a sleep-then-spin wait.

    Sleeps until ``spin`` s before the deadline, then spins on the clock, yielding
    the GIL (``sleep(0)``) so in-process threads (virtual rig, log writer) still run.
    """

    lockstep = False

    def __init__(self, spin: float = 2e-4) -> None:
        self.spin = spin
        self.now: Callable[[], float] = time.monotonic
        #: stopwatch for compute times, s
        self.perf: Callable[[], float] = time.perf_counter

    def sleep_until(self, t: float) -> None:
        remaining = t - time.monotonic()
        if remaining > self.spin:
            time.sleep(remaining - self.spin)
        while time.monotonic() < t:
            time.sleep(0)

    epoch_ns = 0  # frame timestamps (can.Message.timestamp) are already on the Unix time line

    def wall_ns(self) -> int:
        """Host time for log records, ns since the epoch."""
        return time.time_ns()

    @staticmethod
    def command_delay(t_sample: float, t_sent: float) -> float:
        """s after its sample at which a command takes effect: when it was sent (bus latency aside)."""
        return t_sent - t_sample


class LockstepClock:
    """Simulated time: ``sleep_until`` jumps there and runs the ``on_advance`` hooks.

    The in-process virtual rig registers its ``pump`` so that it sees the new time
    (heartbeats, watchdogs) whenever the host waits.  Log records are stamped
    ``epoch_ns`` + simulated time (:meth:`wall_ns`): a lockstep log sits on the viewer's
    time line where the run really started, and a fixed ``epoch_ns`` makes logs reproducible.
    ``perf`` is the stopwatch for compute times (real CPU time by default; pass ``lambda: 0.0``
    for a log that must not depend on the machine).
    """

    lockstep = True

    def __init__(self, start: float = 0.0, epoch_ns: int = 0,
                 perf: Callable[[], float] = time.perf_counter, delay: float = 0.0) -> None:
        self._t = start
        self.delay = delay  # s, the simulated sample-to-command latency (the rig's command_delay)
        self.epoch_ns = int(epoch_ns)
        self.perf = perf
        self.on_advance: list[Callable[[], object]] = []
        #: while this returns True, simulated time runs no faster than real time (a viewer watches)
        self.pace_while: Callable[[], bool] | None = None
        self._paced_from: tuple[float, float] | None = None  # (simulated s, monotonic s) pacing began

    def now(self) -> float:
        return self._t

    def sleep_until(self, t: float) -> None:
        if t > self._t:
            if self.pace_while is not None and self.pace_while():
                self._pace(t)
            else:
                self._paced_from = None
            self._t = t
        for hook in self.on_advance:
            hook()

    def _pace(self, t: float) -> None:
        """Real time from the moment pacing began: simulated ``t`` is reached no sooner than
        ``t - t_begin`` s of wall time after it (a viewer follows a lockstep run as it happens)."""
        if self._paced_from is None:
            self._paced_from = (self._t, time.monotonic())
        t0, wall0 = self._paced_from
        wait = wall0 + (t - t0) - time.monotonic()
        if wait > 0.0:
            time.sleep(wait)

    def wall_ns(self) -> int:
        """Log time in ns since the Unix epoch: ``epoch_ns`` + simulated time."""
        return self.epoch_ns + round(self._t * 1e9)

    def command_delay(self, t_sample: float, t_sent: float) -> float:
        """The simulated latency: the lockstep rig applies a command that long after the Sync it
        answers (its ``command_delay``; 0 = over the whole period)."""
        return self.delay


@dataclass
class RealtimeSettings:
    """Optional real-time settings, applied when permitted, each reported in one line.

    Process-wide ones (:meth:`prepare`) run before bring-up -- a full garbage collection takes
    tens of ms, longer than the amplifier's command timeout, so it must not fall between bring-up
    and the first cycle; per-thread ones (:meth:`apply_to_thread`) run on the control thread.
    """

    fifo_priority: int | None = None  # SCHED_FIFO priority 1..99
    cpu: int | None = None  # pin the control thread to this CPU
    freeze_gc: bool = True  # gc.collect() + gc.freeze() + gc.disable() for the run
    switch_interval: float | None = 5e-4  # s, GIL hand-over interval while running (None: leave)
    _saved_interval: float | None = field(default=None, init=False, repr=False)
    _prepared: bool = field(default=False, init=False, repr=False)

    def prepare(self) -> list[str]:
        """Process-wide settings: garbage collector and the interpreter's thread switch interval."""
        report = []
        self._prepared = True
        if self.freeze_gc:
            gc.collect()
            gc.freeze()
            gc.disable()
            report.append("garbage collector: collected, frozen and disabled for the run")
        else:
            report.append("garbage collector: enabled")
        if self.switch_interval is not None:
            self._saved_interval = sys.getswitchinterval()
            sys.setswitchinterval(self.switch_interval)
            report.append(f"thread switch interval: {self.switch_interval * 1e3:g} ms "
                          "(other threads hand back the GIL sooner)")
        return report

    def apply_to_thread(self) -> list[str]:
        """Settings of the calling (control) thread: SCHED_FIFO and CPU affinity."""
        report = []
        if self.fifo_priority is not None:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.fifo_priority))
                report.append(f"SCHED_FIFO priority {self.fifo_priority}: applied")
            except (OSError, AttributeError) as exc:
                report.append(f"SCHED_FIFO priority {self.fifo_priority}: not permitted ({exc})")
        else:
            report.append("SCHED_FIFO: off (use --fifo-priority)")
        if self.cpu is not None:
            try:
                os.sched_setaffinity(0, {self.cpu})
                report.append(f"CPU affinity {self.cpu}: applied")
            except (OSError, AttributeError) as exc:
                report.append(f"CPU affinity {self.cpu}: not permitted ({exc})")
        else:
            report.append("CPU affinity: off (use --cpu)")
        return report

    def restore(self) -> None:
        """Undo the process-wide settings of :meth:`prepare` (idempotent)."""
        if not self._prepared:
            return
        self._prepared = False
        if self.freeze_gc:
            gc.enable()
            gc.unfreeze()
        if self._saved_interval is not None:
            sys.setswitchinterval(self._saved_interval)
            self._saved_interval = None


Clock = RealTimeClock | LockstepClock
