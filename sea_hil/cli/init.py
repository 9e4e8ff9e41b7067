"""``sea-hil init [DIR]``: copy the shipped configs and scenarios into a folder to edit them.

Then run with ``--config-dir DIR``.  Existing files are never overwritten (``--force`` to replace
them); the copies are the shipped defaults of this sea-hil version.
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from sea_hil.errors import ConfigError
from sea_hil.resources import config_dir

DEFAULT_DIR = Path("sea-hil-config")


def copy_configs(dest: Path, *, force: bool = False) -> list[Path]:
    """Copy every shipped config file into ``dest`` (keeping ``scenarios/``, ``profiles/``, ``foxglove/``)."""
    src = config_dir()
    if dest.exists() and not dest.is_dir():
        raise ConfigError(str(dest), "", "exists and is not a folder")
    files = sorted(p for p in src.rglob("*") if p.is_file() and p.suffix in (".yaml", ".json"))
    targets = [dest / p.relative_to(src) for p in files]
    clash = [t for t in targets if t.exists()]
    if clash and not force:
        raise ConfigError(str(dest), "", (
            f"already holds {len(clash)} of the files (e.g. {clash[0].relative_to(dest)}); "
            "nothing was copied. Pass --force to replace them, or choose another folder"))
    for p, t in zip(files, targets, strict=True):
        t.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(p, t)
    return targets


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dir", nargs="?", type=Path, default=DEFAULT_DIR,
                        help="folder to create (default: %(default)s)")
    parser.add_argument("--force", action="store_true", help="replace files that exist already")


def run(args: argparse.Namespace) -> int:
    written = copy_configs(args.dir, force=args.force)
    print(f"sea-hil init: {len(written)} files in {args.dir}/ (rig.yaml, controller.yaml, supervisor.yaml, "
          "scenarios/, profiles/, foxglove/)")
    print(f"  edit them, then run with: sea-hil run --config-dir {args.dir}")
    return 0
