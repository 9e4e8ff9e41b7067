"""``sea-hil experiment envelope``: the release envelope, the worst release measured always.

A hand grabs the load at rest at q = 0, pulls it to a hold deflection q0, holds it still and lets
go suddenly; the peak true actuation power ``P_act = tau q_dot`` (W) after the release depends on
q0 through the hold torque the law renders there.  This module sweeps q0 over
[:attr:`SweepSettings.lo`, :attr:`SweepSettings.hi`] (rad), refined around the energy limit's
switching deflection ``q_s = sqrt(2 E_max / K_nominal)`` (where modulation on holds the largest
torque, ``sqrt(2 E_max K_nominal)``), for each law of :data:`LAWS`, and puts each point next to
the physical bound of :mod:`sea_hil.safety.release_bound` for the same hold torque.

Every point is a lockstep session of the whole system (host, controller, supervisor, virtual rig)
through :func:`sea_hil.session.run_session`, observed without a log through ``on_truth`` (the
rig's ground truth at every sample) and ``on_output`` (each cycle's controller output).  Only
q0 > 0 is swept: the laws and the rig are symmetric in the sign of the deflection.

Definitions (SI units throughout):

* **hold**: the true load angle ``q`` (rad) and spring torque ``|tau|`` (Nm) at the last sample
  before the release; the hand is stiff, so the hold is close to, not exactly, the target.
* **release phase**: the hand starts to open at ``(n + phase) h`` with ``h`` the control period
  and ``phase`` in [0, 1); a point is run at :attr:`SweepSettings.phases` phases centred in equal
  parts of the period, and the worst (highest peak) is kept, so the worst case does not depend on
  a lucky sample phase.
* **peak**: the largest true ``P_act`` sampled (at the control rate) in the window from the
  release to :attr:`SweepSettings.settle_time` s after it.
* **energy delivered** (first lobe): the trapezoidal integral of the true ``P_act`` from the last
  sample before the release to the first sample after it at which ``P_act <= 0`` again (the
  spring torque or the load speed reaches zero).  Frictionless, that is the load's kinetic energy
  there, comparable with the bound's ``energy_to_load``.  ``energy_total``: the integral of the
  positive part of ``P_act`` over the whole window.
* **time above P_max**: the number of true samples in the window with ``P_act > P_max`` times h.
* **end**: the supervisor's reason the run ended (``END_OF_RUN``: no stop); a stop is a result.
  ``stop_time``: the plant time of the stop's first cycle after the release (a category 1 stop:
  the first cycle in mode ``stop``; torque off at once: the last cycle).
* **bound**: :func:`sea_hil.safety.release_bound.release_bound` at the measured hold torque with
  the reaction delay ``d = h``: a release right after a sample goes unseen for up to one period.
  No control law with that delay can release that hold with a lower peak (frictionless model;
  the bound's own peak is continuous in time, the measured one sampled).

:func:`run_envelope` runs the sweep (in parallel, results independent of the number of jobs),
:func:`write_outputs` writes ``envelope.json``, ``envelope.md`` and ``envelope.png``,
:func:`rerun_point` runs one point again with its full MCAP log.  :func:`worst_case` gives the
worst point of a law (for pass/fail limits).  docs/envelope.md describes the experiment.
"""

from __future__ import annotations

import concurrent.futures
import json
import math
import multiprocessing
import os
import signal
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field, replace
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

from sea_hil.config.laws import LAWS as ALL_LAWS
from sea_hil.config.loading import load_config, scenario_from_mapping
from sea_hil.config.model import Config
from sea_hil.config.scenario import Scenario
from sea_hil.control.controller import ControlOutput
from sea_hil.control.release import release_feasibility
from sea_hil.control.stability import check_stability
from sea_hil.errors import SeaHilError
from sea_hil.host.signals import StopRequest
from sea_hil.resources import CONFIG_DIR
from sea_hil.rig.plant import Truth, max_contact_damping, max_contact_stiffness
from sea_hil.safety.release_bound import ReleaseModel, largest_feasible_hold, release_bound
from sea_hil.session import RunOptions, run_session

#: the laws the envelope sweeps (sea_hil.config.laws), by name -> their overrides (applied after
#: the user's own).  A law whose configuration is refused (unknown value, unstable gains) is
#: reported as not available.
LAWS: dict[str, tuple[str, ...]] = {name: ALL_LAWS[name] for name in ("off", "on", "release-aware")}

