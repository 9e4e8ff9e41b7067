"""The virtual rig: what would be hardware and firmware on a real bench.

The plant of eqs. (3)-(4) with friction, current lag and encoders (:mod:`.plant`), the scenario's
world acting on the load (:mod:`.world`), and the encoder board and current amplifier firmware
speaking the protocol on a python-can bus (:mod:`.virtual_rig`, which wires the amplifier's state
machine :mod:`.amplifier`, the encoder node :mod:`.encoder_board`, the fault injector
:mod:`.faults` and the bus with its transmit-side faults :mod:`.faulty_bus`).  Never imports the
host, the control law or the safety layer: it is the device side of the protocol only.
"""
