"""Scenarios: what the environment does to the load, the reference and the fault schedule.

A scenario file ``configs/scenarios/NAME.yaml`` (format in ``docs/scenarios.md``) is validated
into :class:`ScenarioConfig` (:func:`sea_hil.config.loading.load_scenario` reads it).  Its parts
are played by the two sides of a run:

* the rig's world (:class:`sea_hil.rig.world.World`) -- ``hand``: a stiff spring-damper between
  the load and a hand position p(t). For each grab the hand engages (its stiffness ramps in over
  ``engage_time``) at the load's expected position ``from``, moves p(t) smoothly to ``target``
  over ``reach_time``, holds, and lets go at ``release`` (stiffness ramps out over
  ``release_time``)::

      tau_hand = w(t) [k_h (p(t) - q) + c_h (p_dot(t) - q_dot)]

  ``walls``: one-sided spring-damper contacts at ``position`` (``side: upper`` blocks q above
  it, ``lower`` below it); the contact only pushes, never pulls: tau = -max(0, k_w d + c_w d_dot)
  while the penetration d > 0.  ``pulses``: short torque pulses (rectangular or half-sine).
  ``faults``: the time-scheduled fault injections the virtual rig applies (:class:`FaultSpec`);
* the host's reference (:class:`sea_hil.control.reference.ReferenceTrajectory`) -- q*(t) as a sum
  of smooth moves (9th-order polynomial, C^4, so eq. (11)'s derivatives exist) and an optional
  sine; the regulation case q* = 0 when absent.

Pure: no file is read here.  Units: s, rad, rad/s, Nm, Nm/rad, Nm s/rad.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass

from sea_hil.config.schema import param
from sea_hil.errors import ConfigError

# ------------------------------------------------------------------------- file format


@dataclass(frozen=True, kw_only=True)
class InitialState:
    """Plant state at t = 0. ``theta`` defaults to q + spring_torque / k (spring relaxed if 0)."""

    q: float = param(0.0, unit="rad", ge=-100.0, le=100.0)
    q_dot: float = param(0.0, unit="rad/s", ge=-1000.0, le=1000.0)
    theta: float | None = param(None, unit="rad", ge=-100.0, le=100.0)
    theta_dot: float = param(0.0, unit="rad/s", ge=-1000.0, le=1000.0)
    spring_torque: float | None = param(None, unit="Nm", ge=-100.0, le=100.0,
                                        doc="initial k (theta - q); alternative to theta")
    held: bool = param(False, doc="the spring torque the controller's law in force renders at q, as "
                                  "if a hand had held the load there until t = 0; alternative to theta")

    def validate(self, source: str, prefix: str) -> None:
        given = [name for name in ("theta", "spring_torque") if getattr(self, name) is not None]
        if self.held:
            given.append("held")
        if len(given) > 1:
            raise ConfigError(source, f"{prefix}.{'/'.join(given)}" if prefix else "/".join(given),
                              "give one of theta, spring_torque or held")


@dataclass(frozen=True, kw_only=True)
class Grab:
    """One pull of the hand: engage at ``start``, move from ``from_`` to ``target``, let go at ``release``."""

    start: float = param(unit="s", ge=0.0)
    from_: float | None = param(None, unit="rad", ge=-100.0, le=100.0,
                                doc="hand position at engagement (YAML key 'from'); "
                                    "absent: where the load is when the hand closes on it")
    target: float = param(unit="rad", ge=-100.0, le=100.0)
    reach_time: float = param(1.0, unit="s", gt=0.0, le=60.0, doc="time to move from 'from' to target")
    release: float = param(unit="s", ge=0.0)

    def validate(self, source: str, prefix: str) -> None:
        if self.release < self.start + self.reach_time:
            raise ConfigError(source, f"{prefix}.release", (
                f"{self.release} s is before the pull ends (start {self.start} s + reach_time "
                f"{self.reach_time} s)"))


@dataclass(frozen=True, kw_only=True)
class HandConfig:
    """A hand: stiff spring-damper to a moving hand position."""

    stiffness: float = param(20.0, unit="Nm/rad", gt=0.0, le=500.0)
    damping: float = param(0.2, unit="Nm s/rad", ge=0.0, le=1.0)
    engage_time: float = param(0.05, unit="s", gt=0.0, le=5.0, doc="stiffness ramps in over this time")
    release_time: float = param(0.005, unit="s", gt=0.0, le=5.0, doc="stiffness ramps out over this time")
    grabs: tuple[Grab, ...] = param(())

    def validate(self, source: str, prefix: str) -> None:
        for i in range(1, len(self.grabs)):
            if self.grabs[i].start < self.grabs[i - 1].release + self.release_time:
                raise ConfigError(source, f"{prefix}.grabs[{i}].start", (
                    f"{self.grabs[i].start} s overlaps grab {i - 1} (released at "
                    f"{self.grabs[i - 1].release} s + release_time {self.release_time} s)"))


class WallSide(enum.Enum):
    """Which side of ``position`` the wall occupies."""

    UPPER = "upper"  # blocks q > position
    LOWER = "lower"  # blocks q < position


@dataclass(frozen=True, kw_only=True)
class WallConfig:
    """A soft wall: one-sided spring-damper contact."""

    position: float = param(unit="rad", ge=-100.0, le=100.0)
    side: WallSide = param(WallSide.UPPER)
    stiffness: float = param(5.0, unit="Nm/rad", gt=0.0, le=500.0)
    damping: float = param(0.02, unit="Nm s/rad", ge=0.0, le=1.0)


class PulseShape(enum.Enum):
    RECT = "rect"
    HALF_SINE = "half_sine"


@dataclass(frozen=True, kw_only=True)
class PulseConfig:
    """A torque pulse on the load."""

    start: float = param(unit="s", ge=0.0)
    duration: float = param(unit="s", gt=0.0, le=10.0)
    torque: float = param(unit="Nm", ge=-10.0, le=10.0, doc="peak torque")
    shape: PulseShape = param(PulseShape.HALF_SINE)


@dataclass(frozen=True, kw_only=True)
class Move:
    """A smooth move of q* to ``to`` (rad) over ``duration`` starting at ``start`` (C^4 polynomial)."""

    start: float = param(unit="s", ge=0.0)
    duration: float = param(unit="s", gt=0.0, le=60.0)
    to: float = param(unit="rad", ge=-100.0, le=100.0)


@dataclass(frozen=True, kw_only=True)
class ReferenceConfig:
    """q*(t) = sum of moves + amplitude sin(2 pi f (t - sine_start)) for t >= sine_start."""

    moves: tuple[Move, ...] = param(())
    sine_amplitude: float = param(0.0, unit="rad", ge=0.0, le=10.0)
    sine_frequency: float = param(0.0, unit="Hz", ge=0.0, le=20.0)
    sine_start: float = param(0.0, unit="s", ge=0.0)

    def validate(self, source: str, prefix: str) -> None:
        for i in range(1, len(self.moves)):
            a, b = self.moves[i - 1], self.moves[i]
            if b.start < a.start + a.duration:
                raise ConfigError(source, f"{prefix}.moves[{i}].start",
                                  f"{b.start} s overlaps move {i - 1} (ends {a.start + a.duration} s)")


class FaultKind(enum.Enum):
    """What a fault injection does (the rig's bus behaviour is documented in sea_hil/rig.py)."""

    DROP = "drop"  # node's frames lost with `probability` (seeded) during [at, at + duration)
    DELAY = "delay"  # node's frames sent `delay` s late
    CORRUPT_CRC = "corrupt_crc"  # node's frames sent with a wrong CRC byte, with `probability`
    FREEZE_COUNTER = "freeze_counter"  # node's alive counter stops advancing (frames look stale)
    ENCODER_JUMP = "encoder_jump"  # `counts` added to one encoder from `at` on (permanent)
    ENCODER_STUCK = "encoder_stuck"  # one encoder repeats its last sample
    SILENT = "silent"  # node sends nothing at all (no feedback, no heartbeat)
    AMPLIFIER_FAULT = "amplifier_fault"  # amplifier latches `fault` (cuts current) once, at `at`
    BABBLE = "babble"  # node floods the bus with `count` frames of ID `frame_id`
    ERROR_FRAMES = "error_frames"  # `count` CAN error frames spread over [at, at + duration)
    HEARTBEAT = "heartbeat"  # node's heartbeat reports `state` and/or protocol `version_major`
    DUPLICATE_NODE = "duplicate_node"  # a second node answers Sync with the same IDs (own counter, data)
    CLOCK_DRIFT = "clock_drift"  # the rig nodes' clock runs `rate` (fraction) fast from `at` on
    MOTOR_SIGN_FLIP = "motor_sign_flip"  # motor wired backwards: its torque has the wrong sign
    TORQUE_CONSTANT = "torque_constant"  # the motor's torque constant is `factor` x the nominal one
    CURRENT_OFFSET = "current_offset"  # the amplifier's current sensor reads `offset` A too high
    BROKEN_SPRING = "broken_spring"  # the spring's stiffness drops to `factor` x k


class FaultNode(enum.Enum):
    ENCODER = "encoder"
    AMPLIFIER = "amplifier"
    ALL = "all"


class EncoderChannel(enum.Enum):
    MOTOR = "motor"
    LOAD = "load"


class HeartbeatState(enum.Enum):
    """A node state a ``heartbeat`` injection reports (names of sea_hil.protocol.frames.NodeState)."""

    UNCHANGED = "unchanged"
    BOOT = "boot"
    PREOP = "preop"
    OPERATIONAL = "operational"
    FAULT = "fault"


class AmplifierFaultCause(enum.Enum):
    """Causes an amplifier can latch by injection (names of sea_hil.protocol.frames.AmpFault)."""

    INTERNAL = "internal"
    OVERCURRENT = "overcurrent"
    OVERTEMPERATURE = "overtemperature"
    UNDERVOLTAGE = "undervoltage"


@dataclass(frozen=True, kw_only=True)
class FaultSpec:
    """One fault injection. ``duration`` 0 = until the end of the run (ignored by one-shot kinds)."""

    kind: FaultKind = param()
    at: float = param(0.0, unit="s", ge=0.0)
    duration: float = param(0.0, unit="s", ge=0.0)
    node: FaultNode = param(FaultNode.AMPLIFIER)
    probability: float = param(1.0, ge=0.0, le=1.0, doc="per frame (drop, corrupt_crc)")
    seed: int = param(0, ge=0, doc="seed of the per-frame random draw")
    delay: float = param(0.0, unit="s", ge=0.0, le=10.0, doc="delay kind")
    encoder: EncoderChannel = param(EncoderChannel.LOAD, doc="encoder_jump / encoder_stuck")
    counts: int = param(0, unit="counts", ge=-(1 << 19), le=1 << 19, doc="encoder_jump size")
    fault: AmplifierFaultCause = param(AmplifierFaultCause.INTERNAL, doc="amplifier_fault cause")
    count: int = param(100, ge=1, le=10_000, doc="babble: number of frames (bounded)")
    frame_id: int = param(0, ge=0, le=0x7FF, doc="babble: 11-bit ID (0 = highest priority)")
    state: HeartbeatState = param(HeartbeatState.UNCHANGED, doc="heartbeat: the NodeState it reports")
    version_major: int = param(-1, ge=-1, le=255, doc="heartbeat: the VersionMajor to report (-1: unchanged)")
    rate: float = param(0.0, unit="-", ge=-0.5, le=0.5, doc="clock_drift: 0.01 = the rig's clock 1 % fast")
    factor: float = param(1.0, unit="-", ge=-10.0, le=10.0,
                          doc="torque_constant: Kt x factor; broken_spring: k x factor (> 0)")
    offset: float = param(0.0, unit="A", ge=-10.0, le=10.0, doc="current_offset: sensor error")

    @property
    def end(self) -> float:
        """End time in s (inf when duration is 0)."""
        return self.at + self.duration if self.duration > 0.0 else math.inf

    def active(self, t: float) -> bool:
        """Whether a windowed fault is in force at ``t`` (s)."""
        return self.at <= t < self.end

    def validate(self, source: str, prefix: str) -> None:
        key = f"{prefix}.node" if prefix else "node"
        encoder_kinds = (FaultKind.ENCODER_JUMP, FaultKind.ENCODER_STUCK)
        if self.kind in encoder_kinds and self.node is not FaultNode.ENCODER:
            raise ConfigError(source, key, f"{self.kind.value} needs node: encoder, got {self.node.value}")
        if self.kind is FaultKind.AMPLIFIER_FAULT and self.node is not FaultNode.AMPLIFIER:
            raise ConfigError(source, key, f"amplifier_fault needs node: amplifier, got {self.node.value}")
        if self.kind is FaultKind.BROKEN_SPRING and not 0.0 < self.factor < 1.0:
            raise ConfigError(source, f"{prefix}.factor" if prefix else "factor",
                              f"broken_spring needs 0 < factor < 1 (k x factor), got {self.factor}")
        if self.kind is FaultKind.HEARTBEAT and self.state is HeartbeatState.UNCHANGED \
                and self.version_major < 0:
            raise ConfigError(source, f"{prefix}.state" if prefix else "state",
                              "heartbeat needs a state or a version_major to report")
        if self.kind is FaultKind.DELAY and self.delay <= 0.0:
            raise ConfigError(source, f"{prefix}.delay" if prefix else "delay",
                              "delay kind needs delay > 0 s")


@dataclass(frozen=True, kw_only=True)
class ScenarioConfig:
    """One scenario file."""

    description: str = param("")
    duration: float = param(unit="s", gt=0.0, le=3600.0)
    initial_state: InitialState = param()
    hand: HandConfig | None = param(None)
    walls: tuple[WallConfig, ...] = param(())
    pulses: tuple[PulseConfig, ...] = param(())
    reference: ReferenceConfig | None = param(None)
    faults: tuple[FaultSpec, ...] = param(())


# ---------------------------------------------------------------------- pure helpers


def smoothstep(x: float) -> float:
    """C^2 ramp 0 -> 1 on [0, 1]."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    return x * x * x * (10.0 + x * (-15.0 + 6.0 * x))


# s(x) = 126 x^5 - 420 x^6 + 540 x^7 - 315 x^8 + 70 x^9: 0 -> 1 with derivatives 1..4 zero at both ends
_POLY = (0.0, 0.0, 0.0, 0.0, 0.0, 126.0, -420.0, 540.0, -315.0, 70.0)


def _derivative_tables() -> tuple[tuple[float, ...], ...]:
    """Coefficients of s and of d^n s / dx^n (n = 1..4), highest power first (for Horner)."""
    tables, coeffs = [], list(_POLY)
    for _ in range(5):
        tables.append(tuple(reversed(coeffs)))
        coeffs = [i * coeffs[i] for i in range(1, len(coeffs))]
    return tuple(tables)


_POLY_DERIVATIVES = _derivative_tables()


def step_polynomial(x: float, derivatives: int = 4) -> tuple[float, ...]:
    """s and its first ``derivatives`` derivatives d^n s / dx^n of the C^4 step polynomial at x in [0, 1]."""
    out = []
    for table in _POLY_DERIVATIVES[:derivatives + 1]:
        v = 0.0
        for c in table:
            v = v * x + c
        out.append(v)
    return tuple(out)


class Scenario:
    """A validated scenario file: its name, contents and where it came from."""

    def __init__(self, name: str, config: ScenarioConfig, source: str = "<scenario>") -> None:
        self.name = name
        self.config = config
        self.source = source
        self.duration = config.duration
        self.faults: tuple[FaultSpec, ...] = config.faults

    def with_spring_torque(self, spring_torque: float) -> Scenario:
        """The same scenario starting with this spring torque (Nm): how a ``held`` start is resolved."""
        initial = dataclasses.replace(self.config.initial_state, held=False, spring_torque=spring_torque)
        return Scenario(self.name, dataclasses.replace(self.config, initial_state=initial), self.source)

    def release_times(self) -> list[float]:
        """When the scenario's hand lets go of the load (s)."""
        return [] if self.config.hand is None else [g.release for g in self.config.hand.grabs]
