"""A user's naive torque controller, held to E_max and P_max by the torque filter.

The policy is a stiff proportional controller to 3 rad, ``tau* = 20 Nm/rad (3 - q)``: it asks for
60 Nm at the start, 100 times what the spring can safely hold, and as it overshoots it asks for
the same in the other direction.  Every request passes the energy/power filter
(:mod:`sea_hil.control.energy_filter`; docs/api.md, "Torque requests"): the applied tau* stays
within the hold cap and sqrt(2 k E_max), the energy the requests put into the load within the
tank of E_max, and the power the command releases within P_max.  The example keeps the
unfiltered request next to the applied one (``ControlOutput.tau_request`` and ``tau_ref``) and
the virtual rig's ground truth, and reports:

* peak requested vs peak applied tau*;
* the true peak spring energy and load kinetic energy against E_max;
* the true peak power and the largest energy above P_max within any 50 ms (the supervisor's
  power-check window) against the check's budget ``energy_margin x P_max x window``: the
  filter bounds the command exactly; the spring's lag lets the true power overshoot briefly.

Run: ``python examples/naive_torque.py``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import sea_hil
from sea_hil import RigState, Torque
from sea_hil.control.controller import ControlOutput
from sea_hil.rig.plant import Truth

GAIN = 20.0  # Nm/rad: far beyond any stable stiffness of this rig
TARGET = 3.0  # rad
DURATION = 4.0  # s


def naive(state: RigState, t: float) -> Torque:
    """The careless controller: no limit, no damping."""
    return Torque(GAIN * (TARGET - state.q))


def main(lockstep: bool = True, log: str | Path | None = None) -> dict[str, float]:
    """Run the example; its numbers (SI units)."""
    outputs: list[tuple[float, float, float]] = []  # (t, requested, applied tau*)
    power: list[float] = []  # true P_act at every sample of the run

    def on_output(out: ControlOutput) -> None:
        if out.mode != "stop":  # the policy's cycles (the controlled stop at the end only damps)
            outputs.append((out.t, out.tau_request, out.tau_ref))

    def on_truth(truth: Truth) -> None:
        power.append(truth.P_act)

    with sea_hil.open_rig(lockstep=lockstep, log=log, on_output=on_output, on_truth=on_truth) as rig:
        summary = rig.run(naive, duration=DURATION)
    config = rig.config
    safety, sup = config.controller.safety, config.supervisor
    h = config.rig.period
    window = max(1, round(sup.power_excess_window / h))
    excess = [max(0.0, p - safety.power_max) * h for p in power]
    worst_window = max(sum(excess[i:i + window]) for i in range(max(1, len(excess) - window + 1)))
    return {
        "peak_request": max(abs(r) for _, r, _ in outputs),
        "peak_applied": max(abs(a) for _, _, a in outputs),
        "tau_max": rig.limits.tau_max,
        "true_peak_spring_energy": summary.true_peak_spring_energy,
        "true_peak_kinetic_energy": summary.true_peak_kinetic_energy,
        "true_peak_P_act": summary.true_peak_P_act,
        "worst_window_excess": worst_window,  # J above P_max within any power-check window
        "power_budget": sup.energy_margin * safety.power_max * sup.power_excess_window,
        "energy_max": safety.energy_max,
        "power_max": safety.power_max,
        "ok": float(summary.ok),
    }


def check(numbers: dict[str, float]) -> None:
    """What the example shows: the request is 100x what is applied, and the limits hold."""
    assert numbers["ok"] == 1.0, "the run did not end normally"
    assert numbers["peak_request"] >= 100.0 * numbers["peak_applied"], numbers
    assert numbers["peak_applied"] <= numbers["tau_max"] * (1 + 1e-12), numbers
    assert numbers["true_peak_spring_energy"] <= numbers["energy_max"], numbers
    assert numbers["true_peak_kinetic_energy"] <= numbers["energy_max"], numbers
    assert numbers["worst_window_excess"] <= numbers["power_budget"], numbers
    assert numbers["true_peak_P_act"] <= 1.5 * numbers["power_max"], numbers


if __name__ == "__main__":
    result = main(lockstep="--realtime" not in sys.argv)
    print(f"naive torque controller tau* = {GAIN} (3 - q): requested up to {result['peak_request']:.1f} Nm, "
          f"applied up to {result['peak_applied']:.3f} Nm (filter cap {result['tau_max']:.3f} Nm)")
    print(f"  true peak spring energy {result['true_peak_spring_energy']:.3f} J, load kinetic energy "
          f"{result['true_peak_kinetic_energy']:.3f} J <= E_max {result['energy_max']} J")
    print(f"  true peak power {result['true_peak_P_act']:.3f} W (P_max {result['power_max']} W); above P_max "
          f"at most {result['worst_window_excess'] * 1e3:.2f} mJ in 50 ms (budget "
          f"{result['power_budget'] * 1e3:.2f} mJ)")
    check(result)
