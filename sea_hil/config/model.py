"""The configuration model: ``configs/rig.yaml``, ``controller.yaml``, ``supervisor.yaml`` as types.

Every physical and control parameter lives in the YAML files; this module only describes their
shape (type, unit, allowed range, meaning) with :func:`~sea_hil.config.schema.param`.  Pure: no
file is read here (:mod:`sea_hil.config.loading` reads and validates them into :class:`Config`).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from sea_hil.config.schema import param
from sea_hil.errors import ConfigError

# --------------------------------------------------------------------------- rig.yaml


@dataclass(frozen=True, kw_only=True)
class FrictionConfig:
    """Friction at the flywheel (motor side) and at the load; smooth Coulomb (tanh)."""

    motor_viscous: float = param(unit="Nm s/rad", ge=0.0, le=1.0,
                                 doc="viscous friction of motor + belt, at the flywheel")
    motor_coulomb: float = param(unit="Nm", ge=0.0, le=1.0,
                                 doc="Coulomb friction of motor + belt, at the flywheel")
    load_viscous: float = param(unit="Nm s/rad", ge=0.0, le=1.0, doc="viscous friction of the load bearing")
    load_coulomb: float = param(unit="Nm", ge=0.0, le=1.0, doc="Coulomb friction of the load bearing")
    coulomb_velocity: float = param(
        unit="rad/s", gt=0.0, le=10.0,
        doc="velocity scale of the tanh that smooths Coulomb friction",
    )


@dataclass(frozen=True, kw_only=True)
class PlantConfig:
    """The mechanics of eqs. (3)-(4), Table II."""

    spring_stiffness: float = param(unit="Nm/rad", gt=0.0, le=1e4, doc="k")
    load_inertia: float = param(unit="kg m^2", gt=0.0, le=10.0, doc="M")
    motor_inertia: float = param(unit="kg m^2", gt=0.0, le=10.0, doc="B, motor + flywheel at the flywheel")
    belt_ratio: float = param(unit="-", gt=0.0, le=100.0,
                              doc="speed reduction motor shaft -> flywheel (60/16)")
    friction: FrictionConfig = param()
    integration_step: float = param(
        2.5e-4, unit="s", gt=0.0, le=0.01,
        doc="longest plant sub-step; nonlinear and contact torques are held over one sub-step",
    )


@dataclass(frozen=True, kw_only=True)
class EncoderConfig:
    """Incremental encoders on the motor shaft and on the load."""

    motor_counts_per_rev: int = param(unit="counts/rev", ge=1, le=1 << 20, doc="on the motor shaft")
    load_counts_per_rev: int = param(unit="counts/rev", ge=1, le=1 << 20, doc="on the load")
    noise_counts: float = param(unit="counts", ge=0.0, le=100.0, doc="std of additive noise (0 = off)")
    noise_seed: int = param(ge=0, doc="seed of the measurement-noise generator")


@dataclass(frozen=True, kw_only=True)
class AmplifierConfig:
    """Current-controlled amplifier and motor."""

    torque_constant: float = param(unit="Nm/A", gt=0.0, le=10.0, doc="Kt at the motor shaft")
    current_limit: float = param(unit="A", gt=0.0, le=32.0, doc="hardware saturation of the amplifier")
    current_time_constant: float = param(unit="s", ge=0.0, le=0.1, doc="first-order current-loop lag")
    command_timeout: float = param(unit="s", ge=0.001, le=1.0, doc="power-on command watchdog")
    host_heartbeat_timeout: float = param(unit="s", ge=0.01, le=10.0,
                                          doc="amplifier faults when host heartbeats stop this long")
    supply_voltage: float = param(unit="V", gt=0.0, le=50.0, doc="reported in AmpStatus.BusVoltage")
    max_velocity: float = param(unit="rad/s", gt=0.0, doc="overvelocity trip, flywheel speed")


@dataclass(frozen=True, kw_only=True)
class BusConfig:
    """Where the rig is: any python-can interface and channel."""

    interface: str = param(doc="python-can interface: virtual, socketcan, remote, pcan, kvaser, ...")
    channel: str = param(doc="python-can channel, e.g. can0, vcan0, ws://127.0.0.1:54701/")
    bitrate: int = param(unit="bit/s", ge=10_000, le=1_000_000, doc="classic CAN bit rate")
    axis: int = param(ge=0, le=15, doc="axis number carried in the low bits of every frame ID")
    timing_uncertainty: float = param(
        unit="s", ge=0.0, le=0.1,
        doc="how well the moment a new command takes effect at the amplifier is known (latency jitter)")
    command_latency: float = param(
        unit="s", ge=0.0, le=0.1,
        doc="longest time from a sample to its command taking effect (Sync, feedback, compute, "
            "AmpCommand); the stability check covers every latency from 0 to this")
    development_bus: str = param(
        doc="INTERFACE:CHANNEL that `sea-hil sim` serves when interface is virtual (a virtual bus is "
            "process-local: no other process could reach it)")

    def validate(self, source: str, prefix: str) -> None:
        """``development_bus`` must read INTERFACE:CHANNEL."""
        interface, sep, channel = self.development_bus.partition(":")
        if not (interface and sep and channel):
            key = f"{prefix}.development_bus" if prefix else "development_bus"
            raise ConfigError(source, key, f"{self.development_bus!r} is not INTERFACE:CHANNEL, "
                                           "e.g. udp_multicast:ff11::5ea")

    @property
    def development(self) -> tuple[str, str]:
        """``development_bus`` as (interface, channel)."""
        interface, _, channel = self.development_bus.partition(":")
        return interface, channel


@dataclass(frozen=True, kw_only=True)
class RigConfig:
    """``configs/rig.yaml``: the bench of Table II plus the bus settings."""

    plant: PlantConfig = param()
    encoders: EncoderConfig = param()
    amplifier: AmplifierConfig = param()
    control_rate: float = param(unit="Hz", ge=10.0, le=10_000.0, doc="control loop rate (Table II: 200 Hz)")
    bus: BusConfig = param()

    @property
    def period(self) -> float:
        """Control period in s."""
        return 1.0 / self.control_rate


# --------------------------------------------------------------------- controller.yaml


class TorqueLaw(enum.Enum):
    """Which feed-forward of Sec. III-B the torque loop uses."""

    CASCADED = "cascaded"  # eq. (9) with feed-forward (11)
    INTRINSIC = "intrinsic"  # K = k special case, eqs. (13)-(15)


class LoadAcceleration(enum.Enum):
    """Which estimate of the load acceleration the torque loop (9) uses."""

    OBSERVER = "observer"  # (tau + tau_ext estimate) / M, momentum observer: no differentiation
    DIFFERENCE = "difference"  # the estimator's filtered second difference of q
    NEGLECTED = "neglected"  # q_dd = 0: the paper's simplification (Sec. IV)


class EstimatorKind(enum.Enum):
    """How the rates come from the encoder counts (docs/controller.md, "State estimation")."""

    KALMAN = "kalman"  # a steady-state Kalman filter on the SEA model, both encoders and the current
    DIFFERENCE = "difference"  # backward differences + low-pass, momentum observer for tau_ext


class LimitAction(enum.Enum):
    """What the supervisor does when the energy or power check is violated."""

    AUTO = "auto"  # stop in the release-aware law, log with the paper's law
    STOP = "stop"  # category 1 stop
    LOG = "log"  # a /log warning, the run goes on


class SafetyMode(enum.Enum):
    """Impedance modulation of Sec. III-C (Table I)."""

    OFF = "off"  # nominal K and D, no modulation (paper's first experiment)
    ON = "on"  # eqs. (16)-(19) with E_max and P_max
    RELEASE_AWARE = "release_aware"  # (16)-(19) + a hold-torque cap + a release reflex (docs/controller.md)


@dataclass(frozen=True, kw_only=True)
class ReleaseConfig:
    """The release-aware law: a hold-torque cap from the physical bound and a release reflex."""

    hold_torque_max: float = param(
        0.0, unit="Nm", ge=0.0, le=100.0,
        doc="cap on |tau*| while held; 0 = the largest hold the physical bound lets the reflex release "
            "within P_max (sea_hil.safety.release_bound), at the reflex's detection delay")
    detection_counts: int = param(
        1, unit="counts", ge=1, le=100,
        doc="load encoder counts of motion towards the spring torque, after being held, that mean released")
    held_speed: float = param(0.3, unit="rad/s", gt=0.0, le=100.0,
                              doc="below this load speed the load is held")
    held_balance: float = param(
        0.5, unit="-", ge=0.0, le=1.0,
        doc="held also means an external torque (a hand, a wall: the momentum observer's estimate) "
            "balances at least this share of the spring torque, so a load the actuator sets moving "
            "from rest is no release; 0 = the speed alone decides")
    min_torque: float = param(0.03, unit="Nm", ge=0.0, le=100.0,
                              doc="no reflex below this spring torque (nothing to release)")
    reflex_kp: float = param(10.0, unit="Nm/Nm", ge=0.0, le=1000.0,
                             doc="reflex: tau_m = -reflex_kp tau - reflex_kd tau_dot, amplifier-clamped")
    reflex_kd: float = param(0.2, unit="s", ge=0.0, le=10.0, doc="reflex torque-rate gain")
    reflex_time: float = param(0.06, unit="s", gt=0.0, le=1.0,
                               doc="longest reflex; it ends earlier once the spring torque is nulled")
    allow_infeasible_hold: bool = param(
        False, doc="UNSAFE: accept a hold_torque_max the physical bound says cannot be released within P_max")


@dataclass(frozen=True, kw_only=True)
class ImpedanceConfig:
    """Rendered impedance (7)/(8)."""

    nominal_stiffness_ratio: float = param(unit="-", ge=0.0, le=2.0, doc="K_nominal / k (paper: 0.5)")
    damping_ratio: float = param(unit="-", ge=0.0, le=10.0, doc="zeta of eq. (18)")
    torque_law: TorqueLaw = param(doc="cascaded: (9) + (11); intrinsic: K = k, (13)-(15)")


@dataclass(frozen=True, kw_only=True)
class SafetyConfig:
    """Energy and power limits of eqs. (16)-(19) and Table I."""

    modulation: SafetyMode = param(doc="on: eqs. (16)-(19); off: nominal K and D (first experiment); "
                                       "release_aware: (16)-(19), a hold-torque cap and a release reflex")
    energy_max: float = param(unit="J", ge=0.0, le=100.0, doc="E_p^max")
    power_max: float = param(unit="W", ge=0.0, le=1000.0, doc="P_act^max")
    dissipative_damping: float = param(
        0.04, unit="Nm s/rad", ge=0.0, le=10.0,
        doc="D in the strictly dissipative mode (E_max = P_max = 0, K = 0): (18) would give 0",
    )
    allow_unsafe_table1_combination: bool = param(False,
                                                  doc="UNSAFE: accept the undesirable cells of Table I")
    release: ReleaseConfig = param(doc="the release-aware law (used with modulation: release_aware)")

    def validate(self, source: str, prefix: str) -> None:
        """Reject the 'undesirable' cells of Table I unless explicitly allowed, and E_max > 0 with
        P_max = 0 always: (19) has no finite D there."""
        key = f"{prefix}.energy_max/power_max" if prefix else "energy_max/power_max"
        if self.power_max == 0.0 and self.energy_max > 0.0 and self.allow_unsafe_table1_combination:
            raise ConfigError(source, key, (
                "E_max > 0 with P_max = 0 is refused even with allow_unsafe_table1_combination: "
                "eq. (19) then asks for D = -K e / e_dot, without bound as the load comes to rest "
                "(about 1e159 Nm s/rad at float underflow), which no actuator can render"))
        if self.allow_unsafe_table1_combination:
            return
        if self.energy_max == 0.0 and self.power_max > 0.0:
            raise ConfigError(source, key, (
                "E_max = 0 with P_max > 0 is 'Undesirable (No energy is stored, but may be "
                "released)' per Table I of the paper; use both 0 (strictly dissipative) or both "
                "> 0 (passive), or set allow_unsafe_table1_combination: true"))
        if self.power_max == 0.0 and self.energy_max > 0.0:
            raise ConfigError(source, key, (
                "E_max > 0 with P_max = 0 is 'Undesirable (Energy may be stored but not "
                "released)' per Table I of the paper; use both 0 (strictly dissipative) or both "
                "> 0 (passive), or set allow_unsafe_table1_combination: true"))


@dataclass(frozen=True, kw_only=True)
class TorqueLoopConfig:
    """Torque control (9): tau_m = Kp (tau* - tau) + Kd (dtau* - dtau) + tau_ff."""

    kp: float = param(unit="Nm/Nm", ge=0.0, le=100.0, doc="proportional torque gain of (9)")
    kd: float = param(unit="s", ge=0.0, le=1.0, doc="torque-rate gain of (9)")
    feedforward_scale: float = param(unit="-", ge=0.0, le=1.0, doc="scales tau_ff (1 = eq. 11)")
    higher_derivatives: bool = param(doc="also the estimated load jerk q_ddd (filtered difference) in the "
                                         "feed-forward (11)/(14)")
    load_acceleration: LoadAcceleration = param(
        LoadAcceleration.OBSERVER,
        doc="q_dd in the rate term of (9), tau*_dot = K e_dot + D (q*_dd - q_dd), and in the feed-forward: "
            "observer (momentum observer, estimator.observer_bandwidth), difference (filtered second "
            "difference) or neglected (q_dd = 0, the paper's Sec. IV)")


@dataclass(frozen=True, kw_only=True)
class KalmanConfig:
    """The Kalman filter's process noise (sea_hil.control.kalman): what the model does not know."""

    motor_torque_noise: float = param(
        unit="Nm/sqrt(Hz)", ge=0.0, le=100.0,
        doc="white torque on the flywheel (current-loop and latency mismatch, cogging)")
    load_torque_noise: float = param(unit="Nm/sqrt(Hz)", ge=0.0, le=100.0, doc="white torque on the load")
    motor_disturbance_rate: float = param(
        unit="Nm/(s sqrt(Hz))", gt=0.0, le=1.0e4,
        doc="random walk of a slow torque on the flywheel (Coulomb friction, torque-constant error)")
    load_disturbance_rate: float = param(
        unit="Nm/(s sqrt(Hz))", gt=0.0, le=1.0e4,
        doc="random walk of the external torque on the load (hand, contact, friction): tau_ext")


