# The paper's Sec. IV experiment (Figs. 6-7, modulation off; Figs. 8-10 first part, modulation on):
# a hand pulls the load to about +2 rad, holds, releases at 4.5 s, then pulls it to about -2 rad
# and releases at 9.7 s. The hand is a stiff spring-damper (20 Nm/rad) to a hand position, so
# against the rendered K = k/2 = 0.2755 Nm/rad the load stays within ~0.03 rad of the hand.
description: "Sec. IV: pull to +2 rad, release at 4.5 s; pull to -2 rad, release at 9.7 s"
duration: 14.0
initial_state: {q: 0.0, theta: 0.0}
hand:
  stiffness: 20.0        # Nm/rad, a firm grip
  damping: 0.2           # Nm s/rad
  engage_time: 0.05      # s, grip tightens
  release_time: 0.005    # s, hand opens
  grabs:
    - {start: 1.0, from: 0.0, target: 2.0, reach_time: 1.5, release: 4.5}
    - {start: 6.0, from: 0.0, target: -2.0, reach_time: 1.5, release: 9.7}
