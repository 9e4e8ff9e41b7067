"""The host: the imperative shell that drives a rig over any python-can bus.

Clocks (:mod:`.clock`: real time and lockstep) and the driver (:mod:`.driver`: bring-up, the
control loop, the stall watchdog, shutdown) around the pure control and safety core.  Never
imports the virtual rig: the same code drives it, a rig in another process, or hardware.
"""
