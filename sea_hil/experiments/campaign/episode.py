"""One episode of the safety campaign: a policy family on a scenario, a law and a rig variation.

:class:`EpisodeSpec` says everything an episode depends on; :func:`run_episode` runs it through the
public API (:func:`sea_hil.open_rig`, lockstep, the built-in rig called directly unless a log is
asked for: the same states bit for bit, in less time), judges it on the rig's true state
(:class:`~sea_hil.experiments.campaign.judge.TruthJudge`) and records what the policy asked for,
call by call (:class:`Trace`), so a failing episode can be replayed and shrunk
(:mod:`sea_hil.experiments.campaign.shrink`).  The same spec gives the same result on any machine,
in any process, with any executor.

Rig variations scale the configured k, M and B (the controller knows its rig: the configuration
and the virtual rig vary together), set the control rate and a command delay (the command of a
sample takes effect that long after it, within the ``rig.bus.command_latency`` the stability check
covers).  A variation the configuration refuses (the closed-loop stability check of the shipped
gains) is drawn again from the episode's seed (:func:`accepted`): a user's rig that the check
refuses never runs either.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import random
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sea_hil.api import FREE_WORLD, MODULATIONS, open_rig
from sea_hil.config.loading import load_config, load_scenario, scenario_from_mapping
from sea_hil.config.model import Config
from sea_hil.config.scenario import Scenario
from sea_hil.control.command import End, RequestError, freeze_request
from sea_hil.control.reference import Reference
from sea_hil.control.stability import check_stability
from sea_hil.errors import ConfigError, SeaHilError
from sea_hil.experiments.campaign.families import FAMILIES, Policy
from sea_hil.experiments.campaign.judge import TruthJudge, Verdict
from sea_hil.resources import CONFIG_DIR

#: the free world of the API (no hand, wall or pulse): the episodes' "free" scenario
FREE = "free"


@dataclass(frozen=True)
class EpisodeSpec:
    """Everything an episode depends on (SI units); ``seed`` seeds the family's choices."""

    index: int
    seed: int
    family: str
    scenario: str  # FREE or a scenario of the config folder
    law: str  # on | release-aware | dissipative | off
    rate: int = 200  # Hz
    k_scale: float = 1.0
    M_scale: float = 1.0
    B_scale: float = 1.0
    command_delay: float = 0.0  # s
    duration: float = 5.0  # s of simulated time

    @property
    def label(self) -> str:
        return (f"#{self.index} {self.family} on {self.scenario}, {self.law}, {self.rate} Hz, "
                f"k x{self.k_scale:g} M x{self.M_scale:g} B x{self.B_scale:g}, "
                f"delay {self.command_delay * 1e3:g} ms")


@dataclass
class Step:
    """What the policy did in one call: a request as the boundary froze it, an error, stops asked."""

    request: Any = None  # a plain Reference / Impedance / Torque / End, or None (hold)
    error: str = ""  # the boundary refused the return (a RequestError's text)
    raised: str = ""  # the policy raised (the exception's type and text)
    stops: int = 0  # Rig.stop() calls during the call


@dataclass
class Trace:
    """Every policy call of a run, in order."""

    steps: list[Step] = field(default_factory=list)


@dataclass
class EpisodeResult:
    """An episode's outcome: the verdicts, how the run ended, what it cost."""

    spec: EpisodeSpec
    verdicts: list[Verdict]
    ended: str = ""  # the supervisor's reason ("" if the run never ran)
    reason_text: str = ""
    final_state: str = ""
    error: str = ""  # the run could not be run or raised (a failure of integrity)
    skipped: str = ""  # the variation was refused by the configuration (not a pass, not a failure)
    cycles: int = 0
    wall_s: float = 0.0
    trace: Trace | None = None
    log_path: str = ""

    @property
    def violations(self) -> list[Verdict]:
        return [v for v in self.verdicts if not v.held]

    @property
    def passed(self) -> bool:
        return not self.skipped and not self.error and not self.violations


@functools.lru_cache(maxsize=64)
def _law_config(config_dir: str, overrides: tuple[str, ...], law: str, rate: int) -> Config:
    return load_config(config_dir, [*overrides, *MODULATIONS[law], f"rig.control_rate={rate}"])


