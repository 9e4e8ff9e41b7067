"""Scenarios: what the environment does to the load, plus reference and fault schedule (pure).

A scenario file ``configs/scenarios/NAME.yaml`` (format in ``docs/scenarios.md``) is validated
into :class:`ScenarioConfig` by :func:`load_scenario`, the only function here that reads a file.
:class:`Scenario` is then a pure, deterministic function of time and load state:

* ``hand``: a stiff spring-damper between the load and a hand position p(t). For each grab the
  hand engages (its stiffness ramps in over ``engage_time``) at the load's expected position
  ``from``, moves p(t) smoothly to ``target`` over ``reach_time``, holds, and lets go at
  ``release`` (stiffness ramps out over ``release_time``)::

      tau_hand = w(t) [k_h (p(t) - q) + c_h (p_dot(t) - q_dot)]

* ``walls``: one-sided spring-damper contacts at ``position`` (``side: upper`` blocks q above it,
  ``lower`` below it); the contact only pushes, never pulls: tau = -max(0, k_w d + c_w d_dot)
  while the penetration d > 0.
* ``pulses``: short torque pulses (rectangular or half-sine), Nm over s.
* ``reference``: q*(t) as a sum of smooth moves (9th-order polynomial, C^4, so eq. (11)'s
  derivatives exist) and an optional sine; :data:`sea_hil.reference.REGULATION` when absent.
* ``faults``: the time-scheduled fault injections the virtual rig applies (:class:`FaultSpec`).

Units: s, rad, rad/s, Nm, Nm/rad, Nm s/rad.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from pathlib import Path

from sea_hil.config import CONFIG_DIR, ConfigError, RigConfig, from_mapping, param, read_yaml
from sea_hil.plant import PlantState, max_contact_damping, max_contact_stiffness
from sea_hil.reference import REGULATION, Reference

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

    def validate(self, source: str, prefix: str) -> None:
        if self.theta is not None and self.spring_torque is not None:
            raise ConfigError(source, f"{prefix}.theta/spring_torque" if prefix else "theta/spring_torque",
                              "give theta or spring_torque, not both")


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


class FaultNode(enum.Enum):
    ENCODER = "encoder"
    AMPLIFIER = "amplifier"
    ALL = "all"


class EncoderChannel(enum.Enum):
    MOTOR = "motor"
    LOAD = "load"


class AmplifierFaultCause(enum.Enum):
    """Causes an amplifier can latch by injection (names of sea_hil.protocol.AmpFault)."""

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


def _smoothstep(x: float) -> float:
    """C^2 ramp 0 -> 1 on [0, 1]."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    return x * x * x * (10.0 + x * (-15.0 + 6.0 * x))


# s(x) = 126 x^5 - 420 x^6 + 540 x^7 - 315 x^8 + 70 x^9: 0 -> 1 with derivatives 1..4 zero at both ends
_POLY = (0.0, 0.0, 0.0, 0.0, 0.0, 126.0, -420.0, 540.0, -315.0, 70.0)


def _poly_derivs(x: float) -> tuple[float, float, float, float, float]:
    """s and d^n s / dx^n (n = 1..4) of the C^4 step polynomial at x in [0, 1]."""
    out = []
    coeffs = list(_POLY)
    for _ in range(5):
        v = 0.0
        for c in reversed(coeffs):
            v = v * x + c
        out.append(v)
        coeffs = [i * coeffs[i] for i in range(1, len(coeffs))]
    return tuple(out)  # type: ignore[return-value]


# ------------------------------------------------------------------------- scenario


