"""A user's own log topics, ``/user/<name>``: a JSON schema from a dataclass, within the viewer's rules.

:func:`user_topic` turns a dataclass type into a :class:`UserTopic`: the topic, its
:class:`~sea_hil.log.contract.TopicSpec` (one scalar JSON type per field, as every sea-hil
schema; float fields may be null when not finite) and a getter that makes a record's plain dict
(what the writer process receives: a class defined in a user's ``__main__`` could not be
unpickled there).  Names and fields are checked against the Foxglove viewer's message-path and
schema rules (:mod:`sea_hil.log.viewer_rules`), so a panel can plot ``/user/<name>.<field>``.
"""

from __future__ import annotations

import dataclasses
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

    def values(self, record: Any) -> dict[str, Any]:
        """The record's fields as a plain dict (field name -> value)."""
        return dict(zip(self.names, self.getter(record), strict=True))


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
    return UserTopic(topic, kind, TopicSpec(schema_name, schema, project=False), names, getter)
