"""``sea-hil plot LOG -o DIR``: PNG figures like the paper's Figs. 6-10.

* ``<run>_positions_torques.png`` (Figs. 6, 8): q, theta, q* and tau, tau*;
* ``<run>_energy_power.png`` (Figs. 7, 9): E_p with the E_max line, P_act with the P_max line,
  and the virtual rig's true P_act from ``/sim/truth`` when present;
* ``<run>_impedance.png`` (Fig. 10): K and D with K_nominal and D_bar.

The title says whether modulation was on or off; supervisor transitions are marked in every
figure.  :func:`plot_log` is the API for the experiment report.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from sea_hil.errors import LogError
from sea_hil.log.contract import PART_SUFFIX, RUN_METADATA
from sea_hil.log.reader import LOG_TIME, Log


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


def _modulation(log: Log, impedance: dict[str, np.ndarray]) -> str:
    meta = log.metadata.get(RUN_METADATA, {})
    if "modulation" in meta:
        return f"modulation {meta['modulation']}"
    modes = {r.get("mode") for r in log.messages("/safety/impedance")} - {None}
    if modes:
        return "mode " + ", ".join(sorted(map(str, modes)))
    return ""


def _transitions(log: Log, t0: int) -> list[tuple[float, str]]:
    out, last = [], None
    for r in log.messages("/safety/supervisor"):
        if r.get("state") != last:
            last = r.get("state")
            out.append(((r[LOG_TIME] - t0) / 1e9, str(last)))
    return out


def _finish(axes: list[Any], transitions: list[tuple[float, str]]) -> None:
    """Grid, legend and the supervisor's transitions on every axis of a figure."""
    for ax in axes:
        ax.grid(True, alpha=0.3)
        if ax.lines:
            ax.legend(loc="upper right", fontsize=8)
    _mark(axes, transitions)


def _mark(axes: list[Any], transitions: list[tuple[float, str]]) -> None:
    for ax in axes:
        for t, _state in transitions:
            ax.axvline(t, color="0.6", lw=0.8, ls=":")
    if axes and transitions:
        top = axes[0]
        lo, hi = top.get_xlim()
        last = -math.inf
        for t, state in transitions:
            if t - last < 0.02 * (hi - lo):  # labels would overlap: keep the first
                continue
            last = t
            top.annotate(state, (t, 1.0), xycoords=("data", "axes fraction"), fontsize=7,
                         rotation=90, va="top", ha="right", color="0.4")


def _plot(ax: Any, t: np.ndarray, arr: dict[str, np.ndarray], key: str, label: str, **kw: Any) -> bool:
    if key in arr and len(t) and np.isfinite(arr[key]).any():
        ax.plot(t, arr[key], label=label, lw=kw.pop("lw", 1.2), **kw)
        return True
    return False


def plot_log(path: Path | str, out_dir: Path | str) -> list[Path]:
    """Write the figures of one log into ``out_dir``; returns the PNG paths written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path, out_dir = Path(path), Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    log = Log(path)
    rng = log.time_range()
    if rng is None:
        raise LogError(f"{path}: no messages to plot")
    t0 = rng[0]
    stem = _stem(path)
    ts, st = _series(log, "/sea/state", t0)
    te, en = _series(log, "/safety/energy", t0)
    ti, imp = _series(log, "/safety/impedance", t0)
    tt, truth = _series(log, "/sim/truth", t0)
    trans = _transitions(log, t0)
    mod = _modulation(log, imp)
    title = f"{stem}" + (f" ({mod})" if mod else "")
    written: list[Path] = []

    def save(fig: Any, name: str) -> None:
        fig.suptitle(title, fontsize=10)
        fig.tight_layout()
        p = out_dir / f"{stem}_{name}.png"
        fig.savefig(p, dpi=120)
        plt.close(fig)
        written.append(p)

    # positions and torques (Figs. 6, 8)
    fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
    _plot(a1, ts, st, "q", "q (load)")
    _plot(a1, ts, st, "theta", "θ (motor)")
    _plot(a1, ts, st, "q_ref", "q* (reference)", ls="--")
    a1.set_ylabel("position [rad]")
    _plot(a2, ts, st, "tau", "τ")
    _plot(a2, ts, st, "tau_ref", "τ* (reference)", ls="--")
    _plot(a2, tt, truth, "tau_ext", "τ_ext (true)", lw=0.8, alpha=0.7)
    a2.set_ylabel("torque [Nm]")
    a2.set_xlabel("time [s]")
    _finish([a1, a2], trans)
    save(fig, "positions_torques")

    # energy and power (Figs. 7, 9)
    e_max = _limit(log, en, "energy_max", "energy_max_J")
    p_max = _limit(log, en, "power_max", "power_max_W")
    fig, (b1, b2) = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
    _plot(b1, te, en, "E_p", "E_p")
    if e_max is not None:
        b1.axhline(e_max, color="r", ls="--", lw=1.0, label=f"E_max = {e_max:g} J")
    b1.set_ylabel("energy [J]")
    _plot(b2, te, en, "P_act", "P_act")
    _plot(b2, tt, truth, "P_act", "P_act (true, /sim/truth)", lw=0.8, alpha=0.8)
    if p_max is not None:
        b2.axhline(p_max, color="r", ls="--", lw=1.0, label=f"P_max = {p_max:g} W")
    b2.set_ylabel("power [W]")
    b2.set_xlabel("time [s]")
    _finish([b1, b2], trans)
    save(fig, "energy_power")

    # impedance parameters (Fig. 10)
    fig, (c1, c2) = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
    _plot(c1, ti, imp, "K", "K")
    _plot(c1, ti, imp, "K_nominal", "K nominal", ls="--")
    c1.set_ylabel("stiffness [Nm/rad]")
    _plot(c2, ti, imp, "D", "D")
    _plot(c2, ti, imp, "D_bar", "D̄", ls="--")
    c2.set_ylabel("damping [Nm s/rad]")
    c2.set_xlabel("time [s]")
    _finish([c1, c2], trans)
    save(fig, "impedance")
    return written
