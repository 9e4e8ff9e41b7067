"""Mutation testing of the safety core: would the tests notice if a safety function broke?

Each mutant is one small change to one source file of the safety core (a flipped or shifted
comparison, a swapped operator, a changed constant, ``and``/``or`` swapped, a ``not`` or ``abs()``
or unary minus removed, ``min``/``max`` swapped, a statement deleted).  It is loaded in place of
the original module by an import hook in a fresh ``pytest -x`` process running only that module's
targeted tests (:data:`MODULES`), with a per-mutant timeout.  A mutant the tests fail on is
*killed*; one they pass on *survived*: either a missing test or an equivalent mutant (same
behaviour), which ``tools/mutation_equivalent.yaml`` lists with the reason.

    python tools/mutation.py                       # the issue's eight modules (make mutation)
    python tools/mutation.py --all                 # also release and release_bound
    python tools/mutation.py --module supervisor   # one (make mutation MODULE=supervisor)
    python tools/mutation.py --module supervisor --list   # the mutants, not run
    python tools/mutation.py --module impedance --only limited_damping   # some of its mutants

Results: ``runs/mutation/report.json`` and ``report.md`` (``--out DIR``).  Not run in CI: it is
a review tool (about 20 minutes on two shared cores); docs/testing.md has the scores and how to
read them.

Mutant ids name the function, the operator and the code before and after (plus an occurrence
number when the same change appears twice in one function), not line numbers, so that the
equivalent-mutant list survives edits elsewhere in the file.
"""

from __future__ import annotations

import argparse
import ast
import copy
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
EQUIVALENT_FILE = ROOT / "tools" / "mutation_equivalent.yaml"


@dataclass(frozen=True)
class Target:
    """A module of the safety core: its source files (dotted module names) and targeted tests."""

    modules: tuple[str, ...]
    tests: tuple[str, ...]


#: module -> source modules mutated and the test files (or node ids) run against each mutant
MODULES: dict[str, Target] = {
    "supervisor": Target(("sea_hil.safety.supervisor",), ("tests/test_supervisor.py", *(
        f"tests/test_reliability.py::{name}" for name in (  # the supervisor's own ones there
            "test_a_lost_amp_status_stream_stops_like_lost_feedback",
            "test_one_fresh_amp_status_restarts_the_count",
            "test_error_frames_stop_only_above_the_configured_rate", "test_error_passive_stops_at_once",
            "test_a_node_problem_stops_the_run_at_category_0",
            "test_the_encoder_step_limit_uses_the_measured_interval_of_a_late_host")))),
    "impedance": Target(("sea_hil.control.impedance",),
                        ("tests/test_impedance.py", "tests/test_requests.py")),
    "monitor": Target(("sea_hil.safety.energy_monitor",), (
        "tests/test_monitor.py", "tests/test_limit_monitors.py", "tests/test_monitor_timing.py")),
    "plausibility": Target(("sea_hil.safety.plausibility",),
                           ("tests/test_plausibility.py", "tests/test_supervisor.py")),
    "torque_loop": Target(("sea_hil.control.torque_loop",),
                          ("tests/test_torque_control.py", "tests/test_controller.py")),
    "estimator": Target(("sea_hil.control.estimator",), ("tests/test_estimator.py",)),
    "protocol": Target(("sea_hil.protocol.e2e", "sea_hil.protocol.units", "sea_hil.protocol.packing",
                        "sea_hil.protocol.codec"), ("tests/test_protocol.py", "tests/test_packing.py")),
    "amplifier": Target(("sea_hil.rig.amplifier",), ("tests/test_amplifier.py",)),
    # new safety code after the issue: not in the default run (their tests take ~15 s each)
    "release": Target(("sea_hil.control.release",), ("tests/test_release_aware.py",)),
    "release_bound": Target(("sea_hil.safety.release_bound",), ("tests/test_release_bound.py",)),
}

#: what a run without --module covers: the modules whose scores issue 16 sets targets for
DEFAULT = ("supervisor", "impedance", "monitor", "plausibility", "torque_loop", "estimator", "protocol",
           "amplifier")

# ---------------------------------------------------------------------------- operators

