"""``sea-hil check-config``: validate the configs, print the closed-loop stability margin at every
operating point and the impedance the loop really renders on the load."""

from __future__ import annotations

import argparse
import math

from sea_hil.cli.common import SAFETY_OVERRIDES, add_config_args, config_from_args, hertz, overrides_from_args
from sea_hil.cli.terminal import wrapped_printer
from sea_hil.config.model import Config
from sea_hil.control.impedance import nominal_damping
from sea_hil.control.release import hold_torque_cap, release_feasibility
from sea_hil.control.stability import StabilityReport, analyse, check_stability, describe_mode

#: the rendered impedance should be within this share of the commanded natural frequency ...
RENDERED_FREQUENCY_TOLERANCE = 0.2
#: ... with a damping ratio in this range
RENDERED_DAMPING_RANGE = (0.7, 1.3)


def configure_parser(parser: argparse.ArgumentParser) -> None:
    add_config_args(parser)
    parser.add_argument("--rate", type=hertz, help="control rate in Hz (overrides rig.control_rate, as run)")
    parser.add_argument("--safety", choices=sorted(SAFETY_OVERRIDES), default=None,
                        help="the law to check, as `sea-hil run --safety` (on, off, release-aware, "
                             "dissipative)")
    parser.add_argument("--all-modes", action="store_true",
                        help="print every eigenvalue, not only the slowest 6")


def commanded_impedance(config: Config) -> tuple[float, float]:
    """(natural frequency Hz, damping ratio) of the nominal impedance K, D_bar on the load M."""
    imp = config.controller.impedance
    M = config.rig.plant.load_inertia
    K = config.K_nominal
    D = nominal_damping(K, M, imp.damping_ratio)
    w = math.sqrt(K / M)
    return w / (2.0 * math.pi), D / (2.0 * math.sqrt(K * M)) if K > 0 else 1.0


def rendered_verdict(config: Config, report: StabilityReport) -> tuple[str, bool]:
    """One line comparing the rendered with the commanded impedance, and whether it is close."""
    f_c, z_c = commanded_impedance(config)
    f_r, z_r = report.rendered_impedance()
    off = (f_r - f_c) / f_c if f_c > 0 else math.nan
    lo, hi = RENDERED_DAMPING_RANGE
    close = abs(off) <= RENDERED_FREQUENCY_TOLERANCE and lo <= z_r <= hi
    text = (f"rendered impedance on the load (nominal point): f_n {f_r:.2f} Hz, zeta {z_r:.2f}; "
            f"commanded {f_c:.2f} Hz, zeta {z_c:.2f} ({off:+.0%} in frequency)")
    return text, close


def run(args: argparse.Namespace) -> int:
    args.overrides = overrides_from_args(args)
    config = config_from_args(args)  # ConfigError -> exit 2 in cli.main
    say = wrapped_printer()
    report = analyse(config)
    say(f"control rate {report.rate:g} Hz, stability_decay_rate "
        f"{config.controller.stability_decay_rate:g} 1/s: margin {report.margin:.4f} (every loop mode "
        f"|lambda| < {1.0 - report.margin:.4f}, damping ratio >= {report.min_damping:g})")
    say(f"delays: estimator {report.estimator_delay * 1e3:.2f} ms, command latency 0 to "
        f"{report.transport_delay * 1e3:.2f} ms (rig.bus.command_latency; + zero-order hold), current "
        f"loop lag {report.current_lag * 1e3:.2f} ms")
    text, close = rendered_verdict(config, report)
    say(text)
    if not close:
        lo, hi = RENDERED_DAMPING_RANGE
        say(f"WARNING: the loop does not render the commanded impedance (wanted within "
            f"{RENDERED_FREQUENCY_TOLERANCE:.0%} and zeta in [{lo:g}, {hi:g}]): e.g. "
            "torque_loop.load_acceleration 'neglected' drops -D q_dd from the rate term (eq. 9)")
    for p in report.points:
        verdict = "ok" if p.ok else "UNSTABLE"
        print()
        say(f"[{p.name}] K = {p.K:.4g} Nm/rad, D = {p.D:.4g} Nm s/rad, worst at latency "
            f"{p.latency * 1e3:.2f} ms: spectral radius {p.radius:.4f}, loop modes {p.loop_radius:.4f} "
            f"(margin {1.0 - p.loop_radius:+.4f}), least loop damping {p.loop_damping:.3f} -> {verdict}")
        for m in p.modes if args.all_modes else p.modes[:6]:
            say(f"    {describe_mode(m)}")
    check_stability(config)  # raises ConfigError (exit 2) for an enforced unstable point
    print()
    for line in release_lines(config):
        say(line)
    print()
    say("configuration accepted")
    return 0


def release_lines(config: Config) -> list[str]:
    """What the configured limits can do at an unexpected release, against the physical bound."""
    f = release_feasibility(config)
    safety = config.controller.safety
    lines = [f"unexpected release (physical bound, sea_hil.safety.release_bound): with the amplifier's "
             f"full torque after the quickest reaction ({f.delay * 1e3:.1f} ms: the next sample + the "
             f"command latency) a hold of at most {f.feasible_hold:.3f} Nm can be released within "
             f"P_max = {f.power_max:g} W"]
    law = safety.modulation.value
    if safety.modulation.name == "RELEASE_AWARE":
        cap = hold_torque_cap(config)
        lines.append(f"modulation {law}: hold-torque cap {cap.torque:.3f} Nm, the largest hold releasable "
                     "within P_max when the release is seen only once the load has moved (the reflex "
                     f"reacts {cap.delay * 1e3:.1f} ms after it; the bound at the cap: "
                     f"{cap.bound_at_cap:.3f} W), below the {f.feasible_hold:.3f} Nm of a reaction at the "
                     "next sample")
    elif math.isinf(f.law_hold):
        lines.append(f"modulation {law}: the hold torque is not limited (K_nominal x deflection)")
    else:
        lines.append(f"modulation {law}: the law holds up to {f.law_hold:.3f} Nm (sqrt(2 E_max K_nominal), "
                     f"at the energy limit's switching deflection); releasing that peaks at "
                     f"{f.law_bound:.3f} W or more, whatever the torque loop")
    if f.infeasible_hold:
        lines.append(f"WARNING: P_max = {f.power_max:g} W cannot be met by any law at holds above "
                     f"{f.feasible_hold:.3f} Nm, and this law holds up to {f.law_hold:.3f} Nm "
                     f"({f.law_bound:.3f} W at least): use modulation release_aware, or a P_max of "
                     f"{f.law_bound:.2f} W or more")
    return lines
