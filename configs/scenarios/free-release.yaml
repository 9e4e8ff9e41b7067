# The load starts 1.5 rad out and is let go at t = 0; no hand, no wall. The spring starts with the
# torque the law in force holds the load there with, as if a hand had held it until t = 0:
# K q = 0.413 Nm with modulation off (theta = q/2: k (theta - q) = -K q), 2 E_max / q with the
# energy limit, the release-aware law's cap. The controller starts from rest, knowing nothing.
description: "load starts 1.5 rad out, held by the law in force, released at t = 0"
duration: 5.0
initial_state: {q: 1.5, held: true}