_BOUNDARY = {ast.Lt: ast.LtE, ast.LtE: ast.Lt, ast.Gt: ast.GtE, ast.GtE: ast.Gt}
_NEGATE = {ast.Lt: ast.GtE, ast.LtE: ast.Gt, ast.Gt: ast.LtE, ast.GtE: ast.Lt, ast.Eq: ast.NotEq,
           ast.NotEq: ast.Eq, ast.Is: ast.IsNot, ast.IsNot: ast.Is, ast.In: ast.NotIn, ast.NotIn: ast.In}
_BINOP = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult, ast.FloorDiv: ast.Div,
          ast.Mod: ast.FloorDiv, ast.Pow: ast.Mult, ast.BitOr: ast.BitAnd, ast.BitAnd: ast.BitOr,
          ast.BitXor: ast.BitOr, ast.LShift: ast.RShift, ast.RShift: ast.LShift}
_SWAP_CALLS = {"min": "max", "max": "min"}
_DELETABLE = (ast.Assign, ast.AugAssign, ast.AnnAssign, ast.Expr, ast.Return, ast.Raise, ast.Continue,
              ast.Break)


@dataclass
class Mutant:
    """One change to one source file; ``key`` is stable across edits elsewhere in the file."""

    module: str  # dotted module name
    key: str
    line: int
    operator: str
    before: str
    after: str
    status: str = "not run"  # killed, survived, timeout, equivalent
    seconds: float = 0.0
    reason: str = ""  # why equivalent (from mutation_equivalent.yaml)
    index: int = field(default=0, repr=False)  # node index in ast.walk order
    variant: str = field(default="", repr=False)

    @property
    def id(self) -> str:
        return f"{self.module.rsplit('.', 1)[-1]}:{self.key}"


def _is_docstring(stmt: ast.stmt) -> bool:
    return isinstance(stmt, ast.Expr) and isinstance(stmt.value, ast.Constant) and isinstance(
        stmt.value.value, str)


def _excluded_nodes(tree: ast.Module) -> set[int]:
    """ids of nodes never mutated: annotations, f-strings, docstrings, asserts, enum members,
    dataclass field defaults, ``__slots__``, module-level imports and ``__all__``."""
    out: set[int] = set()

    def drop(node: ast.AST | None) -> None:
        if node is not None:
            out.update(id(n) for n in ast.walk(node))

    for node in ast.walk(tree):
        if isinstance(node, ast.JoinedStr | ast.Assert | ast.Import | ast.ImportFrom):
            drop(node)
        elif isinstance(node, ast.arg):
            drop(node.annotation)
        elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            for deco in node.decorator_list:
                drop(deco)
            if not isinstance(node, ast.ClassDef):
                drop(node.returns)
        elif isinstance(node, ast.AnnAssign):
            drop(node.annotation)
        elif isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id in ("__slots__", "__all__") for t in node.targets):
            drop(node)
        if isinstance(node, ast.ClassDef):
            enum = any("Enum" in ast.unparse(b) for b in node.bases)
            for stmt in node.body:
                if (enum and isinstance(stmt, ast.Assign)) or isinstance(stmt, ast.AnnAssign):
                    drop(stmt)  # enum values are names; dataclass defaults are inputs, not behaviour
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and _is_docstring(body[0]):
            drop(body[0])
    return out