#: "Above a limit" means above it by more than float round-off.
ABOVE = 1.0 + 1e-9


@dataclass(frozen=True)
class SweepSettings:
    """How the envelope is swept (s, rad, Nm/rad, Nm s/rad).

    ``points``: number of hold deflections in [lo, hi] (extended to hold q_s and its window),
    a third of them within ``window`` rad of q_s, q_s itself included.  The hand engages at
    ``start``, reaches the target in ``reach_time``, holds for ``hold_time`` (the torque loop
    settles), opens over ``release_time``; the run goes on for ``settle_time`` after the release.
    The hand's stiffness and damping are capped at a quarter / half of what the plant's sub-step
    integrates (:func:`sea_hil.rig.plant.max_contact_stiffness`).
    """

    points: int = 36
    phases: int = 4
    lo: float = 0.2
    hi: float = 4.0
    window: float = 0.35
    start: float = 0.05
    reach_time: float = 0.8
    hold_time: float = 0.5
    release_time: float = 0.005
    settle_time: float = 1.0
    hand_stiffness: float = 200.0
    hand_damping: float = 0.5

    def phase_values(self) -> list[float]:
        """The release phases (fractions of a period), centred in ``phases`` equal parts."""
        return [(j + 0.5) / self.phases for j in range(self.phases)]


#: the full sweep (``sea-hil experiment envelope``)
FULL = SweepSettings()
#: a coarse envelope for CI and the paper report (``--quick``).  It differs from FULL only in
#: points and phases, so a point of either is rerun by the same ``--point ... --phase ...``.
QUICK = SweepSettings(points=8, phases=2)


# ------------------------------------------------------------------------------ the sweep


def nominal_stiffness(config: Config) -> float:
    """``K_nominal = nominal_stiffness_ratio * k`` (Nm/rad)."""
    return config.K_nominal


def switching_deflection(config: Config) -> float:
    """``q_s = sqrt(2 E_max / K_nominal)`` (rad): where eq. (17) starts to lower K."""
    k = nominal_stiffness(config)
    e_max = config.controller.safety.energy_max
    return math.sqrt(2.0 * e_max / k) if k > 0.0 and e_max > 0.0 else math.nan


