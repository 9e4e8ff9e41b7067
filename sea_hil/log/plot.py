"""``sea-hil plot LOG -o DIR``: PNG figures like the paper's Figs. 6-10.

* ``<run>_positions_torques.png`` (Figs. 6, 8): q, theta, q* and tau, tau*;
* ``<run>_energy_power.png`` (Figs. 7, 9): E_p with the E_max line, P_act with the P_max line,
  and the virtual rig's true P_act from ``/sim/truth`` when present;
* ``<run>_impedance.png`` (Fig. 10): K and D with K_nominal and D_bar.

The title says whether modulation was on or off.  Legends sit beside the axes, never over the
data.  The supervisor's transitions are marked in every axis and named above the top one; a stop
(any reason but the end of the run) is a red line in every axis, named with its stop category and
reason above the top axis, with the supervisor's full reason text under the figure.
:func:`figures` builds the figures (matplotlib objects, for tests and embedding);
:func:`plot_log` writes them, and is the API of the experiment report.
"""

from __future__ import annotations

import math
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sea_hil.errors import LogError
from sea_hil.log.contract import PART_SUFFIX, RUN_METADATA
from sea_hil.log.reader import LOG_TIME, Log

#: Reasons that end a run without a stop (the supervisor's NORMAL_REASONS but the operator stop,
#: which is a stop of a category too).
END_REASONS = frozenset({"END_OF_RUN"})
STOP_STATES = frozenset({"STOPPING", "SAFE"})
STOP_COLOR = "#d62728"
TRANSITION_COLOR = "0.45"
LABEL_GAP_PT = 3.0  # gap between the top axis and the first row of state labels, pt
LABEL_ROW_PT = 11.0  # height of a row of state labels, pt


@dataclass(frozen=True)
class Transition:
    """A change of the supervisor's state, at ``t`` s from the start of the log."""

    t: float
    state: str
    reason: str
    reason_text: str
    stop_category: int | None
    ends_stop: bool = False  # SAFE after STOPPING: the end of a category 1 stop (torque off)

    @property
    def is_normal_end(self) -> bool:
        """Part of the run's normal end (its controlled unloading, then torque off)."""
        return self.reason in END_REASONS

    @property
    def is_stop(self) -> bool:
        """The start of a stop: into STOPPING or SAFE for any reason but the end of the run."""
        return self.state in STOP_STATES and self.reason not in END_REASONS and not self.ends_stop

    @property
    def label(self) -> str:
        """The short label above the top axis."""
        if self.ends_stop:
            return f"{self.state}: torque off"
        if self.is_stop:
            cat = "" if self.stop_category is None else f"cat. {self.stop_category} "
            return f"{self.state}: {cat}stop, {self.reason}"
        if self.state in STOP_STATES:
            return f"{self.state}: {self.reason_text or self.reason}"
        return self.state

    @property
    def note(self) -> str:
        """The full sentence under the figure (stops only)."""
        cat = "" if self.stop_category is None else f", category {self.stop_category}"
        return f"Stop at {self.t:.3f} s ({self.state}{cat}, {self.reason}): {self.reason_text}"


def _stem(path: Path) -> str:
    name = path.name
    if name.endswith(PART_SUFFIX):
        name = name[: -len(PART_SUFFIX)]
    return name[:-5] if name.endswith(".mcap") else path.stem