@dataclass(frozen=True, kw_only=True)
class EstimatorConfig:
    """State estimation from encoder counts."""

    kind: EstimatorKind = param(
        EstimatorKind.KALMAN,
        doc="kalman (a Kalman filter on the SEA model: both encoders and the commanded current) or "
            "difference (backward difference + low-pass, a momentum observer for tau_ext)")
    velocity_cutoff: float = param(unit="Hz", gt=0.0,
                                   doc="difference: first-order low-pass after the backward difference")
    observer_bandwidth: float = param(
        20.0, unit="Hz", gt=0.0, le=1000.0,
        doc="difference: momentum observer of the load's external torque (hand, contact, friction): "
            "q_dd = (tau + tau_ext) / M for the torque loop's rate term")
    kalman: KalmanConfig = param(doc="kalman: the process noise of the filter's model")


@dataclass(frozen=True, kw_only=True)
class MonitorConfig:
    """Passivity monitor (eqs. 1, 2, 5)."""

    window: float = param(unit="s", gt=0.0, le=60.0, doc="sliding window of the classifier")
    tolerance: float = param(unit="J", ge=0.0, le=10.0, doc="energy below which the balance counts as equal")
    relative_tolerance: float = param(unit="-", ge=0.0, le=1.0,
                                      doc="added tolerance per J exchanged through the ports in the window")


