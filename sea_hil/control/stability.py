"""Discrete-time closed-loop stability of the safety controller at the control rate.

Linear model, one control period ``h = 1 / rig.control_rate``, state at the sample instants::

    z = [theta, theta_dot, q, q_dot, (i), u_prev, estimator memory]

* plant: eqs. (3)-(4) and the first-order current loop (``amplifier.current_time_constant``,
  omitted when 0), discretised exactly with a zero-order hold.  Friction is left out: it is
  passive, and a frictionless rig is the least damped case;
* latency: the current computed from sample n takes effect ``d`` after it, so the previous one
  (``u_prev``, a state) acts for the first ``d`` of each period; every ``d`` in
  ``[0, rig.bus.command_latency]`` is checked (0: the lockstep rig; a CAN bus ~0.45 ms);
* estimator: the real one (:func:`~sea_hil.control.estimator.make_estimator`: the Kalman filter
  on the SEA model, or backward difference + low-pass with optional higher derivatives), linear in
  its memory, the sample and the previous command (the Kalman filter's input);
* control law: the real :meth:`~sea_hil.control.torque_loop.TorqueController.command` for fixed K, D
  in regulation, unclamped.

Both maps are read off the production code by unit perturbations (they are linear), so the model
cannot drift from the implementation.  Encoder quantisation and amplifier saturation are ignored.

Operating points: the nominal impedance, and for the modulated modes the extremes the
modulation can command: K -> 0 (17) and D -> D_max = E_max K_nominal / (2 P_max), the largest D
that (19) can produce (see :func:`sea_hil.control.impedance.max_modulated_damping`), the dissipative
mode and the category-1 stop (K = 0, ``supervisor.category1_damping``).  Every point is
enforced: the modulation really commands its extremes (briefly, just after a release), so the
gains must be stable with margin there too.  A frozen-(K, D) test is necessary, not sufficient,
for the time-varying loop; the closed-loop tests cover the transitions.

Criterion: every mode must have ``|lambda| < 1 - margin`` with ``margin = 1 - exp(-sigma h)`` for
``sigma = controller.stability_decay_rate`` (a rate-independent minimum decay rate, 1/s: the same
continuous-time pole is closer to |lambda| = 1 at a higher rate) and a damping ratio of at least
``controller.stability_min_damping`` (a lightly damped loop mode rings at every disturbance even
when it decays fast enough), except the two
*rendered-impedance* modes (the pair of eigenvalues nearest to ``exp(s h)`` for the roots s of
``M s^2 + D s + K``): they are the behaviour asked for -- slow by design when K is small, a free
load (``|lambda| = 1``) when K = 0 -- and may be as slow as that ideal impedance plus a quarter of
the margin (:func:`rendered_mode_limit`), never unstable.  With K = 0 the load's position is
free by design, so an eigenvalue at exactly 1 is that free mode and counts as rendered too.
"""

from __future__ import annotations

import cmath
import functools
import math
from dataclasses import dataclass

import numpy as np

from sea_hil.config.model import Config, LoadAcceleration, SafetyMode, TorqueLaw
from sea_hil.control.estimator import Estimator, make_estimator
from sea_hil.control.impedance import max_modulated_damping, nominal_damping
from sea_hil.control.release import ReleaseReflex
from sea_hil.control.torque_loop import TorqueController
from sea_hil.errors import ConfigError
from sea_hil.model import linear_model, zero_order_hold

#: |lambda| allowed above 1 for rendered modes of a free load (K = 0): eigenvalue round-off
RENDERED_TOLERANCE = 1e-6

#: keys whose values set the loop gains (named in the error message)
GAIN_KEYS = ("torque_loop.kp", "torque_loop.kd", "torque_loop.feedforward_scale",
             "torque_loop.higher_derivatives", "estimator.velocity_cutoff",
             "torque_loop.load_acceleration", "estimator.observer_bandwidth",
             "impedance.nominal_stiffness_ratio", "impedance.damping_ratio", "rig.control_rate")