def _qualnames(tree: ast.Module) -> dict[int, str]:
    """id(node) -> qualified name of the function or class it is in ('<module>' at top level)."""
    names: dict[int, str] = {}

    def visit(node: ast.AST, qual: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                inner = f"{qual}.{child.name}" if qual != "<module>" else child.name
                names[id(child)] = inner
                visit(child, inner)
            else:
                names[id(child)] = qual
                visit(child, qual)

    visit(tree, "<module>")
    return names


def _local_assignment(node: ast.AST) -> bool:
    """An assignment to local names only: deleting it is an UnboundLocalError, not a behaviour."""
    if isinstance(node, ast.Assign):
        targets = node.targets
    elif isinstance(node, ast.AnnAssign):
        targets = [node.target]
    else:
        return False
    return all(isinstance(n, ast.Name) for t in targets for n in ast.walk(t)
               if isinstance(n, ast.Name | ast.Attribute | ast.Subscript))


def _context(node: ast.AST, parent: ast.AST | None) -> ast.AST | str:
    """What a mutant of ``node`` is named by: a constant by its surroundings (``key: value``,
    ``name=value`` or the expression it is in), anything else by itself."""
    if not isinstance(node, ast.Constant) or parent is None:
        return node
    if isinstance(parent, ast.Dict):
        i = next(i for i, v in enumerate(parent.values) if v is node)
        key = parent.keys[i]
        return f"{_short(key) if key is not None else '**'}: {_short(node)}"
    if isinstance(parent, ast.keyword):
        return f"{parent.arg}={_short(node)}"
    if isinstance(parent, ast.expr | ast.stmt) and not isinstance(parent, ast.FunctionDef | ast.ClassDef):
        return parent
    return node


def _short(node: ast.AST) -> str:
    text = ast.unparse(node).replace("\n", " ")
    return text if len(text) <= 120 else text[:117] + "..."


def _constant_variant(value: object) -> bool | int | float | None:
    if isinstance(value, bool):
        return not value
    if isinstance(value, int):
        return 1 if value == 0 else 0 if value == 1 else value + 1
    if isinstance(value, float):
        return 1.0 if value == 0.0 else value * 2.0
    return None


def _variants(node: ast.AST, parent: ast.AST | None) -> Iterator[tuple[str, str]]:
    """(operator name, variant tag) of every mutation of ``node``."""
    if isinstance(node, ast.Compare):
        for i, op in enumerate(node.ops):
            if type(op) in _BOUNDARY:
                yield "boundary", f"cmp{i}:{_BOUNDARY[type(op)].__name__}"
            if type(op) in _NEGATE:
                yield "negate", f"cmp{i}:{_NEGATE[type(op)].__name__}"
    elif isinstance(node, ast.BinOp) and type(node.op) in _BINOP:
        yield "arith", "binop"
    elif isinstance(node, ast.AugAssign) and type(node.op) in _BINOP:
        yield "arith", "augop"
    elif isinstance(node, ast.BoolOp):
        yield "bool", "boolop"
    elif isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.Not | ast.Invert):
        yield ("not" if isinstance(node.op, ast.Not) else "unary"), "unary"
    elif isinstance(node, ast.Constant) and _constant_variant(node.value) is not None:
        yield "constant", "const"
    elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
        if node.func.id == "abs" and len(node.args) == 1:
            yield "abs", "abs"
        elif node.func.id in _SWAP_CALLS:
            yield "minmax", "minmax"


def _apply(node: ast.AST, variant: str) -> ast.AST:
    """The mutated replacement of ``node`` (a fresh node; ``node`` is a copy and may be changed)."""
    if variant.startswith("cmp"):
        i, name = variant[3:].split(":")
        assert isinstance(node, ast.Compare)
        node.ops[int(i)] = getattr(ast, name)()
        return node
    if variant == "binop":
        assert isinstance(node, ast.BinOp)
        node.op = _BINOP[type(node.op)]()
        return node
    if variant == "augop":
        assert isinstance(node, ast.AugAssign)
        node.op = _BINOP[type(node.op)]()
        return node
    if variant == "boolop":
        assert isinstance(node, ast.BoolOp)
        node.op = ast.Or() if isinstance(node.op, ast.And) else ast.And()
        return node
    if variant == "unary":
        assert isinstance(node, ast.UnaryOp)
        return node.operand
    if variant == "const":
        assert isinstance(node, ast.Constant)
        return ast.Constant(_constant_variant(node.value))
    if variant == "abs":
        assert isinstance(node, ast.Call)
        return node.args[0]
    if variant == "minmax":
        assert isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
        node.func = ast.Name(_SWAP_CALLS[node.func.id], ast.Load())
        return node
    if variant == "delete":
        return ast.Pass()
    raise ValueError(variant)


def _parents(tree: ast.AST) -> dict[int, ast.AST]:
    return {id(child): node for node in ast.walk(tree) for child in ast.iter_child_nodes(node)}


def _replace(parent: ast.AST, old: ast.AST, new: ast.AST) -> None:
    for name, value in ast.iter_fields(parent):
        if value is old:
            setattr(parent, name, new)
            return
        if isinstance(value, list):
            for i, item in enumerate(value):
                if item is old:
                    value[i] = new
                    return
    raise ValueError("node not found in its parent")


