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
torque_loop:                   # chosen with sea_hil.stability (docs/controller.md); kp 2, kd 0.01 is unstable
  kp: 0.0                      # Nm/Nm: the feed-forward tau_ff = tau* already gives unit gain on the error
  kd: 0.06                     # s: damps the motor/spring mode; the largest radius margin found at 200 Hz
  feedforward_scale: 1.0       # 1 = the full feed-forward of eq. (11)
  higher_derivatives: false    # the paper neglects q_dd, q_ddd (Sec. IV)
estimator:
  velocity_cutoff: 100.0       # Hz; delay h/2 + h(1-a)/a = 3.0 ms at 200 Hz
monitor:
  window: 1.0                  # s, sliding window of the behaviour classifier
  tolerance: 1.0e-3            # J
stability_margin: 0.005        # require closed-loop spectral radius < 0.995 (0.02 is not reachable
                               # at 200 Hz with K = k/2, zeta = 1: best found 0.9906, docs/controller.md)