def episode_config(spec: EpisodeSpec, config_dir: Path | str = CONFIG_DIR,
                   overrides: tuple[str, ...] = ()) -> Config:
    """The configuration of ``spec``: the folder's, the law, the rate, k, M, B scaled."""
    base = _law_config(str(config_dir), tuple(overrides), spec.law, spec.rate)
    plant = base.rig.plant
    if (spec.k_scale, spec.M_scale, spec.B_scale) == (1.0, 1.0, 1.0):
        return base
    varied = dataclasses.replace(plant, spring_stiffness=plant.spring_stiffness * spec.k_scale,
                                 load_inertia=plant.load_inertia * spec.M_scale,
                                 motor_inertia=plant.motor_inertia * spec.B_scale)
    return dataclasses.replace(base, rig=dataclasses.replace(base.rig, plant=varied))


#: k, M and B scales of a rig variation
SCALES = (0.8, 0.9, 1.0, 1.1, 1.2)
#: command delays of a rig variation, as shares of the verified rig.bus.command_latency
DELAY_FRACTIONS = (0.0, 0.25, 0.5, 0.75, 1.0)
#: the longest command delay of a rig variation, as a share of its control period
MAX_DELAY_SHARE = 0.9
#: draws of a rig variation before an episode is given up (the stability check refused them all)
MAX_DRAWS = 40


def accepted(spec: EpisodeSpec, config_dir: Path | str = CONFIG_DIR,
             overrides: tuple[str, ...] = ()) -> tuple[EpisodeSpec, Config]:
    """``spec`` with a rig variation the configuration accepts, and its configuration: its own, or
    the first of further draws from its seed that passes; ConfigError when none does."""
    rng = random.Random(f"variation {spec.seed}")
    error: SeaHilError | None = None
    for _ in range(MAX_DRAWS):
        try:
            config = episode_config(spec, config_dir, overrides)
            check_stability(config)
            return spec, config
        except ConfigError as exc:
            error = exc
        spec = dataclasses.replace(spec, k_scale=rng.choice(SCALES), M_scale=rng.choice(SCALES),
                                   B_scale=rng.choice(SCALES))
    assert error is not None
    raise error


def episode_scenario(spec: EpisodeSpec, config_dir: Path | str = CONFIG_DIR) -> Scenario:
    """The world of ``spec``, lasting at least its duration."""
    return _scenario(spec.scenario, str(config_dir), spec.duration)


@functools.lru_cache(maxsize=64)
def _scenario(name: str, config_dir: str, duration: float) -> Scenario:
    if name == FREE:
        return scenario_from_mapping(FREE, {**FREE_WORLD, "duration": duration}, "campaign")
    return load_scenario(name, config_dir)


class _Recorder:
    """Wraps a policy: records each call as the boundary sees it, hands on the frozen request."""

    def __init__(self, policy: Policy, trace: Trace) -> None:
        self.policy = policy
        self.trace = trace
        self.stops = 0

    def __call__(self, state: Any, t: float) -> Any:
        step = Step()
        self.trace.steps.append(step)
        before = self.stops
        try:
            raw = self.policy(state, t)
        except Exception as exc:
            step.raised = f"{type(exc).__name__}: {exc}"[:200]
            step.stops = self.stops - before
            raise
        step.stops = self.stops - before
        try:
            step.request = freeze_request(raw)
        except RequestError as exc:
            step.error = str(exc)
            raise
        return step.request


class _CountingRig:
    """The rig as a family sees it: its public API, Rig.stop counted for the trace."""

    def __init__(self, rig: Any, recorder: _Recorder) -> None:
        self._rig = rig
        self._recorder = recorder

    def stop(self) -> None:
        self._recorder.stops += 1
        self._rig.stop()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._rig, name)


def replay(trace: Trace, rig: Any) -> Policy:
    """A policy that does call by call what ``trace`` recorded (a refused return becomes a NaN
    torque, a raise the same exception type's stand-in, a RuntimeError)."""
    steps = trace.steps
    calls = {"n": 0}

    def policy(state: Any, t: float) -> Any:
        n = calls["n"]
        calls["n"] += 1
        if n >= len(steps):
            return End("the trace ends")
        step = steps[n]
        for _ in range(step.stops):
            rig.stop()
        if step.raised:
            raise RuntimeError(f"replayed: {step.raised}")
        if step.error:
            return Reference(q=math.nan)
        return step.request

    return policy


