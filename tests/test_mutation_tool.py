"""tools/mutation.py on a tiny module: it makes the mutants it names and tells killed from survived."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _tool():
    spec = importlib.util.spec_from_file_location("sea_hil_mutation_tool", ROOT / "tools" / "mutation.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


TINY = '''"""A tiny module."""


def clamp(x, lo):
    """x, but at least lo."""
    if x < lo:
        return lo
    return x
'''
TINY_TEST = '''from tiny import clamp


def test_clamp():
    assert clamp(-1.0, 0.0) == 0.0
    assert clamp(2.0, 0.0) == 2.0
'''


def test_generates_named_mutants_and_skips_docstrings():
    tool = _tool()
    ids = {m.id for m in tool.generate("tiny", TINY)}
    assert "tiny:clamp|negate|x < lo -> x >= lo" in ids
    assert "tiny:clamp|boundary|x < lo -> x <= lo" in ids
    assert "tiny:clamp|delete|return lo -> pass" in ids
    assert not any("A tiny module" in i or "at least" in i for i in ids)
    mutant = next(m for m in tool.generate("tiny", TINY) if m.id == "tiny:clamp|negate|x < lo -> x >= lo")
    assert "if x >= lo:" in tool.mutate(TINY, mutant)


def test_runs_the_tests_against_each_mutant_and_reads_the_equivalent_list(tmp_path):
    tool = _tool()
    (tmp_path / "tiny.py").write_text(TINY)
    (tmp_path / "test_tiny.py").write_text(TINY_TEST)
    target = tool.Target(("tiny",), ("test_tiny.py",))
    boundary = "tiny:clamp|boundary|x < lo -> x <= lo"  # at x == lo both return lo
    result = tool.run_module("tiny", target, {boundary: "same value at x == lo"}, echo=False, root=tmp_path)
    status = {m.id: m.status for m in result.mutants}
    assert status["tiny:clamp|negate|x < lo -> x >= lo"] == "killed"
    assert status["tiny:clamp|delete|return lo -> pass"] == "killed"
    assert status[boundary] == "equivalent"
    assert result.score == 1.0
    result = tool.run_module("tiny", target, {}, echo=False, root=tmp_path, only="boundary")
    assert [m.status for m in result.mutants] == ["survived"] and result.score == 0.0
