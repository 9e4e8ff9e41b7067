"""``sea-hil recover LOG.mcap.part [-o OUT.mcap]``: rebuild a valid MCAP after a crash.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from sea_hil.log.recover import recover


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", type=Path, help="crashed run's .mcap.part (or any MCAP)")
    parser.add_argument("-o", "--output", type=Path, default=None,
                        help="output .mcap (default: the input name without .part)")
    parser.add_argument("--force", action="store_true", help="overwrite an existing output")


def run(args: argparse.Namespace) -> int:
    r = recover(args.log, args.output, force=args.force)
    state = "complete file" if r.source_complete else f"stopped at: {r.stopped_at or 'end of file'}"
    print(f"{r.output}: {r.messages} messages from {r.chunks} chunks ({state})")
    return 0
