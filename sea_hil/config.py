"""Typed, validated configuration: ``configs/*.yaml`` -> frozen dataclasses.

Every physical and control parameter lives in the YAML files; this module only
describes their shape (type, unit, allowed range) and refuses anything else with
an error that names the file, the key path and the allowed range.

Fields are declared with :func:`param`, which records the unit and range in the
dataclass field metadata.  :func:`load_config` reads ``rig.yaml`` and
``controller.yaml`` from a directory, applies ``--set key=value`` overrides and
returns a :class:`Config`.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"


class ConfigError(ValueError):
    """A configuration value is missing, unknown, of the wrong type or out of range."""

    def __init__(self, source: str, key: str, problem: str) -> None:
        self.source = source
        self.key = key
        self.problem = problem
        super().__init__(f"{source}: {key}: {problem}")


def param(
    default: Any = dataclasses.MISSING,
    *,
    unit: str = "",
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    lt: float | None = None,
    doc: str = "",
) -> Any:
    """A config field with unit, documentation and an allowed range."""
    meta = {"unit": unit, "ge": ge, "gt": gt, "le": le, "lt": lt, "doc": doc}
    return field(default=default, metadata=meta)


def _range_text(meta: typing.Mapping[str, Any]) -> str:
    lo = f"[{meta['ge']}" if meta.get("ge") is not None else (
        f"({meta['gt']}" if meta.get("gt") is not None else "(-inf")
    hi = f"{meta['le']}]" if meta.get("le") is not None else (
        f"{meta['lt']})" if meta.get("lt") is not None else "inf)")
    return f"{lo}, {hi}"


def _allowed(meta: typing.Mapping[str, Any]) -> str:
    """', allowed [lo, hi] unit' for fields with a range, else ''."""
    if all(meta.get(b) is None for b in ("ge", "gt", "le", "lt")):
        return ""
    unit = f" {meta['unit']}" if meta.get("unit") else ""
    return f", allowed {_range_text(meta)}{unit}"


def _check_range(value: float, meta: typing.Mapping[str, Any], source: str, key: str) -> None:
    if not math.isfinite(value):
        raise ConfigError(source, key, f"{value!r} is not a finite number{_allowed(meta)}")
    bad = (
        (meta.get("ge") is not None and value < meta["ge"])
        or (meta.get("gt") is not None and value <= meta["gt"])
        or (meta.get("le") is not None and value > meta["le"])
        or (meta.get("lt") is not None and value >= meta["lt"])
    )
    if bad:
        unit = f" {meta['unit']}" if meta.get("unit") else ""
        raise ConfigError(source, key, f"{value!r}{unit} is out of range, allowed {_range_text(meta)}")


def _convert(tp: Any, value: Any, meta: typing.Mapping[str, Any], source: str, key: str) -> Any:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _convert(inner, value, meta, source, key)
    if dataclasses.is_dataclass(tp):
        return from_mapping(tp, value, source, key)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(source, key, f"expected a list, got {type(value).__name__} {value!r}")
        (inner, _ellipsis) = typing.get_args(tp)
        return tuple(
            _convert(inner, v, meta, source, f"{key}[{i}]") for i, v in enumerate(value)
        )
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        allowed = [m.value for m in tp]
        if isinstance(value, bool) and {"on", "off"} <= set(allowed):
            value = "on" if value else "off"  # YAML 1.1 reads bare on/off as booleans
        if value not in allowed:
            raise ConfigError(source, key, f"{value!r} is not one of {allowed}")
        return tp(value)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(source, key, f"expected true/false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(source, key, f"expected an integer, got {value!r}{_allowed(meta)}")
        _check_range(value, meta, source, key)
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(source, key, f"expected a number, got {value!r}{_allowed(meta)}")
        _check_range(float(value), meta, source, key)
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(source, key, f"expected a string, got {value!r}")
        return value
    raise TypeError(f"unsupported config field type {tp!r} at {key}")  # pragma: no cover


def from_mapping(cls: type, data: Any, source: str, prefix: str = "") -> Any:
    """Build dataclass ``cls`` from a mapping, validating every key."""
    where = prefix or "<top level>"
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(source, where, f"expected a mapping, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(
            source, f"{prefix}.{unknown[0]}" if prefix else str(unknown[0]),
            f"unknown key; allowed keys here: {', '.join(sorted(fields))}",
        )
    kwargs = {}
    for name, f in fields.items():
        key = f"{prefix}.{name}" if prefix else name
        if name in data:
            kwargs[name] = _convert(hints[name], data[name], f.metadata, source, key)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            if dataclasses.is_dataclass(hints[name]):
                kwargs[name] = from_mapping(hints[name], {}, source, key)
            else:
                raise ConfigError(source, key, f"missing required key{_allowed(f.metadata)}")
    obj = cls(**kwargs)
    check = getattr(obj, "validate", None)
    if check is not None:
        check(source, prefix)
    return obj


def to_mapping(obj: Any) -> Any:
    """Plain YAML-able form of a config dataclass (enums as their values)."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_mapping(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, enum.Enum):
        return obj.value
    if isinstance(obj, tuple):
        return [to_mapping(v) for v in obj]
    return obj