@dataclass(frozen=True, kw_only=True)
class ControllerConfig:
    """``configs/controller.yaml``: the safety controller of Sec. III."""

    impedance: ImpedanceConfig = param()
    safety: SafetyConfig = param()
    torque_loop: TorqueLoopConfig = param()
    estimator: EstimatorConfig = param()
    monitor: MonitorConfig = param()
    stability_decay_rate: float = param(
        unit="1/s", ge=0.0, le=1000.0,
        doc="every closed-loop mode must decay at least this fast: spectral radius < exp(-rate h)")
    stability_min_damping: float = param(
        0.1, unit="-", ge=0.0, le=1.0,
        doc="every loop mode (not the rendered impedance) must have at least this damping ratio")


# --------------------------------------------------------------------- supervisor.yaml


@dataclass(frozen=True, kw_only=True)
class PolicyConfig:
    """A user's policy (``sea_hil.open_rig(...).run(policy)``): its time budget and errors."""

    budget: float = param(
        0.3, unit="periods", gt=0.0, le=1.0,
        doc="the policy may take this share of a control period (perf_counter); a slower call's result "
            "is discarded, the last safe request held, and the cycle counts as a loop overrun "
            "(max_consecutive_overruns of them: category 1 stop LOOP_OVERRUN)")
    max_errors: int = param(
        0, ge=0, le=1000,
        doc="consecutive policy errors (an exception, or a return that is no valid request: wrong type, "
            "NaN, negative K or D) held with the last safe request before the category 0 stop "
            "EXCEPTION; 0 = the first error stops")


