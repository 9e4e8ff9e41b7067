"""The ``sea-hil`` command line: a thin dispatcher to one module per verb.

Each verb's module (``sea_hil/cli/<verb>.py``, as cantools' ``subparsers/``) provides
``configure_parser(parser)`` and ``run(args) -> int``; it is imported only when its verb runs,
so a broken optional dependency of one verb never breaks the others.  Errors map to the
documented exit codes here, in one place (:data:`EXIT_CODES`): a verb raises, :func:`main`
prints one line naming what went wrong (the traceback only with ``--debug``) and exits.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import traceback
from collections.abc import Sequence

from sea_hil import __version__
from sea_hil.errors import BringupError, BusError, ConfigError, LogError, ProtocolError, RigError, SeaHilError

#: verb -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "experiment": ("sea_hil.cli.experiment", "the paper's Sec. IV experiment (paper) or the release envelope "
                   "(envelope), with a report"),
    "run": ("sea_hil.cli.run", "run a scenario with the safety controller and supervisor"),
    "sim": ("sea_hil.cli.sim", "run the virtual rig alone on a CAN bus"),
    "init": ("sea_hil.cli.init", "copy the default configs and scenarios into a folder for editing"),
    "check-config": ("sea_hil.cli.check_config",
                     "validate the configs and print the closed-loop stability margin"),
    "frames": ("sea_hil.cli.frames", "print one control cycle of protocol frames, byte by byte"),
    "dbc": ("sea_hil.cli.dbc", "print (or copy with -o) the rig protocol's DBC file"),
    "inspect": ("sea_hil.cli.inspect", "summarise an MCAP log and check it is complete"),
    "recover": ("sea_hil.cli.recover", "rebuild a valid MCAP from a crashed run's .mcap.part"),
    "plot": ("sea_hil.cli.plot", "plot a log like the paper's Figs. 6-10"),
    "export": ("sea_hil.cli.export", "export the raw CAN frames to .asc/.blf/.log/.csv"),
    "replay": ("sea_hil.cli.replay", "replay a log's rig-side frames onto a bus"),
}

EXIT_OK = 0  #: normal end (or a stop by a fault the scenario injects on purpose)
EXIT_SAFETY_STOP = 1  #: the supervisor stopped the run (or a check failed: inspect, experiment)
EXIT_USAGE = 2  #: bad command line, config, scenario or log file
EXIT_BRINGUP = 3  #: the rig or the bus could not be brought up
EXIT_INTERRUPTED = 130  #: interrupted before a run started (a run stopped by a signal: 128 + signal)
EXIT_BROKEN_PIPE = 141  #: stdout closed by its reader (128 + SIGPIPE, as a shell tool killed by it)

#: error kind -> (exit code, what the one-line message calls it)
EXIT_CODES: dict[type[SeaHilError], tuple[int, str]] = {
    ConfigError: (EXIT_USAGE, "configuration error"),
    LogError: (EXIT_USAGE, "log error"),
    ProtocolError: (EXIT_USAGE, "protocol error"),
    BusError: (EXIT_BRINGUP, "bus error"),
    BringupError: (EXIT_BRINGUP, "bring-up failed"),
    RigError: (EXIT_SAFETY_STOP, "virtual rig error"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sea-hil",
        description="Energy-based safety for series-elastic actuator rigs on CAN.")
    parser.add_argument("--version", action="version", version=f"sea-hil {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_module, help_text) in COMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    return parser


def exit_code_for(exc: SeaHilError) -> tuple[int, str]:
    """The documented exit code of an error, and what to call it."""
    for kind in type(exc).__mro__:
        if kind in EXIT_CODES:
            return EXIT_CODES[kind]
    return EXIT_SAFETY_STOP, "error"


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    top = build_parser()
    if not argv or argv[0] not in COMMANDS:
        top.parse_args(argv or ["--help"])
        return EXIT_USAGE
    name, rest = argv[0], argv[1:]
    module_name, help_text = COMMANDS[name]
    module = importlib.import_module(module_name)
    parser = argparse.ArgumentParser(prog=f"sea-hil {name}", description=help_text)
    parser.add_argument("--debug", action="store_true", help="print the traceback of an error")
    module.configure_parser(parser)
    args = parser.parse_args(rest)
    try:
        if getattr(args, "profiles", None):
            from sea_hil.cli.common import expand_profiles

            expand_profiles(args)
        return int(module.run(args) or 0)
    except SeaHilError as exc:
        if args.debug:
            traceback.print_exc()
        code, what = exit_code_for(exc)
        print(f"sea-hil {name}: {what}: {exc}", file=sys.stderr)
        return code
    except KeyboardInterrupt:
        print(f"sea-hil {name}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # the reader of stdout went away (`| head`): stop quietly
        from sea_hil.cli.terminal import silence_stdout

        silence_stdout()
        return EXIT_BROKEN_PIPE


if __name__ == "__main__":
    sys.exit(main())
