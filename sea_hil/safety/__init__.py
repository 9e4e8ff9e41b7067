"""The safety layer, pure and deterministic: what watches the controller and decides to stop.

The run's state machine with every host-side watchdog and the IEC 60204-1 stop categories
(:mod:`.supervisor`), the energy / passivity monitor of eqs. (1), (2), (5)
(:mod:`.energy_monitor`), and the flywheel momentum plausibility check of eq. (3)
(:mod:`.plausibility`).  No bus, clock, thread or file here (import-linter enforces it).
"""
