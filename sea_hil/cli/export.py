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
                             "-- python-can's can.LogReader, Vector's tools, SavvyCAN and cantools read "
                             f"these -- or .csv, sea-hil's table for spreadsheets and pandas (columns "
                             f"{', '.join(CSV_COLUMNS)}; id and data in hex; not python-can's CSV layout, "
                             "which has no direction)")


def run(args: argparse.Namespace) -> int:
    n = export(args.log, args.output)
    note = (" (sea-hil's CSV table; for python-can's can.LogReader export .asc, .blf or .log)"
            if args.output.suffix.lower() == ".csv" else "")
    print(f"{args.output}: {n} frames{note}")
    return 0
