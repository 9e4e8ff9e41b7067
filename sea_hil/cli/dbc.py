"""``sea-hil dbc [-o FILE]``: the rig protocol's DBC, for ``cantools decode``, SavvyCAN or a vendor
tool (an installed sea-hil carries it inside the package; this prints or copies that one file)."""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

from sea_hil.cli.common import output_file
from sea_hil.resources import dbc_path


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("-o", "--output", type=Path, default=None,
                        help="write the DBC to this new file (default: print it to stdout), e.g. "
                             "`sea-hil dbc -o sea_rig.dbc` then `candump -L can0 | cantools decode "
                             "sea_rig.dbc`")


def run(args: argparse.Namespace) -> int:
    src = dbc_path()
    if args.output is None:
        sys.stdout.write(src.read_text(encoding="utf-8"))
        return 0
    dst = output_file(args.output, "--output")
    dst.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src, dst)
    print(f"{dst}: the rig protocol's DBC ({src.name})", file=sys.stderr)
    return 0
