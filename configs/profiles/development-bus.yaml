# Host and virtual rig in two processes of one machine without SocketCAN; never with hardware.
#
# A host and `sea-hil sim` in two processes, joined by python-can's udp_multicast (the default
# without SocketCAN) or remote (websocket) interface:
#
#   sea-hil sim                                                       # terminal 1
#   sea-hil run --bus udp_multicast:ff11::5ea --profile development-bus   # terminal 2
#
# Such a bus crosses the kernel's network stack between two Python processes that share the CPU
# with everything else: a Sync's feedback comes back in well under a millisecond most of the
# time (docs/performance.md), but every few seconds one cycle takes several milliseconds, and a
# busy machine stalls either process for tens of milliseconds.  The shipped watchdogs are sized
# for a CAN bus (replies within 0.3 ms, jitter of a few us) and stop such a run as they should.
# This profile widens the timing watchdogs so that a development run completes; every check
# still runs and still stops the run when its (wider) bound is crossed.
#
# The loop's stability is checked for command latencies up to rig.bus.command_latency (0.5 ms,
# a CAN bus); such a bus's tail (p99 ~2 ms) goes beyond it, so the torque loop rings now and then.
# ONLY for the virtual rig: a real SEA under these settings could run on extrapolated feedback
# for 50 ms and its amplifier would hold a stale command for 150 ms instead of 20 ms, long enough
# for the flywheel to store energy no monitor saw.  Never use it against hardware; a real bench
# gets SocketCAN (or another CAN adapter) and the shipped values.
#
# The command latency of such a bus (Sync to feedback to command across two processes, 1-2 ms)
# is beyond any latency the loop can be verified stable for with these gains (check-config refuses
# 1.5 ms): the host-timing monitor, which stops a run whose latency leaves the verified range,
# only warns here (once per run; the summary counts the cycles).
supervisor:
  host_timing_action: log        # shipped: stop (HOST_TIMING, category 1)
  feedback_deadline: 0.8         # wait 4 ms of the 5 ms period for the feedback (shipped 0.5)
  max_missed_samples: 10         # bridge 50 ms of missed feedback (shipped 2 = 10 ms)
  stall_timeout_periods: 20      # control thread silent 100 ms before the stall watchdog (shipped 3)
  max_consecutive_overruns: 20   # 100 ms of overruns in a row (shipped 5)
rig:
  amplifier:
    command_timeout: 0.15        # s, the amplifier's own command watchdog, sent in Configure (shipped
                                 # 0.02); longer than the stall watchdog, which must act first
  bus:
    timing_uncertainty: 0.003    # s, how well the moment a command takes effect is known (shipped 0.001)
