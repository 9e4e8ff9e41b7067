"""What a Foxglove-compatible viewer accepts: its JSON-schema and message-path rules, in Python.

A log is right when the viewer shows it.  Foxglove and Lichtblick (the open-source fork of
Foxglove Studio, github:lichtblick-suite/lichtblick) read a ``json`` channel through
``packages/mcap-support/src/parseChannel.ts`` and ``parseJsonSchema.ts``; a schema those reject
makes the viewer drop the channel whole (one alert, then no data on that topic at all).  The
functions here are a port of those rules, so that tests and the logger can refuse a schema
before a user finds an empty panel:

* :func:`schema_error` -- ``parseJsonSchema``: the root is ``type: object``; every property has
  ``oneOf`` made only of alternatives with a number ``const`` (an enum), or exactly one string
  ``type`` out of boolean, string (``contentEncoding`` absent or ``base64``), number, integer,
  object (recursively, and with ``properties``), array (``items`` of one of those types;
  ``contentEncoding`` not allowed on string items).  ``"null"``, type lists such as
  ``["number", "null"]`` and a missing ``type`` are rejected.
* :func:`channel_error` -- ``parseChannel``: ``json`` messages need a ``jsonschema`` schema; an
  empty schema is accepted (any JSON), otherwise it must be a JSON object passing the rule above.
* :func:`parse_message_path` -- ``packages/message-path/src/grammar.ne``: the topic / message-path
  syntax of panel settings (``/topic.field[0]{id==1}.@derivative``).

The viewer does not validate message *values* against the schema: a ``null`` in a number field
is shown as null (plots skip it).  sea-hil therefore writes one type per field and says "may be
null" in the description of the fields that can be null.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from typing import Any

#: ``type`` values a property may have (parseJsonSchema's switch).
SCALAR_TYPES = frozenset({"boolean", "string", "number", "integer"})
#: Property types a Plot panel can draw (message-path fields the viewer reads as numbers or bools).
PLOTTABLE_TYPES = frozenset({"number", "integer", "boolean"})


class ViewerRuleError(ValueError):
    """A schema or path the viewer would refuse; the message is the viewer's own wording."""


def _join(path: list[str]) -> str:
    return ".".join(path)


def _check_object(schema: Any, type_name: str, key_path: list[str]) -> None:
    """``addFieldsRecursive`` of parseJsonSchema.ts: raise where the viewer throws."""
    if not isinstance(schema, dict) or schema.get("type") != "object":
        got = schema.get("type") if isinstance(schema, dict) else schema
        raise ViewerRuleError(f'Expected "type": "object" for schema {type_name}, got {_js(got)}')
    props = schema.get("properties")
    if not isinstance(props, dict):
        # Object.entries(undefined) throws in the viewer: every object needs "properties"
        raise ViewerRuleError(f"Cannot convert undefined or null to object (schema {type_name} "
                              "has no 'properties')")
    for field_name, field in props.items():
        where = _join([*key_path, field_name])
        if not isinstance(field, dict):
            raise ViewerRuleError(f"Unsupported type undefined for {where}")
        one_of = field.get("oneOf")
        if isinstance(one_of, list):
            if all(isinstance(alt, dict) and _is_number(alt.get("const")) for alt in one_of):
                continue
            raise ViewerRuleError(f"Unsupported type for {where}: oneOf alternatives must have number values")
        kind = field.get("type")
        if kind == "string":
            encoding = field.get("contentEncoding")
            if encoding not in (None, "base64"):
                raise ViewerRuleError(f"Unsupported contentEncoding {_js(encoding)} in {where}")
        elif kind in ("boolean", "number", "integer"):
            pass
        elif kind == "object":
            _check_object(field, f"{type_name}.{field_name}", [*key_path, field_name])
        elif kind == "array":
            items = field.get("items")
            items = items if isinstance(items, dict) else {}
            item_kind = items.get("type")
            if item_kind == "string":
                if items.get("contentEncoding") is not None:
                    raise ViewerRuleError(f"Unsupported contentEncoding {_js(items['contentEncoding'])} "
                                          f"for array item {where}")
            elif item_kind in ("boolean", "number", "integer"):
                pass
            elif item_kind == "object":
                _check_object(items, f"{type_name}.{field_name}", [*key_path, field_name])
            else:
                raise ViewerRuleError(f"Unsupported type {_js(item_kind)} for array item {where}")
        else:
            raise ViewerRuleError(f"Unsupported type {_js(kind)} for {where}")


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _js(value: Any) -> str:
    """JSON.stringify of a value as the viewer prints it in its alerts."""
    return "undefined" if value is None else json.dumps(value, separators=(",", ":"))


