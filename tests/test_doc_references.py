"""Every ``sea_hil.x.y`` that the docs, docstrings, examples and tools name exists: a module that
imports, or an attribute of one (the package was split into folders once, and 14 references
went stale without anyone noticing)."""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import pytest

from sea_hil.log.contract import PERMISSIVE, TOPICS

ROOT = Path(__file__).resolve().parent.parent
SOURCES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")),
           ROOT / "firmware_protocol" / "PROTOCOL.md",
           *sorted((ROOT / "sea_hil").rglob("*.py")), *sorted((ROOT / "examples").glob("*.py")),
           *sorted((ROOT / "tools").glob("*.py"))]
REFERENCE = re.compile(r"\bsea_hil(?:\.[A-Za-z_][A-Za-z_0-9]*)+")
#: schema names the log writes, not module paths (docs/foxglove.md): sea_hil.can.<DbcName>,
#: sea_hil.user.<name>.<class>, and the contract's own (sea_hil.SeaState, ...)
SCHEMA_PREFIXES = ("sea_hil.can", "sea_hil.user")
SCHEMA_NAMES = frozenset({spec.schema_name for spec in TOPICS.values()} | {PERMISSIVE.schema_name})


def references() -> dict[str, str]:
    """reference -> the first file that names it."""
    found: dict[str, str] = {}
    for path in SOURCES:
        for ref in REFERENCE.findall(path.read_text(encoding="utf-8")):
            if not ref.startswith(SCHEMA_PREFIXES) and ref not in SCHEMA_NAMES:
                found.setdefault(ref, str(path.relative_to(ROOT)))
    return found


def resolves(ref: str) -> bool:
    """``sea_hil.a.b.C.d``: the longest importable module prefix, then attributes."""
    parts = ref.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for name in parts[i:]:
            if not hasattr(obj, name):
                return False
            obj = getattr(obj, name)
        return True
    return False


def test_references_are_found() -> None:
    assert len(references()) > 50, "the scan finds the package's own references"


@pytest.mark.parametrize(("ref", "where"), sorted(references().items()))
def test_every_named_module_path_exists(ref: str, where: str) -> None:
    assert resolves(ref), f"{where} names {ref}, which does not exist"
