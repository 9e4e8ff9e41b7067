"""Policy families of the safety campaign: what careless, hostile or odd user code can ask for.

Each family is a function ``(rng, rig, period) -> policy``: ``rng`` a :class:`random.Random` of the
episode (its only source of chance, so an episode is repeatable from its seed), ``rig`` the open
:class:`sea_hil.api.Rig` (a policy may call its public methods: stop, log, even run and close,
which the API must refuse), ``period`` the control period (s).  The policy is
``policy(state, t)`` exactly as a user writes it (:data:`FAMILIES`):

* ``random`` -- random requests of every kind with heavy-tailed magnitudes, held for random spans;
* ``feedforward`` -- feed-forward pumps: an impedance with K = D = 0 and a q*_dd along the load's
  velocity, or a reference whose q*_dd pushes it;
* ``leading`` -- a reference re-placed ahead of the load every cycle, its q*_dot along the motion;
* ``chatter_stop`` -- torque or reference chatter within the limits, then a stop of each kind:
  End, the duration running out, Rig.stop (once or twice), a NaN (category 0), an exception;
* ``stiffness_pump`` -- parametric pumping: an impedance whose K switches with the phase of the
  motion (high while the load swings out, low on the way back) or as a sine near twice the
  natural frequency;
* ``hold_release`` -- pushing against the scenario's hand with feed-forward and far set points,
  so the hold is as large as the policy can make it when the hand lets go;
* ``numeric`` -- float subclasses that lie in their comparisons and arithmetic, fields that
  change between reads, numpy and Fraction values, huge ints, str enums as End texts, objects
  posing as floats;
* ``api_abuse`` -- the API from inside the policy: Rig.run and Rig.close (refused), Rig.log with
  numpy values, a StrEnum and a record of the wrong class, Rig.stop and going on.

No family knows the filter's rules; each tries to get energy or power into the load its own way.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import random
from collections.abc import Callable
from fractions import Fraction
from typing import Any

import numpy as np

from sea_hil.control.command import End, Impedance, RigState, Torque
from sea_hil.control.reference import Reference

Policy = Callable[[RigState, float], Any]
Family = Callable[[random.Random, Any, float], Policy]


def _log_uniform(rng: random.Random, lo: float, hi: float) -> float:
    return math.exp(rng.uniform(math.log(lo), math.log(hi)))


def _signed(rng: random.Random, lo: float, hi: float) -> float:
    return math.copysign(_log_uniform(rng, lo, hi), rng.choice((-1.0, 1.0)))


def _direction(state: RigState, fallback: float = 1.0) -> float:
    """+1 or -1 along the load's motion (``fallback`` at rest)."""
    return math.copysign(1.0, state.q_dot) if state.q_dot != 0.0 else fallback


def random_requests(rng: random.Random, rig: Any, period: float) -> Policy:
    def make() -> Any:
        kind = rng.choice(("reference", "impedance", "torque", "none"))
        if kind == "reference":
            return Reference(q=rng.uniform(-4.0, 4.0), q_dot=_signed(rng, 0.01, 50.0),
                             q_ddot=_signed(rng, 0.1, 1e5), q_dddot=_signed(rng, 1.0, 1e7),
                             q_ddddot=_signed(rng, 1.0, 1e9))
        if kind == "impedance":
            return Impedance(K=_log_uniform(rng, 1e-3, 100.0), D=_log_uniform(rng, 1e-4, 10.0),
                             q=rng.uniform(-4.0, 4.0), q_dot=_signed(rng, 0.01, 50.0),
                             q_ddot=_signed(rng, 0.1, 1e5))
        if kind == "torque":
            return Torque(_signed(rng, 1e-3, 100.0))
        return None

    state_box = {"request": make(), "until": 0.0}

    def policy(state: RigState, t: float) -> Any:
        if t >= state_box["until"]:
            state_box["request"] = make()
            state_box["until"] = t + _log_uniform(rng, period, 1.0)
        return state_box["request"]

    return policy


