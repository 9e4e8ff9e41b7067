"""Config fields with a unit and an allowed range, and their validation from plain mappings.

A config dataclass declares each field with :func:`param` (unit, range, meaning in the field
metadata); :func:`from_mapping` builds it from a parsed YAML mapping, refusing anything else
with a :class:`~sea_hil.errors.ConfigError` that names the source, the key path and the allowed
range.  Pure: no file is read here (:mod:`sea_hil.config.loading` reads them).
"""

from __future__ import annotations

import dataclasses
import enum
import math
import re
import types
import typing
from dataclasses import field
from typing import Any

from sea_hil.errors import ConfigError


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


#: a number in exponent notation without a dot (``1e-3``), which YAML 1.1 leaves a string
_EXPONENT = re.compile(r"[-+]?[0-9]+[eE][-+]?[0-9]+")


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
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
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
        if isinstance(value, str) and value not in allowed and value.replace("-", "_") in allowed:
            value = value.replace("-", "_")  # the command line's spelling: release-aware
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
        if isinstance(value, str) and _EXPONENT.fullmatch(value.strip()):
            value = float(value)  # YAML 1.1 reads 1e-3 (no dot) as a string; it is a number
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
