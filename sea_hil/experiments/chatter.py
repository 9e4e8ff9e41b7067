"""How much the motor torque chatters: the high-frequency part of the true applied motor torque.

Measured on the virtual rig's ground truth (``/sim/truth``, one sample per control period) of a
lockstep run of a scenario (the paper's ``paper-pull-release`` by default) on the reference, no
policy, as the paper experiment runs it.  Figures (:class:`Chatter`), SI:

* ``hf_rms`` (Nm): the RMS of ``tau_m`` minus its :data:`AVERAGE_WINDOW` (50 ms) centred moving
  average: what is heard and felt on the bench, the solid band in a torque plot;
* ``quiet_hf_rms`` (Nm): the same outside the first :data:`RELEASE_ALLOWANCE` (50 ms) after each
  release of the hand, where the reflex and the modulation move the full torque by design;
* ``tau_rms`` (Nm): the RMS of the spring torque, the torque the actuator transmits;
* ``total_variation`` (Nm/s): ``sum |tau_m[n] - tau_m[n-1]|`` over the run's duration;
* ``reversals`` (-): of the torque steps, the share whose sign is opposite to the step before;
* ``peak_current`` (A) and ``saturated`` (s): the time at the current limit outside the first
  :data:`RELEASE_ALLOWANCE` after a release.

:func:`quantisation_floor`: the same figures of what the encoders' quantisation alone makes of the
motor torque along the run's true trajectory: the torque loop's position terms (``(kp + s) tau* -
kp tau`` with ``tau* = K (q* - q)``, ``tau = k (theta - q)``, at the nominal impedance) on the
rounding errors of the two encoders (the counts the true angles give, plus
``rig.encoders.noise_counts`` of noise).  No rate estimate, however good, takes the loop below it;
the rate estimates add to it.
"""

from __future__ import annotations

import math
import random
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sea_hil.config.model import Config
from sea_hil.config.scenario import Scenario
from sea_hil.protocol.units import EncoderScale
from sea_hil.rig.plant import Truth

#: s, the moving average whose residual is the high-frequency part
AVERAGE_WINDOW = 0.05
#: s after a release during which the current may sit at its limit and the torque move at will
RELEASE_ALLOWANCE = 0.05


@dataclass(frozen=True, slots=True)
class Chatter:
    """The figures of one torque series (module docstring), SI units."""

    hf_rms: float  # Nm
    quiet_hf_rms: float  # Nm, outside RELEASE_ALLOWANCE after each release
    tau_rms: float  # Nm
    total_variation: float  # Nm/s
    reversals: float  # share of torque steps, 0..1
    peak_current: float  # A
    saturated: float  # s at the current limit outside RELEASE_ALLOWANCE after a release


@dataclass(frozen=True, slots=True)
class Measurement:
    """A run's figures, the quantisation floor along its trajectory, and how it ended."""

    run: Chatter
    floor: Chatter
    ended: str  # END_OF_RUN when it ran to its end, else the stop's reason


def high_frequency(x: np.ndarray, samples: int) -> np.ndarray:
    """``x`` minus its centred moving average over ``samples`` (odd; the ends: the samples there)."""
    half = samples // 2
    padded = np.concatenate([np.full(half, x[0]), x, np.full(half, x[-1])])
    kernel = np.ones(2 * half + 1) / (2 * half + 1)
    return x - np.convolve(padded, kernel, mode="valid")


def figures(t: np.ndarray, tau_m: np.ndarray, tau: np.ndarray, current: np.ndarray, config: Config,
            releases: Sequence[float]) -> Chatter:
    """:class:`Chatter` of series sampled once per control period (s, Nm, Nm, A)."""
    h = config.rig.period
    samples = max(1, round(AVERAGE_WINDOW / h)) | 1
    hf = high_frequency(tau_m, samples)
    steps = np.diff(tau_m)
    moving = steps[np.abs(steps) > 1e-12]
    reversals = float(np.mean(moving[1:] * moving[:-1] < 0.0)) if moving.size > 1 else 0.0
    near_release = np.zeros(t.shape, dtype=bool)
    for r in releases:
        near_release |= (t >= r) & (t < r + RELEASE_ALLOWANCE)
    at_limit = np.abs(current) >= config.rig.amplifier.current_limit * (1.0 - 1e-9)
    duration = max(float(t[-1] - t[0]), h) if t.size else h
    quiet = hf[~near_release]
    return Chatter(
        hf_rms=float(np.sqrt(np.mean(hf ** 2))),
        quiet_hf_rms=float(np.sqrt(np.mean(quiet ** 2))) if quiet.size else 0.0,
        tau_rms=float(np.sqrt(np.mean(tau ** 2))),
        total_variation=float(np.sum(np.abs(steps)) / duration),
        reversals=reversals,
        peak_current=float(np.max(np.abs(current), initial=0.0)),
        saturated=float(np.count_nonzero(at_limit & ~near_release) * h),
    )


def quantisation_floor(truth: Sequence[Truth], config: Config, releases: Sequence[float]) -> Chatter:
    """:class:`Chatter` of the position terms' quantisation error along the true trajectory (module
    docstring); the noise of ``rig.encoders.noise_counts`` drawn from ``rig.encoders.noise_seed``."""
    rig, ctrl = config.rig, config.controller
    scale = EncoderScale.from_rig(rig)
    k = rig.plant.spring_stiffness
    K = config.K_nominal
    kp, s = ctrl.torque_loop.kp, ctrl.torque_loop.feedforward_scale
    noise = rig.encoders.noise_counts
    rng = random.Random(rig.encoders.noise_seed)

    def error(x: float, per_count: float) -> float:
        counts = x / per_count + (rng.gauss(0.0, noise) if noise > 0.0 else 0.0)
        return (math.floor(counts) - x / per_count) * per_count

    e_q = np.array([error(tr.q, scale.rad_per_load_count) for tr in truth])
    e_theta = np.array([error(tr.theta, scale.rad_per_motor_count) for tr in truth])
    # tau_m = (kp + s) K (q* - q) - kp k (theta - q): a measured q off by e_q moves it by
    # (kp k - (kp + s) K) e_q, a measured theta off by e_theta by -kp k e_theta
    torque = (kp * k - (kp + s) * K) * e_q - kp * k * e_theta
    t = np.array([tr.t for tr in truth])
    return figures(t, torque - torque.mean(), np.zeros_like(t), np.zeros_like(t), config, releases)


def measure(config: Config, scenario: Scenario, duration: float | None = None) -> Measurement:
    """Run ``scenario`` on the lockstep virtual rig (no bus) with ``config`` and measure it."""
    from sea_hil.session import RunOptions, run_session

    truth: list[Truth] = []
    result = run_session(config, scenario, RunOptions(duration=duration, direct=True, on_truth=truth.append))
    end = duration if duration is not None else scenario.config.duration
    releases = [r for r in scenario.release_times() if r < end]
    t = np.array([s.t for s in truth])
    run = figures(t, np.array([s.tau_m for s in truth]), np.array([s.tau for s in truth]),
                  np.array([s.current for s in truth]), config, releases)
    return Measurement(run, quantisation_floor(truth, config, releases), result.summary.reason)