def module_path(module: str, root: Path = ROOT) -> Path:
    """The source file of a dotted module name, under ``root``."""
    return root.joinpath(*module.split(".")).with_suffix(".py")


def generate(module: str, source: str) -> list[Mutant]:
    """Every mutant of ``source`` (the text of ``module``), in source order."""
    tree = ast.parse(source)
    excluded = _excluded_nodes(tree)
    quals = _qualnames(tree)
    parents = _parents(tree)
    nodes = list(ast.walk(tree))
    found: list[Mutant] = []
    for index, node in enumerate(nodes):
        if id(node) in excluded:
            continue
        qual = quals.get(id(node), "<module>")
        parent = parents.get(id(node))
        variants = list(_variants(node, parent))
        in_function = qual != "<module>" and not isinstance(node, ast.FunctionDef | ast.ClassDef)
        if (isinstance(node, _DELETABLE) and in_function and not isinstance(parent, ast.ClassDef)
                and not _local_assignment(node)):
            variants.append(("delete", "delete"))
        for op, variant in variants:
            context = _context(node, parent)
            if isinstance(context, str):
                before = context
                after = context.rsplit(_short(node), 1)[0] + _short(_apply(copy.deepcopy(node), variant))
            elif context is node:
                before, after = _short(node), _short(_apply(copy.deepcopy(node), variant))
            else:  # the expression the constant is in, with the constant changed
                before = _short(context)
                twin = copy.deepcopy(context)
                assert isinstance(node, ast.Constant)
                old = next(n for n in ast.walk(twin) if isinstance(n, ast.Constant)
                           and n.value == node.value and n.col_offset == node.col_offset
                           and n.lineno == node.lineno)
                if twin is old:
                    after = _short(_apply(old, variant))
                else:
                    _replace(_parents(twin)[id(old)], old, _apply(old, variant))
                    after = _short(twin)
            if op == "delete":
                after = "pass"
            found.append(Mutant(module, "", getattr(node, "lineno", 0), op, before, after,
                                index=index, variant=variant))
    # stable keys: function | operator | before -> after, numbered among identical ones
    seen: dict[str, int] = {}
    for m in sorted(found, key=lambda m: (m.line, m.index, m.variant)):
        qual = quals.get(id(nodes[m.index]), "<module>")
        base = f"{qual}|{m.operator}|{m.before} -> {m.after}"
        n = seen.get(base, 0)
        seen[base] = n + 1
        m.key = base if n == 0 else f"{base} #{n + 1}"
    return sorted(found, key=lambda m: (m.line, m.index, m.variant))


def mutate(source: str, mutant: Mutant) -> str:
    """The source text with ``mutant`` applied."""
    tree = ast.parse(source)
    nodes = list(ast.walk(tree))
    node = nodes[mutant.index]
    parent = _parents(tree).get(id(node))
    new = _apply(node, mutant.variant)
    if new is not node:
        assert parent is not None
        _replace(parent, node, new)
    ast.fix_missing_locations(tree)
    return ast.unparse(tree)


# ---------------------------------------------------------------------------- running

#: The runner: a server process that imports pytest and the third-party libraries once (never
#: sea_hil), then forks a child per mutant; the child serves the mutated file in place of the module
#: through an import hook and runs pytest.  Protocol on stdin/stdout: "path<TAB>timeout" ->
#: "exit code" or "timeout".
_SERVER = r"""
import importlib, importlib.abc, importlib.util, os, signal, sys, time
module, original = sys.argv[1:3]
args = sys.argv[3:]
sys.dont_write_bytecode = True
for name in ('numpy', 'scipy', 'scipy.linalg', 'cantools', 'can', 'yaml', 'jsonschema', 'e2e', 'mcap',
             'hypothesis', 'hypothesis.strategies'):
    try:
        importlib.import_module(name)
    except ImportError:
        pass
try:
    from hypothesis import settings
    settings.register_profile('mutation', database=None, derandomize=True, deadline=None)
    settings.load_profile('mutation')
except ImportError:
    pass
import pytest
assert not any(m == 'sea_hil' or m.startswith('sea_hil.') for m in sys.modules), 'sea_hil imported early'
out = sys.stdout
devnull = os.open(os.devnull, os.O_WRONLY)
for line in sys.stdin:
    mutated, timeout = line.rstrip('\n').split('\t')
    pid = os.fork()
    if pid == 0:
        class _Loader(importlib.abc.Loader):
            def create_module(self, spec): return None
            def exec_module(self, mod):
                with open(mutated, 'rb') as f: code = compile(f.read(), original, 'exec')
                exec(code, mod.__dict__)
        class _Finder(importlib.abc.MetaPathFinder):
            def find_spec(self, fullname, path, target=None):
                if fullname != module: return None
                return importlib.util.spec_from_file_location(fullname, original, loader=_Loader())
        sys.meta_path.insert(0, _Finder())
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        try:
            code = int(pytest.main(args))
        except BaseException:
            code = 99
        os._exit(code)
    deadline = time.monotonic() + float(timeout)
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            answer = str(os.waitstatus_to_exitcode(status))
            break
        if time.monotonic() > deadline:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            answer = 'timeout'
            break
        time.sleep(0.002)
    out.write(answer + '\n')
    out.flush()
"""


