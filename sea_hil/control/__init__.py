"""The control law, pure and deterministic: the paper's impedance controller with its energy- and
power-based modulation (eqs. 7-19).

Reference q*(t) (:mod:`.reference`) -> state estimate from encoder counts (:mod:`.estimator`) ->
impedance and modulation (:mod:`.impedance`) -> torque loop and current (:mod:`.torque_loop`),
one cycle in :mod:`.controller`; the discrete-time stability check of the whole loop in
:mod:`.stability`.  No bus, clock, thread or file here (import-linter enforces it).
"""