class Scenario:
    """A validated scenario: environment torque, reference and faults as functions of time."""

    def __init__(self, name: str, config: ScenarioConfig, source: str = "<scenario>") -> None:
        self.name = name
        self.config = config
        self.source = source
        self.duration = config.duration
        self.faults: tuple[FaultSpec, ...] = config.faults
        hand = config.hand
        self._hand = hand
        self._grabs = tuple((g.start, g.from_, g.target, g.reach_time, g.release)
                            for g in (hand.grabs if hand else ()))
        self._anchors: dict[int, float] = {}  # grab index -> q when a 'from'-less grab closed
        self._walls = tuple((w.position, w.side is WallSide.UPPER, w.stiffness, w.damping)
                            for w in config.walls)
        self._pulses = tuple((p.start, p.duration, p.torque, p.shape is PulseShape.HALF_SINE)
                             for p in config.pulses)
        ref = config.reference
        self._moves: tuple[tuple[float, float, float, float], ...] = ()
        if ref is not None:
            moves, level = [], 0.0
            for m in ref.moves:
                moves.append((m.start, m.duration, level, m.to - level))
                level = m.to
            self._moves = tuple(moves)

    # -- plant side

    def check(self, rig: RigConfig) -> None:
        """Refuse contacts stiffer than the plant's sub-step integrates stably (ConfigError)."""
        kmax, cmax = max_contact_stiffness(rig), max_contact_damping(rig)
        items = []
        if self._hand is not None:
            items.append(("hand", self._hand.stiffness, self._hand.damping))
        items += [(f"walls[{i}]", w.stiffness, w.damping) for i, w in enumerate(self.config.walls)]
        for key, k, c in items:
            if k > kmax:
                raise ConfigError(self.source, f"{key}.stiffness", (
                    f"{k} Nm/rad is too stiff for plant.integration_step {rig.plant.integration_step} s; "
                    f"allowed up to {kmax:.4g} Nm/rad (or shorten the integration step)"))
            if c > cmax:
                raise ConfigError(self.source, f"{key}.damping", (
                    f"{c} Nm s/rad is too high for plant.integration_step {rig.plant.integration_step} s; "
                    f"allowed up to {cmax:.4g} Nm s/rad"))

    def initial_state(self, rig: RigConfig) -> PlantState:
        """The plant state at t = 0 (amplifier current 0)."""
        s = self.config.initial_state
        if s.theta is not None:
            theta = s.theta
        else:
            theta = s.q + (s.spring_torque or 0.0) / rig.plant.spring_stiffness
        self._anchors.clear()  # a new run: the hand has not touched the load yet
        return PlantState(theta=theta, theta_dot=s.theta_dot, q=s.q, q_dot=s.q_dot, current=0.0)

    def _active_grab(self, t: float) -> int | None:
        hand = self._hand
        if hand is None:
            return None
        for i, (start, _p0, _p1, _reach, release) in enumerate(self._grabs):
            if start <= t < release + hand.release_time:
                return i
        return None

    def hand_position(self, t: float) -> tuple[float, float, float] | None:
        """(weight 0..1, p, p_dot) of the hand at ``t``, or None when no hand touches the load."""
        hand = self._hand
        if hand is None:
            return None
        for i, (start, p0, p1, reach, release) in enumerate(self._grabs):
            if start <= t < release + hand.release_time:
                if p0 is None:  # closes where the load is (target until it has touched the load)
                    p0 = self._anchors.get(i, p1)
                w = _smoothstep((t - start) / hand.engage_time)
                if t > release:
                    w *= 1.0 - _smoothstep((t - release) / hand.release_time)
                x = (t - start) / reach
                if x >= 1.0:
                    return w, p1, 0.0
                s, ds = _poly_derivs(x)[:2]
                return w, p0 + (p1 - p0) * s, (p1 - p0) * ds / reach
        return None

    def hand_torque(self, t: float, q: float, q_dot: float) -> float:
        """Torque of the hand on the load, Nm (a grab without ``from`` latches q when it starts)."""
        i = self._active_grab(t)
        if i is not None and self._grabs[i][1] is None and i not in self._anchors:
            self._anchors[i] = q
        hp = self.hand_position(t)
        if hp is None:
            return 0.0
        w, p, p_dot = hp
        hand = self._hand
        assert hand is not None
        return w * (hand.stiffness * (p - q) + hand.damping * (p_dot - q_dot))

    def wall_torque(self, q: float, q_dot: float) -> float:
        """Torque of the walls on the load, Nm (push only)."""
        total = 0.0
        for pos, upper, k, c in self._walls:
            if upper:
                d, dd = q - pos, q_dot
            else:
                d, dd = pos - q, -q_dot
            if d > 0.0:
                f = k * d + c * dd
                if f > 0.0:
                    total += -f if upper else f
        return total

    def pulse_torque(self, t: float) -> float:
        """Torque of the pulses at ``t``, Nm."""
        total = 0.0
        for start, dur, peak, half_sine in self._pulses:
            if start <= t < start + dur:
                total += peak * math.sin(math.pi * (t - start) / dur) if half_sine else peak
        return total

    def external_torque(self, t: float, q: float, q_dot: float) -> float:
        """tau_ext on the load (Nm) at time ``t`` (s), load angle ``q`` (rad), speed ``q_dot`` (rad/s)."""
        tau = 0.0
        if self._grabs:
            tau += self.hand_torque(t, q, q_dot)
        if self._walls:
            tau += self.wall_torque(q, q_dot)
        if self._pulses:
            tau += self.pulse_torque(t)
        return tau

    torque = external_torque  # a Scenario is a plant.ExternalTorque

    # -- host side

    def reference(self, t: float) -> Reference:
        """q*(t) and its derivatives (REGULATION when the scenario has none)."""
        ref = self.config.reference
        if ref is None:
            return REGULATION
        q = qd = qdd = qddd = qdddd = 0.0
        for start, dur, level, delta in self._moves:
            if t < start:
                break
            x = (t - start) / dur
            if x >= 1.0:
                q = level + delta
                qd = qdd = qddd = qdddd = 0.0
                continue
            s, d1, d2, d3, d4 = _poly_derivs(x)
            q = level + delta * s
            qd, qdd = delta * d1 / dur, delta * d2 / dur ** 2
            qddd, qdddd = delta * d3 / dur ** 3, delta * d4 / dur ** 4
        if ref.sine_amplitude > 0.0 and ref.sine_frequency > 0.0 and t >= ref.sine_start:
            w = 2.0 * math.pi * ref.sine_frequency
            a, ph = ref.sine_amplitude, w * (t - ref.sine_start)
            sn, cs = math.sin(ph), math.cos(ph)
            q += a * sn
            qd += a * w * cs
            qdd -= a * w * w * sn
            qddd -= a * w ** 3 * cs
            qdddd += a * w ** 4 * sn
        return Reference(q=q, q_dot=qd, q_ddot=qdd, q_dddot=qddd, q_ddddot=qdddd)