@dataclass(frozen=True, slots=True)
class Mode:
    """One closed-loop eigenvalue and its continuous-time equivalent ``s = ln(lambda) / h``."""

    eigenvalue: complex
    magnitude: float
    frequency: float  # natural frequency |s| / 2 pi, Hz
    damping: float  # -Re(s) / |s| (1 for a pole at z = 0 or s = 0 handled as 1)
    group: str  # state group with the largest participation
    rendered: bool  # one of the two rendered-impedance modes


@dataclass(frozen=True, slots=True)
class OperatingPoint:
    """Closed loop at one (K, D)."""

    name: str
    K: float
    D: float
    modes: tuple[Mode, ...]  # at the checked latency that is worst for this point
    limit: float  # 1 - margin
    offending: Mode | None
    latency: float = 0.0  # s, the command latency ``modes`` are for
    min_damping: float = 0.0  # damping ratio every loop mode must reach (-)

    @property
    def rendered(self) -> tuple[Mode, ...]:
        """The two rendered-impedance modes."""
        return tuple(m for m in self.modes if m.rendered)

    @property
    def loop_damping(self) -> float:
        """Smallest damping ratio over the loop modes (not the rendered impedance) (-)."""
        return min((m.damping for m in self.modes if not m.rendered and m.magnitude > 1e-9), default=1.0)

    @property
    def radius(self) -> float:
        """Spectral radius of the closed loop (-)."""
        return max(m.magnitude for m in self.modes)

    @property
    def loop_radius(self) -> float:
        """Largest |lambda| over the modes that are not the rendered impedance (-)."""
        return max((m.magnitude for m in self.modes if not m.rendered), default=0.0)

    @property
    def ok(self) -> bool:
        return self.offending is None


@dataclass(frozen=True, slots=True)
class StabilityReport:
    """Result of :func:`analyse`."""

    rate: float  # Hz
    margin: float
    estimator_delay: float  # s
    transport_delay: float  # s, the longest command latency checked (rig.bus.command_latency)
    current_lag: float  # s
    points: tuple[OperatingPoint, ...]
    min_damping: float = 0.0  # controller.stability_min_damping
    rendered: tuple[float, float] = (math.nan, math.nan)  # Hz, -: rendered_impedance() at the nominal point

    @property
    def ok(self) -> bool:
        return all(p.ok for p in self.points)

    def rendered_impedance(self) -> tuple[float, float]:
        """(natural frequency Hz, damping ratio) of the impedance the loop renders on the load at the
        nominal point (:func:`rendered_impedance`)."""
        return self.rendered


def _plant_matrices(config: Config) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Continuous (A, b, groups) of eqs. (3)-(4) + current lag; input = commanded current (A).

    The rig's linear model (:func:`sea_hil.model.linear_model`, as the plant), frictionless; without a
    current lag the current state is dropped (the command drives the torque directly).
    """
    A, Bu = linear_model(config.rig, 0.0, 0.0)
    n = 5 if config.rig.amplifier.current_time_constant > 0.0 else 4
    groups = ["motor", "motor", "load", "load", "current loop"][:n]
    return A[:n, :n], Bu[:n, 0], groups


def _estimator_setup(config: Config) -> tuple[Estimator, tuple[int, ...]]:
    """(the configured estimator, indices of its memory the law depends on)."""
    loop = config.controller.torque_loop
    higher = loop.higher_derivatives or loop.load_acceleration is LoadAcceleration.DIFFERENCE
    est = make_estimator(config.rig, config.controller.estimator, higher, loop.load_acceleration)
    return est, est.memory_in_use(loop.load_acceleration)


def _estimator_maps(config: Config) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Fe, Fy, Fu): est_new = Fe est_prev + Fy [theta, q] + Fu tau_m_prev, read off the real
    estimator (the memory the law uses; ``tau_m_prev``, Nm, the previous cycle's command)."""
    est, used = _estimator_setup(config)
    ne = len(used)
    size = len(est.memory_names)
    Fe = np.zeros((ne, ne))
    Fy = np.zeros((ne, 2))
    Fu = np.zeros(ne)
    for j in range(ne + 3):
        prev = [0.0] * size
        sample = [0.0, 0.0, 0.0]
        if j < ne:
            prev[used[j]] = 1.0
        else:
            sample[j - ne] = 1.0
        est.set_memory(prev)
        est.update(sample[0], sample[1], tau_m=sample[2])
        memory = est.memory()
        col = np.array([memory[i] for i in used])
        if j < ne:
            Fe[:, j] = col
        elif j < ne + 2:
            Fy[:, j - ne] = col
        else:
            Fu[:] = col
    return Fe, Fy, Fu


