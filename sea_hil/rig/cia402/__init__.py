"""A virtual CiA 402 servo drive (device side only) around the rig's plant, on a python-can bus.

Many labs drive their series-elastic actuator with a commercial servo drive speaking CANopen
(CiA 301) and the drive profile CiA 402 in cyclic synchronous torque mode (CST, mode 10), instead of
sea-hil's own DBC protocol.  :class:`VirtualCia402Drive` stands in for such a drive: python-canopen's
``LocalNode`` with the object dictionary of ``firmware_protocol/sea_hil_drive.eds``
(:func:`eds_path`), the CiA 402 state machine, SYNC-driven PDOs, heartbeat producer and consumer,
EMCY, and the same :class:`~sea_hil.rig.plant.Plant` and :class:`~sea_hil.rig.world.World` as
:class:`~sea_hil.rig.virtual_rig.VirtualRig`.  A master is not part of this package; the drive is
checked against python-canopen's ``canopen.BaseNode402``.

Modules: :mod:`.drive` (the drive on a bus: NMT, SDO, SYNC, PDOs, supervision, plant),
:mod:`.state_machine` (the CiA 402 state machine as pure tables), :mod:`.pdo` (PDO configuration and
transmission, pure), :mod:`.emergency` (EMCY codes, error register and history, pure),
:mod:`.supervision` (heartbeat consumer and deadlines, pure), :mod:`.scaling` (SI <-> counts and
per mille, pure), :mod:`.dictionary` (the EDS, object indices, write checks).
"""

from __future__ import annotations

from sea_hil.rig.cia402.dictionary import eds_path
from sea_hil.rig.cia402.drive import NmtState, VirtualCia402Drive
from sea_hil.rig.cia402.emergency import ErrorCode
from sea_hil.rig.cia402.state_machine import Command, State

__all__ = ["Command", "ErrorCode", "NmtState", "State", "VirtualCia402Drive", "eds_path"]
