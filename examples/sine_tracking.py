"""Sine tracking with the paper's impedance law (eq. 8, modulation eqs. 16-19), on the virtual rig.

The policy returns q*(t) = A (1 - cos 2 pi f t) and its four derivatives (the feed-forward of
eq. 11 uses them); the rig renders the configured impedance K = k/2, zeta = 1 around it.  The
example logs its own tracking error on ``/user/tracking`` and reports it after the first period.

Why the error is small: with the full feed-forward ``tau* = K e + D e_dot + M q*_ddot`` the load
obeys ``M e_ddot + D e_dot + K e = tau_friction`` (eq. 8 with eq. 4), so what remains is the load
friction over the rendered stiffness, ``(F_c + b |q_dot|) / K``.  The Coulomb part reverses with the
load (a step of ``2 F_c``), so the error swings by up to twice that term; the measured q is
quantised to one load encoder count.  :func:`check` allows exactly that: ``2 (F_c + b v_max) / K``
plus one count.

Run: ``python examples/sine_tracking.py`` (lockstep, deterministic; ``--realtime`` for the wall clock).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path

import sea_hil
from sea_hil import Reference, RigState

AMPLITUDE = 0.5  # rad: q* swings between 0 and 2 A
FREQUENCY = 0.5  # Hz
DURATION = 4.0  # s, two periods


@dataclass(frozen=True)
class Tracking:
    """Tracking error of the sine example (rad)."""

    t: float
    q_ref: float
    q: float
    error: float


def reference(t: float) -> Reference:
    """q* = A (1 - cos w t) and its derivatives (rad, rad/s, ..., rad/s^4): starts at rest at 0."""
    w = 2.0 * math.pi * FREQUENCY
    c, s = math.cos(w * t), math.sin(w * t)
    return Reference(q=AMPLITUDE * (1.0 - c), q_dot=AMPLITUDE * w * s, q_ddot=AMPLITUDE * w * w * c,
                     q_dddot=-AMPLITUDE * w ** 3 * s, q_ddddot=-AMPLITUDE * w ** 4 * c)


def main(lockstep: bool = True, log: str | Path | None = None) -> dict[str, float]:
    """Run the example; its numbers (SI units)."""
    errors: list[float] = []

    with sea_hil.open_rig(lockstep=lockstep, log=log) as rig:
        period = 1.0 / FREQUENCY

        def policy(state: RigState, t: float) -> Reference:
            # state.q_ref is the q* acting now (asked for one cycle ago)
            error = state.q_ref - state.q
            if t >= period:  # after the first period: the start-up transient is over
                errors.append(error)
            rig.log("tracking", Tracking(t, state.q_ref, state.q, error))
            return reference(t)

        summary = rig.run(policy, duration=DURATION)
    plant = rig.config.rig.plant
    K = rig.config.controller.impedance.nominal_stiffness_ratio * plant.spring_stiffness
    v_max = AMPLITUDE * 2.0 * math.pi * FREQUENCY
    friction = (plant.friction.load_coulomb + plant.friction.load_viscous * v_max) / K
    count = 2.0 * math.pi / rig.config.rig.encoders.load_counts_per_rev
    return {
        "rms_error": math.sqrt(sum(e * e for e in errors) / len(errors)),
        "peak_error": max(abs(e) for e in errors),
        "friction_error": friction,  # rad, (F_c + b v_max) / K
        "count": count,  # rad, one load encoder count
        "amplitude": AMPLITUDE,
        "peak_E_p": summary.peak_E_p,
        "energy_max": rig.config.controller.safety.energy_max,
        "ok": float(summary.ok),
        "cycles": float(summary.cycles),
        "policy_cycles": float(summary.policy_calls),
    }


def check(numbers: dict[str, float]) -> None:
    """What the example shows: the run ended normally and tracks within the friction bound."""
    assert numbers["ok"] == 1.0, "the run did not end normally"
    assert numbers["peak_error"] <= 2.0 * numbers["friction_error"] + numbers["count"], numbers
    assert numbers["peak_E_p"] <= numbers["energy_max"], numbers


if __name__ == "__main__":
    result = main(lockstep="--realtime" not in sys.argv)
    print(f"sine tracking, A = {result['amplitude']} rad at {FREQUENCY} Hz: "
          f"rms error {result['rms_error'] * 1e3:.2f} mrad, peak {result['peak_error'] * 1e3:.2f} mrad "
          f"(bound 2 (F_c + b v) / K + 1 count = "
          f"{(2 * result['friction_error'] + result['count']) * 1e3:.2f} mrad); "
          f"peak E_p {result['peak_E_p']:.4f} J <= E_max {result['energy_max']} J")
    check(result)
