"""Argument helpers every verb shares, in one place (as python-can's ``can/cli.py``)."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from sea_hil.config.laws import LAWS
from sea_hil.config.loading import load_config, profile_overrides
from sea_hil.config.model import Config
from sea_hil.errors import ConfigError
from sea_hil.host.bus import BusSpec
from sea_hil.log.live import LiveSettings, parse_endpoint
from sea_hil.resources import CONFIG_DIR


def _positive(text: str, unit: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number ({unit})") from None
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number of {unit} > 0")
    return value


def seconds(text: str) -> float:
    """argparse type: a finite duration > 0 s (``--duration 0``, ``nan``, ``inf`` are usage errors)."""
    return _positive(text, "seconds")


def hertz(text: str) -> float:
    """argparse type: a finite rate > 0 Hz (the config then checks its range)."""
    return _positive(text, "Hz")


def non_negative(text: str) -> float:
    """argparse type: a finite number >= 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(value) and value >= 0.0):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number >= 0")
    return value


def output_folder(path: Path, option: str) -> Path:
    """``path`` as a folder to write into (created); :class:`ConfigError` when it is a file."""
    if path.exists() and not path.is_dir():
        raise ConfigError(option, str(path), "is a file; give a folder to write into")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(option, str(path), f"cannot create the folder: {exc.strerror or exc}") from None
    return path


def output_file(path: Path, option: str) -> Path:
    """``path`` as a new file to write; :class:`ConfigError` when it is a folder or exists."""
    if path.is_dir():
        raise ConfigError(option, str(path), "is a folder; give a file name")
    if path.exists():
        raise ConfigError(option, str(path), "exists; nothing overwrites a log (choose another name)")
    if path.parent.exists() and not path.parent.is_dir():
        raise ConfigError(option, str(path), f"{path.parent} is a file, not a folder")
    return path


def add_config_args(parser: argparse.ArgumentParser) -> None:
    """``--config-dir``, repeatable ``--profile NAME`` and repeatable ``--set key.path=value``."""
    parser.add_argument("--config-dir", type=Path, default=CONFIG_DIR,
                        help="directory with rig.yaml, controller.yaml, supervisor.yaml "
                             "(default: %(default)s)")
    parser.add_argument("--profile", dest="profiles", action="append", default=[], metavar="NAME",
                        help="apply configs/profiles/NAME.yaml (or a path) before any --set, e.g. "
                             "--profile development-bus")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config value, e.g. --set rig.plant.friction.load_viscous=0")


def expand_profiles(args: argparse.Namespace) -> None:
    """Put the settings of every ``--profile`` in front of ``args.overrides`` (``--set`` wins).

    Called once after parsing, so every verb sees, reports and logs the values in force.
    """
    profiles = getattr(args, "profiles", None)
    if profiles:
        expanded = [o for name in profiles for o in profile_overrides(name, args.config_dir)]
        args.overrides = [*expanded, *args.overrides]


def add_scenario_arg(parser: argparse.ArgumentParser, default: str | None = None) -> None:
    """``--scenario NAME`` (configs/scenarios/NAME.yaml) or a path."""
    parser.add_argument("--scenario", default=default,
                        help="scenario name in configs/scenarios/ or a path to a scenario YAML")


def add_bus_arg(parser: argparse.ArgumentParser, help_text: str, required: bool = False) -> None:
    """``--bus INTERFACE:CHANNEL`` (split at the first colon) and repeatable ``--bus-option K=V``."""
    parser.add_argument("--bus", default=None, metavar="INTERFACE:CHANNEL", help=help_text, required=required)
    parser.add_argument("--bus-option", dest="bus_options", action="append", default=[], metavar="KEY=VALUE",
                        help="a further can.Bus keyword argument, e.g. port=43200 (udp_multicast: every "
                             "group on one port reaches every listener on that port; a bench of its own "
                             "needs its own port)")


