# The paper's Sec. IV experiment (Figs. 6-7, modulation off; Figs. 8-10 first part, modulation on):
# a hand pulls the load to about +2 rad, holds, releases at 4.5 s, then pulls it to about -2 rad
# and releases at 9.7 s. The hand is a stiff spring-damper (20 Nm/rad) to a hand position; the
# hand goes to 2.3 rad so that against the rendered K = k/2 = 0.2755 Nm/rad the load holds at
# 20 * 2.3 / 20.2755 = 2.27 rad: 1/2 K q^2 = 0.71 J, K q = 0.63 Nm, the paper's "approx. 0.7 J,
# 0.66 Nm" without modulation.
description: "Sec. IV: pull to +2 rad, release at 4.5 s; pull to -2 rad, release at 9.7 s"
duration: 14.0
initial_state: {q: 0.0, theta: 0.0}
hand:
  stiffness: 20.0        # Nm/rad, a firm grip
  damping: 0.2           # Nm s/rad
  engage_time: 0.05      # s, grip tightens
  release_time: 0.005    # s, hand opens
  grabs:
    - {start: 1.0, target: 2.3, reach_time: 1.5, release: 4.5}
    - {start: 6.0, target: -2.3, reach_time: 1.5, release: 9.7}
