"""The motor torque's chatter on the paper experiment, and its trade-off against the release peak.

Prints markdown (docs/controller.md, "How much the motor torque chatters"):

* the table (default): per law, control rate and encoder noise, the figures of
  :mod:`sea_hil.experiments.chatter` on ``paper-pull-release`` (lockstep, shipped configs plus
  ``--set``), each next to its quantisation floor;
* ``--curve R1,R2,...``: the trade-off over ``estimator.kalman.load_disturbance_rate``: the worst
  HF RMS over every law, rate and noise level, against the quick release envelope's worst peaks
  (the paper's law and modulation off as multiples of the physical bound, the release-aware law as
  a multiple of P_max)::

      python tools/chatter.py
      python tools/chatter.py --curve 0.03,0.1,0.3,1,3
      python tools/chatter.py --set controller.estimator.kind=difference
"""

from __future__ import annotations

import argparse

from sea_hil.config.loading import load_config, load_scenario
from sea_hil.errors import ConfigError
from sea_hil.experiments.chatter import Chatter, measure
from sea_hil.experiments.envelope import QUICK, run_envelope, worst_case

LAWS = ("off", "on", "release_aware")
RATES = (200, 1000)
NOISES = (0.0, 0.5)


def _overrides(law: str, rate: int, noise: float, extra: list[str]) -> list[str]:
    return [*extra, f"controller.safety.modulation={law}", f"rig.control_rate={rate}",
            f"rig.encoders.noise_counts={noise}"]


def _cell(run: float, floor: float, digits: int = 3) -> str:
    return f"{run:.{digits}f} ({floor:.{digits + 1}f})"


def table(extra: list[str]) -> None:
    scenario = load_scenario("paper-pull-release")
    print("| law | rate (Hz) | noise (counts) | HF RMS of tau_m (Nm) | ... outside 50 ms after a release | "
          "RMS of tau (Nm) | total variation of tau_m (Nm/s) | torque steps that reverse | "
          "peak current (A) | at the limit outside 50 ms after a release (s) | ended |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for law in LAWS:
        for rate in RATES:
            for noise in NOISES:
                m = measure(load_config(overrides=_overrides(law, rate, noise, extra)), scenario)
                r, f = m.run, m.floor
                print(f"| {law} | {rate} | {noise:g} | {_cell(r.hf_rms, f.hf_rms)} | "
                      f"{_cell(r.quiet_hf_rms, f.quiet_hf_rms)} | {r.tau_rms:.3f} | "
                      f"{_cell(r.total_variation, f.total_variation, 1)} | "
                      f"{r.reversals:.0%} ({f.reversals:.0%}) | {r.peak_current:.2f} | {r.saturated:.3f} | "
                      f"{m.ended} |", flush=True)
    print("\n(in brackets: the quantisation floor along the same trajectory, "
          "sea_hil.experiments.chatter.quantisation_floor)")


def curve(rates: list[str], extra: list[str]) -> None:
    scenario = load_scenario("paper-pull-release")
    print("| load_disturbance_rate (Nm/(s sqrt(Hz))) | worst HF RMS (Nm) | worst outside releases (Nm) | "
          "off: release peak / bound | on: release peak / bound | release-aware: peak / P_max |")
    print("|---|---|---|---|---|---|")
    for value in rates:
        ov = [*extra, f"controller.estimator.kalman.load_disturbance_rate={value}"]
        runs: list[Chatter] = []
        try:
            for law in LAWS:
                for rate in RATES:
                    for noise in NOISES:
                        config = load_config(overrides=_overrides(law, rate, noise, ov))
                        runs.append(measure(config, scenario).run)
        except ConfigError as exc:  # the stability check refuses it somewhere
            print(f"| {value} | refused: {str(exc).split(': ', 2)[-1][:160]} | | | | |", flush=True)
            continue
        env = run_envelope(overrides=ov, settings=QUICK, jobs=2)
        w = {law: worst_case(env.results, law) for law in ("off", "on", "release-aware")}
        print(f"| {value} | {max(c.hf_rms for c in runs):.3f} | {max(c.quiet_hf_rms for c in runs):.3f} | "
              f"{w['off'].worst.peak_power / w['off'].bound.peak_power:.2f} | "
              f"{w['on'].worst.peak_power / w['on'].bound.peak_power:.2f} | "
              f"{w['release-aware'].worst.peak_power / env.P_max:.2f} |", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config override")
    parser.add_argument("--curve", default=None, metavar="R1,R2",
                        help="the trade-off over estimator.kalman.load_disturbance_rate")
    args = parser.parse_args()
    if args.curve:
        curve(args.curve.split(","), args.set)
    else:
        table(args.set)


if __name__ == "__main__":
    main()