#: the operating point of the release-aware law's reflex (its own law, control/release.py)
REFLEX_POINT = "release reflex"


def _law_row(config: Config, K: float, D: float, ne: int, reflex: bool = False) -> np.ndarray:
    """Row g: current (A) = g @ est_new, from the real estimator and torque controller in regulation
    (or the release reflex's law, unclamped)."""
    rig, ctrl = config.rig, config.controller
    torque = TorqueController(rig, ctrl)
    release = ReleaseReflex(config)
    est, used = _estimator_setup(config)
    M = rig.plant.load_inertia
    g = np.zeros(ne)
    for j in range(ne):
        memory = [0.0] * len(est.memory_names)
        memory[used[j]] = 1.0
        est.set_memory(memory)
        q_ddot = est.load_acceleration(ctrl.torque_loop.load_acceleration)
        q_dddot = est.q_dddot if ctrl.torque_loop.higher_derivatives else 0.0
        if reflex:
            tau_m = release.torque(est.tau, est.tau_dot)
        else:
            _ref, _ff, tau_m = torque.command(
                K, D, -est.q, -est.q_dot, -q_ddot, -q_dddot, q_ddot, est.tau, est.tau_dot,
                0.0, 0.0, 0.0, M)
        g[j] = tau_m * torque.amps_per_nm
    return g


def closed_loop(config: Config, K: float, D: float, latency: float | None = None,
                reflex: bool = False) -> tuple[np.ndarray, list[str]]:
    """Closed-loop transition matrix over one period at fixed (K, D), and each state's group.

    ``latency`` (s, default ``rig.bus.command_latency``): the command computed from a sample takes
    effect that long after it; until then the previous one acts.  State ``[x, u_prev, est]``.
    """
    h = config.rig.period
    d = config.rig.bus.command_latency if latency is None else min(max(latency, 0.0), h)
    A, b, groups = _plant_matrices(config)
    Ad, _ = zero_order_hold(A, b, h)
    Phi_rest, Gamma_rest = zero_order_hold(A, b, h - d)
    _, Gamma_d = zero_order_hold(A, b, d)
    b_old = Phi_rest @ Gamma_d  # the previous command, acting over [0, d)
    b_new = Gamma_rest  # this sample's command, over [d, h)
    Fe, Fy, Fu = _estimator_maps(config)
    # the estimator's input is the previous command in Nm: the state u_prev is in A
    Fu = Fu * config.rig.plant.belt_ratio * config.rig.amplifier.torque_constant
    nx, ne = Ad.shape[0], Fe.shape[0]
    g = _law_row(config, K, D, ne, reflex)
    C = np.zeros((2, nx))
    C[0, 0] = 1.0  # theta
    C[1, 2] = 1.0  # q
    u_from_x = g @ Fy @ C  # this sample's command from the plant state ...
    u_from_est = g @ Fe  # ... and from the estimator's memory ...
    u_from_u = float(g @ Fu)  # ... and from the previous command (the Kalman filter's input)
    n = nx + 1 + ne
    Acl = np.zeros((n, n))
    Acl[:nx, :nx] = Ad + np.outer(b_new, u_from_x)
    Acl[:nx, nx] = b_old + b_new * u_from_u
    Acl[:nx, nx + 1:] = np.outer(b_new, u_from_est)
    Acl[nx, :nx] = u_from_x
    Acl[nx, nx] = u_from_u
    Acl[nx, nx + 1:] = u_from_est
    Acl[nx + 1:, :nx] = Fy @ C
    Acl[nx + 1:, nx] = Fu
    Acl[nx + 1:, nx + 1:] = Fe
    est, used = _estimator_setup(config)
    observer = est.observer_states()
    memory_groups = ["observer" if est.memory_names[i] in observer else "estimator" for i in used]
    return Acl, [*groups, "transport delay", *memory_groups]