# --------------------------------------------------------------------------- rig.yaml


@dataclass(frozen=True, kw_only=True)
class FrictionConfig:
    """Friction at the flywheel (motor side) and at the load; smooth Coulomb (tanh)."""

    motor_viscous: float = param(unit="Nm s/rad", ge=0.0, le=1.0,
                                 doc="viscous friction of motor + belt, at the flywheel")
    motor_coulomb: float = param(unit="Nm", ge=0.0, le=1.0,
                                 doc="Coulomb friction of motor + belt, at the flywheel")
    load_viscous: float = param(unit="Nm s/rad", ge=0.0, le=1.0, doc="viscous friction of the load bearing")
    load_coulomb: float = param(unit="Nm", ge=0.0, le=1.0, doc="Coulomb friction of the load bearing")
    coulomb_velocity: float = param(
        unit="rad/s", gt=0.0, le=10.0,
        doc="velocity scale of the tanh that smooths Coulomb friction",
    )


@dataclass(frozen=True, kw_only=True)
class PlantConfig:
    """The mechanics of eqs. (3)-(4), Table II."""

    spring_stiffness: float = param(unit="Nm/rad", gt=0.0, le=1e4, doc="k")
    load_inertia: float = param(unit="kg m^2", gt=0.0, le=10.0, doc="M")
    motor_inertia: float = param(unit="kg m^2", gt=0.0, le=10.0, doc="B, motor + flywheel at the flywheel")
    belt_ratio: float = param(unit="-", gt=0.0, le=100.0,
                              doc="speed reduction motor shaft -> flywheel (60/16)")
    friction: FrictionConfig = param()
    integration_step: float = param(
        2.5e-4, unit="s", gt=0.0, le=0.01,
        doc="longest plant sub-step; nonlinear and contact torques are held over one sub-step",
    )


@dataclass(frozen=True, kw_only=True)
class EncoderConfig:
    """Incremental encoders on the motor shaft and on the load."""

    motor_counts_per_rev: int = param(unit="counts/rev", ge=1, le=1 << 20, doc="on the motor shaft")
    load_counts_per_rev: int = param(unit="counts/rev", ge=1, le=1 << 20, doc="on the load")
    noise_counts: float = param(unit="counts", ge=0.0, le=100.0, doc="std of additive noise (0 = off)")
    noise_seed: int = param(ge=0, doc="seed of the measurement-noise generator")


