"""The campaign's report: a table per family and guarantee, the worst cases, a figure, the data.

:func:`write_report` writes into a folder:

* ``campaign.json`` -- the settings, every episode's spec, end and verdicts (the data the tables
  are made of, for a later look);
* ``report.md`` -- episodes, violations and the worst value as a share of its limit per family and
  guarantee, the worst episode of each guarantee with the command that runs it again, how the
  runs ended, what the campaign cost, and the failures with their reproducers;
* ``campaign.png`` -- per family, the worst share of each guarantee's limit over its episodes.
"""

from __future__ import annotations

import json
import math
from collections import Counter, defaultdict
from dataclasses import asdict
from pathlib import Path
from typing import Any

from sea_hil.experiments.campaign.episode import SCALES, EpisodeResult
from sea_hil.experiments.campaign.judge import GUARANTEES, Verdict
from sea_hil.experiments.campaign.runner import Campaign


def _verdict(v: Verdict) -> dict[str, Any]:
    return {"guarantee": v.guarantee, "worst": v.worst, "limit": v.limit, "at": v.at,
            "violated_at": None if v.held else v.violated_at}


def to_mapping(campaign: Campaign, failures: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    """Everything of the campaign as plain JSON values."""
    return {
        "settings": asdict(campaign.settings), "executor": campaign.executor, "jobs": campaign.jobs,
        "wall_s": campaign.wall_s, "interrupted": campaign.interrupted, "failures": failures or [],
        "episodes": [{"spec": asdict(r.spec), "ended": r.ended, "reason_text": r.reason_text,
                      "error": r.error, "skipped": r.skipped, "cycles": r.cycles, "wall_s": r.wall_s,
                      "verdicts": [_verdict(v) for v in r.verdicts]} for r in campaign.results],
    }


def table(campaign: Campaign) -> dict[tuple[str, str], tuple[int, int, float, int]]:
    """(family, guarantee) -> (episodes judged, violations, worst share of the limit, its episode)."""
    rows: dict[tuple[str, str], list[Any]] = {}
    for r in campaign.results:
        for v in r.verdicts:
            row = rows.setdefault((r.spec.family, v.guarantee), [0, 0, -math.inf, -1])
            row[0] += 1
            row[1] += 0 if v.held else 1
            if v.ratio > row[2]:
                row[2], row[3] = v.ratio, r.spec.index
    return {k: (a, b, c, d) for k, (a, b, c, d) in rows.items()}


def worst_cases(campaign: Campaign) -> dict[str, tuple[EpisodeResult, Verdict]]:
    """The episode with the highest share of each guarantee's limit."""
    out: dict[str, tuple[EpisodeResult, Verdict]] = {}
    for r in campaign.results:
        for v in r.verdicts:
            if v.guarantee not in out or v.ratio > out[v.guarantee][1].ratio:
                out[v.guarantee] = (r, v)
    return out


def summary_lines(campaign: Campaign) -> list[str]:
    """A few lines for the terminal: episodes, violations, the worst share of each limit."""
    judged = [r for r in campaign.results if not r.skipped]
    bad = campaign.failures
    lines = [f"{len(judged)} episodes judged ({len(campaign.results) - len(judged)} not run), "
             f"{len(bad)} broke a guarantee, in {campaign.wall_s:.0f} s on {campaign.jobs} job(s), "
             f"{campaign.executor}"]
    for name, (r, v) in sorted(worst_cases(campaign).items()):
        lines.append(f"{name:13s} worst {v.ratio:6.3f} of its limit (episode {r.spec.index}, "
                     f"{r.spec.family}, {r.spec.law})")
    return lines


def _figure(campaign: Campaign, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = table(campaign)
    families = campaign.settings.families
    guarantees = [g for g in GUARANTEES if any((f, g) in rows for f in families)]
    fig, ax = plt.subplots(figsize=(9, 4.5))
    width = 0.8 / max(1, len(guarantees))
    for i, g in enumerate(guarantees):
        values = [max(rows.get((f, g), (0, 0, 0.0, -1))[2], 0.0) for f in families]
        ax.bar([x + i * width for x in range(len(families))], values, width, label=g)
    ax.axhline(1.0, color="black", linewidth=1.0, linestyle="--", label="the limit")
    ax.set_xticks([x + 0.4 - width / 2 for x in range(len(families))], families, rotation=30, ha="right")
    ax.set_ylabel("worst value / limit")
    ax.set_title(f"sea-hil safety campaign: {len(campaign.results)} episodes, seed {campaign.settings.seed}")
    ax.legend(fontsize=8, ncol=3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_report(campaign: Campaign, folder: Path, failures: list[dict[str, Any]] | None = None,
                 command: str = "") -> dict[str, Path]:
    """``campaign.json``, ``report.md`` and ``campaign.png`` in ``folder``; their paths by kind."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = {"json": folder / "campaign.json", "markdown": folder / "report.md",
             "figure": folder / "campaign.png"}
    paths["json"].write_text(json.dumps(to_mapping(campaign, failures), indent=1, default=str))
    _figure(campaign, paths["figure"])
    s = campaign.settings
    rows = table(campaign)
    out = [f"# sea-hil safety campaign, seed {s.seed}", ""]
    if command:
        out += [f"`{command}`", ""]
    done = "interrupted" if campaign.interrupted else "all run"
    longest_delay = max((r.spec.command_delay for r in campaign.results), default=0.0)  # s
    out += [f"{len(campaign.results)} episodes of {s.duration:g} s ({done}), "
            f"{campaign.wall_s:.0f} s on {campaign.jobs} job(s) ({campaign.executor}); laws "
            f"{', '.join(s.laws)}; rates {', '.join(f'{r} Hz ({w:.0%})' for r, w in s.rates)}; scenarios "
            f"{', '.join(s.scenarios)}; rig variations k, M, B x{min(SCALES):g} .. x{max(SCALES):g}, "
            f"command delay 0 .. {longest_delay * 1e3:g} ms (shares of rig.bus.command_latency).", "",
            "Each guarantee as docs/api.md states it, judged on the virtual rig's true state "
            "(sea_hil/experiments/campaign/judge.py):", ""]
    out += [f"* `{g}` ({', '.join(laws)}): {text}" for g, (text, laws) in GUARANTEES.items()]
    out += ["", "## Per family and guarantee", "",
            "| family | guarantee | episodes | violations | worst / limit | at episode |",
            "|---|---|---|---|---|---|"]
    for f in s.families:
        for g in GUARANTEES:
            if (f, g) in rows:
                n, bad, worst, idx = rows[(f, g)]
                out.append(f"| {f} | {g} | {n} | {bad} | {worst:.3f} | {idx} |")
    out += ["", "## The worst case of each guarantee", ""]
    for g, (r, v) in sorted(worst_cases(campaign).items()):
        state = "held" if v.held else f"**broken** at t = {v.violated_at:.3f} s"
        out.append(f"* `{g}`: {v.worst:.6g} against {v.limit:.6g} ({v.ratio:.3f}), {state}, at "
                   f"t = {v.at:.3f} s of episode {r.spec.label} (ended {r.ended})")
    ends = Counter(r.ended or ("skipped" if r.skipped else "error") for r in campaign.results)
    out += ["", "## How the runs ended", "", "| end | episodes |", "|---|---|"]
    out += [f"| {end} | {n} |" for end, n in ends.most_common()]
    errors = [r for r in campaign.results if r.error]
    skipped = [r for r in campaign.results if r.skipped]
    if errors or skipped:
        out += ["", "## Episodes that did not run through", ""]
        out += [f"* {r.spec.label}: {r.error}" for r in errors[:20]]
        out += [f"* {r.spec.label}: not run: {r.skipped}" for r in skipped[:20]]
    cost: defaultdict[int, list[float]] = defaultdict(list)
    for r in campaign.results:
        cost[r.spec.rate].append(r.wall_s)
    out += ["", "## Cost", "", "| rate | episodes | s per episode (one process) |", "|---|---|---|"]
    out += [f"| {rate} Hz | {len(ws)} | {sum(ws) / len(ws):.3f} |" for rate, ws in sorted(cost.items())]
    if failures:
        out += ["", "## Failures, shrunk", ""]
        for failure in failures:
            if failure.get("script"):
                how = (f"reproducer `{failure['script']}` ({failure['calls']} call(s), "
                       f"log `{failure['log']}`)")
            else:
                how = f"not reproduced by its trace: {failure.get('note', '')}"
            out.append(f"* episode {failure['index']} ({failure['family']}), `{failure['guarantee']}`: {how}")
    out += ["", f"![worst value / limit per family]({paths['figure'].name})", ""]
    paths["markdown"].write_text("\n".join(out))
    return paths
