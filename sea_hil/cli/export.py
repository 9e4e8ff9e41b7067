"""``sea-hil export LOG OUT.{asc,blf,log,csv}``: the raw frames for CAN tools (:mod:`sea_hil.log.export`).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from sea_hil.log.export import CSV_COLUMNS, export


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", type=Path, help="MCAP log")
    parser.add_argument("output", type=Path,
                        help="output file (never the input): .asc (Vector), .blf (Vector), .log (can-utils) "
                             f"or .csv (columns {', '.join(CSV_COLUMNS)}; id and data in hex)")


def run(args: argparse.Namespace) -> int:
    n = export(args.log, args.output)
    print(f"{args.output}: {n} frames")
    return 0