def sweep_points(q_s: float, settings: SweepSettings) -> list[float]:
    """``settings.points`` hold deflections (rad), ascending, q_s among them when it is finite.

    A third (an even number, at least 2) lies within ``window`` of q_s, quadratically closer
    towards it; the rest is spread evenly over the range outside the window.
    """
    n = max(3, settings.points)
    lo, hi = settings.lo, settings.hi
    if not math.isfinite(q_s) or q_s <= 0.0:
        return [float(x) for x in np.linspace(lo, hi, n)]
    w = min(settings.window, 0.5 * q_s)
    lo, hi = min(lo, q_s - w), max(hi, q_s + w)
    m = max(1, n // 6)  # points each side within the window
    near = [q_s + s * w * (j / m) ** 2 for j in range(1, m + 1) for s in (-1.0, 1.0)]
    far = n - 1 - 2 * m
    left_len, right_len = (q_s - w) - lo, hi - (q_s + w)
    n_left = round(far * left_len / (left_len + right_len)) if left_len + right_len > 0 else 0
    n_left = min(far, n_left if left_len > 1e-9 else 0)
    n_right = far - n_left
    left = list(np.linspace(lo, q_s - w, n_left + 1)[:-1]) if n_left else []
    right = list(np.linspace(q_s + w, hi, n_right + 1)[1:]) if n_right else []
    return sorted(float(x) for x in [*left, *near, q_s, *right])


def _hand(config: Config, settings: SweepSettings) -> tuple[float, float]:
    """The hand's stiffness (Nm/rad) and damping (Nm s/rad), within what the plant integrates."""
    rig = config.rig
    return (min(settings.hand_stiffness, 0.25 * max_contact_stiffness(rig)),
            min(settings.hand_damping, 0.5 * max_contact_damping(rig)))


def release_time(config: Config, settings: SweepSettings, phase: float) -> float:
    """When the hand starts to open (s): ``phase`` of a period after a sample, past the hold."""
    h = config.rig.period
    n = math.ceil((settings.start + settings.reach_time + settings.hold_time) / h)
    return (n + phase) * h


def point_scenario(config: Config, q0: float, phase: float, settings: SweepSettings) -> Scenario:
    """Rest at q = 0, grab, pull to ``q0`` (rad), hold still, release at ``phase``, settle."""
    release = release_time(config, settings, phase)
    stiffness, damping = _hand(config, settings)
    return scenario_from_mapping(f"envelope-q{q0:.4f}-p{phase:.3f}", {
        "description": f"release envelope: hold at {q0:.4f} rad, release at phase {phase:.3f}",
        "duration": release + settings.settle_time,
        "initial_state": {"q": 0.0, "theta": 0.0},
        "hand": {"stiffness": stiffness, "damping": damping, "engage_time": 0.05,
                 "release_time": settings.release_time,
                 "grabs": [{"start": settings.start, "target": q0, "reach_time": settings.reach_time,
                            "release": release}]},
    }, source="<envelope point>")


@dataclass(frozen=True)
class PhaseRun:
    """One release of one point at one phase (SI: rad, Nm, W, J, s; times after the release)."""

    phase: float
    release: float  # s of the scenario
    hold_deflection: float  # rad, true q at the last sample before the release
    hold_torque: float  # Nm, |true spring torque| there
    hold_speed: float  # rad/s, |true q_dot| there (held still: ~0)
    peak_power: float  # W, largest true P_act in the window
    peak_time: float  # s after the release
    peak_power_measured: float  # W, largest P_act the controller computed in the window
    energy: float  # J, first lobe (module docstring)
    energy_total: float  # J, integral of the positive part of P_act over the window
    time_above: float  # s, true samples above P_max times the period
    tail_power: float  # W, largest |P_act| in the last tenth of the window (settled: ~0)
    end: str  # the supervisor's reason the run ended (END_OF_RUN: no stop)
    end_text: str
    stop_category: int | None
    stop_time: float | None  # s after the release of the stop's first cycle (None: no stop; module doc)
    cycles: int


def _first_lobe(t: np.ndarray, p: np.ndarray) -> float:
    """Trapezoid of P from t[0] to the first sample after a positive one with P <= 0 (J)."""
    positive = np.flatnonzero(p[1:] > 0.0)
    if not positive.size:
        return 0.0
    start = int(positive[0]) + 1
    after = np.flatnonzero(p[start:] <= 0.0)
    end = start + int(after[0]) if after.size else len(p) - 1
    return float(np.trapezoid(np.clip(p[:end + 1], 0.0, None), t[:end + 1]))


def run_point(config: Config, q0: float, phase: float, settings: SweepSettings,
              log_path: Path | None = None, stop: StopRequest | None = None) -> PhaseRun:
    """One lockstep session: hold at ``q0`` (rad), release at ``phase``; analysed from the truth.

    ``log_path``: write the full MCAP log there.  ``stop``: the operator's stop request.
    """
    scenario = point_scenario(config, q0, phase, settings)
    release = release_time(config, settings, phase)
    truths: list[Truth] = []
    outputs: list[tuple[float, float, str]] = []  # (plant time of the cycle's sample, P_act, mode)

    def on_output(out: ControlOutput) -> None:
        # lockstep: the rig reports a sample's truth just before the host computes that cycle
        outputs.append((truths[-1].t if truths else math.nan, out.P_act, out.mode))

    options = RunOptions(lockstep=True, log_path=log_path, stop=stop, on_output=on_output,
                         on_truth=truths.append)
    result = run_session(config, scenario, options)
    summary = result.summary
    end = summary.reason if not result.bringup_error else "BRINGUP_FAILED"
    end_text = summary.reason_text if not result.bringup_error else result.bringup_error
    t = np.array([x.t for x in truths])
    p = np.array([x.P_act for x in truths])
    h = config.rig.period
    before = np.flatnonzero(t < release)
    stop_time = None
    if end not in ("END_OF_RUN", "BRINGUP_FAILED") and outputs:
        # the first cycle of a controlled stop, else (torque off at once) the last cycle
        stop_time = next((tm for tm, _, mode in outputs if mode == "stop"), outputs[-1][0]) - release
    if not before.size or before[-1] + 1 >= len(t):
        nan = math.nan
        return PhaseRun(phase, release, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan, end, end_text,
                        summary.stop_category, stop_time, summary.cycles)
    i = int(before[-1])
    hold = truths[i]
    win = slice(i, int(np.searchsorted(t, release + settings.settle_time, side="right")))
    tw, pw = t[win], p[win]
    after = tw > release
    j = int(np.argmax(np.where(after, pw, -np.inf)))
    meas = [pm for tm, pm, _ in outputs if release < tm <= release + settings.settle_time]
    tail = pw[tw >= release + 0.9 * settings.settle_time]
    positive = np.clip(pw, 0.0, None)
    return PhaseRun(
        phase=phase, release=release, hold_deflection=hold.q, hold_torque=abs(hold.tau),
        hold_speed=abs(hold.q_dot), peak_power=float(pw[j]), peak_time=float(tw[j] - release),
        peak_power_measured=max(meas) if meas else math.nan, energy=_first_lobe(tw, pw),
        energy_total=float(np.trapezoid(positive, tw)),
        time_above=float(np.count_nonzero(pw[after] > config.controller.safety.power_max * ABOVE) * h),
        tail_power=float(np.max(np.abs(tail))) if tail.size else math.nan,
        end=end, end_text=end_text, stop_category=summary.stop_category,
        stop_time=None if stop_time is None else float(stop_time), cycles=summary.cycles)


@dataclass(frozen=True)
class Bound:
    """The physical bound at a hold torque (:class:`sea_hil.safety.release_bound.ReleaseBound`)."""

    peak_power: float  # W
    peak_time: float  # s after the release
    null_time: float  # s
    energy_to_load: float  # J
    proven: bool
    note: str = ""  # why there is no bound (a hold beyond the motor's torque)


def bound_at(config: Config, hold_torque: float, delay: float) -> Bound:
    """:func:`release_bound` for the rig of ``config``; NaN with a note if it does not apply."""
    model = ReleaseModel.from_rig(config.rig)
    if not math.isfinite(hold_torque):
        return Bound(math.nan, math.nan, math.nan, math.nan, False, "no hold measured")
    if hold_torque > model.torque_max:
        return Bound(math.nan, math.nan, math.nan, math.nan, False,
                     f"hold {hold_torque:.3f} Nm above the motor's {model.torque_max:.4g} Nm")
    b = release_bound(model, hold_torque, delay)
    return Bound(b.peak_power, b.peak_time, b.null_time, b.energy_to_load, b.proven)


@dataclass(frozen=True)
class PointResult:
    """One point of one law: its worst phase, every phase, and the bound at the worst's hold."""

    law: str
    target: float  # rad, the hand's target (the sweep's q0)
    worst: PhaseRun
    phases: tuple[PhaseRun, ...]
    bound: Bound

    @property
    def q0(self) -> float:
        """The measured hold deflection of the worst phase (rad)."""
        return self.worst.hold_deflection


@dataclass(frozen=True)
class _Task:
    """What a worker needs for one point of one law (picklable)."""

    law: str
    law_overrides: tuple[str, ...]  # the law's own, after the user's
    config_dir: str
    overrides: tuple[str, ...]
    target: float
    settings: SweepSettings


def _law_config(config_dir: Path | str, overrides: Sequence[str], law: str) -> Config:
    return load_config(config_dir, [*overrides, *LAWS[law]])


def _run_task(task: _Task, stop: StopRequest | None = None) -> PointResult:
    """Every phase of one point of one law (a worker's unit of work)."""
    config = load_config(task.config_dir, [*task.overrides, *task.law_overrides])
    runs = tuple(run_point(config, task.target, ph, task.settings, stop=stop)
                 for ph in task.settings.phase_values())
    finite = [r for r in runs if math.isfinite(r.peak_power)]
    worst = max(finite, key=lambda r: r.peak_power) if finite else runs[0]
    return PointResult(task.law, task.target, worst, runs, bound_at(config, worst.hold_torque,
                                                                    config.rig.period))


@dataclass(frozen=True)
class LawStatus:
    """A law asked for: its overrides, and why it is not available (empty: it is)."""

    name: str
    overrides: tuple[str, ...]
    reason: str = ""

    @property
    def available(self) -> bool:
        return not self.reason


def law_status(config_dir: Path | str, overrides: Sequence[str], names: Iterable[str]) -> list[LawStatus]:
    """Each named law with the reason its configuration is refused (unknown law: KeyError)."""
    out = []
    for name in names:
        if name not in LAWS:
            raise KeyError(f"unknown law {name!r}; known: {', '.join(LAWS)}")
        try:
            check_stability(_law_config(config_dir, overrides, name))
        except SeaHilError as exc:
            out.append(LawStatus(name, LAWS[name], str(exc)))
        else:
            out.append(LawStatus(name, LAWS[name]))
    return out


@dataclass
class Envelope:
    """A whole sweep and the settings it ran with (SI units)."""

    settings: SweepSettings
    config_dir: str
    overrides: list[str]
    laws: list[LawStatus]
    targets: list[float]  # rad
    q_s: float  # rad
    K_nominal: float  # Nm/rad
    E_max: float  # J
    P_max: float  # W
    period: float  # s
    delay: float  # s, the bound's reaction delay (one period)
    torque_max: float  # Nm at the flywheel
    largest_feasible_hold: float  # Nm: above it no law can keep the peak <= P_max (reaction below)
    reaction: float  # s, the quickest reaction of any law: the next sample + the command latency
    hand: tuple[float, float]  # Nm/rad, Nm s/rad
    results: list[PointResult] = field(default_factory=list)
    jobs: int = 1
    wall_s: float = 0.0
    command: str = ""
    interrupted: bool = False  # an operator stop ended the sweep early (results: what was done)

    def of(self, law: str) -> list[PointResult]:
        """The points of one law, by target."""
        return [r for r in self.results if r.law == law]


def worst_case(results: Iterable[PointResult], law: str) -> PointResult:
    """The point of ``law`` with the highest peak true P_act (ValueError if it has none)."""
    mine = [r for r in results if r.law == law and math.isfinite(r.worst.peak_power)]
    if not mine:
        raise ValueError(f"no measured point of law {law!r}")
    return max(mine, key=lambda r: r.worst.peak_power)


def _ignore_sigint() -> None:
    """Workers leave Ctrl-C to the parent, which cancels what has not started."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _pool(jobs: int) -> concurrent.futures.ProcessPoolExecutor:
    methods = multiprocessing.get_all_start_methods()
    # forkserver: never forks a parent that runs threads; the server imports the sweep once
    ctx = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
    if ctx.get_start_method() == "forkserver":
        ctx.set_forkserver_preload([__name__])
    return concurrent.futures.ProcessPoolExecutor(max_workers=jobs, mp_context=ctx,
                                                  initializer=_ignore_sigint)


def run_envelope(config_dir: Path | str = CONFIG_DIR, overrides: Sequence[str] = (),
                 settings: SweepSettings = FULL, laws: Sequence[str] | None = None, jobs: int | None = None,
                 progress: Callable[[int, int, PointResult], None] | None = None,
                 stop: StopRequest | None = None, command: str = "") -> Envelope:
    """Run the sweep: every available law (default: all of :data:`LAWS`) at every point.

    ``jobs`` worker processes (default ``os.cpu_count()``; 1 = in this process), each running
    whole points; results are sorted by law and point, so they do not depend on ``jobs``.
    ``progress(done, total, result)`` after each point.  ``stop`` (an operator stop): no new
    point starts, the envelope comes back with what is done and ``interrupted`` set.  With
    ``jobs > 1`` the workers start by forkserver (spawn where there is none): a script calling
    this needs the ``if __name__ == "__main__":`` guard.
    """
    start = time.monotonic()
    base = load_config(config_dir, overrides)
    status = law_status(config_dir, overrides, list(LAWS) if laws is None else laws)
    q_s = switching_deflection(base)
    targets = sweep_points(q_s, settings)
    model = ReleaseModel.from_rig(base.rig)
    p_max = base.controller.safety.power_max
    # the quickest reaction any law can have: the next sample plus the command latency (the figure
    # check-config prints; release_feasibility)
    quickest = release_feasibility(base).delay
    env = Envelope(
        settings=settings, config_dir=str(config_dir), overrides=list(overrides), laws=status,
        targets=targets, q_s=q_s, K_nominal=nominal_stiffness(base), E_max=base.controller.safety.energy_max,
        P_max=p_max, period=base.rig.period, delay=base.rig.period, torque_max=model.torque_max,
        largest_feasible_hold=largest_feasible_hold(model, p_max, quickest), reaction=quickest,
        hand=_hand(base, settings), command=command)
    tasks = [_Task(s.name, s.overrides, str(config_dir), tuple(overrides), q, settings)
             for s in status if s.available for q in targets]
    jobs = max(1, min(jobs or os.cpu_count() or 1, len(tasks) or 1))
    env.jobs = jobs
    results: list[PointResult] = []

    def stopped() -> bool:
        return stop is not None and stop.stop.is_set()

    def done(result: PointResult) -> None:
        results.append(result)
        if progress is not None:
            progress(len(results), len(tasks), result)

    if jobs == 1:
        for task in tasks:
            if stopped():
                break
            done(_run_task(task, stop))
    else:
        with _pool(jobs) as pool:
            pending = {pool.submit(_run_task, task) for task in tasks}
            try:
                while pending and not stopped():
                    finished, pending = concurrent.futures.wait(
                        pending, timeout=0.2, return_when=concurrent.futures.FIRST_COMPLETED)
                    for fut in finished:
                        done(fut.result())
            finally:
                for fut in pending:
                    fut.cancel()
    env.interrupted = stopped()
    if env.interrupted:  # a point cut short by the stop is not a result
        results = [r for r in results if not any(p.end == "USER_STOP" for p in r.phases)]
    order = {name: i for i, name in enumerate(LAWS)}
    env.results = sorted(results, key=lambda r: (order[r.law], r.target))
    env.wall_s = time.monotonic() - start
    return env


def rerun_point(config_dir: Path | str, overrides: Sequence[str], law: str, q0: float, phase: float | None,
                settings: SweepSettings, log_path: Path,
                stop: StopRequest | None = None) -> tuple[PhaseRun, Bound, list[PhaseRun]]:
    """One point of one law again, with its full MCAP log at ``log_path``.

    ``phase`` None: every phase of ``settings`` is run first without a log and the worst is
    logged.  Returns the logged run, its bound and the phases tried (empty with a given phase).
    """
    [status] = law_status(config_dir, overrides, [law])
    if not status.available:
        raise ValueError(f"law {law!r} is not available: {status.reason}")
    config = _law_config(config_dir, overrides, law)
    tried: list[PhaseRun] = []
    if phase is None:
        tried = [run_point(config, q0, ph, settings, stop=stop) for ph in settings.phase_values()]
        phase = max(tried, key=lambda r: r.peak_power if math.isfinite(r.peak_power) else -math.inf).phase
    run = run_point(config, q0, phase, settings, log_path=log_path, stop=stop)
    return run, bound_at(config, run.hold_torque, config.rig.period), tried


# ------------------------------------------------------------------------------ outputs


def _jsonable(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    return x


def to_mapping(env: Envelope) -> dict[str, Any]:
    """The whole envelope as plain data (NaN -> None), the content of envelope.json."""
    data = asdict(env)
    data["laws"] = [{"name": s.name, "overrides": list(s.overrides), "available": s.available,
                     "reason": s.reason} for s in env.laws]
    data["results"] = [{**asdict(r), "q0": r.q0} for r in env.results]
    data["worst"] = {s.name: asdict(worst_case(env.results, s.name)) for s in env.laws
                     if s.available and any(r.law == s.name for r in env.results)}
    data["units"] = {"deflection": "rad", "torque": "Nm", "power": "W", "energy": "J", "time": "s"}
    return _jsonable(data)


def _end(r: PhaseRun) -> str:
    if r.end == "END_OF_RUN":
        return "end of run"
    cat = f"cat. {r.stop_category} " if r.stop_category is not None else ""
    at = f" at +{r.stop_time:.2f} s" if r.stop_time is not None else ""
    return f"{cat}stop {r.end}{at}"


def _ratio(peak: float, bound: float) -> float:
    return peak / bound if math.isfinite(bound) and bound > 0.0 else math.nan


def _g(x: float, digits: int = 3) -> str:
    return "-" if not math.isfinite(x) else f"{x:.{digits}f}"


def rerun_command(env: Envelope, result: PointResult) -> str:
    """The command that runs ``result``'s worst phase again with its MCAP log."""
    parts = ["sea-hil experiment envelope", f"--point {result.target!r}", f"--law {result.law}",
             f"--phase {result.worst.phase!r}"]
    if Path(env.config_dir) != Path(CONFIG_DIR):
        parts.append(f"--config-dir {env.config_dir}")
    return " ".join(parts + [f"--set {o}" for o in env.overrides])


def summary_lines(env: Envelope) -> list[str]:
    """The envelope's summary: the worst case per law, against P_max and the bound (Markdown)."""
    lines = []
    for s in env.laws:
        if not s.available:
            lines.append(f"- **{s.name}**: not available: {s.reason}")
            continue
        try:
            w = worst_case(env.results, s.name)
        except ValueError:
            lines.append(f"- **{s.name}**: no point measured")
            continue
        r, b = w.worst, w.bound
        vs_bound = (f"{r.peak_power / b.peak_power:.2f} times the bound {b.peak_power:.3f} W at that hold"
                    if math.isfinite(b.peak_power) and b.peak_power > 0 else f"no bound ({b.note})")
        lines.append(
            f"- **{s.name}**: worst at q0 = {r.hold_deflection:.3f} rad (target {w.target:.3f} rad, "
            f"q_s = {env.q_s:.3f} rad), hold torque {r.hold_torque:.3f} Nm: peak true P_act "
            f"{r.peak_power:.3f} W, {r.peak_power / env.P_max:.2f} times P_max = {env.P_max:g} W, "
            f"{vs_bound}; "
            f"{r.time_above:.3f} s above P_max, {r.energy * 1e3:.1f} mJ delivered (first lobe); "
            f"ended {_end(r)}. Again with its log: `{rerun_command(env, w)}`.")
    return lines


def write_markdown(env: Envelope, path: Path, figure: Path | None = None) -> Path:
    """envelope.md: settings, definitions, the summary and a table per law."""
    s = env.settings
    h = env.period
    lines = [
        "# sea-hil: the release envelope",
        "",
        f"Generated {datetime.now().isoformat(timespec='seconds')}"
        + (f" by `{env.command}`" if env.command else "")
        + f", configuration `{env.config_dir}`, overrides: "
        + (", ".join(f"`{o}`" for o in env.overrides) if env.overrides else "none")
        + f". {len(env.targets)} hold deflections x {s.phases} release phases per law, lockstep, "
        f"{env.jobs} job(s), {env.wall_s:.1f} s wall.",
        "",
        f"A hand (stiffness {env.hand[0]:.4g} Nm/rad, damping {env.hand[1]:.4g} Nm s/rad) grabs the load "
        f"at rest at q = 0, pulls it to the target in {s.reach_time:g} s, holds it for {s.hold_time:g} s "
        f"and opens over {s.release_time:g} s; the run goes on for {s.settle_time:g} s after the release. "
        "Only q0 > 0 is swept (the laws and the rig are symmetric).",
        "",
        f"In force: K_nominal = {env.K_nominal:.4g} Nm/rad, E_max = {env.E_max:g} J, "
        f"P_max = {env.P_max:g} W, control period h = {h * 1e3:g} ms, switching deflection "
        "q_s = sqrt(2 E_max / K_nominal) = "
        f"{env.q_s:.4f} rad (hold torque sqrt(2 E_max K_nominal) = "
        f"{math.sqrt(2 * env.E_max * env.K_nominal):.4f} Nm). Motor torque at the flywheel up to "
        f"{env.torque_max:.4g} Nm; the largest hold any law can release within P_max, reacting "
        f"with full torque at the next sample plus the command latency ({env.reaction * 1e3:g} ms; "
        f"`sea-hil check-config` prints the same figure): {env.largest_feasible_hold:.4f} Nm.",
        "",
        "## Terms",
        "",
        "- **q0, hold torque**: the true load angle and |spring torque| at the last sample before the "
        "release (not the hand's target).",
        f"- **peak**: the largest true P_act = tau q_dot (the virtual rig's ground truth, sampled every "
        f"{h * 1e3:g} ms) after the release; the worst of {s.phases} release phases (the hand opens "
        "at " + ", ".join(f"{p:g}" for p in s.phase_values()) + " of a period after a sample).",
        "- **energy**: the trapezoidal integral of the true P_act from the release until it is first <= 0 "
        "again (the first lobe: the load's kinetic energy there, without friction).",
        "- **time > P_max**: true samples after the release above P_max, times h.",
        f"- **bound**: `sea_hil.safety.release_bound` at the measured hold torque, reaction delay "
        f"d = h = {env.delay * 1e3:g} ms (a release right after a sample goes unseen that long): no law "
        "with that delay releases that hold with a lower peak (continuous time, frictionless).",
        "- **end**: how the run ended (a supervisor stop is a result, not an error).",
        "",
        "## Worst case per law",
        "",
        *summary_lines(env),
        "",
    ]
    if figure is not None:
        lines += [f"![release envelope]({figure.name})", ""]
    for st in env.laws:
        if not st.available:
            continue
        lines += [f"## {st.name} (`" + " ".join(f"--set {o}" for o in st.overrides) + "`)", "",
                  "| target (rad) | q0 (rad) | hold torque (Nm) | peak P (W) | phase | peak / P_max | "
                  "energy (mJ) | time > P_max (s) | end | bound (W) | peak / bound |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in env.of(st.name):
            w, b = r.worst, r.bound
            ratio = _ratio(w.peak_power, b.peak_power)
            lines.append(
                f"| {r.target:.3f} | {_g(w.hold_deflection)} | {_g(w.hold_torque)} | {_g(w.peak_power)} | "
                f"{w.phase:g} | {_g(w.peak_power / env.P_max, 2)} | {_g(w.energy * 1e3, 1)} | "
                f"{_g(w.time_above)} | {_end(w)} | {_g(b.peak_power) if not b.note else b.note} | "
                f"{_g(ratio, 2)} |")
        lines.append("")
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


def plot_envelope(env: Envelope, path: Path) -> Path:
    """envelope.png: peak true P_act vs hold deflection per law (log y) with P_max and the bound
    at each point's hold; below it the hold torque with the largest feasible hold."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax2) = plt.subplots(2, 1, sharex=True, figsize=(10, 7), layout="constrained",
                                  height_ratios=(2.2, 1.0))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    laws = [s for s in env.laws if s.available]
    for i, st in enumerate(laws):
        rs = [r for r in env.of(st.name) if math.isfinite(r.worst.peak_power)]
        if not rs:
            continue
        c = colors[i % len(colors)]
        q = np.array([r.q0 for r in rs])
        ax.plot(q, [r.worst.peak_power for r in rs], "o-", color=c, ms=3.5, lw=1.3,
                label=f"{st.name}: peak true P_act")
        ax.plot(q, [r.bound.peak_power for r in rs], "--", color=c, lw=1.0, alpha=0.8,
                label=f"{st.name}: physical bound at its hold (d = {env.delay * 1e3:g} ms)")
        ax2.plot(q, [r.worst.hold_torque for r in rs], "o-", color=c, ms=3.0, lw=1.2, label=f"{st.name}")
    ax.axhline(env.P_max, color="r", ls="--", lw=1.0, label=f"P_max = {env.P_max:g} W")
    ax2.axhline(env.largest_feasible_hold, color="r", ls=":", lw=1.0,
                label=f"largest hold within P_max ({env.largest_feasible_hold:.3f} Nm)")
    for a in (ax, ax2):
        if math.isfinite(env.q_s):
            a.axvline(env.q_s, color="0.45", ls=":", lw=1.0,
                      label=f"q_s = {env.q_s:.3f} rad" if a is ax else None)
        a.grid(True, alpha=0.3, which="both")
        if a.get_legend_handles_labels()[0]:
            a.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=8)
    ax.set_yscale("log")
    ax.set_ylabel("peak P_act after release [W]")
    ax2.set_ylabel("hold torque [Nm]")
    ax2.set_xlabel("hold deflection q0 [rad]")
    fig.suptitle(f"release envelope: worst of {env.settings.phases} release phases per point", fontsize=10)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def write_outputs(env: Envelope, out: Path) -> dict[str, Path]:
    """``out``/envelope.json, envelope.png and envelope.md; returns them by kind."""
    out.mkdir(parents=True, exist_ok=True)
    js = out / "envelope.json"
    js.write_text(json.dumps(to_mapping(env), indent=1) + "\n", encoding="utf-8")
    png = plot_envelope(env, out / "envelope.png")
    md = write_markdown(env, out / "envelope.md", figure=png)
    return {"json": js, "markdown": md, "figure": png}


def with_points(settings: SweepSettings, points: int | None) -> SweepSettings:
    """``settings`` with another number of points (None: unchanged)."""
    return settings if points is None else replace(settings, points=points)
