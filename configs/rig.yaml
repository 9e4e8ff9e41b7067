# The bench of the paper's Table II (Roozing, Groothuis, Stramigioli), plus what the paper does not
# list but a simulator and a driver need. SI units throughout; each key's unit is in its comment and
# in sea_hil/config.py, which validates this file.
plant:
  spring_stiffness: 0.551      # k, Nm/rad (Table II)
  load_inertia: 1.37e-3        # M, kg m^2 (Table II)
  motor_inertia: 1.02e-3       # B, kg m^2, motor + flywheel seen at the flywheel (Table II)
  belt_ratio: 3.75             # 60/16 speed reduction, motor shaft -> flywheel (Table II)
  friction:                    # not in the paper: plausible values for ball-bearing flywheels
    motor_viscous: 2.0e-4      # Nm s/rad at the flywheel (motor + belt)
    motor_coulomb: 4.0e-3      # Nm at the flywheel
    load_viscous: 5.0e-5       # Nm s/rad
    load_coulomb: 2.0e-3       # Nm
    coulomb_velocity: 0.05     # rad/s, tanh smoothing of Coulomb friction (no chatter)
  integration_step: 2.5e-4     # s, longest plant sub-step (exact ZOH of the linear part; friction and
                               # contact torques held per sub-step: stable for contact omega*h < 0.2)
encoders:
  motor_counts_per_rev: 2000   # counts/rev on the motor shaft (Table II); theta resolves 3.75x finer
  load_counts_per_rev: 2000    # counts/rev on the load (Table II)
  noise_counts: 0.0            # std of additive measurement noise in counts (0 = off)
  noise_seed: 1
amplifier:                     # a 24 V DC motor with a current-controlled amplifier (not in the paper)
  torque_constant: 0.0302      # Kt, Nm/A at the motor shaft
  current_limit: 10.0          # A, amplifier saturation (0.30 Nm motor, 1.13 Nm at the flywheel)
  current_time_constant: 5.0e-4  # s, first-order current-loop lag (~320 Hz bandwidth)
  command_timeout: 0.020       # s, power-on command watchdog (4 periods at 200 Hz)
  host_heartbeat_timeout: 0.3  # s, 3 host heartbeat periods
  supply_voltage: 24.0         # V
  max_velocity: 150.0          # rad/s at the flywheel, overvelocity trip
control_rate: 200              # Hz (Table II)
bus:
  interface: virtual           # any python-can interface: virtual, socketcan, remote, pcan, kvaser, ...
  channel: sea-hil             # e.g. can0, vcan0, ws://127.0.0.1:54701/
  bitrate: 1000000             # bit/s
  axis: 0                      # axis number in the low 4 bits of every frame ID
  timing_uncertainty: 0.001    # s, how well the host knows when a command takes effect (latency jitter
                               # of host + bus; the energy monitor and the momentum check allow for it)
  command_latency: 0.001       # s, sample -> command in effect, at most: Sync, feedback and AmpCommand at
                               # 1 Mbit/s (~0.45 ms) plus the host's compute (p99 ~0.5 ms, Python); the
                               # stability check covers 0..this, the supervisor stops a run beyond it
                               # (HOST_TIMING)
  development_bus: "udp_multicast:ff11::5ea"  # what `sea-hil sim` serves while interface is virtual:
                               # python-can's UDP multicast on an interface-local IPv6 group (never
                               # leaves the host); `sea-hil run --bus udp_multicast:ff11::5ea` joins it
