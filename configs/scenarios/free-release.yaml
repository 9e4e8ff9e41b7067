# The load starts displaced by 1.5 rad and is let go at t = 0; no hand, no wall. theta = q/2 is
# the static state a hand holding the load against the nominal K = k/2 leaves behind
# (k (theta - q) = -K q).
description: "load starts 1.5 rad out, released at t = 0"
duration: 5.0
initial_state: {q: 1.5, theta: 0.75}
