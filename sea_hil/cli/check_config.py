"""``sea-hil check-config``: validate the configs and print the closed-loop stability margin."""

from __future__ import annotations

import argparse

from sea_hil.cli.common import add_config_args, config_from_args
from sea_hil.control.stability import analyse, check_stability, describe_mode


def configure_parser(parser: argparse.ArgumentParser) -> None:
    add_config_args(parser)
    parser.add_argument("--all-modes", action="store_true",
                        help="print every eigenvalue, not only the slowest 6")


def run(args: argparse.Namespace) -> int:
    config = config_from_args(args)  # ConfigError -> exit 2 in cli.main
    report = analyse(config)
    print(f"control rate {report.rate:g} Hz, stability_decay_rate "
          f"{config.controller.stability_decay_rate:g} 1/s: margin {report.margin:.4f} "
          f"(spectral radius must be < {1.0 - report.margin:.4f})")
    print(f"delays: estimator {report.estimator_delay * 1e3:.2f} ms, "
          f"transport {report.transport_delay * 1e3:.2f} ms "
          f"(+ zero-order hold), current loop lag {report.current_lag * 1e3:.2f} ms")
    for p in report.points:
        verdict = "ok" if p.ok else "UNSTABLE"
        print(f"\n[{p.name}] K = {p.K:.4g} Nm/rad, D = {p.D:.4g} Nm s/rad: spectral radius {p.radius:.4f}, "
              f"loop modes {p.loop_radius:.4f}, margin {1.0 - p.loop_radius:+.4f} -> {verdict}")
        for m in p.modes if args.all_modes else p.modes[:6]:
            print(f"    {describe_mode(m)}")
    check_stability(config)  # raises ConfigError (exit 2) for an enforced unstable point
    print("\nconfiguration accepted")
    return 0