@dataclass(frozen=True, kw_only=True)
class SupervisorConfig:
    """``configs/supervisor.yaml``: host-side watchdogs and stop behaviour."""

    max_missed_samples: int = param(ge=0, le=100,
                                    doc="consecutive bad feedback samples bridged; one more: category 0")
    heartbeat_timeout_periods: float = param(ge=1.0, le=100.0, doc="in heartbeat periods")
    stall_timeout_periods: float = param(ge=1.0, le=100.0, doc="in control periods")
    host_timing_cycles: int = param(
        10, ge=1, le=10_000,
        doc=("cycles, within the last twice as many, whose sample-to-command latency (a late sample's "
             "lateness included) exceeds rig.bus.command_latency, the range the stability check verified: "
             "a category 1 stop (HOST_TIMING)"))
    host_timing_action: LimitAction = param(
        LimitAction.STOP,
        doc=("stop: the category 1 stop HOST_TIMING; log: a warning, once per run (the development-bus "
             "profile: a transport slower than any verifiable latency); auto is stop"))
    max_consecutive_overruns: int = param(ge=1, le=10_000,
                                          doc="consecutive loop overruns before a category 1 stop")
    feedback_deadline: float = param(unit="periods", gt=0.0, lt=1.0,
                                      doc="wait for this cycle's feedback up to this fraction of a period")
    energy_margin: float = param(
        unit="-", ge=0.0, le=10.0,
        doc="energy check: delivered may exceed available by this share; power check: the window's "
            "excess above P_max may reach this share of P_max x power_excess_window")
    power_excess_window: float = param(
        0.05, unit="s", gt=0.0, le=10.0,
        doc="power check: int (P_act - P_max)+ dt over this window, against energy_margin P_max window")
    limit_action: LimitAction = param(
        LimitAction.AUTO,
        doc="what a violated energy or power check does: stop (category 1), log (a /log warning only), "
            "auto (stop with modulation release_aware, log with the paper's law: its reproduction)")
    stop_active_behaviour: bool = param(doc="category 1 stop when the monitor observes active behaviour")
    max_velocity: float = param(unit="rad/s", gt=0.0, doc="plausibility: fastest believable encoder speed")
    max_torque: float = param(unit="Nm", gt=0.0, doc="plausibility: largest believable spring torque")
    category1_duration: float = param(unit="s", gt=0.0, le=60.0,
                                      doc="damping-only phase before torque off")
    category1_damping: float = param(unit="Nm s/rad", ge=0.0, doc="D during the category 1 stop (K = 0)")
    stop_speed: float = param(
        0.3, unit="rad/s", gt=0.0, le=100.0,
        doc="a controlled stop (category 1, and every normal end) is complete, torque off, once the "
            "load is slower than this and a torque-off would release at most stop_release_power")
    stop_release_power: float = param(
        0.5, unit="-", gt=0.0, le=1.0,
        doc="share of P_max a torque-off may still release for a controlled stop to end before "
            "category1_duration (sea_hil.safety.release_bound.torque_off_peak, from the measured state)")
    model_check_window: float = param(unit="s", gt=0.0, le=1.0,
                                      doc="window of the motor-side momentum check (eq. 3)")
    model_check_tolerance: float = param(unit="Nm s", gt=0.0, le=1.0,
                                         doc="momentum residual allowed over the window, plus friction")
    model_check_relative: float = param(unit="-", ge=0.0, le=1.0,
                                        doc="plus this share of the net torque impulse (Kt, B uncertainty)")
    max_error_frames: int = param(
        10, ge=0, le=100_000,
        doc="CAN error frames tolerated within error_frame_window; one more: category 0 (a real bus sees "
            "the odd error frame); error-passive or bus-off stops at once")
    error_frame_window: float = param(1.0, unit="s", gt=0.0, le=600.0, doc="window of max_error_frames")
    max_clock_drift: float = param(
        0.02, unit="-", gt=0.0, le=0.5,
        doc="a node's clock (heartbeat Uptime) may run this share off the host's; more: category 0")
    bringup_timeout: float = param(unit="s", gt=0.0, le=60.0, doc="wait for each bring-up step")
    user_stop_category: int = param(ge=0, le=1, doc=(
        "stop category of an operator stop (Ctrl-C, SIGTERM, a script's stop): 1 = a controlled stop "
        "(damping only, the spring unloaded within P_max, torque off once the load is at rest, at most "
        "category1_duration); 0 = torque off at once (the free spring may release more than P_max)"))
    post_stop_observation: float = param(unit="s", ge=0.0, le=60.0,
                                         doc="Sync with torque off after a stop: the log shows its effect")
    policy: PolicyConfig = param(doc="a user's policy run through the Python API (docs/api.md)")


@dataclass(frozen=True, kw_only=True)
class Config:
    """Everything a run needs: rig, controller and supervisor."""

    rig: RigConfig
    controller: ControllerConfig
    supervisor: SupervisorConfig

    @property
    def K_nominal(self) -> float:
        """The nominal rendered stiffness, ``impedance.nominal_stiffness_ratio x k`` (Nm/rad): the
        one place it is computed."""
        return self.controller.impedance.nominal_stiffness_ratio * self.rig.plant.spring_stiffness