def schema_error(schema: Any, type_name: str = "<schema>") -> str | None:
    """The viewer's error for a JSON schema, or None if it accepts it."""
    try:
        _check_object(schema, type_name, [])
    except ViewerRuleError as exc:
        return str(exc)
    return None


def check_schema(schema: Any, type_name: str = "<schema>") -> None:
    """Raise :class:`ViewerRuleError` (naming schema and field) if the viewer would drop it."""
    error = schema_error(schema, type_name)
    if error is not None:
        raise ViewerRuleError(f"schema {type_name}: {error}")


def channel_error(message_encoding: str, schema_encoding: str | None, schema_data: bytes) -> str | None:
    """parseChannel.ts for ``json`` channels: the viewer's error, or None."""
    if message_encoding != "json":
        return None  # other encodings are outside what sea-hil writes
    if schema_encoding != "jsonschema":
        return (f"Message encoding json with schema encoding '{schema_encoding}' is not supported "
                "(expected jsonschema)")
    if not schema_data:
        return None
    try:
        schema = json.loads(schema_data)
    except ValueError as exc:
        return f"schema is not JSON: {exc}"
    if not isinstance(schema, dict):
        return f"Invalid schema, expected JSON object, got {type(schema).__name__}"
    return schema_error(schema)


# ------------------------------------------------------------------------- message paths

_ID = r"[a-zA-Z0-9_-]+"
_TOPIC = re.compile(r"(?:/(?:[a-zA-Z0-9_-]*))+")
_NAME = re.compile(r"\.(" + _ID + r")")
_SLICE = re.compile(r"\[(-?[0-9]*|\$" + _ID + r")(?::(-?[0-9]*|\$" + _ID + r"))?\]")
_FILTER = re.compile(r"\{(" + _ID + r"(?:\." + _ID + r")*)?(?:==([^}]*))?\}")
_MODIFIER = re.compile(r"\.@(" + _ID + r")?$")


@dataclass(frozen=True)
class MessagePath:
    """A parsed ``/topic.field.sub`` path: the topic and the field names (slices/filters dropped)."""

    topic: str
    fields: tuple[str, ...]
    modifier: str | None = None


def parse_message_path(text: str) -> MessagePath:
    """Parse a message path as grammar.ne does (slash topics, ``.name``, ``[i]``, ``{a==b}``, ``.@m``).

    Raises :class:`ViewerRuleError` for a path the grammar does not match.  Quoted topic and field
    names are not needed by sea-hil and are refused.
    """
    m = _TOPIC.match(text)
    if m is None or m.end() == 0:
        raise ViewerRuleError(f"message path {text!r}: must start with a /topic")
    topic = m.group(0)
    pos = m.end()
    fields: list[str] = []
    modifier = None
    while pos < len(text):
        mod = _MODIFIER.match(text, pos)
        if mod is not None:
            modifier = mod.group(1) or ""
            pos = mod.end()
            break
        name = _NAME.match(text, pos)
        if name is not None:
            fields.append(name.group(1))
            pos = name.end()
            sl = _SLICE.match(text, pos)
            if sl is not None:
                pos = sl.end()
            flt = _FILTER.match(text, pos)
            if flt is not None:
                pos = flt.end()
            continue
        flt = _FILTER.match(text, pos)
        if flt is not None:
            pos = flt.end()
            continue
        raise ViewerRuleError(f"message path {text!r}: cannot parse at {text[pos:]!r}")
    return MessagePath(topic, tuple(fields), modifier)


def field_schema(schema: dict[str, Any], fields: tuple[str, ...]) -> dict[str, Any] | None:
    """The property schema a path's fields name inside ``schema`` (None if a name is missing)."""
    node: dict[str, Any] = schema
    for name in fields:
        if node.get("type") == "array":
            node = node.get("items") or {}
        props = node.get("properties")
        if not isinstance(props, dict) or name not in props:
            return None
        node = props[name]
    return node


def field_kind(field: dict[str, Any]) -> str:
    """The viewer's view of a property: its ``type``, or ``"integer"`` for a const-number enum."""
    if isinstance(field.get("oneOf"), list):
        return "integer"
    return str(field.get("type"))