class Runner:
    """One server process for one source module and its tests (see :data:`_SERVER`)."""

    def __init__(self, module: str, original: Path, tests: list[str], cwd: Path = ROOT,
                 python: str = sys.executable) -> None:
        self.original = original
        env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1", "OPENBLAS_NUM_THREADS": "1",
               "OMP_NUM_THREADS": "1"}
        args = [python, "-c", _SERVER, module, str(original),
                "-x", "-q", "-p", "no:cacheprovider", "--no-header", "-W", "ignore", *tests]
        self.proc = subprocess.Popen(args, cwd=cwd, env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     text=True)
        self._dir = tempfile.TemporaryDirectory(prefix="sea-hil-mutant-")

    def run(self, source_text: str, timeout: float) -> tuple[str, float]:
        """Run the tests with ``source_text`` as the module: ('killed' | 'survived' | 'timeout', s)."""
        assert self.proc.stdin is not None and self.proc.stdout is not None
        path = Path(self._dir.name) / self.original.name
        path.write_text(source_text)
        start = time.monotonic()
        self.proc.stdin.write(f"{path}\t{timeout}\n")
        self.proc.stdin.flush()
        answer = self.proc.stdout.readline().strip()
        seconds = time.monotonic() - start
        if not answer:
            raise RuntimeError("the mutation server died")
        if answer == "timeout":
            return "timeout", seconds  # counted as killed: the tests did not pass
        return ("survived" if answer == "0" else "killed"), seconds

    def close(self) -> None:
        if self.proc.stdin is not None:
            self.proc.stdin.close()
        self.proc.wait(timeout=30)
        self._dir.cleanup()


def load_equivalent(path: Path = EQUIVALENT_FILE) -> dict[str, str]:
    """Mutant id -> reason, from the reviewed list."""
    if not path.exists():
        return {}
    import yaml

    data = yaml.safe_load(path.read_text()) or []
    return {str(entry["id"]): str(entry["reason"]) for entry in data}


@dataclass
class ModuleResult:
    name: str
    mutants: list[Mutant]
    seconds: float
    baseline: float

    def count(self, *statuses: str) -> int:
        return sum(m.status in statuses for m in self.mutants)

    @property
    def score(self) -> float:
        """Killed over the non-equivalent mutants (timeouts count as killed)."""
        live = len(self.mutants) - self.count("equivalent")
        return self.count("killed", "timeout") / live if live else 1.0


def run_module(name: str, target: Target, equivalent: dict[str, str], echo: bool = True,
               root: Path = ROOT, only: str | None = None) -> ModuleResult:
    """Generate and run every mutant of one module of :data:`MODULES`."""
    start = time.monotonic()
    tests = list(target.tests)
    done: list[Mutant] = []
    baseline = 0.0
    for module in target.modules:
        path = module_path(module, root)
        source = path.read_text()
        runner = Runner(module, path, tests, cwd=root)
        try:
            status, baseline = runner.run(source, timeout=600.0)
            if status != "survived":
                raise SystemExit(f"{name}: the targeted tests {tests} do not pass on the unmutated {path}")
            timeout = max(20.0, 6.0 * baseline)
            mutants = [m for m in generate(module, source) if not only or only in m.id]
            for i, m in enumerate(mutants):
                if m.id in equivalent:
                    m.status, m.reason = "equivalent", equivalent[m.id]
                else:
                    m.status, m.seconds = runner.run(mutate(source, m), timeout)
                done.append(m)
                if echo and m.status == "survived":
                    print(f"  [{i + 1}/{len(mutants)}] survived {m.id}  ({path.name}:{m.line})", flush=True)
        finally:
            runner.close()
    return ModuleResult(name, done, time.monotonic() - start, baseline)


