# The reference swings the load from 0 to 1.5 rad; a soft wall at 1.0 rad stops it (one-sided
# spring-damper contact), and the load then presses on the wall until the reference returns.
description: "reference swings the load into a soft wall at 1.0 rad"
duration: 6.0
initial_state: {q: 0.0, theta: 0.0}
walls:
  - {position: 1.0, side: upper, stiffness: 5.0, damping: 0.02}
reference:
  moves:
    - {start: 1.0, duration: 1.0, to: 1.5}
    - {start: 3.5, duration: 1.0, to: 0.0}
