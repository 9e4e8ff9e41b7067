# The paper's modulated experiment (Figs. 8-10) in full: the +-2 rad pulls of paper-pull-release
# (releases at 4.5 s and 9.7 s), then "almost +-4 rad (from 15 s)": the hand goes to +3.9 rad,
# released at 19.5 s, then to -3.9 rad, released at 24.7 s. Meant for safety.modulation: on (E_max = P_max = 0.25).
description: "Sec. IV, Figs. 8-10: +-2 rad pulls, then +-4 rad pulls from 15 s"
duration: 29.0
initial_state: {q: 0.0, theta: 0.0}
hand:
  stiffness: 20.0
  damping: 0.2
  engage_time: 0.05
  release_time: 0.005
  grabs:
    - {start: 1.0, target: 2.3, reach_time: 1.5, release: 4.5}
    - {start: 6.0, target: -2.3, reach_time: 1.5, release: 9.7}
    - {start: 15.0, target: 3.9, reach_time: 2.0, release: 19.5}
    - {start: 20.5, target: -3.9, reach_time: 2.0, release: 24.7}
