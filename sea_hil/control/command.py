"""What a user's policy sees and may ask for, as plain immutable values (pure).

A policy (``sea_hil.open_rig(...).run(policy)``, docs/api.md) is called once per control cycle
with a :class:`RigState` and answers with one request; the safety controller turns it into the
command (:meth:`sea_hil.control.controller.SafetyController.control`):

* :class:`~sea_hil.control.reference.Reference` -- q* and its derivatives for the paper's
  impedance law (7)/(8) with the configured modulation (16)-(19);
* :class:`Impedance` -- K, D and q*: the requested K and D take the nominal values' place in
  (17)-(19), clamped into the range the stability check verified (:func:`impedance_limits`);
* :class:`Torque` -- a spring torque tau* for the torque loop (9);
* ``None`` -- hold the last accepted request;
* :class:`End` -- end the run normally (END_OF_RUN: a controlled stop unloads the spring, then
  torque off).

Whatever the request, its spring-torque target then passes the energy/power filter of
:mod:`sea_hil.control.energy_filter` (hold cap, load energy within E_max, released power within
P_max, urgent unloading) before the torque loop acts on it.

:func:`freeze_request` is the one boundary a return value passes first: it reads every field once,
makes it a plain finite float (or refuses it with a message that names the field) and builds a
new request of the base class, so no object of the user's reaches the controller, the codec or
the log.  SI units throughout (s, rad, rad/s, rad/s^2, Nm, Nm/rad, Nm s/rad, J, W).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields
from typing import NamedTuple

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
    """Returned by a policy: end the run now, normally (reason END_OF_RUN: the spring is unloaded
    within P_max by a controlled stop, then torque off)."""

    text: str = "the policy ended the run"


#: what a policy may return besides ``None`` (hold)
Request = Reference | Impedance | Torque


class RigState(NamedTuple):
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


#: longest End text kept (characters); the rest is cut
MAX_TEXT = 200


class RequestError(ValueError):
    """A policy's return that is no request; the message names the field and what is wrong."""


def plain_float(value: object, where: str) -> float:
    """``value`` as a plain, finite ``float``, read once; :class:`RequestError` naming ``where`` else.

    Accepted: ``float`` and ``int`` (and their subclasses, e.g. ``numpy.float64``, read through the
    base type's own conversion, so no overridden ``__float__``, comparison or arithmetic of a
    subclass is ever called) and other :class:`numbers.Real` (``numpy.float32``, ``Fraction``),
    converted by ``float()``.  ``bool`` is refused (True is no number of radians), as is
    anything not finite.
    """
    try:
        if isinstance(value, bool):
            raise RequestError(f"{where} = {value!r} is a bool, not a number")
        if isinstance(value, float):
            x = float.__float__(value)  # the stored double, whatever the subclass overrides
        elif isinstance(value, int):
            x = float(int.__int__(value))
        elif isinstance(value, numbers.Real):
            x = float.__float__(float(value))
        else:
            raise RequestError(f"{where} = {_describe(value)} is not a number")
    except RequestError:
        raise
    except Exception as exc:  # a fake subclass, an int too large for a float, a raising __float__
        raise RequestError(
            f"{where} = {_describe(value)} does not convert to a number ({exc!r:.80})") from None
    if not math.isfinite(x):
        raise RequestError(f"{where} = {x!r} is not finite")
    return x


def plain_text(value: object, where: str) -> str:
    """``value`` as a plain ``str`` (a ``str`` subclass, e.g. a ``StrEnum``, read as its characters),
    at most :data:`MAX_TEXT` characters; :class:`RequestError` for anything else."""
    if not isinstance(value, str):
        raise RequestError(f"{where} = {_describe(value)} is not a str")
    try:
        text = str.__str__(value)
    except Exception as exc:
        raise RequestError(f"{where} = {_describe(value)} does not read as text ({exc!r:.80})") from None
    return text if len(text) <= MAX_TEXT else text[:MAX_TEXT - 3] + "..."


def _describe(value: object) -> str:
    """A short, safe description of a user's object (its type; a repr only for plain built-ins)."""
    kind = type(value)
    if kind in (int, float, str, bool, type(None), complex, bytes):
        return f"{value!r:.60}"
    if kind.__module__ == "builtins":
        return f"a {kind.__name__}"
    return f"a {kind.__module__}.{kind.__qualname__}"


def _fields(kind: type, value: object) -> dict[str, float]:
    """Every field of a request dataclass ``kind``, read once from ``value`` and made plain."""
    out: dict[str, float] = {}
    for f in fields(kind):
        where = f"{kind.__name__}.{f.name}"
        try:
            raw = getattr(value, f.name)
        except Exception as exc:
            raise RequestError(f"{where} cannot be read ({exc!r:.80})") from None
        out[f.name] = plain_float(raw, where)
    return out


def freeze_request(value: object) -> Request | End | None:
    """The one boundary a policy's return passes before anything else reads it.

    A :class:`~sea_hil.control.reference.Reference`, :class:`Impedance` or :class:`Torque` (or an
    instance of a subclass) becomes a new instance of the base class itself with every field read
    exactly once and made a plain finite float (:func:`plain_float`); :class:`End` becomes an End
    with a plain text; ``None`` stays None.  Anything else, a field that does not convert or is
    not finite, and an Impedance with K or D < 0 raise :class:`RequestError` naming the field.
    From here on only plain floats and strings reach the controller, the codec and the log.
    """
    if value is None:
        return None
    for kind in (Reference, Impedance, Torque):
        if isinstance(value, kind):
            request = kind(**_fields(kind, value))
            break
    else:
        if isinstance(value, End):
            try:
                text = value.text
            except Exception as exc:
                raise RequestError(f"End.text cannot be read ({exc!r:.80})") from None
            return End(plain_text(text, "End.text"))
        raise RequestError(f"{_describe(value)}; expected a Reference, Impedance, Torque, End or None")
    if isinstance(request, Impedance) and (request.K < 0.0 or request.D < 0.0):
        raise RequestError(
            f"Impedance K = {request.K!r} Nm/rad, D = {request.D!r} Nm s/rad: both must be >= 0")
    return request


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