def add_live_args(parser: argparse.ArgumentParser) -> None:
    """``--foxglove [HOST:]PORT`` and ``--foxglove-decimate N``: serve the log's topics live."""
    parser.add_argument("--foxglove", metavar="[HOST:]PORT", default=None,
                        help="serve the run live over the Foxglove WebSocket protocol (binds 127.0.0.1 "
                             "unless HOST is given; port 0 picks a free one); in Foxglove: Open connection "
                             "-> Foxglove WebSocket -> ws://127.0.0.1:PORT")
    parser.add_argument("--foxglove-decimate", type=int, default=1, metavar="N",
                        help="send every N-th per-cycle and frame message to the viewer (default 1; the "
                             "log file keeps all)")
    parser.add_argument("--foxglove-wait", type=non_negative, default=0.0, metavar="S",
                        help="wait up to S s for a viewer to subscribe before the run starts (default 0: "
                             "do not wait; a late viewer still gets the bring-up's /log and supervisor "
                             "messages)")
    parser.add_argument("--foxglove-no-pace", dest="foxglove_pace", action="store_false",
                        help="lockstep: do not slow the run to real time while a viewer watches")


def live_from_args(args: argparse.Namespace) -> LiveSettings | None:
    """The live-view settings of ``--foxglove`` (None without it)."""
    if args.foxglove is None:
        return None
    try:
        host, port = parse_endpoint(args.foxglove)
        return LiveSettings(port=port, host=host, decimate=args.foxglove_decimate,
                            wait=getattr(args, "foxglove_wait", 0.0),
                            pace=getattr(args, "foxglove_pace", True))
    except ValueError as exc:
        raise ConfigError("--foxglove", args.foxglove, str(exc)) from None


def announce_live(url: str) -> None:
    """Tell the user where the live view is."""
    print(f"Foxglove live view: {url} (Open connection -> Foxglove WebSocket)", file=sys.stderr, flush=True)


def parse_bus(text: str, options: Sequence[str] = ()) -> BusSpec:
    """``socketcan:vcan0`` -> BusSpec('socketcan', 'vcan0'); ``remote:ws://h:1/`` keeps the rest
    intact; ``options`` are ``KEY=VALUE`` strings (values read as YAML scalars: 43200 is an int)."""
    interface, sep, channel = text.partition(":")
    if not sep or not interface or not channel:
        raise ConfigError("--bus", text, "expected INTERFACE:CHANNEL, e.g. virtual:sea-hil or socketcan:can0")
    return BusSpec(interface, channel, parse_bus_options(options))


def parse_bus_options(options: Sequence[str]) -> dict[str, Any]:
    """``["port=43200"]`` -> ``{"port": 43200}``."""
    out: dict[str, Any] = {}
    for text in options:
        key, sep, raw = text.partition("=")
        if not sep or not key.strip():
            raise ConfigError("--bus-option", text, "expected KEY=VALUE, e.g. port=43200")
        try:
            out[key.strip()] = yaml.safe_load(raw) if raw.strip() else ""
        except yaml.YAMLError as exc:
            raise ConfigError("--bus-option", text, f"invalid value: {exc}") from None
    return out


#: ``--safety NAME`` of run and check-config: the laws by name (the API's ``modulation=``)
SAFETY_OVERRIDES = LAWS


def overrides_from_args(args: argparse.Namespace) -> list[str]:
    """``--rate`` and ``--safety`` as config overrides (applied after ``--set``)."""
    extra = list(args.overrides)
    if getattr(args, "rate", None) is not None:
        extra.append(f"rig.control_rate={args.rate}")
    if getattr(args, "safety", None):
        extra += SAFETY_OVERRIDES[args.safety]
    return extra


def config_from_args(args: argparse.Namespace) -> Config:
    """Load the configs named by ``--config-dir`` / ``--set``."""
    return load_config(args.config_dir, args.overrides)