@dataclass(frozen=True, kw_only=True)
class AmplifierConfig:
    """Current-controlled amplifier and motor."""

    torque_constant: float = param(unit="Nm/A", gt=0.0, le=10.0, doc="Kt at the motor shaft")
    current_limit: float = param(unit="A", gt=0.0, le=32.0, doc="hardware saturation of the amplifier")
    current_time_constant: float = param(unit="s", ge=0.0, le=0.1, doc="first-order current-loop lag")
    command_timeout: float = param(unit="s", ge=0.001, le=1.0, doc="power-on command watchdog")
    host_heartbeat_timeout: float = param(unit="s", ge=0.01, le=10.0,
                                          doc="amplifier faults when host heartbeats stop this long")
    supply_voltage: float = param(unit="V", gt=0.0, le=50.0, doc="reported in AmpStatus.BusVoltage")
    max_velocity: float = param(unit="rad/s", gt=0.0, doc="overvelocity trip, flywheel speed")


@dataclass(frozen=True, kw_only=True)
class BusConfig:
    """Where the rig is: any python-can interface and channel."""

    interface: str = param(doc="python-can interface: virtual, socketcan, remote, pcan, kvaser, ...")
    channel: str = param(doc="python-can channel, e.g. can0, vcan0, ws://127.0.0.1:54701/")
    bitrate: int = param(unit="bit/s", ge=10_000, le=1_000_000, doc="classic CAN bit rate")
    axis: int = param(ge=0, le=15, doc="axis number carried in the low bits of every frame ID")
    timing_uncertainty: float = param(
        unit="s", ge=0.0, le=0.1,
        doc="how well the moment a new command takes effect at the amplifier is known (latency jitter)")


@dataclass(frozen=True, kw_only=True)
class RigConfig:
    """``configs/rig.yaml``: the bench of Table II plus the bus settings."""

    plant: PlantConfig = param()
    encoders: EncoderConfig = param()
    amplifier: AmplifierConfig = param()
    control_rate: float = param(unit="Hz", ge=10.0, le=10_000.0, doc="control loop rate (Table II: 200 Hz)")
    bus: BusConfig = param()

    @property
    def period(self) -> float:
        """Control period in s."""
        return 1.0 / self.control_rate


# --------------------------------------------------------------------- controller.yaml


class TorqueLaw(enum.Enum):
    """Which feed-forward of Sec. III-B the torque loop uses."""

    CASCADED = "cascaded"  # eq. (9) with feed-forward (11)
    INTRINSIC = "intrinsic"  # K = k special case, eqs. (13)-(15)


class SafetyMode(enum.Enum):
    """Impedance modulation of Sec. III-C (Table I)."""

    OFF = "off"  # nominal K and D, no modulation (paper's first experiment)
    ON = "on"  # eqs. (16)-(19) with E_max and P_max


@dataclass(frozen=True, kw_only=True)
class ImpedanceConfig:
    """Rendered impedance (7)/(8)."""

    nominal_stiffness_ratio: float = param(unit="-", ge=0.0, le=2.0, doc="K_nominal / k (paper: 0.5)")
    damping_ratio: float = param(unit="-", ge=0.0, le=10.0, doc="zeta of eq. (18)")
    torque_law: TorqueLaw = param(doc="cascaded: (9) + (11); intrinsic: K = k, (13)-(15)")


@dataclass(frozen=True, kw_only=True)
class SafetyConfig:
    """Energy and power limits of eqs. (16)-(19) and Table I."""

    modulation: SafetyMode = param(doc="on: eqs. (16)-(19); off: nominal K and D (first experiment)")
    energy_max: float = param(unit="J", ge=0.0, le=100.0, doc="E_p^max")
    power_max: float = param(unit="W", ge=0.0, le=1000.0, doc="P_act^max")
    dissipative_damping: float = param(
        0.04, unit="Nm s/rad", ge=0.0, le=10.0,
        doc="D in the strictly dissipative mode (E_max = P_max = 0, K = 0): (18) would give 0",
    )
    allow_unsafe_table1_combination: bool = param(False,
                                                  doc="UNSAFE: accept the undesirable cells of Table I")

    def validate(self, source: str, prefix: str) -> None:
        """Reject the 'undesirable' cells of Table I unless explicitly allowed."""
        if self.allow_unsafe_table1_combination:
            return
        key = f"{prefix}.energy_max/power_max" if prefix else "energy_max/power_max"
        if self.energy_max == 0.0 and self.power_max > 0.0:
            raise ConfigError(source, key, (
                "E_max = 0 with P_max > 0 is 'Undesirable (No energy is stored, but may be "
                "released)' per Table I of the paper; use both 0 (strictly dissipative) or both "
                "> 0 (passive), or set allow_unsafe_table1_combination: true"))
        if self.power_max == 0.0 and self.energy_max > 0.0:
            raise ConfigError(source, key, (
                "E_max > 0 with P_max = 0 is 'Undesirable (Energy may be stored but not "
                "released)' per Table I of the paper; use both 0 (strictly dissipative) or both "
                "> 0 (passive), or set allow_unsafe_table1_combination: true"))


