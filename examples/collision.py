"""A collision against the scenario's wall: peak contact force and energy, with the paper's law.

The ``collision`` scenario has a soft wall at 1.0 rad (5 Nm/rad, 0.02 Nm s/rad).  The policy swings
q* smoothly from 0 to 3 rad in 1 s (eq. 8 with q*'s derivatives), far behind the wall, holds it
there and swings back.  Without modulation the virtual spring would then store K e^2 / 2 = 0.28 J
and press with K e = 0.55 Nm; with it (eqs. 16-19) E_p stays <= E_max, and the static contact
torque is the hold torque of eq. (17), ``2 E_max / e`` <= ``sqrt(2 E_max K)`` (at the switching
deflection q_s = sqrt(2 E_max / K)).  The example reports, from the virtual rig's ground truth:

* the peak contact torque (the wall's torque on the load, Nm) at impact and while pressing;
* the load's kinetic energy at impact, the peak E_p and the peak physical spring energy (J).

At impact the wall also takes the load's kinetic energy: its spring at most ``sqrt(2 k_w E_kin)``
more, its damping ``c_w v``; :func:`check` holds the peak to that sum.

Run: ``python examples/collision.py``.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import sea_hil
from sea_hil import Reference, RigState
from sea_hil.rig.plant import Truth

TARGET = 3.0  # rad, q* behind the wall
SWING = 1.0  # s per swing
HOLD_FROM, BACK_AT = 0.5, 3.0  # s: the swing in starts, the swing back starts
DURATION = 4.5  # s


def swing(t: float, start: float, a: float, b: float) -> Reference:
    """q* from a to b over SWING s from ``start`` (half cosine, C^1), with its derivatives."""
    x = min(max((t - start) / SWING, 0.0), 1.0)
    if x <= 0.0 or x >= 1.0:
        return Reference(q=a if x <= 0.0 else b)
    w = math.pi / SWING
    d = 0.5 * (b - a)
    c, s = math.cos(w * (t - start)), math.sin(w * (t - start))
    return Reference(q=a + d * (1.0 - c), q_dot=d * w * s, q_ddot=d * w * w * c,
                     q_dddot=-d * w ** 3 * s, q_ddddot=-d * w ** 4 * c)


def policy(state: RigState, t: float) -> Reference:
    """Into the wall and back."""
    return swing(t, HOLD_FROM, 0.0, TARGET) if t < BACK_AT else swing(t, BACK_AT, TARGET, 0.0)


def main(lockstep: bool = True, log: str | Path | None = None, modulation: str = "on") -> dict[str, float]:
    """Run the example; its numbers (SI units)."""
    truth: list[Truth] = []
    with sea_hil.open_rig(lockstep=lockstep, log=log, scenario="collision", modulation=modulation,
                          on_truth=truth.append) as rig:
        summary = rig.run(policy, duration=DURATION)
    config = rig.config
    plant = config.rig.plant
    wall = rig.scenario.config.walls[0]
    M = plant.load_inertia
    contact = [tr for tr in truth if tr.q > wall.position]
    impact = contact[0]
    settle = [tr for tr in contact if impact.t + 0.5 <= tr.t <= BACK_AT]  # pressing, at rest
    K = config.controller.impedance.nominal_stiffness_ratio * plant.spring_stiffness
    e_max = config.controller.safety.energy_max
    v_impact = max(tr.q_dot for tr in truth if tr.t <= impact.t)
    kinetic = 0.5 * M * v_impact ** 2
    return {
        "peak_contact_torque": max(-tr.tau_ext for tr in contact),
        "static_contact_torque": max(-tr.tau_ext for tr in settle),
        "impact_kinetic_energy": kinetic,
        # Nm: the hold torque, plus the wall spring taking the impact's kinetic energy
        # (k_w d^2 / 2 = E_kin), plus the wall damping at the impact speed
        "impact_bound": math.sqrt(2.0 * e_max * K) + math.sqrt(2.0 * wall.stiffness * kinetic)
        + wall.damping * v_impact,
        "peak_E_p": summary.peak_E_p,
        "true_peak_spring_energy": summary.true_peak_spring_energy,
        "hold_bound": math.sqrt(2.0 * e_max * K),  # Nm, sqrt(2 E_max K)
        "unmodulated_E_p": 0.5 * K * (TARGET - wall.position) ** 2,
        "unmodulated_contact_torque": K * (TARGET - wall.position),
        "energy_max": e_max,
        "ok": float(summary.ok),
    }


def check(numbers: dict[str, float]) -> None:
    """What the example shows: E_p <= E_max, and the wall is pressed with at most the hold torque
    (plus the wall damping's share while the load still moves, at impact)."""
    assert numbers["ok"] == 1.0, "the run did not end normally"
    assert numbers["peak_E_p"] <= numbers["energy_max"] * (1 + 1e-9), numbers
    assert numbers["unmodulated_E_p"] > numbers["energy_max"], numbers  # the limit had work to do
    assert numbers["static_contact_torque"] <= numbers["hold_bound"], numbers
    assert numbers["peak_contact_torque"] <= numbers["impact_bound"], numbers
    assert numbers["static_contact_torque"] < numbers["unmodulated_contact_torque"], numbers


if __name__ == "__main__":
    result = main(lockstep="--realtime" not in sys.argv)
    print(f"collision with the wall, q* = {TARGET} rad: peak contact torque "
          f"{result['peak_contact_torque']:.3f} Nm at impact (kinetic energy "
          f"{result['impact_kinetic_energy'] * 1e3:.1f} mJ), "
          f"{result['static_contact_torque']:.3f} Nm pressing (hold bound sqrt(2 E_max K) = "
          f"{result['hold_bound']:.3f} Nm; unmodulated {result['unmodulated_contact_torque']:.3f} Nm)")
    print(f"  peak E_p {result['peak_E_p']:.3f} J <= E_max {result['energy_max']} J (unmodulated "
          f"{result['unmodulated_E_p']:.3f} J); true peak spring energy "
          f"{result['true_peak_spring_energy']:.3f} J")
    check(result)
