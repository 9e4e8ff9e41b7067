"""``sea-hil plot LOG -o DIR``: figures like the paper's Figs. 6-10 from a log.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from sea_hil.cli.common import output_folder
from sea_hil.log.plot import plot_log


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", type=Path, help="MCAP log")
    parser.add_argument("-o", "--output", type=Path, default=Path("."),
                        help="output directory, created if needed (default: the current folder)")


def run(args: argparse.Namespace) -> int:
    if args.output.exists() and not args.output.is_dir():
        output_folder(args.output, "-o")  # the error: a file, not a folder
    # the log is read (and refused if bad) before the output folder exists
    paths = plot_log(args.log, args.output)
    for p in paths:
        print(p)
    return 0
