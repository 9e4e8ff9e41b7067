"""The ``sea-hil`` command line: a thin dispatcher to each verb's module.

Each verb lives in its own module, which provides ``configure_parser(parser)`` and
``run(args) -> int``; modules are imported only when their verb runs, so a broken
optional dependency of one verb never breaks the others.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from pathlib import Path

from sea_hil import __version__
from sea_hil.config import CONFIG_DIR, Config, ConfigError, load_config
from sea_hil.foxglove_live import LiveSettings, parse_endpoint

#: verb -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "experiment": ("sea_hil.experiment", "reproduce the paper's Sec. IV experiment and write a report"),
    "run": ("sea_hil.run", "run a scenario with the safety controller and supervisor"),
    "sim": ("sea_hil.sim_cli", "run the virtual rig alone on a CAN bus"),
    "check-config": ("sea_hil.check_config",
                     "validate the configs and print the closed-loop stability margin"),
    "frames": ("sea_hil.frames", "print one control cycle of protocol frames, byte by byte"),
    "inspect": ("sea_hil.logtools.inspect", "summarise an MCAP log and check it is complete"),
    "recover": ("sea_hil.logtools.recover", "rebuild a valid MCAP from a crashed run's .mcap.part"),
    "plot": ("sea_hil.logtools.plot", "plot a log like the paper's Figs. 6-10"),
    "export": ("sea_hil.logtools.export", "export the raw CAN frames to .asc/.blf/.log/.csv"),
    "replay": ("sea_hil.logtools.replay", "replay a log's rig-side frames onto a bus"),
}


def add_config_args(parser: argparse.ArgumentParser) -> None:
    """``--config-dir`` and repeatable ``--set key.path=value``."""
    parser.add_argument("--config-dir", type=Path, default=CONFIG_DIR,
                        help="directory with rig.yaml, controller.yaml, supervisor.yaml "
                             "(default: %(default)s)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config value, e.g. --set rig.plant.friction.load_viscous=0")


def add_scenario_arg(parser: argparse.ArgumentParser, default: str | None = None) -> None:
    """``--scenario NAME`` (configs/scenarios/NAME.yaml) or a path."""
    parser.add_argument("--scenario", default=default,
                        help="scenario name in configs/scenarios/ or a path to a scenario YAML")


def add_bus_arg(parser: argparse.ArgumentParser, help_text: str) -> None:
    """``--bus INTERFACE:CHANNEL`` (split at the first colon)."""
    parser.add_argument("--bus", default=None, metavar="INTERFACE:CHANNEL", help=help_text)


def add_live_args(parser: argparse.ArgumentParser) -> None:
    """``--foxglove [HOST:]PORT`` and ``--foxglove-decimate N``: serve the log's topics live."""
    parser.add_argument("--foxglove", metavar="[HOST:]PORT", default=None,
                        help="serve the run live over the Foxglove WebSocket protocol (binds 127.0.0.1 "
                             "unless HOST is given; port 0 picks a free one); in Foxglove: Open connection "
                             "-> Foxglove WebSocket -> ws://127.0.0.1:PORT")
    parser.add_argument("--foxglove-decimate", type=int, default=1, metavar="N",
                        help="send every N-th per-cycle and frame message to the viewer (default 1; the "
                             "log file keeps all)")


def live_from_args(args: argparse.Namespace) -> LiveSettings | None:
    """The live-view settings of ``--foxglove`` (None without it)."""
    if args.foxglove is None:
        return None
    try:
        host, port = parse_endpoint(args.foxglove)
        return LiveSettings(port=port, host=host, decimate=args.foxglove_decimate)
    except ValueError as exc:
        raise ConfigError("--foxglove", args.foxglove, str(exc)) from None


def announce_live(url: str) -> None:
    """Tell the user where the live view is."""
    print(f"Foxglove live view: {url} (Open connection -> Foxglove WebSocket)", file=sys.stderr, flush=True)


def parse_bus(text: str) -> tuple[str, str]:
    """``socketcan:vcan0`` -> ('socketcan', 'vcan0'); ``remote:ws://h:1/`` keeps the rest intact."""
    interface, sep, channel = text.partition(":")
    if not sep or not interface or not channel:
        raise ConfigError("--bus", text, "expected INTERFACE:CHANNEL, e.g. virtual:sea-hil or socketcan:can0")
    return interface, channel


def config_from_args(args: argparse.Namespace) -> Config:
    """Load the configs named by ``--config-dir`` / ``--set``."""
    return load_config(args.config_dir, args.overrides)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sea-hil",
        description="Energy-based safety for series-elastic actuator rigs on CAN.")
    parser.add_argument("--version", action="version", version=f"sea-hil {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_module, help_text) in COMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    top = build_parser()
    if not argv or argv[0] not in COMMANDS:
        top.parse_args(argv or ["--help"])
        return 2
    name, rest = argv[0], argv[1:]
    module_name, help_text = COMMANDS[name]
    module = importlib.import_module(module_name)
    parser = argparse.ArgumentParser(prog=f"sea-hil {name}", description=help_text)
    module.configure_parser(parser)
    args = parser.parse_args(rest)
    try:
        return int(module.run(args) or 0)
    except ConfigError as exc:
        print(f"sea-hil {name}: configuration error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"sea-hil {name}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
