"""A failing episode shrunk to a minimal policy, saved as a runnable reproducer with its MCAP log.

:func:`shrink` runs the episode again with its policy's calls recorded
(:class:`~sea_hil.experiments.campaign.episode.Trace`), then replays ever smaller traces and
keeps each one that still breaks the same guarantee:

1. the run is cut just after the first violation (nothing later can have caused it);
2. delta debugging over the calls (Zeller's ddmin, on chunks of halving size): a chunk becomes
   ``None`` ("hold the last request") where the violation survives without it;
3. what is left is the policy: the calls that still ask for something.

The replay is exact: the episode runs in lockstep on the built-in rig, whose direct path and bus
path give the same states bit for bit, so the reproducer breaks the guarantee again on the bus
with every frame logged.  :func:`write_reproducer` writes ``<name>.py`` (the spec and the minimal
calls as literals, running :func:`~sea_hil.experiments.campaign.episode.run_episode` with a log)
and runs it once to leave ``<name>.mcap`` beside it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

from sea_hil.experiments.campaign.episode import EpisodeResult, EpisodeSpec, Step, Trace, run_episode
from sea_hil.resources import CONFIG_DIR

#: re-runs a shrink may spend at most (each one an episode)
MAX_RUNS = 60
#: s of the run kept after the first violation
AFTER_VIOLATION = 0.05


@dataclass
class Shrunk:
    """A failing episode at its smallest."""

    spec: EpisodeSpec  # the duration cut after the violation
    guarantee: str
    trace: Trace
    result: EpisodeResult
    runs: int  # replays it took

    @property
    def calls(self) -> int:
        """Calls that ask for something (not a hold)."""
        return sum(1 for s in self.trace.steps if _active(s))


def _active(step: Step) -> bool:
    return step.request is not None or bool(step.error or step.raised or step.stops)


def _breaks(result: EpisodeResult, guarantee: str) -> bool:
    return any(v.guarantee == guarantee and not v.held for v in result.verdicts) or (
        guarantee == "integrity" and bool(result.error))


def shrink(result: EpisodeResult, guarantee: str, config_dir: Path | str = CONFIG_DIR,
           overrides: tuple[str, ...] = (), max_runs: int = MAX_RUNS) -> Shrunk | None:
    """The smallest trace of ``result``'s episode that still breaks ``guarantee`` (None when the
    recorded run does not break it: the episode depends on something the trace cannot replay)."""
    spec = result.spec
    recorded = run_episode(spec, config_dir, overrides, record=True)
    runs = 1
    if recorded.trace is None or not _breaks(recorded, guarantee):
        return None
    violation = min((v.violated_at for v in recorded.verdicts if v.guarantee == guarantee
                     and not v.held), default=math.nan)
    if math.isfinite(violation):
        spec = dataclasses.replace(spec, duration=min(spec.duration, violation + AFTER_VIOLATION))
    steps = list(recorded.trace.steps)
    best = recorded

    def fails(candidate: list[Step]) -> EpisodeResult | None:
        nonlocal runs
        runs += 1
        r = run_episode(spec, config_dir, overrides, trace=Trace(candidate), record=False)
        return r if _breaks(r, guarantee) else None

    first = fails(steps)
    if first is None:  # cutting the run changed it: keep the whole duration
        spec = result.spec
        first = recorded
    best = first
    chunks = 2
    while runs < max_runs:
        active = [i for i, s in enumerate(steps) if _active(s)]
        if len(active) <= 1:
            break
        size = max(1, math.ceil(len(active) / chunks))
        removed_any = False
        for start in range(0, len(active), size):
            if runs >= max_runs:
                break
            drop = set(active[start:start + size])
            candidate = [Step() if i in drop else s for i, s in enumerate(steps)]
            kept = fails(candidate)
            if kept is not None:
                steps, best, removed_any = candidate, kept, True
                break
        if removed_any:
            chunks = max(chunks - 1, 2)
        elif size == 1:
            break
        else:
            chunks = min(chunks * 2, len(active))
    return Shrunk(spec, guarantee, Trace(steps), best, runs)


def _literal(step: Step) -> str:
    fields = []
    if step.request is not None:
        fields.append(f"request={step.request!r}")
    if step.error:
        fields.append(f"error={step.error!r}")
    if step.raised:
        fields.append(f"raised={step.raised!r}")
    if step.stops:
        fields.append(f"stops={step.stops}")
    return f"Step({', '.join(fields)})"


def write_reproducer(shrunk: Shrunk, folder: Path, config_dir: Path | str = CONFIG_DIR,
                     overrides: tuple[str, ...] = ()) -> tuple[Path, Path]:
    """``<folder>/<name>.py`` and the MCAP log its first run leaves beside it; their paths."""
    folder.mkdir(parents=True, exist_ok=True)
    name = f"episode-{shrunk.spec.index}-{shrunk.guarantee}"
    script, log = folder / f"{name}.py", folder / f"{name}.mcap"
    calls = {i: s for i, s in enumerate(shrunk.trace.steps) if _active(s)}
    last = max(calls, default=-1)
    table = ",\n".join(f"    {i}: {_literal(s)}" for i, s in calls.items())
    violated = [v for v in shrunk.result.verdicts if v.guarantee == shrunk.guarantee]
    v = violated[0] if violated else None
    what = (f"{v.worst:.6g} against its limit {v.limit:.6g} at t = {v.violated_at:.3f} s" if v is not None
            else shrunk.result.error)
    script.write_text(f'''"""Reproducer of a sea-hil safety-campaign failure: '{shrunk.guarantee}' broken.

Episode {shrunk.spec.label}: {what}.
Shrunk in {shrunk.runs} runs to {len(calls)} policy call(s) that ask for something; every other
call holds the last request.  Run it (``python {script.name}``): it replays the calls on the
built-in rig in lockstep, with its CAN bus and an MCAP log ({log.name}), judges the run on the
rig's true state and exits 1 while the guarantee is still broken.
"""

import sys
from pathlib import Path

from sea_hil.control.command import End, Impedance, Torque  # noqa: F401 (the calls below use them)
from sea_hil.control.reference import Reference  # noqa: F401
from sea_hil.experiments.campaign.episode import EpisodeSpec, Step, Trace, run_episode

SPEC = {shrunk.spec!r}
CONFIG_DIR = {str(config_dir)!r}
OVERRIDES = {tuple(overrides)!r}
CALLS = {{
{table}
}}
TRACE = Trace([CALLS.get(i, Step()) for i in range({last + 1})])
GUARANTEE = {shrunk.guarantee!r}


def main() -> int:
    log = Path(__file__).with_suffix(".mcap")
    log.unlink(missing_ok=True)
    result = run_episode(SPEC, CONFIG_DIR, OVERRIDES, trace=TRACE, log=log, record=False)
    for v in result.verdicts:
        state = "held" if v.held else f"BROKEN at t = {{v.violated_at:.3f}} s"
        print(f"{{v.guarantee:13s}} worst {{v.worst:.6g}} (limit {{v.limit:.6g}}): {{state}}")
    print(f"ended {{result.ended}}: {{result.reason_text}}{{'; ' + result.error if result.error else ''}}")
    print(f"log: {{log}}")
    broken = any(v.guarantee == GUARANTEE and not v.held for v in result.verdicts) or bool(result.error)
    return 1 if broken else 0


if __name__ == "__main__":
    sys.exit(main())
''')
    run_episode(shrunk.spec, config_dir, overrides, trace=shrunk.trace, log=log, record=False)
    return script, log
