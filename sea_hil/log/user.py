"""A user's own log topics, ``/user/<name>``: a JSON schema from a dataclass, within the viewer's rules.

:func:`user_topic` turns a dataclass type into a :class:`UserTopic`: the topic, its
:class:`~sea_hil.log.contract.TopicSpec` (one scalar JSON type per field, as every sea-hil
schema; float fields may be null when not finite) and a getter that makes a record's plain dict
(what the writer process receives: a class defined in a user's ``__main__`` could not be
unpickled there).  Every value is made plain when it is logged (``float``, ``int``, ``bool``,
``str`` of the built-in types, read once: a ``numpy.float64``, a ``float`` subclass or a
``StrEnum`` is logged as its value), and a value of the wrong kind is a :class:`TypeError` in the
user's call, naming the topic and the field, never a record the writer cannot write.  Names and
fields are checked against the Foxglove viewer's message-path and schema rules
(:mod:`sea_hil.log.viewer_rules`), so a panel can plot ``/user/<name>.<field>``.
"""

from __future__ import annotations

import dataclasses
import numbers
import operator
import re
import typing
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from sea_hil.log.contract import TopicSpec
from sea_hil.log.viewer_rules import ViewerRuleError, check_schema, parse_message_path

USER_PREFIX = "/user/"
#: a name: letters, digits and underscores, segments separated by "/"
NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*")
_TYPES: dict[Any, str] = {float: "number", int: "integer", bool: "boolean", str: "string"}


@dataclass(frozen=True)
class UserTopic:
    """One ``/user/<name>`` topic: its spec and how a record of ``kind`` becomes its JSON object."""

    topic: str
    kind: type
    spec: TopicSpec
    names: tuple[str, ...]
    getter: Callable[[Any], tuple[Any, ...]]
    kinds: tuple[str, ...] = ()  # JSON type per field, in the order of ``names``

    def values(self, record: Any) -> dict[str, Any]:
        """The record's fields as a plain dict (field name -> plain value); TypeError naming the
        field when a value is not of its field's kind."""
        out: dict[str, Any] = {}
        for name, kind, value in zip(self.names, self.kinds, self.getter(record), strict=True):
            out[name] = _plain(value, kind, f"{self.topic}.{name}")
        return out


def _plain(value: Any, kind: str, where: str) -> float | int | bool | str:
    """``value`` as the built-in type of JSON ``kind`` (number, integer, boolean, string)."""
    try:
        if kind == "number" and isinstance(value, int | float) and not isinstance(value, bool):
            return float.__float__(value) if isinstance(value, float) else float(int.__int__(value))
        if kind == "number" and isinstance(value, numbers.Real) and not isinstance(value, bool):
            return float.__float__(float(value))
        if kind == "integer" and isinstance(value, numbers.Integral) and not isinstance(value, bool):
            return int.__int__(value) if isinstance(value, int) else int(value)
        if kind == "boolean" and isinstance(value, bool | numbers.Integral) and value in (0, 1):
            return bool(int(value))
        if kind == "string" and isinstance(value, str):
            return str.__str__(value)
    except Exception as exc:
        raise TypeError(
            f"{where}: {type(value).__name__} value does not convert to a {kind} ({exc!r:.80})") from None
    raise TypeError(f"{where}: a {kind} field got a {type(value).__module__}.{type(value).__qualname__}")


def user_topic(name: str, kind: type) -> UserTopic:
    """The topic ``/user/<name>`` for records of the dataclass ``kind``; ValueError / TypeError
    naming the name, the class and the field when the viewer could not show it."""
    if not isinstance(name, str) or not NAME.fullmatch(name):
        raise ValueError(f"user log name {name!r}: use letters, digits and _ (segments separated by /), "
                         "e.g. 'tracking' for /user/tracking")
    if not (isinstance(kind, type) and dataclasses.is_dataclass(kind)):
        raise TypeError(f"/user/{name}: a record must be a dataclass instance, got {kind.__name__}")
    try:
        hints = typing.get_type_hints(kind)
    except Exception as exc:
        raise TypeError(f"/user/{name}: cannot resolve the field types of {kind.__name__}: {exc}") from None
    props: dict[str, dict[str, Any]] = {}
    for f in dataclasses.fields(kind):
        json_type = _TYPES.get(hints.get(f.name))
        if json_type is None:
            raise TypeError(f"/user/{name}: field {kind.__name__}.{f.name} is {hints.get(f.name)!r}; "
                            "a logged field is float, int, bool or str")
        doc = f"{kind.__name__}.{f.name}"
        if json_type == "number":
            doc += ". May be null: not a finite number"
        props[f.name] = {"type": json_type, "description": doc}
    if not props:
        raise TypeError(f"/user/{name}: {kind.__name__} has no fields to log")
    topic = USER_PREFIX + name
    schema_name = f"sea_hil.user.{name.replace('/', '.')}.{kind.__name__}"
    schema = {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": schema_name,
              "description": (kind.__doc__ or kind.__name__).strip().splitlines()[0],
              "type": "object", "properties": props, "required": list(props), "additionalProperties": False}
    try:
        check_schema(schema, schema_name)
        for field_name in props:
            parse_message_path(f"{topic}.{field_name}")
    except (ViewerRuleError, ValueError) as exc:
        raise ValueError(f"/user/{name}: the Foxglove viewer would refuse it: {exc}") from None
    names = tuple(props)
    get = operator.attrgetter(*names)
    getter: Callable[[Any], tuple[Any, ...]] = get if len(names) > 1 else (lambda r: (get(r),))
    return UserTopic(topic, kind, TopicSpec(schema_name, schema, project=False), names, getter,
                     tuple(props[n]["type"] for n in names))