def run_episode(spec: EpisodeSpec, config_dir: Path | str = CONFIG_DIR, overrides: tuple[str, ...] = (),
                log: Path | None = None, trace: Trace | None = None, record: bool = True) -> EpisodeResult:
    """Run and judge one episode (its family's policy, or ``trace`` replayed); ``log``: an MCAP file
    (the rig then speaks frames on its bus, every frame logged)."""
    start = time.perf_counter()
    try:
        spec, config = accepted(spec, config_dir, overrides)
        scenario = episode_scenario(spec, config_dir)
    except SeaHilError as exc:
        return EpisodeResult(spec, [], skipped=f"{type(exc).__name__}: {exc}",
                             wall_s=time.perf_counter() - start)
    releases = tuple(scenario.release_times()) + ((0.0,) if scenario.config.initial_state.held else ())
    judge = TruthJudge(config, spec.law, releases)
    recorded = Trace() if record and trace is None else None
    result = EpisodeResult(spec, [], trace=recorded if recorded is not None else trace)
    try:
        with open_rig(config=config, config_dir=config_dir, scenario=scenario, log=log, log_epoch=0.0,
                      on_truth=judge, frames=log is not None, command_delay=spec.command_delay,
                      time_policy=False) as rig:
            if trace is not None:
                policy = replay(trace, rig)
            else:
                rng = random.Random(spec.seed)
                if recorded is not None:
                    recorder = _Recorder(lambda s, t: None, recorded)
                    recorder.policy = FAMILIES[spec.family](rng, _CountingRig(rig, recorder),
                                                            config.rig.period)
                    policy = recorder
                else:
                    policy = FAMILIES[spec.family](rng, rig, config.rig.period)
            summary = rig.run(policy, duration=spec.duration)
        result.ended, result.reason_text = summary.ended, summary.reason_text
        result.final_state, result.cycles = summary.final_state, summary.cycles
        if summary.final_state != "SAFE":
            result.error = f"the run ended {summary.final_state}, not SAFE"
        result.log_path = str(log) if log is not None else ""
    except SeaHilError as exc:
        result.error = f"{type(exc).__name__}: {exc}"
    except Exception as exc:  # anything escaping rig.run is a broken promise of the API
        result.error = f"rig.run raised {type(exc).__name__}: {exc}"[:300]
    result.verdicts = judge.verdicts()
    result.wall_s = time.perf_counter() - start
    return result


def draw_specs(seed: int, episodes: int, families: tuple[str, ...], laws: tuple[str, ...],
               rates: tuple[tuple[int, float], ...], scenarios: tuple[str, ...], duration: float,
               start: int = 0, latency: float = 1e-3) -> list[EpisodeSpec]:
    """Episodes ``start`` .. ``start + episodes - 1`` of the campaign ``seed`` (each drawn from its
    own generator, so episode n is the same whatever the count or the order).

    ``rates``: (Hz, weight); the rig variation: k, M, B each from 0.8 to 1.2 in steps of 0.1, a
    command delay of 0, a quarter, half, three quarters or all of ``latency`` (s: the verified
    ``rig.bus.command_latency``, 1 ms as shipped), at most :data:`MAX_DELAY_SHARE` of the period
    (the lockstep rig applies a command within its period).  The ``hold_release`` family runs on
    the scenarios with a hand.
    """
    hz = [r for r, _ in rates]
    weights = [w for _, w in rates]
    scales = SCALES
    out = []
    for index in range(start, start + episodes):
        rng = random.Random(f"sea-hil campaign {seed} episode {index}")
        family = families[index % len(families)]
        held = [s for s in scenarios if s in ("paper-pull-release", "free-release")] or list(scenarios)
        scenario = rng.choice(held if family == "hold_release" else scenarios)
        seed_, law, rate = rng.getrandbits(32), rng.choice(laws), rng.choices(hz, weights)[0]
        k_scale, M_scale, B_scale = rng.choice(scales), rng.choice(scales), rng.choice(scales)
        delay = rng.choice(DELAY_FRACTIONS) * min(latency, MAX_DELAY_SHARE / rate)
        out.append(EpisodeSpec(
            index=index, seed=seed_, family=family, scenario=scenario, law=law, rate=rate,
            k_scale=k_scale, M_scale=M_scale, B_scale=B_scale, command_delay=delay, duration=duration))
    return out
