"""The drive's object dictionary: the EDS, the object indices, and the rules of an accepted write.

The EDS (``firmware_protocol/sea_hil_drive.eds``, :func:`eds_path`) is the single description of
the objects, shared by the drive and any master (``canopen.BaseNode402(node_id, eds_path())``).
This module holds the indices the drive code names and the checks a write must pass before the
drive accepts it, each refusal a CiA 301 SDO abort code (:data:`ABORT_RANGE` etc.): a value outside
the object's LowLimit/HighLimit (:func:`check_range`), a PDO COB-ID, transmission type or mapping
entry the drive cannot serve (:func:`check_cob_id`, :func:`check_transmission_type`,
:func:`check_mapping_entry`).  The drive raises them as ``canopen.SdoAbortedError``.
"""

from __future__ import annotations

from pathlib import Path

import canopen
from canopen import objectdictionary
from canopen.objectdictionary import ODVariable

from sea_hil import resources

#: the EDS's file name in firmware_protocol/ (package data sea_hil/_data/firmware in a wheel)
EDS_NAME = "sea_hil_drive.eds"

# --- communication profile (CiA 301)
DEVICE_TYPE = 0x1000
ERROR_REGISTER = 0x1001
ERROR_FIELD = 0x1003
COB_ID_SYNC = 0x1005
CYCLE_PERIOD = 0x1006
SYNC_WINDOW = 0x1007
COB_ID_EMCY = 0x1014
CONSUMER_HEARTBEAT = 0x1016
PRODUCER_HEARTBEAT = 0x1017
SYNC_OVERFLOW = 0x1019
RPDO_COMM, RPDO_MAP, TPDO_COMM, TPDO_MAP = 0x1400, 0x1600, 0x1800, 0x1A00
# --- manufacturer objects
LOAD_ENCODER = 0x2100  # sub 1: load position actual value, load encoder counts
QUICK_STOP_SLOPE = 0x2101  # per mille of rated torque per second
# --- drive profile (CiA 402)
ABORT_CONNECTION = 0x6007
ERROR_CODE = 0x603F
CONTROLWORD = 0x6040
STATUSWORD = 0x6041
QUICK_STOP_OPTION = 0x605A
SHUTDOWN_OPTION = 0x605B
DISABLE_OPERATION_OPTION = 0x605C
FAULT_REACTION_OPTION = 0x605E
MODES = 0x6060
MODES_DISPLAY = 0x6061
POSITION = 0x6064
VELOCITY = 0x606C
TARGET_TORQUE = 0x6071
MAX_TORQUE = 0x6072
MAX_CURRENT = 0x6073
RATED_CURRENT = 0x6075
RATED_TORQUE = 0x6076
TORQUE_ACTUAL = 0x6077
CURRENT_ACTUAL = 0x6078
TORQUE_SLOPE = 0x6087
INTERPOLATION_PERIOD = 0x60C2
SUPPORTED_MODES = 0x6502

#: modes of operation (0x6060) the drive accepts: 0 = no mode (no torque), 10 = CST
NO_MODE = 0
CYCLIC_SYNCHRONOUS_TORQUE = 10
SUPPORTED_MODE_CODES = frozenset({NO_MODE, CYCLIC_SYNCHRONOUS_TORQUE})

# --- SDO abort codes (CiA 301)
ABORT_UNSUPPORTED_ACCESS = 0x06010000
ABORT_READ_ONLY = 0x06010002
ABORT_NO_OBJECT = 0x06020000
ABORT_CANNOT_MAP = 0x06040041
ABORT_PDO_LENGTH = 0x06040042
ABORT_INCOMPATIBLE = 0x06040043
ABORT_RANGE = 0x06090030
ABORT_TOO_HIGH = 0x06090031
ABORT_TOO_LOW = 0x06090032
ABORT_DEVICE_STATE = 0x08000022
ABORT_NO_DATA = 0x08000024

# --- COB-ID bits
PDO_INVALID = 1 << 31
NO_RTR = 1 << 30  # PDO: no RTR allowed; 0x1005: the device generates SYNC
EXTENDED_FRAME = 1 << 29
CAN_ID_MASK = 0x7FF