def rendered_impedance(config: Config, K: float, D: float, latency: float) -> tuple[float, float]:
    """(natural frequency Hz, damping ratio) of the impedance the closed loop renders on the load.

    What a hand feels: the loop's compliance from an external torque on the load to its position,
    ``G(z)``, inverted to the impedance ``Z = 1 / G`` at ``z = exp(j w h)`` and fitted by least
    squares to ``K_r - M_r w^2 + j D_r w`` over 0.2 .. 1 times the commanded natural frequency;
    ``f = sqrt(K_r / M_r) / 2 pi``, ``zeta = D_r / (2 sqrt(K_r M_r))``.  An eigenvalue pair would
    do only while the rendered modes are a clear complex pair; a well-tracked, critically damped
    impedance splits into several real modes near the ideal double root.  (NaN, NaN) for K = 0.
    """
    if K <= 0.0:
        return math.nan, math.nan
    rig = config.rig
    h, M = rig.period, rig.plant.load_inertia
    Acl, _groups = closed_loop(config, K, D, latency)
    A, _b, _ = _plant_matrices(config)
    b_ext = np.zeros(A.shape[0])
    b_ext[3] = 1.0 / M  # a torque on the load (Nm), held over the period
    _, gamma = zero_order_hold(A, b_ext, h)
    n = Acl.shape[0]
    g_in = np.zeros(n, dtype=complex)
    g_in[:A.shape[0]] = gamma
    w0 = math.sqrt(K / M)
    ws = np.linspace(0.2, 1.0, 10) * w0
    Z = []
    for w in ws:
        z = cmath.exp(1j * w * h)
        x = np.linalg.solve(z * np.eye(n) - Acl, g_in)
        Z.append(1.0 / complex(x[2]))  # q per Nm -> Nm per rad
    Zr = np.array([v.real for v in Z])
    Zi = np.array([v.imag for v in Z])
    (K_r, minus_M), *_ = np.linalg.lstsq(np.column_stack([np.ones_like(ws), ws ** 2]), Zr, rcond=None)
    D_r = float(np.dot(Zi, ws) / np.dot(ws, ws))
    M_r = -float(minus_M)
    if K_r <= 0.0 or M_r <= 0.0:
        return math.nan, math.nan
    return math.sqrt(K_r / M_r) / (2.0 * math.pi), D_r / (2.0 * math.sqrt(K_r * M_r))


def _rendered_pair(lam: np.ndarray, ideal: list[complex]) -> set[int]:
    """Indices of the two eigenvalues (a conjugate pair or two real ones) nearest the ideal pair."""
    z1, z2 = ideal
    best: tuple[float, set[int]] = (math.inf, set())
    n = len(lam)
    for a in range(n):
        for b in range(a + 1, n):
            la, lb = complex(lam[a]), complex(lam[b])
            real = abs(la.imag) < 1e-9 and abs(lb.imag) < 1e-9
            if not (real or abs(la - lb.conjugate()) < 1e-9 * max(1.0, abs(la))):
                continue
            cost = min(abs(la - z1) + abs(lb - z2), abs(la - z2) + abs(lb - z1))
            if cost < best[0]:
                best = (cost, {a, b})
    return best[1]


def _modes(config: Config, K: float, D: float, latency: float, reflex: bool = False) -> tuple[Mode, ...]:
    h = config.rig.period
    M = config.rig.plant.load_inertia
    Acl, groups = closed_loop(config, K, D, latency, reflex)
    lam, V = np.linalg.eig(Acl)
    W = np.linalg.inv(V)
    participation = np.abs(W * V.T)  # [mode, state]
    names = sorted(set(groups))
    rendered = _rendered_pair(lam, [cmath.exp(complex(r) * h) for r in np.roots([M, D, K])])
    modes = []
    for i, z in enumerate(lam):
        z = complex(z)
        mag = abs(z)
        if mag < 1e-12:
            freq, zeta = math.inf, 1.0
        else:
            s = cmath.log(z) / h
            wn = abs(s)
            freq = wn / (2.0 * math.pi)
            zeta = -s.real / wn if wn > 1e-9 else 1.0
        share = {name: 0.0 for name in names}
        for j, grp in enumerate(groups):
            share[grp] += float(participation[i, j])
        free_load = K == 0.0 and abs(z - 1.0) < 1e-6
        modes.append(Mode(z, mag, freq, zeta, max(share, key=share.__getitem__), i in rendered or free_load))
    modes.sort(key=lambda m: -m.magnitude)
    return tuple(modes)