# ---------------------------------------------------------------------------- loading


def scenario_path(name_or_path: str, config_dir: Path | str = CONFIG_DIR) -> Path:
    """``NAME`` -> config_dir/scenarios/NAME.yaml if it exists, else ``name_or_path`` as a path."""
    candidate = Path(config_dir) / "scenarios" / f"{name_or_path}.yaml"
    if candidate.is_file():
        return candidate
    path = Path(name_or_path)
    if path.is_file():
        return path
    available = sorted(p.stem for p in (Path(config_dir) / "scenarios").glob("*.yaml"))
    raise ConfigError(str(name_or_path), "<file>", (
        f"no scenario {name_or_path!r}: neither {candidate} nor a file of that path exists; "
        f"available: {', '.join(available) or 'none'}"))


def _rename_from(data: object) -> object:
    """YAML key ``from`` (a Python keyword) -> field ``from_`` in hand grabs."""
    if isinstance(data, dict) and isinstance(data.get("hand"), dict):
        hand = dict(data["hand"])
        grabs = hand.get("grabs")
        if isinstance(grabs, list):
            hand["grabs"] = [
                {("from_" if k == "from" else k): v for k, v in g.items()} if isinstance(g, dict) else g
                for g in grabs
            ]
        data = {**data, "hand": hand}
    return data


def scenario_from_mapping(name: str, data: object, source: str = "<scenario>") -> Scenario:
    """Validate a parsed scenario mapping into a :class:`Scenario`."""
    if isinstance(data, dict) and "name" in data:
        data = {k: v for k, v in data.items() if k != "name"}
    cfg = from_mapping(ScenarioConfig, _rename_from(data), source)
    return Scenario(name, cfg, source)


def load_scenario(name_or_path: str, config_dir: Path | str = CONFIG_DIR) -> Scenario:
    """Load and validate a scenario by name (configs/scenarios/NAME.yaml) or path."""
    path = scenario_path(name_or_path, config_dir)
    data = read_yaml(path)
    name = data.get("name", path.stem) if isinstance(data, dict) else path.stem
    return scenario_from_mapping(str(name), data, str(path))


def list_scenarios(config_dir: Path | str = CONFIG_DIR) -> list[str]:
    """Names of the scenarios in config_dir/scenarios."""
    return sorted(p.stem for p in (Path(config_dir) / "scenarios").glob("*.yaml"))
