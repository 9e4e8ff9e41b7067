"""Write the README's sample output of ``make run RUN_ARGS=--short`` from a real run.

The block between ``<!-- sample:start -->`` and ``<!-- sample:end -->`` in README.md is what
``sea-hil experiment paper --short --quiet`` prints up to its list of files (the claims and their
figures; lockstep, so the same on every machine).  ``tests/test_experiment.py`` compares it with
the run it makes anyway, so the README cannot drift from what a user sees::

    python tools/readme_sample.py          # rewrite the block (about 20-30 s)
"""

from __future__ import annotations

import contextlib
import io
import re
import sys
import tempfile
from pathlib import Path

README = Path(__file__).resolve().parent.parent / "README.md"
START, END = "<!-- sample:start -->", "<!-- sample:end -->"


def sample_lines(printed: str) -> list[str]:
    """The claims part of the experiment's output: from its "done." line to the first blank line
    after the claims (the file list after it names paths that differ per run)."""
    lines = printed.splitlines()
    start = next(i for i, line in enumerate(lines) if "sea-hil experiment paper: done." in line)
    end = next((i for i in range(start, len(lines)) if not lines[i].strip()), len(lines))
    return lines[start:end]


def readme_sample(readme: str = "") -> list[str]:
    """The lines of the README's sample block (inside its code fence)."""
    text = readme or README.read_text(encoding="utf-8")
    match = re.search(re.escape(START) + r"\n```\n(.*?)```\n" + re.escape(END), text, re.S)
    if match is None:
        raise SystemExit(f"{README}: no {START} ... {END} block with a code fence")
    return match.group(1).splitlines()


def main() -> int:
    from sea_hil.cli import main as cli

    with tempfile.TemporaryDirectory() as tmp:
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            code = cli(["experiment", "paper", "--short", "--quiet", "--out", str(Path(tmp) / "paper")])
    if code != 0:
        print(out.getvalue(), file=sys.stderr)
        return code
    block = "\n".join(sample_lines(out.getvalue()))
    text = README.read_text(encoding="utf-8")
    readme_sample(text)  # the markers are there
    new = re.sub(re.escape(START) + r"\n```\n.*?```\n" + re.escape(END),
                 lambda _m: f"{START}\n```\n{block}\n```\n{END}", text, flags=re.S)
    README.write_text(new, encoding="utf-8")
    print(f"{README}: sample output rewritten ({len(block.splitlines())} lines)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
