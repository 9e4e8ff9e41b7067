"""A stiffness sweep: K from 0.1 k to k in steps, the modulation keeping E_p <= E_max.

The load rests against a wall at 0.5 rad; the policy asks for an :class:`~sea_hil.Impedance` about
q* = 2 rad, 1.5 rad behind the wall, and raises the requested K every 0.4 s from 0.1 k to k
(k = the spring's stiffness).  Unmodulated, K e^2 / 2 would reach 0.62 J at K = k.  What the rig
renders instead (docs/api.md, "Impedance requests"):

* K is clamped to ``K_max`` (the stiffest impedance the closed-loop stability check verified:
  K_nominal = k/2 as shipped), then eq. (17) lowers it to ``2 E_max / e^2`` where the stored
  energy would pass E_max: the rendered K never exceeds the request, and E_p <= E_max;
* D is the requested one (here the critical damping of the requested K), raised only by eq. (19).

Run: ``python examples/stiffness_sweep.py``.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import sea_hil
from sea_hil import Impedance, RigState
from sea_hil.config.loading import scenario_from_mapping

WALL = 0.5  # rad
TARGET = 2.0  # rad, q* behind the wall
STEPS = 10  # K = 0.1 k, 0.2 k, ..., k
STEP_TIME = 0.4  # s per step

#: the world: a free load with a stiff wall at WALL (docs/scenarios.md)
WORLD = scenario_from_mapping("wall", {
    "description": "a wall at 0.5 rad", "duration": 60.0,
    "walls": [{"position": WALL, "side": "upper", "stiffness": 20.0, "damping": 0.05}]})


def main(lockstep: bool = True, log: str | Path | None = None) -> dict[str, object]:
    """Run the sweep; per step the requested K, the rendered K at the end of the step and the
    peak E_p (SI units)."""
    steps = [{"K_request": (i + 1) / STEPS, "K": 0.0, "E_p": 0.0} for i in range(STEPS)]

    def step_of(t: float) -> int:
        return min(int(t / STEP_TIME), STEPS - 1)

    with sea_hil.open_rig(lockstep=lockstep, log=log, scenario=WORLD) as rig:
        k = rig.config.rig.plant.spring_stiffness
        M = rig.config.rig.plant.load_inertia
        zeta = rig.config.controller.impedance.damping_ratio
        for step in steps:
            step["K_request"] *= k

        def policy(state: RigState, t: float) -> Impedance:
            if t > 0.0:  # state.K and state.E_p: the command asked for one cycle ago, now acting
                acting = steps[step_of(t - state.period)]
                acting["K"] = state.K  # the last one of the step remains
                acting["E_p"] = max(acting["E_p"], state.E_p)
            K = steps[step_of(t)]["K_request"]
            return Impedance(K=K, D=2.0 * zeta * math.sqrt(K * M), q=TARGET)

        summary = rig.run(policy, duration=STEPS * STEP_TIME)
    return {"steps": steps, "K_max": rig.config.controller.impedance.nominal_stiffness_ratio * k,
            "energy_max": rig.config.controller.safety.energy_max, "peak_E_p": summary.peak_E_p,
            "unmodulated_E_p": 0.5 * k * (TARGET - WALL) ** 2, "ok": summary.ok}


def check(numbers: dict[str, object]) -> None:
    """What the example shows: every step renders K <= request, K <= K_max, E_p <= E_max."""
    assert numbers["ok"], "the run did not end normally"
    e_max = float(numbers["energy_max"])  # type: ignore[arg-type]
    assert float(numbers["peak_E_p"]) <= e_max * (1 + 1e-9), numbers  # type: ignore[arg-type]
    assert float(numbers["unmodulated_E_p"]) > e_max  # type: ignore[arg-type]  # the limit had work to do
    for step in numbers["steps"]:  # type: ignore[attr-defined]
        assert step["K"] <= step["K_request"] * (1 + 1e-9), step
        assert step["K"] <= float(numbers["K_max"]) * (1 + 1e-9), step  # type: ignore[arg-type]
        assert step["E_p"] <= e_max * (1 + 1e-9), step


if __name__ == "__main__":
    result = main(lockstep="--realtime" not in sys.argv)
    print(f"stiffness sweep against a wall, e = {TARGET - WALL} rad "
          f"(unmodulated E_p at K = k: {result['unmodulated_E_p']:.2f} J):")
    for step in result["steps"]:  # type: ignore[attr-defined]
        print(f"  K requested {step['K_request']:.3f} Nm/rad -> rendered {step['K']:.3f} Nm/rad, "
              f"peak E_p {step['E_p']:.3f} J")
    print(f"  K_max {result['K_max']:.3f} Nm/rad, E_max {result['energy_max']} J, "
          f"peak E_p {result['peak_E_p']:.3f} J")
    check(result)
