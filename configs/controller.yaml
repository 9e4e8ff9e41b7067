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
  allow_unsafe_table1_combination: false
torque_loop:
  kp: 2.0                      # Nm/Nm
  kd: 0.01                     # s
  feedforward_scale: 1.0       # 1 = the full feed-forward of eq. (11)
  higher_derivatives: false    # the paper neglects q_dd, q_ddd (Sec. IV)
estimator:
  velocity_cutoff: 50.0        # Hz
monitor:
  window: 1.0                  # s, sliding window of the behaviour classifier
  tolerance: 1.0e-3            # J
stability_margin: 0.02         # require closed-loop spectral radius < 0.98
