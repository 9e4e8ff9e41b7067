"""``sea-hil export LOG OUT.{asc,blf,log,csv}``: the raw frames in python-can's file formats.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from sea_hil.log.export import export


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", type=Path, help="MCAP log")
    parser.add_argument("output", type=Path, help="output file: .asc, .blf, .log (can-utils) or .csv")


def run(args: argparse.Namespace) -> int:
    n = export(args.log, args.output)
    print(f"{args.output}: {n} frames")
    return 0
