# Host-side watchdogs and the stop behaviour of the supervisor (IEC 60204-1 stop categories).
max_missed_samples: 2          # consecutive missing/late/stale/corrupt feedback bridged; one more = cat. 0
heartbeat_timeout_periods: 3   # node heartbeat timeout, in heartbeat periods (DBC GenMsgCycleTime)
stall_timeout_periods: 3       # stall watchdog: control thread not fed for this many periods
max_consecutive_overruns: 5    # consecutive loop overruns before a category 1 stop
host_timing_cycles: 10         # cycles (of the last 20) whose sample-to-command latency, a late sample's lateness
                               # included, exceeds rig.bus.command_latency (what check-config verified): cat. 1
host_timing_action: stop       # stop (HOST_TIMING, category 1) | log (a warning once per run: development bus only)
feedback_deadline: 0.5         # wait for this cycle's feedback up to this fraction of a period
energy_margin: 0.10            # energy check: an excursion may deliver 10 % more than the load could receive;
                               # power check: 10 % of P_max x power_excess_window above P_max
power_excess_window: 0.05      # s: int (P_act - P_max)+ dt over 50 ms (a release lasts ~0.1 s)
limit_action: auto             # stop (category 1) | log (warning) | auto: stop with release_aware, log with
                               # the paper's law (its reproduction shows where it exceeds its limits)
stop_active_behaviour: true    # category 1 stop when the passivity monitor observes active behaviour
max_velocity: 100.0            # rad/s, fastest believable load or flywheel speed (plausibility)
max_torque: 3.0                # Nm, largest believable spring torque (plausibility)
category1_duration: 1.0        # s of damping-only (K = 0) control before torque off
category1_damping: 0.04        # Nm s/rad during the category 1 stop
stop_speed: 0.3                # rad/s: a controlled stop (category 1, every normal end) is complete once the
stop_release_power: 0.5        # load is slower and a torque-off would release <= this share of P_max
model_check_window: 0.05       # s: motor-side momentum check B dtheta_dot = int (tau_m - tau) dt (eq. 3) ...
model_check_tolerance: 0.002   # Nm s: ... may be off by this, plus encoder quantisation, friction and ...
model_check_relative: 0.1      # ... 10 % of the net torque impulse (Kt, B); beyond that an encoder is wrong
max_error_frames: 10           # CAN error frames tolerated within error_frame_window; one more = cat. 0 ...
error_frame_window: 1.0        # ... s (error-passive or bus-off of the host's controller: cat. 0 at once)
max_clock_drift: 0.02          # a node's clock (heartbeat Uptime) may run 2 % off the host's; more = cat. 0
bringup_timeout: 2.0           # s to wait for each bring-up step
user_stop_category: 1          # an operator stop (Ctrl-C, SIGTERM): 1 = controlled (unloads within P_max), 0 = torque off
post_stop_observation: 0.25    # s of Sync with torque off after the stop: the log shows its effect
policy:                        # a user's policy run through the Python API (docs/api.md)
  budget: 0.3                  # share of a period a policy call may take; slower: result discarded, held, an overrun
  max_errors: 0                # consecutive policy errors (exception, invalid return) held before the category 0 stop
