"""The one DBC loader: ``firmware_protocol/sea_rig.dbc`` parsed once per process (cantools).

Every reader of the DBC (the codec, the log's frame decoder, the log tools) goes through
:func:`load_dbc`, so the file is parsed once and all of them see the same database.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import cast

import cantools
from cantools.database.can import Database

from sea_hil.errors import ProtocolError
from sea_hil.resources import DBC_PATH


@functools.lru_cache(maxsize=8)
def _load(path: Path) -> Database:
    try:
        return cast(Database, cantools.database.load_file(str(path), database_format="dbc"))
    except FileNotFoundError:
        raise ProtocolError(f"{path}: DBC file not found") from None
    except Exception as exc:  # cantools raises its own ParseError and friends
        raise ProtocolError(f"{path}: not a valid DBC file: {exc}") from None


def load_dbc(path: Path | str = DBC_PATH) -> Database:
    """The parsed DBC at ``path`` (cached: do not modify the returned database)."""
    return _load(Path(path).resolve())


def axis_bits(db: Database, path: Path | str = DBC_PATH) -> int:
    """How many low ID bits carry the axis (the DBC attribute ``AxisFieldBits``)."""
    attrs = db.dbc.attributes if db.dbc else {}
    if "AxisFieldBits" not in attrs:
        raise ProtocolError(f"{path}: missing database attribute 'AxisFieldBits'")
    return int(attrs["AxisFieldBits"].value)
