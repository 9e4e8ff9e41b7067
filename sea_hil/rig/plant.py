"""The series-elastic actuator of eqs. (3)-(4) with the rig's non-idealities (pure, deterministic).

State ``x = [theta, theta_dot, q, q_dot, i]`` (rad, rad/s, rad, rad/s, A)::

    B theta_dd = tau_m - k (theta - q) - b_m theta_dot + tau_cm     (3) + friction
    M q_dd     = tau_ext + k (theta - q) - b_l q_dot + tau_cl       (4) + friction
    T i_dot    = sat(i_cmd) - i                                     first-order current loop
    tau_m      = belt_ratio * Kt * i                                torque at the flywheel

with smooth Coulomb friction ``tau_c = -F_c tanh(v / v_c)`` (no chatter). ``sat`` clamps the
command to ``amplifier.current_limit`` (and, when given, to a lower firmware limit), so the
actual current never exceeds it. With ``current_time_constant = 0`` the current follows the
command at once.

Integration: the linear part (inertias, spring, viscous friction, current lag) is discretised
exactly with a zero-order hold (matrix exponential, precomputed); the nonlinear torques (Coulomb
friction and the external torque, e.g. a hand or wall spring-damper on q) are evaluated at the
start of each sub-step and held over it. The integrator therefore adds or loses no energy by
itself: with friction and inputs zero the update is the exact flow of the conservative system.
Sub-steps are at most ``plant.integration_step`` long; an external spring-damper of stiffness
``k_e`` and damping ``c_e`` stays stable and accurate while ``h sqrt(k_e / M) < 0.2`` and
``h c_e / M < 0.2`` (see :func:`substeps_for`).

Encoder sampling (:class:`EncoderModel`) is the floor of the true angle in counts
(``protocol.EncoderScale``), with optional Gaussian noise in counts from a fixed seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np

from sea_hil.config.model import RigConfig
from sea_hil.model import linear_model, zero_order_hold
from sea_hil.protocol.units import EncoderScale

#: largest h*omega (and h*c/M) of an external spring-damper for which a sub-step is "stable and accurate"
CONTACT_STEP_LIMIT = 0.2


@dataclass(frozen=True, slots=True)
class PlantState:
    """rad, rad/s, rad, rad/s, A (actual amplifier current)."""

    theta: float = 0.0
    theta_dot: float = 0.0
    q: float = 0.0
    q_dot: float = 0.0
    current: float = 0.0


class Truth(NamedTuple):
    """Ground truth of one instant, SI: s, rad, rad/s, Nm, W."""

    t: float
    q: float
    q_dot: float
    theta: float
    theta_dot: float
    tau: float  # true spring torque k (theta - q)
    tau_m: float  # motor torque at the flywheel actually applied (after lag and saturation)
    tau_ext: float
    P_act: float  # tau * q_dot (the paper's symbol)
    current: float = 0.0  # A, actual amplifier current


class ExternalTorque(Protocol):
    """Torque on the load (Nm) from the environment: hand, wall, pulse."""

    def torque(self, t: float, q: float, q_dot: float) -> float: ...


class NoExternal:
    """No environment: tau_ext = 0."""

    empty = True  # the plant need not ask
    def torque(self, t: float, q: float, q_dot: float) -> float:
        return 0.0


NO_EXTERNAL = NoExternal()


def substeps_for(dt: float, max_step: float) -> int:
    """Smallest number of equal sub-steps of ``dt`` (s) no longer than ``max_step`` (s)."""
    if dt <= 0.0 or max_step <= 0.0:
        raise ValueError(f"dt ({dt!r} s) and max_step ({max_step!r} s) must be > 0")
    return max(1, math.ceil(dt / max_step - 1e-9))


def max_contact_stiffness(rig: RigConfig, step: float | None = None) -> float:
    """Stiffest external spring (Nm/rad) a sub-step of ``step`` s integrates stably and accurately."""
    h = rig.plant.integration_step if step is None else step
    return rig.plant.load_inertia * (CONTACT_STEP_LIMIT / h) ** 2


def max_contact_damping(rig: RigConfig, step: float | None = None) -> float:
    """Largest external damping (Nm s/rad) a sub-step of ``step`` s integrates stably."""
    h = rig.plant.integration_step if step is None else step
    return rig.plant.load_inertia * CONTACT_STEP_LIMIT / h


class Plant:
    """Eqs. (3)-(4) with friction, current lag and saturation; exact-ZOH integration.

    ``dt`` is the control period (s); ``substeps`` sub-steps per period (default: enough that
    none is longer than ``rig.plant.integration_step``).
    """

    def __init__(self, rig: RigConfig, dt: float, substeps: int | None = None) -> None:
        if not dt > 0.0:
            raise ValueError(f"control period dt must be > 0 s, got {dt!r}")
        self.rig = rig
        self.dt = float(dt)
        self.substeps = substeps_for(dt, rig.plant.integration_step) if substeps is None else int(substeps)
        if self.substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps!r}")
        self.h = self.dt / self.substeps
        p, f, a = rig.plant, rig.plant.friction, rig.amplifier
        self.k = p.spring_stiffness
        self.B = p.motor_inertia
        self.M = p.load_inertia
        self.torque_per_amp = p.belt_ratio * a.torque_constant  # Nm at the flywheel per A
        self.current_limit = a.current_limit
        self.lag = a.current_time_constant
        self.motor_coulomb = f.motor_coulomb
        self.load_coulomb = f.load_coulomb
        self.coulomb_velocity = f.coulomb_velocity
        self._A, self._Bu = self.continuous(f.motor_viscous, f.load_viscous)
        self._phi, self._gam = self._discretise(self.h)
        self._partial: dict[float, tuple[list[list[float]], list[list[float]]]] = {}

    # -- model

    def continuous(self, b_m: float, b_l: float) -> tuple[np.ndarray, np.ndarray]:
        """The linear part (:func:`sea_hil.model.linear_model`) for viscous friction b_m, b_l."""
        return linear_model(self.rig, b_m, b_l)

    def _discretise(self, h: float) -> tuple[list[list[float]], list[list[float]]]:
        """Exact ZOH over one sub-step h, as plain lists for the sub-step loop."""
        phi, gamma = zero_order_hold(self._A, self._Bu, h)
        return phi.tolist(), gamma.tolist()

    def saturate(self, current_command: float, limit: float | None = None) -> float:
        """The command clamped to the amplifier's saturation (and an optional lower limit), A."""
        lim = self.current_limit if limit is None else min(limit, self.current_limit)
        if current_command != current_command:  # NaN -> no current
            return 0.0
        return max(-lim, min(lim, current_command))

    def friction(self, theta_dot: float, q_dot: float) -> tuple[float, float]:
        """Nonlinear (Coulomb, tanh-smoothed) friction torques on motor and load (Nm) at the
        given speeds (rad/s); the viscous part is in the linear model."""
        vc = self.coulomb_velocity
        return (-self.motor_coulomb * math.tanh(theta_dot / vc),
                -self.load_coulomb * math.tanh(q_dot / vc))

    # -- integration

    def _substeps(self, x: list[float], u: float, external: ExternalTorque, t: float, n: int, h: float,
                  phi: list[list[float]], gam: list[list[float]]) -> list[float]:
        """``n`` sub-steps of ``h`` s from time ``t``: x <- Phi x + Gamma [u, tau_nl_motor, tau_nl_load].

        The nonlinear torques (Coulomb friction, the external torque) are evaluated at the start of
        each sub-step and held over it.  Written out element by element (the hot loop of a
        lockstep run; the same sums, in the same order, as the matrix product).
        """
        (p00, p01, p02, p03, p04), (p10, p11, p12, p13, p14), (p20, p21, p22, p23, p24), \
            (p30, p31, p32, p33, p34), (p40, p41, p42, p43, p44) = phi
        (g00, g01, g02), (g10, g11, g12), (g20, g21, g22), (g30, g31, g32), (g40, g41, g42) = gam
        u0, u1, u2, u3, u4 = g00 * u, g10 * u, g20 * u, g30 * u, g40 * u  # the command's share
        vc, fm, fl = self.coulomb_velocity, self.motor_coulomb, self.load_coulomb
        tanh, held_current = math.tanh, self.lag <= 0.0
        torque = None if getattr(external, "empty", False) else external.torque
        x0, x1, x2, x3, x4 = x
        for j in range(n):
            tm = -fm * tanh(x1 / vc)
            tl = -fl * tanh(x3 / vc)
            if torque is not None:
                tl += torque(t + j * h, x2, x3)
            x0, x1, x2, x3, x4 = (
                p00 * x0 + p01 * x1 + p02 * x2 + p03 * x3 + p04 * x4 + u0 + g01 * tm + g02 * tl,
                p10 * x0 + p11 * x1 + p12 * x2 + p13 * x3 + p14 * x4 + u1 + g11 * tm + g12 * tl,
                p20 * x0 + p21 * x1 + p22 * x2 + p23 * x3 + p24 * x4 + u2 + g21 * tm + g22 * tl,
                p30 * x0 + p31 * x1 + p32 * x2 + p33 * x3 + p34 * x4 + u3 + g31 * tm + g32 * tl,
                u if held_current else p40 * x0 + p41 * x1 + p42 * x2 + p43 * x3 + p44 * x4 + u4
                + g41 * tm + g42 * tl)
        return [x0, x1, x2, x3, x4]

    def step(self, state: PlantState, current_command: float, external: ExternalTorque = NO_EXTERNAL,
             t: float = 0.0, current_limit: float | None = None) -> PlantState:
        """Advance exactly one control period ``dt`` from time ``t`` (s) with the command held (A)."""
        u = self.saturate(current_command, current_limit)
        x = [state.theta, state.theta_dot, state.q, state.q_dot, state.current]
        return PlantState(*self._substeps(x, u, external, t, self.substeps, self.h, self._phi, self._gam))

    def advance(self, state: PlantState, current_command: float, external: ExternalTorque,
                t: float, duration: float, current_limit: float | None = None) -> PlantState:
        """Advance an arbitrary ``duration`` (s >= 0): whole sub-steps, then one shorter one."""
        if duration < 0.0:
            raise ValueError(f"duration must be >= 0 s, got {duration!r}")
        u = self.saturate(current_command, current_limit)
        x = [state.theta, state.theta_dot, state.q, state.q_dot, state.current]
        h = self.h
        n = int(duration / h)
        rest = duration - n * h
        x = self._substeps(x, u, external, t, n, h, self._phi, self._gam)
        if rest > 1e-12 * h:
            key = round(rest, 9)
            mats = self._partial.get(key)
            if mats is None:
                if len(self._partial) > 64:
                    self._partial.clear()
                mats = self._partial[key] = self._discretise(rest)
            x = self._substeps(x, u, external, t + n * h, 1, rest, *mats)
        return PlantState(*x)

    # -- observables

    def motor_torque(self, state: PlantState) -> float:
        """tau_m at the flywheel from the actual current, Nm."""
        return self.torque_per_amp * state.current

    def truth(self, state: PlantState, external: ExternalTorque = NO_EXTERNAL, t: float = 0.0) -> Truth:
        """Ground truth at time ``t``."""
        tau = self.k * (state.theta - state.q)
        return Truth(t=t, q=state.q, q_dot=state.q_dot, theta=state.theta, theta_dot=state.theta_dot,
                     tau=tau, tau_m=self.motor_torque(state),
                     tau_ext=external.torque(t, state.q, state.q_dot),
                     P_act=tau * state.q_dot, current=state.current)

    def energy(self, state: PlantState) -> float:
        """Total mechanical energy 1/2 B thd^2 + 1/2 M qd^2 + 1/2 k (th - q)^2, J."""
        d = state.theta - state.q
        return 0.5 * (self.B * state.theta_dot ** 2 + self.M * state.q_dot ** 2 + self.k * d * d)

    def actuation_energy(self, state: PlantState) -> float:
        """V of eq. (5): 1/2 B thd^2 + 1/2 k (th - q)^2, J."""
        d = state.theta - state.q
        return 0.5 * (self.B * state.theta_dot ** 2 + self.k * d * d)

    def eigenfrequencies(self) -> tuple[float, float]:
        """Undamped angular frequencies (rad/s) of the free two-mass system: (0, sqrt(k (1/B + 1/M)))."""
        return 0.0, math.sqrt(self.k * (1.0 / self.B + 1.0 / self.M))


class EncoderModel:
    """Motor and load encoders: floor of the true angle in counts, optional seeded noise.

    Noise (``encoders.noise_counts`` std, counts) is added to the fractional count before the
    floor; the generator is seeded with ``encoders.noise_seed`` so runs are reproducible.
    """

    def __init__(self, rig: RigConfig) -> None:
        self.scale = EncoderScale.from_rig(rig)
        self.noise = rig.encoders.noise_counts
        self._rng = np.random.default_rng(rig.encoders.noise_seed)

    def sample(self, theta: float, q: float) -> tuple[int, int]:
        """(motor_counts, load_counts), unwrapped, for flywheel angle ``theta`` and load ``q`` (rad)."""
        if self.noise <= 0.0:
            return self.scale.motor_counts(theta), self.scale.load_counts(q)
        nm, nl = self._rng.normal(0.0, self.noise, 2)
        return (math.floor(theta / self.scale.rad_per_motor_count + nm),
                math.floor(q / self.scale.rad_per_load_count + nl))