def operating_points(config: Config) -> list[tuple[str, float, float]]:
    """(name, K, D) the closed loop is analysed at, for the configured mode."""
    rig, ctrl, sup = config.rig, config.controller, config.supervisor
    M = rig.plant.load_inertia
    zeta = ctrl.impedance.damping_ratio
    K_nom = config.K_nominal
    D_nom = nominal_damping(K_nom, M, zeta)
    safety = ctrl.safety
    points = [("nominal", K_nom, D_nom)]
    if safety.modulation is not SafetyMode.OFF:
        if safety.energy_max == 0.0 and safety.power_max == 0.0:
            points = [("dissipative", 0.0, safety.dissipative_damping)]
        else:
            D_max = max_modulated_damping(K_nom, safety.energy_max, safety.power_max, D_nom)
            points.append(("K->0 (17), D_bar(0) (18)", 0.0, 0.0))
            if math.isfinite(D_max):
                points.append(("K nominal, D_max (19)", K_nom, D_max))
                points.append(("K->0 (17), D_max (19)", 0.0, D_max))
    points.append(("category-1 stop", 0.0, sup.category1_damping))
    if safety.modulation is SafetyMode.RELEASE_AWARE:
        points.append((REFLEX_POINT, 0.0, 0.0))
    return points


def stability_margin(config: Config) -> float:
    """``1 - exp(-sigma h)``: how far inside the unit circle every mode must be at this rate."""
    return 1.0 - math.exp(-config.controller.stability_decay_rate * config.rig.period)


def rendered_mode_limit(config: Config, K: float, D: float) -> float:
    """Largest |lambda| allowed for a rendered-impedance mode at (K, D).

    As slow as the ideal impedance ``M s^2 + D s + K`` is (its slowest ``|exp(s h)|``) plus a
    quarter of the margin, but never below ``1 - margin`` and never above 1 (+ round-off).
    """
    h = config.rig.period
    margin = stability_margin(config)
    slowest = max(abs(cmath.exp(complex(r) * h)) for r in np.roots([config.rig.plant.load_inertia, D, K]))
    return min(max(1.0 - margin, slowest + 0.25 * margin), 1.0 + RENDERED_TOLERANCE)


#: command latencies checked, as fractions of ``rig.bus.command_latency``
LATENCY_FRACTIONS = (0.0, 0.5, 1.0)


def _offending(config: Config, K: float, D: float, modes: tuple[Mode, ...]) -> Mode | None:
    """The first mode that breaks the criterion (module docstring), largest |lambda| first."""
    limit = 1.0 - stability_margin(config)
    rendered_limit = rendered_mode_limit(config, K, D)
    min_damping = config.controller.stability_min_damping
    for m in modes:
        if m.rendered:
            if m.magnitude > rendered_limit:
                return m
        elif m.magnitude >= limit or (m.magnitude > 1e-9 and m.damping < min_damping):
            return m
    return None


def analyse(config: Config) -> StabilityReport:
    """Closed-loop modes at every operating point of :func:`operating_points`, at every command
    latency of :data:`LATENCY_FRACTIONS`; each point reports its worst latency."""
    ctrl, rig = config.controller, config.rig
    limit = 1.0 - stability_margin(config)
    latencies = [f * rig.bus.command_latency for f in LATENCY_FRACTIONS]
    result = []
    for name, K, D in operating_points(config):
        candidates = []
        for d in latencies:
            modes = _modes(config, K, D, d, reflex=name == REFLEX_POINT)
            offending = _offending(config, K, D, modes)
            loop = OperatingPoint(name, K, D, modes, limit, offending, d, ctrl.stability_min_damping)
            # worst first: an offending mode, then the largest loop |lambda|, then the least damping
            candidates.append(((offending is not None, loop.loop_radius, -loop.loop_damping), loop))
        result.append(max(candidates, key=lambda c: c[0])[1])
    nominal = result[0]
    return StabilityReport(
        rate=rig.control_rate, margin=stability_margin(config),
        estimator_delay=_estimator_setup(config)[0].velocity_delay(),
        transport_delay=rig.bus.command_latency, current_lag=rig.amplifier.current_time_constant,
        points=tuple(result), min_damping=ctrl.stability_min_damping,
        rendered=rendered_impedance(config, nominal.K, nominal.D, nominal.latency))


