# The safety controller of Sec. III: impedance (7)/(8), torque loop (9) with feed-forward (11),
# energy/power modulation (16)-(19). Validated by sea_hil/config.py; `sea-hil check-config` prints
# the closed-loop margin these values give at the configured rate.
impedance:
  nominal_stiffness_ratio: 0.5 # K_nominal / k; the paper uses K = k/2 at 200 Hz
  damping_ratio: 1.0           # zeta of eq. (18)
  torque_law: cascaded         # cascaded = eq. (9) + (11); intrinsic = K = k, eqs. (13)-(15)
safety:
  modulation: "on"             # "on" = eqs. (16)-(19); "off" = nominal K and D
  energy_max: 0.25             # E_p^max, J (Sec. IV)
  power_max: 0.25              # P_act^max, W (Sec. IV)
  dissipative_damping: 0.04    # Nm s/rad, D of the strictly dissipative mode (E_max = P_max = 0, K = 0)
  allow_unsafe_table1_combination: false
torque_loop:                   # chosen with sea_hil.stability, docs/controller.md (kp 2, kd 0.01 is unstable)
  kp: 3.5                      # Nm/Nm: torque-error bandwidth sqrt(k (1 + kp) / B) = 7.8 Hz
  kd: 0.23                     # s: damps that motor/spring mode (and stays stable at D_max of eq. 19)
  feedforward_scale: 1.0       # 1 = the full feed-forward of eq. (11)
  higher_derivatives: false    # the paper neglects q_dd, q_ddd (Sec. IV)
estimator:
  velocity_cutoff: 100.0       # Hz; delay h/2 + h(1-a)/a = 2.7 ms at 200 Hz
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
