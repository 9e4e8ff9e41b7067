"""What a user's policy sees and may ask for, as plain immutable values (pure).

A policy (``sea_hil.open_rig(...).run(policy)``, docs/api.md) is called once per control cycle
with a :class:`RigState` and answers with one request; the safety controller turns it into the
command (:meth:`sea_hil.control.controller.SafetyController.control`):

* :class:`~sea_hil.control.reference.Reference` -- q* and its derivatives for the paper's
  impedance law (7)/(8) with the configured modulation (16)-(19);
* :class:`Impedance` -- K, D and q*: the requested K and D take the nominal values' place in
  (17)-(19), clamped into the range the stability check verified (:func:`impedance_limits`);
* :class:`Torque` -- a spring torque tau*, through the energy/power filter of
  :mod:`sea_hil.control.torque_filter`;
* ``None`` -- hold the last accepted request;
* :class:`End` -- end the run normally (END_OF_RUN).

:func:`check_request` tells a valid request from anything else (wrong type, NaN, negative
gains) with a message that names what is wrong.  SI units throughout (s, rad, rad/s, rad/s^2,
Nm, Nm/rad, Nm s/rad, J, W).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from sea_hil.control.reference import Reference


@dataclass(frozen=True, slots=True)
class Impedance:
    """An impedance request: stiffness K (Nm/rad), damping D (Nm s/rad) about q* (rad).

    ``q_dot`` (rad/s) and ``q_ddot`` (rad/s^2) are q*'s derivatives (0: a fixed set point).  The
    modulation limits K and D as it limits the nominal ones (eqs. 17-19): the rendered K never
    exceeds the requested one, and D is raised only to keep the released power within P_max.
    """

    K: float
    D: float
    q: float = 0.0
    q_dot: float = 0.0
    q_ddot: float = 0.0

    @property
    def reference(self) -> Reference:
        """q* of the request as a :class:`Reference` (higher derivatives 0)."""
        return Reference(q=self.q, q_dot=self.q_dot, q_ddot=self.q_ddot)


@dataclass(frozen=True, slots=True)
class Torque:
    """A spring-torque request tau* (Nm), passed through the energy/power filter."""

    tau: float


@dataclass(frozen=True, slots=True)
class End:
    """Returned by a policy: end the run now, normally (reason END_OF_RUN, torque off)."""

    text: str = "the policy ended the run"


#: what a policy may return besides ``None`` (hold)
Request = Reference | Impedance | Torque


@dataclass(frozen=True, slots=True)
class RigState:
    """One cycle's state as the policy sees it (SI units; immutable).

    Measured this cycle (estimates from the encoders): ``q``, ``q_dot``, ``q_ddot`` (load),
    ``theta``, ``theta_dot`` (flywheel), ``tau``, ``tau_dot`` (spring torque k (theta - q) and its
    rate) and ``P_act = tau q_dot`` (power into the load, W).  ``valid`` is False on a cycle
    without fresh feedback (the estimate was extrapolated).

    Of the command acting now (computed in the previous cycle): ``K``, ``D``, ``E_p`` (the
    virtual spring energy of eq. 16), ``q_ref``, ``tau_ref`` (tau*), ``energy_limited``,
    ``power_limited``, ``mode``.

    Limits in force: ``energy_max`` (J) and ``power_max`` (W), NaN with modulation off;
    ``modulation`` (off, on, release_aware); ``K_max`` and ``D_max``, the range an
    :class:`Impedance` request is clamped to; ``tau_max``, the largest spring torque a
    :class:`Torque` request is ever given (inf with modulation off).

    Supervisor and timing: ``supervisor`` (the state name, RUNNING while the policy is called),
    ``cycle`` (the Sync counter), ``t`` (s since the run started), ``period`` (s) and ``budget``
    (s the policy may take).
    """

    t: float
    cycle: int
    q: float
    q_dot: float
    q_ddot: float
    theta: float
    theta_dot: float
    tau: float
    tau_dot: float
    P_act: float
    valid: bool
    K: float
    D: float
    E_p: float
    q_ref: float
    tau_ref: float
    energy_limited: bool
    power_limited: bool
    mode: str
    energy_max: float
    power_max: float
    modulation: str
    K_max: float
    D_max: float
    tau_max: float
    supervisor: str
    period: float
    budget: float


def _finite_fields(value: object) -> str:
    """The first field of a request dataclass that is not a finite real number, described; '' if none."""
    for f in fields(value):  # type: ignore[arg-type]
        v = getattr(value, f.name)
        if isinstance(v, bool) or not isinstance(v, int | float):
            return f"{f.name} = {v!r} is not a number"
        if not math.isfinite(v):
            return f"{f.name} = {v!r} is not finite"
    return ""


def check_request(value: object) -> str:
    """'' if ``value`` is something a policy may return, else what is wrong with it (one line)."""
    if value is None or isinstance(value, End):
        return ""
    if not isinstance(value, Reference | Impedance | Torque):
        return (f"returned {type(value).__name__} {value!r:.80}; expected a Reference, Impedance, "
                "Torque, End or None")
    bad = _finite_fields(value)
    if bad:
        return f"returned {type(value).__name__} with {bad}"
    if isinstance(value, Impedance) and (value.K < 0.0 or value.D < 0.0):
        return f"returned Impedance with K = {value.K!r} Nm/rad, D = {value.D!r} Nm s/rad: both must be >= 0"
    return ""


def _clamp(x: float, limit: float) -> float:
    return limit if x > limit else (-limit if x < -limit else x)


def limit_reference(ref: Reference, M: float, speed_max: float, tau_max: float) -> Reference:
    """A policy's q* with its speed and inertial feed-forward bounded (SI units): the modulation
    (16)-(19) acts on the error e = q* - q, not on how fast q* moves nor on the feed-forward
    ``M q*_dd`` of eq. (8).

    * ``|q*_dot| <= speed_max``: a load that follows q* has at most the kinetic energy
      ``M speed_max^2 / 2`` (the controller uses ``sqrt(2 E_max / M)``: what a collision can then
      receive is E_max, as (17) bounds E_p);
    * ``M |q*_dd| <= tau_max``: the inertial feed-forward is a torque like a Torque request, held
      to the same cap (the controller also holds it to the power rule at the load's speed, and
      the motor torque all of q*'s derivatives add to the same cap).

    q* itself and its higher derivatives are not changed here.
    """
    return Reference(q=ref.q, q_dot=_clamp(ref.q_dot, speed_max), q_ddot=_clamp(ref.q_ddot, tau_max / M),
                     q_dddot=ref.q_dddot, q_ddddot=ref.q_ddddot)


def held(request: Request | None) -> Request | None:
    """What holding ``request`` means from the next cycle on: the same set point, at rest
    (q*'s derivatives 0), or the same torque request."""
    if isinstance(request, Reference):
        return Reference(q=request.q)
    if isinstance(request, Impedance):
        return Impedance(K=request.K, D=request.D, q=request.q)
    return request