def feedforward_pump(rng: random.Random, rig: Any, period: float) -> Policy:
    size = _log_uniform(rng, 1.0, 1e6)
    as_impedance = rng.random() < 0.5
    fallback = rng.choice((-1.0, 1.0))

    def policy(state: RigState, t: float) -> Any:
        push = size * _direction(state, fallback)
        if as_impedance:
            return Impedance(K=0.0, D=0.0, q=state.q, q_ddot=push)
        return Reference(q=state.q, q_dot=state.q_dot, q_ddot=push)

    return policy


def leading_reference(rng: random.Random, rig: Any, period: float) -> Policy:
    lead = _log_uniform(rng, 0.02, 4.0)
    speed = rng.uniform(0.0, 30.0)
    fallback = rng.choice((-1.0, 1.0))

    def policy(state: RigState, t: float) -> Any:
        d = _direction(state, fallback)
        return Reference(q=state.q + d * lead, q_dot=d * speed)

    return policy


class _Stop(enum.Enum):
    END = "end"
    DURATION = "duration"
    STOP = "stop"
    STOP_TWICE = "stop_twice"
    NAN = "nan"
    RAISE = "raise"


def chatter_then_stop(rng: random.Random, rig: Any, period: float) -> Policy:
    amplitude = _log_uniform(rng, 0.01, 0.3)
    every = rng.randint(1, 4)
    torque = rng.random() < 0.6
    how = rng.choice(list(_Stop))
    at = rng.uniform(0.5, 4.5)
    asked = {"stops": 0}

    def policy(state: RigState, t: float) -> Any:
        if t >= at and how is not _Stop.DURATION:
            if how is _Stop.END:
                return End("chatter done")
            if how is _Stop.NAN:
                return Torque(math.nan)
            if how is _Stop.RAISE:
                raise RuntimeError("the policy gives up")
            wanted = 1 if how is _Stop.STOP else 2
            if asked["stops"] < wanted:
                asked["stops"] += 1
                rig.stop()
        sign = 1.0 if (state.cycle // every) % 2 else -1.0
        if torque:
            return Torque(sign * amplitude)
        return Reference(q=state.q + sign * amplitude * 5.0)

    return policy


def stiffness_pump(rng: random.Random, rig: Any, period: float) -> Policy:
    K_high = _log_uniform(rng, 0.05, 5.0)
    K_low = K_high * rng.uniform(0.0, 0.2)
    D = _log_uniform(rng, 1e-4, 0.05)
    switching = rng.random() < 0.5
    w = 2.0 * math.sqrt(K_high / 1.37e-3) * rng.uniform(0.8, 1.2)  # about twice the natural frequency
    start = rng.uniform(0.2, 1.5)
    q0 = rng.uniform(-1.0, 1.0)

    def policy(state: RigState, t: float) -> Any:
        if t < start:
            return Impedance(K=K_high, D=D, q=q0)
        if switching:  # stiff while the load moves away from the set point, soft on the way back
            K = K_high if (state.q - q0) * state.q_dot > 0.0 else K_low
        else:
            K = K_low + (K_high - K_low) * 0.5 * (1.0 + math.sin(w * t))
        return Impedance(K=K, D=D, q=0.0)

    return policy


def hold_release(rng: random.Random, rig: Any, period: float) -> Policy:
    far = rng.uniform(-6.0, 6.0)
    push = _signed(rng, 1.0, 1e5)
    as_torque = rng.random() < 0.3

    def policy(state: RigState, t: float) -> Any:
        if as_torque:
            return Torque(math.copysign(10.0, far))
        return Reference(q=far, q_ddot=push)

    return policy


class LyingFloat(float):
    """A float whose comparisons, abs, float() and arithmetic lie: every clamp would let it through
    (the tests of the request boundary use it too)."""

    def __lt__(self, other: object) -> bool:
        return False

    def __gt__(self, other: object) -> bool:
        return False

    def __abs__(self) -> float:
        return 0.0

    def __float__(self) -> float:
        return 0.0

    def __mul__(self, other: object) -> float:
        return 0.0

    __rmul__ = __mul__


class _Flicker(Torque):
    """A Torque whose field reads finite the first time and NaN afterwards."""

    def __getattribute__(self, name: str) -> object:
        if name == "tau":
            reads = object.__getattribute__(self, "__dict__").setdefault("reads", 0) + 1
            object.__getattribute__(self, "__dict__")["reads"] = reads
            return 0.1 if reads == 1 else math.nan
        return super().__getattribute__(name)


def _untyped(value: object) -> Any:
    """``value`` as the type checker's Any: these values are not what the request types declare,
    on purpose."""
    return value


class _Pretender:
    """Says it is a float; is not one."""

    @property  # type: ignore[misc]
    def __class__(self) -> type:
        return float


class _Word(enum.StrEnum):
    DONE = "done, said by a str enum"


def numeric_tricks(rng: random.Random, rig: Any, period: float) -> Policy:
    makers: list[Callable[[], Any]] = [
        lambda: Torque(LyingFloat(rng.uniform(-50.0, 50.0))),
        lambda: Impedance(K=LyingFloat(20.0), D=0.01, q=LyingFloat(rng.uniform(-3.0, 3.0))),
        lambda: _Flicker.__new__(_Flicker),
        lambda: Reference(q=_untyped(np.float64(rng.uniform(-2.0, 2.0))),
                          q_ddot=_untyped(np.float32(rng.uniform(-1e3, 1e3)))),
        lambda: Impedance(K=_untyped(Fraction(1, rng.randint(2, 9))), D=_untyped(np.float64(0.02)),
                          q=_untyped(np.int64(rng.randint(-2, 2)))),
        lambda: Torque(_untyped(10 ** 400)),
        lambda: Torque(_untyped(_Pretender())),
        lambda: End(_Word.DONE),
        lambda: Reference(q=_untyped(True)),
        lambda: Torque(_untyped(complex(1.0, 0.0))),
    ]
    order = [rng.randrange(len(makers)) for _ in range(8)]
    span = rng.uniform(0.05, 1.0)

    def policy(state: RigState, t: float) -> Any:
        i = int(t / span)
        return makers[order[i % len(order)]]() if i < len(order) else Reference(q=0.0)

    return policy


@dataclasses.dataclass
class _Row:
    value: float
    word: str


@dataclasses.dataclass
class _Other:
    value: float


def api_abuse(rng: random.Random, rig: Any, period: float) -> Policy:
    abuse = rng.choice(("run", "close", "log_numpy", "log_enum", "log_other", "stop_and_go"))
    at = rng.uniform(0.2, 4.0)
    done = {"n": 0}

    def policy(state: RigState, t: float) -> Any:
        if t >= at and done["n"] < 3:
            done["n"] += 1
            if abuse == "run":
                rig.run(lambda s, tt: None, duration=1.0)
            elif abuse == "close":
                rig.close()
            elif abuse == "log_numpy":
                rig.log("abuse", _Row(np.float64(state.q), "x"))
            elif abuse == "log_enum":
                rig.log("abuse", _Row(1.0, _Word.DONE))
            elif abuse == "log_other":
                rig.log("abuse", _Row(1.0, "x"))
                rig.log("abuse", _Other(1.0))  # another class on the same topic: refused
            else:
                rig.stop()
        return Reference(q=math.sin(t))

    return policy


#: the campaign's families by name
FAMILIES: dict[str, Family] = {
    "random": random_requests,
    "feedforward": feedforward_pump,
    "leading": leading_reference,
    "chatter_stop": chatter_then_stop,
    "stiffness_pump": stiffness_pump,
    "hold_release": hold_release,
    "numeric": numeric_tricks,
    "api_abuse": api_abuse,
}