def _series(log: Log, topic: str, t0: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    arr = log.arrays(topic)
    if LOG_TIME not in arr:
        return np.zeros(0), {}
    return (arr[LOG_TIME] - t0) / 1e9, arr


def _limit(log: Log, energy: dict[str, np.ndarray], field: str, meta_key: str) -> float | None:
    """The limit in force: from /safety/energy (null there = no modulation, no line), else from
    the run's metadata (logs that do not carry it per cycle)."""
    values = energy.get(field)
    if values is not None and values.size:
        return float(np.nanmax(values)) if np.isfinite(values).any() else None
    for data in log.metadata.values():
        for key in (meta_key, field):
            if key in data:
                try:
                    v = float(data[key])
                except ValueError:
                    continue
                if math.isfinite(v):
                    return v
    return None


def _modulation(log: Log) -> str:
    meta = log.metadata.get(RUN_METADATA, {})
    if "modulation" in meta:
        return f"modulation {meta['modulation']}"
    modes = {r.get("mode") for r in log.messages("/safety/impedance")} - {None}
    if modes:
        return "mode " + ", ".join(sorted(map(str, modes)))
    return ""


def transitions(log: Log, t0: int) -> list[Transition]:
    """The supervisor's state changes, t in s from ``t0`` (ns)."""
    out: list[Transition] = []
    last = None
    for r in log.messages("/safety/supervisor"):
        if r.get("state") != last:
            # the end of a stop's controlled phase (a normal end's unloading is no stop to mark)
            ends = (last == "STOPPING" and r.get("state") == "SAFE"
                    and str(r.get("reason") or "") not in END_REASONS)
            last = r.get("state")
            cat = r.get("stop_category")
            out.append(Transition((r[LOG_TIME] - t0) / 1e9, str(last), str(r.get("reason") or ""),
                                  str(r.get("reason_text") or ""), None if cat is None else int(cat), ends))
    return out


def _legend(ax: Any) -> None:
    """The legend beside the axes (right), so it never covers the data."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=8)


def _lines(axes: list[Any], trans: list[Transition]) -> None:
    """A line per transition in every axis: stops solid red (in the legend), the others dotted grey."""
    stops = [tr for tr in trans if tr.is_stop]
    for ax in axes:
        for tr in trans:
            if tr.is_stop:
                ax.axvline(tr.t, color=STOP_COLOR, lw=1.8, zorder=5,
                           label=f"stop ({tr.reason})" if tr is stops[0] else None)
            elif tr.ends_stop:
                ax.axvline(tr.t, color=STOP_COLOR, lw=1.2, ls="--", zorder=5)
            else:
                ax.axvline(tr.t, color=TRANSITION_COLOR, lw=0.8, ls=":", zorder=1)


def _labels(fig: Any, axes: list[Any], trans: list[Transition]) -> None:
    """The transitions named above the top axis (in rows where they would overlap); stops in red
    with their category and reason, and the reason text under the bottom axis."""
    if not axes or not trans:
        return
    top = axes[0]
    labels = []
    for tr in trans:
        stop = tr.is_stop or tr.ends_stop
        labels.append(top.annotate(
            tr.label, (tr.t, 1.0), xycoords=("data", "axes fraction"), xytext=(0.0, LABEL_GAP_PT),
            textcoords="offset points", fontsize=7.5 if stop else 7, ha="left", va="bottom",
            color=STOP_COLOR if stop else TRANSITION_COLOR, fontweight="bold" if stop else "normal",
            annotation_clip=False, gid="sea-hil-stop" if tr.is_stop else "sea-hil-transition"))
    notes = []
    for i, tr in enumerate(trans):
        if tr.is_stop:
            nxt = trans[i + 1] if i + 1 < len(trans) else None
            end = f"; torque off ({nxt.state}) at {nxt.t:.3f} s" if nxt is not None and nxt.ends_stop else ""
            notes.append(textwrap.fill(tr.note + end, 150))
    if notes:
        note = "\n".join(notes)
        axes[-1].annotate(note, (0.0, 0.0), xycoords=("axes fraction", axes[-1].xaxis.label),
                          xytext=(0.0, -4.0), textcoords="offset points", fontsize=8, color=STOP_COLOR,
                          ha="left", va="top", annotation_clip=False, gid="sea-hil-stop-note")
    _arrange(fig, top, labels)


def _arrange(fig: Any, top: Any, labels: list[Any]) -> None:
    """Keep the state labels inside the figure and apart: right-align those that would run past
    the axis, put a label that would overlap an earlier one into the next row up."""
    renderer = fig.canvas.get_renderer()
    fig.draw_without_rendering()
    right = top.get_window_extent(renderer).x1
    for a in labels:
        if a.get_window_extent(renderer).x1 > right:
            a.set_ha("right")
    placed: list[tuple[int, Any]] = []
    for a in labels:
        row = 0
        while True:
            a.set_position((0.0, LABEL_GAP_PT + row * LABEL_ROW_PT))
            box = a.get_window_extent(renderer)
            if not any(r == row and box.overlaps(b) for r, b in placed):
                break
            row += 1
        placed.append((row, box))


def figures(path: Path | str) -> list[tuple[str, Any]]:
    """The figures of one log as (name, matplotlib Figure); the caller closes them."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    log = Log(path)
    rng = log.time_range()
    if rng is None:
        raise LogError(f"{path}: no messages to plot")
    t0 = rng[0]
    ts, st = _series(log, "/sea/state", t0)
    te, en = _series(log, "/safety/energy", t0)
    ti, imp = _series(log, "/safety/impedance", t0)
    tt, truth = _series(log, "/sim/truth", t0)
    trans = transitions(log, t0)
    mod = _modulation(log)
    title = _stem(path) + (f" ({mod})" if mod else "")
    out: list[tuple[str, Any]] = []

    def plot(ax: Any, t: np.ndarray, arr: dict[str, np.ndarray], key: str, label: str, **kw: Any) -> None:
        if key in arr and len(t) and np.isfinite(arr[key]).any():
            ax.plot(t, arr[key], label=label, lw=kw.pop("lw", 1.2), **kw)

    def new() -> tuple[Any, Any, Any]:
        fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(10, 6.5), layout="constrained")
        return fig, a1, a2

    def finish(name: str, fig: Any, axes: list[Any]) -> None:
        fig.suptitle(title, fontsize=10)
        for ax in axes:
            ax.grid(True, alpha=0.3)
        _lines(axes, trans)
        for ax in axes:
            _legend(ax)
        _labels(fig, axes, trans)
        out.append((name, fig))

    # positions and torques (Figs. 6, 8)
    fig, a1, a2 = new()
    plot(a1, ts, st, "q", "q (load)")
    plot(a1, ts, st, "theta", "θ (motor)")
    plot(a1, ts, st, "q_ref", "q* (reference)", ls="--")
    a1.set_ylabel("position [rad]")
    plot(a2, ts, st, "tau", "τ")
    plot(a2, ts, st, "tau_ref", "τ* (reference)", ls="--")
    plot(a2, tt, truth, "tau_ext", "τ_ext (true)", lw=0.8, alpha=0.7)
    a2.set_ylabel("torque [Nm]")
    a2.set_xlabel("time [s]")
    finish("positions_torques", fig, [a1, a2])

    # energy and power (Figs. 7, 9)
    e_max = _limit(log, en, "energy_max", "energy_max_J")
    p_max = _limit(log, en, "power_max", "power_max_W")
    fig, b1, b2 = new()
    plot(b1, te, en, "E_p", "E_p")
    if e_max is not None:
        b1.axhline(e_max, color="r", ls="--", lw=1.0, label=f"E_max = {e_max:g} J")
    b1.set_ylabel("energy [J]")
    plot(b2, te, en, "P_act", "P_act")
    plot(b2, tt, truth, "P_act", "P_act (true, /sim/truth)", lw=0.8, alpha=0.8)
    if p_max is not None:
        b2.axhline(p_max, color="r", ls="--", lw=1.0, label=f"P_max = {p_max:g} W")
    b2.set_ylabel("power [W]")
    b2.set_xlabel("time [s]")
    finish("energy_power", fig, [b1, b2])

    # impedance parameters (Fig. 10)
    fig, c1, c2 = new()
    plot(c1, ti, imp, "K", "K")
    plot(c1, ti, imp, "K_nominal", "K nominal", ls="--")
    c1.set_ylabel("stiffness [Nm/rad]")
    plot(c2, ti, imp, "D", "D")
    plot(c2, ti, imp, "D_bar", "D̄", ls="--")
    c2.set_ylabel("damping [Nm s/rad]")
    c2.set_xlabel("time [s]")
    finish("impedance", fig, [c1, c2])
    return out


def plot_log(path: Path | str, out_dir: Path | str) -> list[Path]:
    """Write the figures of one log into ``out_dir``; returns the PNG paths written."""
    import matplotlib.pyplot as plt

    path, out_dir = Path(path), Path(out_dir)
    figs = figures(path)
    out_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for name, fig in figs:
        p = out_dir / f"{_stem(path)}_{name}.png"
        fig.savefig(p, dpi=120)
        plt.close(fig)
        written.append(p)
    return written
