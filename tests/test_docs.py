"""The documentation that is generated or quoted from the sources is current."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_configuration_reference_is_current():
    result = subprocess.run([sys.executable, str(ROOT / "tools" / "gen_config_reference.py"), "--check"],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr


def test_readme_states_the_two_setup_commands_that_ci_runs():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert "make run" in readme and "make test" in readme
    assert "make test" in ci and "make run" in ci


def test_architecture_names_every_module_and_only_modules_that_exist():
    text = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    package = ROOT / "sea_hil"
    for path in sorted(package.rglob("*.py")):
        if path.name in ("__init__.py", "__main__.py"):
            continue
        assert path.stem in text, f"docs/architecture.md does not mention {path.relative_to(ROOT)}"
    for sub in sorted(p for p in package.iterdir() if p.is_dir() and (p / "__init__.py").exists()):
        assert f"{sub.name}/" in text, f"docs/architecture.md does not mention package {sub.name}/"
    import re

    for name in set(re.findall(r"\b([a-z_]+)\.py\b", text)):
        assert list(package.rglob(f"{name}.py")), f"docs/architecture.md names {name}.py: no such module"


def test_layers_drawn_in_the_architecture_are_the_enforced_contract():
    import tomllib

    text = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    layers = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"][0]
    drawn = text.split("Layers (")[1].split("```")[1].replace("\n", " ")
    names = [layer.replace("sea_hil.", "").replace(" ", "") for layer in layers["layers"]]
    assert [n.strip() for n in drawn.replace(" ", "").split(">")] == names