@dataclass(frozen=True, kw_only=True)
class TorqueLoopConfig:
    """Torque control (9): tau_m = Kp (tau* - tau) + Kd (dtau* - dtau) + tau_ff."""

    kp: float = param(unit="Nm/Nm", ge=0.0, le=100.0, doc="proportional torque gain of (9)")
    kd: float = param(unit="s", ge=0.0, le=1.0, doc="torque-rate gain of (9)")
    feedforward_scale: float = param(unit="-", ge=0.0, le=1.0, doc="scales tau_ff (1 = eq. 11)")
    higher_derivatives: bool = param(doc="use estimated q_dd, q_ddd in (11)/(14)")


@dataclass(frozen=True, kw_only=True)
class EstimatorConfig:
    """Velocity estimation from encoder counts."""

    velocity_cutoff: float = param(unit="Hz", gt=0.0, doc="first-order low-pass after backward difference")


@dataclass(frozen=True, kw_only=True)
class MonitorConfig:
    """Passivity monitor (eqs. 1, 2, 5)."""

    window: float = param(unit="s", gt=0.0, le=60.0, doc="sliding window of the classifier")
    tolerance: float = param(unit="J", ge=0.0, le=10.0, doc="energy below which the balance counts as equal")
    relative_tolerance: float = param(unit="-", ge=0.0, le=1.0,
                                      doc="added tolerance per J exchanged through the ports in the window")


@dataclass(frozen=True, kw_only=True)
class ControllerConfig:
    """``configs/controller.yaml``: the safety controller of Sec. III."""

    impedance: ImpedanceConfig = param()
    safety: SafetyConfig = param()
    torque_loop: TorqueLoopConfig = param()
    estimator: EstimatorConfig = param()
    monitor: MonitorConfig = param()
    stability_decay_rate: float = param(
        unit="1/s", ge=0.0, le=1000.0,
        doc="every closed-loop mode must decay at least this fast: spectral radius < exp(-rate h)")


# --------------------------------------------------------------------- supervisor.yaml


@dataclass(frozen=True, kw_only=True)
class SupervisorConfig:
    """``configs/supervisor.yaml``: host-side watchdogs and stop behaviour."""

    max_missed_samples: int = param(ge=0, le=100,
                                    doc="consecutive bad feedback samples bridged; one more: category 0")
    heartbeat_timeout_periods: float = param(ge=1.0, le=100.0, doc="in heartbeat periods")
    stall_timeout_periods: float = param(ge=1.0, le=100.0, doc="in control periods")
    max_consecutive_overruns: int = param(ge=1, le=10_000,
                                          doc="consecutive loop overruns before a category 1 stop")
    feedback_deadline: float = param(unit="periods", gt=0.0, lt=1.0,
                                      doc="wait for this cycle's feedback up to this fraction of a period")
    energy_margin: float = param(unit="-", ge=0.0, le=10.0, doc="relative margin above E_max / P_max")
    energy_violation_time: float = param(unit="s", ge=0.0, le=60.0,
                                         doc="how long E_p / P_act may exceed limit + margin")
    stop_active_behaviour: bool = param(doc="category 1 stop when the monitor observes active behaviour")
    max_velocity: float = param(unit="rad/s", gt=0.0, doc="plausibility: fastest believable encoder speed")
    max_torque: float = param(unit="Nm", gt=0.0, doc="plausibility: largest believable spring torque")
    category1_duration: float = param(unit="s", gt=0.0, le=60.0,
                                      doc="damping-only phase before torque off")
    category1_damping: float = param(unit="Nm s/rad", ge=0.0, doc="D during the category 1 stop (K = 0)")
    model_check_window: float = param(unit="s", gt=0.0, le=1.0,
                                      doc="window of the motor-side momentum check (eq. 3)")
    model_check_tolerance: float = param(unit="Nm s", gt=0.0, le=1.0,
                                         doc="momentum residual allowed over the window, plus friction")
    model_check_relative: float = param(unit="-", ge=0.0, le=1.0,
                                        doc="plus this share of the net torque impulse (Kt, B uncertainty)")
    bringup_timeout: float = param(unit="s", gt=0.0, le=60.0, doc="wait for each bring-up step")
    post_stop_observation: float = param(unit="s", ge=0.0, le=60.0,
                                         doc="Sync with torque off after a stop: the log shows its effect")


