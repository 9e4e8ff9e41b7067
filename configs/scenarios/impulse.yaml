# A short knock on the load: a 20 ms half-sine torque pulse of 0.3 Nm peak at 1 s
# (angular impulse 2/pi * 0.3 Nm * 0.02 s = 3.8e-3 Nm s, ~2.8 rad/s on the load alone).
description: "20 ms, 0.3 Nm half-sine torque pulse at 1 s"
duration: 4.0
initial_state: {q: 0.0, theta: 0.0}
pulses:
  - {start: 1.0, duration: 0.02, torque: 0.3, shape: half_sine}