def report(results: list[ModuleResult], equivalent: dict[str, str], out: Path, wall: float) -> str:
    """Write report.json and report.md into ``out``; return the markdown table."""
    out.mkdir(parents=True, exist_ok=True)
    rows = ["| module | mutants | killed | equivalent | survived | score | time |",
            "|---|---|---|---|---|---|---|"]
    for r in results:
        rows.append(f"| {r.name} | {len(r.mutants)} | {r.count('killed', 'timeout')} | "
                    f"{r.count('equivalent')} | {r.count('survived')} | {r.score:.0%} | {r.seconds:.0f} s |")
    used = {m.id for r in results for m in r.mutants}
    stale = sorted(k for k in equivalent if k not in used and any(
        k.startswith(f"{mod.rsplit('.', 1)[-1]}:") for r in results for mod in MODULES[r.name].modules))
    lines = ["# Mutation testing", "", *rows, "", f"Wall time {wall:.0f} s.", ""]
    survivors = [m for r in results for m in r.mutants if m.status == "survived"]
    if survivors:
        lines += ["## Survived", ""]
        lines += [f"- `{m.id}` ({m.module.replace('.', '/')}.py:{m.line})" for m in survivors]
        lines.append("")
    if stale:
        lines += ["## Stale entries of tools/mutation_equivalent.yaml (no such mutant)", ""]
        lines += [f"- `{k}`" for k in stale]
        lines.append("")
    (out / "report.md").write_text("\n".join(lines))
    data = {"wall_seconds": wall, "modules": [
        {"name": r.name, "mutants": len(r.mutants), "killed": r.count("killed", "timeout"),
         "equivalent": r.count("equivalent"), "survived": r.count("survived"), "score": r.score,
         "seconds": r.seconds, "baseline_seconds": r.baseline,
         "results": [{k: v for k, v in asdict(m).items() if k not in ("index", "variant")} | {"id": m.id}
                     for m in r.mutants]}
        for r in results], "stale_equivalent": stale}
    (out / "report.json").write_text(json.dumps(data, indent=1))
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--module", action="append", choices=sorted(MODULES),
                        help=f"a module to run (repeatable; default: {', '.join(DEFAULT)})")
    parser.add_argument("--all", action="store_true", help="every module, also release and release_bound")
    parser.add_argument("--only", help="run only the mutants whose id contains this text")
    parser.add_argument("--list", action="store_true", help="list the mutants, do not run them")
    parser.add_argument("--out", type=Path, default=ROOT / "runs" / "mutation", help="report folder")
    parser.add_argument("--equivalent-table", action="store_true",
                        help="print the equivalent mutants as a markdown list (for docs/testing.md)")
    args = parser.parse_args(argv)
    if args.equivalent_table:
        for key, reason in load_equivalent().items():
            print(f"- `{key}`: {reason}")
        return 0
    names = list(MODULES) if args.all else args.module or list(DEFAULT)
    equivalent = load_equivalent()
    if args.list:
        for name in names:
            for module in MODULES[name].modules:
                for m in generate(module, module_path(module).read_text()):
                    mark = "  [equivalent]" if m.id in equivalent else ""
                    print(f"{m.line:4d}  {m.id}{mark}")
        return 0
    start = time.monotonic()
    results = []
    for name in names:
        target = MODULES[name]
        print(f"{name}: {', '.join(target.modules)} against {' '.join(target.tests)}", flush=True)
        r = run_module(name, MODULES[name], equivalent, only=args.only)
        print(f"{name}: {len(r.mutants)} mutants, {r.count('killed', 'timeout')} killed, "
              f"{r.count('equivalent')} equivalent, {r.count('survived')} survived: score {r.score:.0%} "
              f"({r.seconds:.0f} s)", flush=True)
        results.append(r)
    table = report(results, equivalent, args.out, time.monotonic() - start)
    print(table)
    print(f"report: {args.out / 'report.md'}, {args.out / 'report.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
