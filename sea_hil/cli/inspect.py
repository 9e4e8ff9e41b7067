"""``sea-hil inspect LOG``: what happened in a run, why it stopped, and whether the log is complete.

Exit code 0 if the log is complete, 1 if it is not, 2 if the file cannot be read at all.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict
from pathlib import Path

from sea_hil.cli.terminal import print_out
from sea_hil.log.inspect import analyse, format_report


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", type=Path, help="MCAP log (.mcap, or a crashed run's .mcap.part)")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")


def run(args: argparse.Namespace) -> int:
    rep = analyse(args.log)  # LogError: exit 2
    # a reader that stops early (`| head`) does not change the verdict: same exit code
    print_out(json.dumps(asdict(rep), indent=2, default=str) if args.json else format_report(rep))
    return 0 if rep.complete else 1
