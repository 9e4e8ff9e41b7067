# The safety controller of Sec. III: impedance (7)/(8), torque loop (9) with feed-forward (11),
# energy/power modulation (16)-(19). Validated by sea_hil/config.py; `sea-hil check-config` prints
# the closed-loop margin these values give at the configured rate.
impedance:
  nominal_stiffness_ratio: 0.5 # K_nominal / k; the paper uses K = k/2 at 200 Hz
  damping_ratio: 1.0           # zeta of eq. (18)
  torque_law: cascaded         # cascaded = eq. (9) + (11); intrinsic = K = k, eqs. (13)-(15)
safety:
  modulation: release_aware    # release_aware = (16)-(19) + a hold-torque cap and a release reflex, so that
                               # an unexpected release stays within P_max (docs/controller.md); "on" = the
                               # paper's eqs. (16)-(19) alone (`--safety on`; `sea-hil experiment paper`
                               # runs it), which holds up to 0.371 Nm and releases that at 1.36 W or more;
                               # "off" = nominal K and D
  energy_max: 0.25             # E_p^max, J (Sec. IV)
  power_max: 0.25              # P_act^max, W (Sec. IV)
  dissipative_damping: 0.04    # Nm s/rad, D of the strictly dissipative mode (E_max = P_max = 0, K = 0)
  allow_unsafe_table1_combination: false
  release:                     # the release-aware law (modulation: release_aware; docs/controller.md)
    hold_torque_max: 0.0       # Nm; 0 = the largest hold the physical bound lets the reflex release within P_max
    detection_counts: 1        # load encoder counts of motion towards the spring torque that mean "let go"
    held_speed: 0.3            # rad/s: slower than this the load is held ...
    held_balance: 0.5          # ... and an external torque (hand, wall) balances >= this share of the spring
                               # torque (momentum observer): a load set moving from rest is no release
    min_torque: 0.03           # Nm: no reflex below this spring torque
    reflex_kp: 10.0            # Nm/Nm: the reflex nulls the spring torque, tau_m = -kp tau - kd tau_dot ...
    reflex_kd: 0.2             # s: ... clamped to the amplifier's torque
    reflex_time: 0.06          # s, longest reflex (it ends once the spring torque is nulled)
    allow_infeasible_hold: false
torque_loop:                   # chosen with sea_hil.control.stability (docs/controller.md, "Default gains")
  kp: 2.5                      # Nm/Nm: torque-error bandwidth sqrt(k (1 + kp) / B) = 6.9 Hz
  kd: 0.25                     # s: damps the motor/spring mode (zeta >= 0.1 at D_max of eq. 19, 1 ms latency)
  feedforward_scale: 1.0       # 1 = the full feed-forward of eq. (11)
  higher_derivatives: false    # no load jerk q_ddd in the feed-forward
  load_acceleration: observer  # q_dd in (9) and its feed-forward from the momentum observer; "neglected"
                               # is the paper's simplification: the load bounces (docs/controller.md)
estimator:
  kind: kalman                 # kalman: a Kalman filter on the SEA model (both encoders, the current);
                               # difference: backward differences + low-pass (docs/controller.md)
  kalman:                      # the filter's process noise: what its model of (3)-(4) does not know
    motor_torque_noise: 0.001  # Nm/sqrt(Hz), white torque on the flywheel (current lag, latency)
    load_torque_noise: 0.001   # Nm/sqrt(Hz), white torque on the load
    motor_disturbance_rate: 0.1  # Nm/(s sqrt(Hz)), random walk of a slow flywheel torque (friction)
    load_disturbance_rate: 0.5   # Nm/(s sqrt(Hz)), random walk of tau_ext (a hand, a contact): the trade-off
                                 # of chatter against rendering and release (docs/controller.md, "Chatter")
  velocity_cutoff: 200.0       # Hz, difference: delay h/2 + h(1-a)/a = 2.5 ms at 200 Hz
  observer_bandwidth: 20.0     # Hz, difference: momentum observer of tau_ext (q_dd for (9))
monitor:
  window: 1.0                  # s, sliding window of the behaviour classifier
  tolerance: 5.0e-3            # J: quantisation of the balance at rest (1 count of each encoder)
  relative_tolerance: 0.05     # + 5 % of the energy exchanged in the window (current-loop lag)
                               # + |torque step| x |flywheel speed| x rig.bus.timing_uncertainty per period
                               # + what a change of the measured Sync round trip can make of the
                               #   work and the storage (docs/controller.md, "Timing terms")
stability_decay_rate: 1.5      # 1/s: every closed-loop mode decays at least this fast (time constant
                               # <= 0.67 s), at every operating point, the modulation's extremes
                               # included: spectral radius < exp(-1.5 h) = 0.9925 at 200 Hz, 0.9985 at 1 kHz
stability_min_damping: 0.1     # and every loop mode (motor/spring, estimator, observer) damps with zeta >= 0.1
