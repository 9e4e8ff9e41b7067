"""The package: every subpackage ships, data files have one source, ``sea-hil init`` copies them.

The wheel itself is built, installed outside the checkout and run by ``.ci/run``
(``tools/check_wheel.sh``); these tests pin what that relies on.
"""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from sea_hil import resources
from sea_hil.cli import main
from sea_hil.cli.init import copy_configs
from sea_hil.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]


def _pyproject() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))


def test_every_subpackage_is_listed_for_the_wheel() -> None:
    listed = set(_pyproject()["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "sea_hil").rglob("*.py")}
    assert found <= listed, f"add to pyproject.toml [tool.setuptools] packages: {sorted(found - listed)}"


def test_each_data_file_has_one_source_in_the_checkout() -> None:
    # the wheel maps configs/ and firmware_protocol/ into sea_hil/_data: no copy lives in the tree
    assert not (ROOT / "sea_hil" / "_data").exists()
    tracked = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True,
                             check=True).stdout.split()
    for name in ("sea_rig.dbc", "rig.yaml", "controller.yaml", "supervisor.yaml", "sea-hil.json"):
        copies = [t for t in tracked if Path(t).name == name]
        assert len(copies) == 1, (name, copies)
    mapping = _pyproject()["tool"]["setuptools"]["package-dir"]
    assert mapping == {"sea_hil._data.configs": "configs", "sea_hil._data.firmware": "firmware_protocol"}


def test_resources_are_the_checkouts_top_level_files() -> None:
    assert resources.config_dir() == ROOT / "configs"
    assert resources.dbc_path() == ROOT / "firmware_protocol" / "sea_rig.dbc"
    assert resources.layout_path() == ROOT / "configs" / "foxglove" / "sea-hil.json"
    assert resources.dbc_path().is_file() and resources.layout_path().is_file()


def test_init_copies_every_config_and_refuses_to_overwrite(tmp_path: Path, capsys) -> None:
    dest = tmp_path / "mine"
    assert main(["init", str(dest)]) == 0
    src = resources.config_dir()
    shipped = sorted(p.relative_to(src) for p in src.rglob("*") if p.is_file())
    copied = sorted(p.relative_to(dest) for p in dest.rglob("*") if p.is_file())
    assert copied == shipped and Path("scenarios/free-release.yaml") in copied
    assert all((dest / p).read_bytes() == (src / p).read_bytes() for p in shipped)
    (dest / "rig.yaml").write_text("# edited\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="already holds"):
        copy_configs(dest)
    assert (dest / "rig.yaml").read_text(encoding="utf-8") == "# edited\n"  # nothing overwritten
    assert main(["init", str(dest)]) == 2 and "--force" in capsys.readouterr().err
    copy_configs(dest, force=True)
    assert (dest / "rig.yaml").read_bytes() == (src / "rig.yaml").read_bytes()


def test_a_run_works_from_an_initialised_folder(tmp_path: Path) -> None:
    dest = tmp_path / "cfg"
    copy_configs(dest)
    proc = subprocess.run([sys.executable, "-m", "sea_hil", "run", "--config-dir", str(dest),
                           "--scenario", "free-release", "--duration", "0.5", "--no-log", "--quiet"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