def describe_mode(m: Mode) -> str:
    """``lambda = a+bj, |lambda| = r, f_n = f Hz, zeta = z, <group>``."""
    kind = "rendered impedance" if m.rendered else m.group
    return (f"lambda = {m.eigenvalue.real:+.4f}{m.eigenvalue.imag:+.4f}j, |lambda| = {m.magnitude:.4f}, "
            f"f_n = {m.frequency:.2f} Hz, zeta = {m.damping:+.3f} ({kind})")


@functools.lru_cache(maxsize=256)
def check_stability(config: Config) -> StabilityReport:
    """:func:`analyse`, raising :class:`ConfigError` naming the gain keys, radius and mode.

    Pure and memoised per configuration (a campaign builds a controller per episode from a few
    hundred configurations); a refused one is checked again each time."""
    ctrl = config.controller
    if ctrl.impedance.torque_law is TorqueLaw.INTRINSIC and ctrl.impedance.nominal_stiffness_ratio != 1.0:
        raise ConfigError("controller.yaml", "impedance.torque_law/nominal_stiffness_ratio", (
            "torque_law 'intrinsic' renders K = k (eqs. 13-15) and needs nominal_stiffness_ratio: 1.0, "
            f"got {ctrl.impedance.nominal_stiffness_ratio!r}"))
    if ctrl.impedance.torque_law is TorqueLaw.INTRINSIC and ctrl.safety.modulation is not SafetyMode.OFF:
        raise ConfigError("controller.yaml", "impedance.torque_law/safety.modulation", (
            "torque_law 'intrinsic' (eqs. 13-15) holds only for K = k, but the modulation of eq. (17) "
            "lowers K (and the dissipative mode sets K = 0): use torque_law 'cascaded' with "
            "modulation 'on'"))
    report = analyse(config)
    for p in report.points:
        if p.offending is not None:
            m = p.offending
            if m.rendered:
                bound = "> 1 (rendered mode unstable)"
            elif m.magnitude >= p.limit:
                bound = f">= {p.limit:.4f} (exp(-stability_decay_rate h))"
            else:
                bound = (f"has damping ratio {m.damping:.3f} < stability_min_damping {p.min_damping:g} "
                         "(a lightly damped loop mode)")
            est = ctrl.estimator
            estimator = (f"estimator {est.kind.value}" if est.kind.value == "kalman" else
                         f"estimator {est.kind.value} (velocity_cutoff {est.velocity_cutoff:g} Hz, "
                         f"observer_bandwidth {est.observer_bandwidth:g} Hz)")
            raise ConfigError("stability check", f"operating point '{p.name}'", (
                f"closed loop not stable with margin at {report.rate:g} Hz and a command latency of "
                f"{p.latency * 1e3:.2f} ms (K = {p.K:.4g} Nm/rad, D = {p.D:.4g} Nm s/rad): a "
                f"{m.frequency:.1f} Hz {'rendered' if m.rendered else m.group} mode, |lambda| "
                f"{m.magnitude:.4f} {bound}. It depends on rig.control_rate ({config.rig.control_rate:g} Hz, "
                f"or --rate), rig.bus.command_latency ({config.rig.bus.command_latency * 1e3:g} ms) and "
                f"controller.yaml's torque_loop (kp {ctrl.torque_loop.kp:g}, kd {ctrl.torque_loop.kd:g}, "
                f"load_acceleration {ctrl.torque_loop.load_acceleration.value}) and {estimator}. "
                "`sea-hil check-config` with the same --config-dir, --rate, --safety and --set shows "
                "every operating point"))
    return report