#: transmission types a PDO may have: 0-240 synchronous, 254/255 event-driven (no RTR types)
SYNCHRONOUS_MAX = 240
EVENT_DRIVEN = frozenset({254, 255})


def eds_path() -> Path:
    """The drive's EDS: ``firmware_protocol/sea_hil_drive.eds`` (package data in a wheel)."""
    return Path(resources._data_root("firmware")) / EDS_NAME


def load_object_dictionary(node_id: int) -> objectdictionary.ObjectDictionary:
    """The EDS imported for ``node_id`` ($NODEID resolved in the default COB-IDs)."""
    return canopen.import_od(str(eds_path()), node_id)


def check_range(od: ODVariable, value: int | float) -> int | None:
    """The abort code for a value outside the object's LowLimit/HighLimit, else None."""
    if od.max is not None and value > od.max:
        return ABORT_TOO_HIGH
    if od.min is not None and value < od.min:
        return ABORT_TOO_LOW
    return None


def restricted_can_id(can_id: int) -> bool:
    """CiA 301's restricted CAN-IDs (NMT, SYNC/EMCY of any node, TIME, SDO, heartbeat, LSS)."""
    return (can_id == 0x000 or 0x001 <= can_id <= 0x07F or 0x101 <= can_id <= 0x180
            or 0x581 <= can_id <= 0x5FF or 0x601 <= can_id <= 0x67F or 0x6E0 <= can_id <= 0x6FF
            or 0x701 <= can_id <= 0x77F or 0x780 <= can_id <= 0x7FF)


def check_cob_id(new: int, old: int) -> int | None:
    """The abort code for a PDO COB-ID write (CiA 301), else None.

    29-bit identifiers are not supported; a valid PDO's CAN-ID cannot change (disable it first);
    a PDO cannot be enabled on a restricted CAN-ID.
    """
    if new & EXTENDED_FRAME:
        return ABORT_RANGE
    if new & PDO_INVALID:
        return None
    if not old & PDO_INVALID and new & CAN_ID_MASK != old & CAN_ID_MASK:
        return ABORT_RANGE
    if restricted_can_id(new & CAN_ID_MASK):
        return ABORT_RANGE
    return None


def check_transmission_type(value: int) -> int | None:
    """The abort code for a transmission type the drive does not serve (RTR types 241-253)."""
    if value <= SYNCHRONOUS_MAX or value in EVENT_DRIVEN:
        return None
    return ABORT_RANGE


def decode_mapping_entry(value: int) -> tuple[int, int, int]:
    """A mapping entry (index << 16 | sub-index << 8 | bits) as (index, sub-index, bits)."""
    return value >> 16, (value >> 8) & 0xFF, value & 0xFF


def is_dummy(index: int) -> bool:
    """Whether ``index`` is a dummy-mapping data type entry (0x0002-0x0007: skip in an RPDO)."""
    return 0x0001 <= index <= 0x0007


def mapped_variable(od: objectdictionary.ObjectDictionary, index: int, subindex: int) -> ODVariable | None:
    """The variable a mapping entry names, or None if the dictionary has none."""
    if index not in od:
        return None
    obj = od[index]
    if isinstance(obj, ODVariable):
        return obj if subindex == 0 else None
    if subindex not in obj:
        return None
    var = obj[subindex]
    return var if isinstance(var, ODVariable) else None


def check_mapping_entry(od: objectdictionary.ObjectDictionary, value: int, *, receive: bool) -> int | None:
    """The abort code for a PDO mapping entry the drive cannot map, else None.

    The entry must name an existing, PDO-mappable object (an RPDO's: writable, or a dummy type;
    a TPDO's: readable) with exactly its size in bits (whole objects, byte granularity).
    """
    if value == 0:
        return None
    index, subindex, bits = decode_mapping_entry(value)
    var = mapped_variable(od, index, subindex)
    if var is None:
        return ABORT_NO_OBJECT
    dummy = is_dummy(index)
    if dummy and not receive:
        return ABORT_CANNOT_MAP
    if not dummy and not var.pdo_mappable:
        return ABORT_CANNOT_MAP
    if not dummy and (not var.writable if receive else not var.readable):
        return ABORT_CANNOT_MAP
    if not var.fixed_size or bits != len(var) or bits % 8:
        return ABORT_INCOMPATIBLE
    return None