@dataclass(frozen=True, kw_only=True)
class Config:
    """Everything a run needs: rig, controller and supervisor."""

    rig: RigConfig
    controller: ControllerConfig
    supervisor: SupervisorConfig


_SECTIONS: dict[str, type] = {
    "rig": RigConfig,
    "controller": ControllerConfig,
    "supervisor": SupervisorConfig,
}


def read_yaml(path: Path) -> Any:
    """Parse a YAML file; syntax errors name the file and the line."""
    try:
        with open(path, encoding="utf-8") as f:
            return yaml.safe_load(f)
    except FileNotFoundError:
        raise ConfigError(str(path), "<file>", "file not found") from None
    except yaml.YAMLError as exc:
        raise ConfigError(str(path), "<file>", f"invalid YAML: {exc}") from None


def parse_override(text: str) -> tuple[list[str], Any]:
    """``rig.friction.load_viscous=0`` -> (['rig', 'friction', 'load_viscous'], 0)."""
    if "=" not in text:
        raise ConfigError("--set", text, "expected key.path=value")
    key, raw = text.split("=", 1)
    path = [p for p in key.strip().split(".") if p]
    if not path:
        raise ConfigError("--set", text, "empty key")
    try:
        value = yaml.safe_load(raw) if raw.strip() else None
    except yaml.YAMLError as exc:
        raise ConfigError("--set", ".".join(path), f"invalid YAML value {raw!r}: {exc}") from None
    return path, value


def apply_overrides(tree: dict[str, Any], overrides: typing.Iterable[str]) -> None:
    """Apply ``--set`` overrides in place on the raw YAML trees."""
    for text in overrides:
        path, value = parse_override(text)
        if path[0] not in tree:
            raise ConfigError("--set", ".".join(path), f"unknown section; allowed: {', '.join(tree)}")
        node = tree
        for part in path[:-1]:
            nxt = node.get(part)
            if nxt is None:
                nxt = node[part] = {}
            if not isinstance(nxt, dict):
                raise ConfigError("--set", ".".join(path), f"{part!r} is not a mapping")
            node = nxt
        node[path[-1]] = value


def load_config(
    config_dir: Path | str = CONFIG_DIR,
    overrides: typing.Iterable[str] = (),
) -> Config:
    """Load and validate ``rig.yaml``, ``controller.yaml`` and ``supervisor.yaml``."""
    config_dir = Path(config_dir)
    raw = {name: read_yaml(config_dir / f"{name}.yaml") for name in _SECTIONS}
    overrides = list(overrides)
    apply_overrides(raw, overrides)
    parts = {}
    for name, cls in _SECTIONS.items():
        source = str(config_dir / f"{name}.yaml")
        touched = [o for o in overrides if o.split(".", 1)[0] == name]
        if touched:
            source += f" (with --set {' '.join(touched)})"
        parts[name] = from_mapping(cls, raw[name], source)
    return Config(**parts)


def dump_config(config: Config) -> str:
    """The fully resolved configuration as YAML (for logs and reports)."""
    return yaml.safe_dump(to_mapping(config), sort_keys=False)
