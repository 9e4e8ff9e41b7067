"""The virtual CiA 402 servo drive: python-canopen's ``LocalNode`` around the SEA plant, on a bus.

:class:`VirtualCia402Drive` stands in for a commercial servo drive in cyclic synchronous torque
mode (CST, mode 10) driving the motor of the rig's series-elastic actuator
(:class:`sea_hil.rig.plant.Plant`, eqs. (3)-(4), with the scenario's :class:`~sea_hil.rig.world.World`
on the load).  It speaks CANopen (CiA 301) and the drive profile (CiA 402) on any
``can.BusABC``, with the object dictionary of ``firmware_protocol/sea_hil_drive.eds``
(:func:`~sea_hil.rig.cia402.dictionary.eds_path`), and satisfies python-canopen's own master,
``canopen.BaseNode402`` (see ``tests/test_cia402_drive.py``).  The parts, each documented where
it is implemented: :mod:`.state_machine` (the CiA 402 state machine, pure tables),
:mod:`.pdo` (when PDOs go out and are applied), :mod:`.emergency` (EMCY codes, 0x1001, 0x1003),
:mod:`.supervision` (heartbeat consumer, SYNC and RPDO deadlines), :mod:`.scaling` (SI <-> counts
and per mille), :mod:`.dictionary` (object indices and the rules of an accepted write).

Units.  SI inside (rad, rad/s, Nm, A, s); counts and per mille only at the object dictionary's edge
(:mod:`.scaling`).  Torques are at the motor shaft: 0x6071 target torque is per mille of 0x6076
motor rated torque (mNm), the current command is ``tau / Kt`` (``amplifier.torque_constant``),
clamped to 0x6072 max torque, 0x6073 max current (per mille of 0x6075 motor rated current, mA)
and the amplifier's ``current_limit``.  0x6064 counts motor-encoder increments (``floor(theta
belt_ratio cpr / 2 pi)``), 0x606C increments/s, vendor object 0x2100:01 load-encoder counts
(both sampled by :class:`~sea_hil.rig.plant.EncoderModel`, with the encoders' configured noise).
At power-on (and reset application) the drive derives 0x6076 = Kt x 0x6075, 0x6072 and 0x6073
(the amplifier's current limit) and 0x60C2 (the control period) from ``config.rig``; the EDS's
defaults are those of the shipped ``configs/rig.yaml``.

NMT (CiA 301).  Power-on is the first :meth:`~VirtualCia402Drive.pump` (lockstep) or
:meth:`~VirtualCia402Drive.start` (real time): boot-up message, PRE-OPERATIONAL; start, stop,
enter pre-operational, reset node (application: every object to its power-on value, faults
cleared, the state machine from NOT READY TO SWITCH ON; the plant keeps moving) and reset
communication (0x1000-0x1FFF to power-on values), each reset with a new boot-up and supervision
started afresh.  PDOs only in OPERATIONAL; SDO in PRE-OPERATIONAL and OPERATIONAL (not STOPPED);
EMCY in PRE-OPERATIONAL and OPERATIONAL; heartbeats (0x1017, ms) in every state after boot, in the
drive's clock.  A SYNC is consumed in every NMT state (in lockstep it is the tick of plant time),
its PDO part only in OPERATIONAL.

SDO.  python-canopen's SDO server on every object; live values (statusword, actual values, error
objects) are read callbacks; every write is checked first (:mod:`.dictionary`): a value outside the
EDS's LowLimit/HighLimit is refused with abort 0x06090031/0x06090032, an unsupported mode with
0x06090030, a PDO COB-ID, transmission type or mapping that the drive cannot serve with the CiA
301 codes (mapping a PDO that is valid or whose sub-index 0 is not 0: 0x06010000; an object that
cannot be mapped: 0x06040041; more than 64 bits: 0x06040042; a wrong length: 0x06040043), 0x1019
while 0x1006 is not 0 with 0x08000022.  A write of 0x6040 takes effect at once (an RPDO's at its
SYNC); a write of 0x6060 shows in 0x6061 from the next SYNC on.

SYNC (COB-ID 0x1005, default 0x80).  Lockstep, on each SYNC: (1) the synchronous RPDOs received
since the previous SYNC are applied (transmission type 0-240; 254/255 were applied on arrival),
(2) 0x6061 takes the mode in 0x6060, (3) the plant advances exactly one control period with the
current command of (1) (a stop that finished in the previous period completes first), (4) the
encoders, velocity, torque and current are sampled into 0x6064, 0x606C, 0x6077, 0x6078, 0x2100:01,
the monitors run (over-velocity, heartbeat, SYNC and RPDO deadlines), (5) every TPDO due is sent
(type 1-240: every n-th SYNC; 0: when its data changed), (6) ``on_truth`` gets the ground truth of
the sample.  The sample sent at the k-th SYNC is the plant at t = k h (h = ``config.rig.period``):
like :class:`~sea_hil.rig.virtual_rig.VirtualRig` in lockstep, a setpoint acts over the period that
ends at the next sample (no transport delay).  Real time: the plant runs continuously against the
clock (from the first SYNC on: until then it holds its initial state); on a SYNC it is advanced to
"now" with the command in force, then (1), (2), (4)-(6).  With 0x1019 > 0 the SYNC carries a
counter (byte 0, 1..0x1019) and a TPDO's SYNC start value (sub-index 6) picks the SYNC of its first
transmission; a SYNC of another length than 0x1019 says is still processed and raises EMCY 0x8240
(cleared by the next good one).  0x1007 synchronous window (us): a synchronous RPDO arriving later
than that after the SYNC is discarded for that cycle (counted in ``rpdos_outside_window``).
0x1006 communication cycle period (us) and 0x60C2 are stored and readable (the lockstep period is
``config.rig.period`` whatever they hold); 0x1006 > 0 arms the SYNC-loss supervision.

Supervision, while the power stage is on, takes the 0x6007 abort connection reaction (0 none,
1 fault, 2 disable voltage, 3 quick stop) and sends an EMCY: a monitored heartbeat (0x1016 entry
``node_id << 16 | time_ms``; armed by that node's first heartbeat) missing for longer than its
time (0x8130, error register bit 4; EMCY data byte 0 = the node ID); no SYNC for longer than 3 x
0x1006 once SYNCs came (0x8700, the CiA 402 "sync controller" code); an RPDO with an event timer
(sub-index 5, ms) missing for longer than that (0x8250); NMT stop or reset communication while the
power stage is on (0x8100).
Without the power stage on (or with reaction 0, 2, 3) the loss is a condition: EMCY, error
register, statusword warning bit, until the input is back (then the error-reset EMCY 0x0000 once
no error is left).

Faults (transition 13, fault reaction per 0x605E, then FAULT): over-velocity |theta_dot| >
``amplifier.max_velocity`` (0x8400; fault reset refused while it lasts), an abort-connection
fault (above), an injected one (:meth:`VirtualCia402Drive.inject_fault`, or a scenario's
``amplifier_fault`` at its time: internal 0x5000, overcurrent 0x2310, overtemperature 0x4310,
undervoltage 0x3220; the scenario's other fault kinds belong to VirtualRig's DBC protocol and are
ignored with a warning).  Each fault is an EMCY (code, error register, 0x603F, 0x1003); fault reset
(controlword bit 7 rising edge, transition 15) clears it and sends the error-reset EMCY.  The
drive never resets itself.  There is no following-error supervision: CST has no position loop.

Time.  Lockstep (default): no thread; :meth:`~VirtualCia402Drive.pump` handles every pending frame
and the due heartbeats, timers and event-driven TPDOs, and returns; the timers run on ``clock``
(default: the plant time, which advances one period per SYNC), so everything is deterministic.
Torque ramps (quick stop, slow down, fault reaction) advance with the plant: in lockstep one period
per SYNC (a ramp waits for SYNCs, as the plant does), in real time with the clock.  Real time:
:meth:`~VirtualCia402Drive.start` runs the same in a daemon thread against ``time.monotonic``.
:meth:`~VirtualCia402Drive.pump`, ``start``, ``stop``, ``shutdown``, ``inject_fault`` and ``value``
take the drive's lock (so does the real-time thread for each batch of frames).
"""

from __future__ import annotations

import contextlib
import dataclasses
import enum
import threading
import time
from collections.abc import Callable

import can
import canopen
from canopen import SdoAbortedError, objectdictionary
from canopen.nmt import NmtSlave
from canopen.objectdictionary import ODVariable

from sea_hil.config.model import Config
from sea_hil.config.scenario import AmplifierFaultCause, FaultKind, FaultSpec, Scenario
from sea_hil.rig.cia402 import dictionary as d
from sea_hil.rig.cia402 import scaling
from sea_hil.rig.cia402 import state_machine as sm
from sea_hil.rig.cia402.emergency import Emcy, ErrorCode, ErrorLog
from sea_hil.rig.cia402.pdo import PdoConfig, Rpdo, Tpdo, pack, read_config, unpack
from sea_hil.rig.cia402.supervision import HeartbeatConsumer, Watch
from sea_hil.rig.plant import EncoderModel, Plant, PlantState, Truth
from sea_hil.rig.timing import TOLERANCE, HeartbeatTimer
from sea_hil.rig.world import World

#: s, longest idle wait of the real-time thread
MAX_IDLE = 0.005
#: s past a due time the real-time thread wakes, so the timer comparison is past it
IDLE_SLACK = 1e-4
#: SYNC lost after this many communication cycle periods (0x1006) without one
SYNC_LOSS_PERIODS = 3
#: the number of RPDOs and TPDOs the EDS has
RPDO_COUNT, TPDO_COUNT = 2, 4
#: the codes of the scenario's amplifier_fault causes
INJECTED_CODES: dict[AmplifierFaultCause, int] = {
    AmplifierFaultCause.INTERNAL: ErrorCode.DEVICE_HARDWARE,
    AmplifierFaultCause.OVERCURRENT: ErrorCode.CONTINUOUS_OVER_CURRENT,
    AmplifierFaultCause.OVERTEMPERATURE: ErrorCode.DRIVE_TEMPERATURE,
    AmplifierFaultCause.UNDERVOLTAGE: ErrorCode.DC_LINK_UNDER_VOLTAGE,
}


class NmtState(enum.IntEnum):
    """The NMT states (CiA 301), value = the heartbeat's state byte."""

    INITIALISING = 0
    STOPPED = 4
    OPERATIONAL = 5
    PRE_OPERATIONAL = 127


#: NMT command specifiers (CiA 301)
NMT_START, NMT_STOP, NMT_PRE_OPERATIONAL, NMT_RESET_NODE, NMT_RESET_COMMUNICATION = 1, 2, 128, 129, 130
#: python-canopen's NMT command name for each state the drive enters
_NMT_NAMES = {NmtState.INITIALISING: "INITIALISING", NmtState.STOPPED: "STOPPED",
              NmtState.OPERATIONAL: "OPERATIONAL", NmtState.PRE_OPERATIONAL: "PRE-OPERATIONAL"}

#: objects whose (sub-index 0) value the drive keeps at hand, updated on every accepted write
_CACHED = (d.COB_ID_SYNC, d.CYCLE_PERIOD, d.SYNC_WINDOW, d.COB_ID_EMCY, d.PRODUCER_HEARTBEAT,
           d.SYNC_OVERFLOW, d.QUICK_STOP_SLOPE, d.ABORT_CONNECTION, d.QUICK_STOP_OPTION, d.SHUTDOWN_OPTION,
           d.DISABLE_OPERATION_OPTION, d.FAULT_REACTION_OPTION, d.MODES, d.TARGET_TORQUE, d.MAX_TORQUE,
           d.MAX_CURRENT, d.RATED_CURRENT, d.RATED_TORQUE, d.TORQUE_SLOPE)
_OPTION_CODES = (d.QUICK_STOP_OPTION, d.SHUTDOWN_OPTION, d.DISABLE_OPERATION_OPTION, d.FAULT_REACTION_OPTION)
_PDO_PARAMETERS = range(d.RPDO_COMM, d.TPDO_MAP + TPDO_COUNT)


class _DriveNmt(NmtSlave):
    """python-canopen's NMT slave with the drive deciding what a command does and no heartbeat task.

    ``NmtSlave`` would send the heartbeat with a python-can cyclic task on the wall clock and keep
    INITIALISING after a reset command; the drive sends its heartbeat in its own clock and runs the
    resets itself (boot-up, PRE-OPERATIONAL).
    """

    def __init__(self, node_id: int, local_node: canopen.LocalNode,
                 on_command: Callable[[int], None]) -> None:
        super().__init__(node_id, local_node)
        self._on_command = on_command

    def on_command(self, can_id: int, data: bytearray, timestamp: float) -> None:
        """An NMT frame: the drive's handler gets the command if it addresses this node (or all)."""
        if len(data) >= 2 and data[1] in (self.id, 0):
            self._on_command(data[0])

    def start_heartbeat(self, heartbeat_time_ms: int) -> None:
        """No cyclic task: the drive produces the heartbeat (0x1017) in its own clock."""

    def stop_heartbeat(self) -> None:
        """No cyclic task to stop."""

    def update_heartbeat(self) -> None:
        """No cyclic task to update."""


class _DriveNode(canopen.LocalNode):
    """python-canopen's ``LocalNode`` with the drive's NMT and a hook after every stored write."""

    def __init__(self, node_id: int, od: objectdictionary.ObjectDictionary,
                 on_nmt: Callable[[int], None], after_write: Callable[[int, int, bytes], None]) -> None:
        super().__init__(node_id, od)
        # LocalNode registers NmtSlave.on_write for 0x1017, which starts a python-can cyclic task on
        # the wall clock; the drive's own heartbeat replaces it (LocalNode has no public way to drop
        # a write callback).
        self._write_callbacks.remove(self.nmt.on_write)
        self.nmt = _DriveNmt(node_id, self, on_nmt)
        self._after_write = after_write

    def set_data(self, index: int, subindex: int, data: bytes, check_writable: bool = False) -> None:
        """Check (write callbacks), store, then let the drive act on the stored value."""
        super().set_data(index, subindex, data, check_writable)
        self._after_write(index, subindex, bytes(data))


class VirtualCia402Drive:
    """A CiA 402 servo drive in cyclic synchronous torque mode around the SEA plant, on a bus.

    ``bus``: any python-can bus (the drive reads and writes it; it is not closed here).
    ``config``: the rig (plant, amplifier, encoders, control period) from ``config.rig``.
    ``scenario``: the world acting on the load (hand, walls, pulses) and its initial state.
    ``node_id``: 1..127.  ``lockstep``: no thread, :meth:`pump` (default) or real time
    (:meth:`start`).  ``clock``: the timers' time base in s (default: plant time in lockstep,
    ``time.monotonic`` in real time).  ``on_truth(Truth)`` at every SYNC sample,
    ``on_event(t, level, text)`` for NMT, state-machine, fault and EMCY events (t = plant time).
    """

    def __init__(self, bus: can.BusABC, config: Config, scenario: Scenario, *, node_id: int = 1,
                 lockstep: bool = True, clock: Callable[[], float] | None = None,
                 on_truth: Callable[[Truth], None] | None = None,
                 on_event: Callable[[float, str, str], None] | None = None) -> None:
        if not 1 <= node_id <= 127:
            raise ValueError(f"CANopen node ID must be 1..127, got {node_id!r}")
        rig = config.rig
        self.bus = bus
        self.config = config
        self.scenario = scenario
        self.node_id = node_id
        self.lockstep = lockstep
        self.on_truth = on_truth
        self.on_event = on_event
        self.world = World(scenario.config, scenario.source)
        self.world.check(rig)
        self.plant = Plant(rig, rig.period)
        self.encoders = EncoderModel(rig)
        self.dt = rig.period
        self.state: PlantState = self.world.initial_state(rig)
        self.t = 0.0  # plant (scenario) time, s
        self.truth: Truth | None = None
        if clock is None:
            clock = (lambda: self.t) if lockstep else time.monotonic
        self.clock = clock
        self._kt = rig.amplifier.torque_constant
        self._amp_limit = rig.amplifier.current_limit
        self._max_velocity = rig.amplifier.max_velocity
        self._counts_per_rad = scaling.counts_per_rad(rig.encoders.motor_counts_per_rev, rig.plant.belt_ratio)
        # the drive's state
        self.machine = sm.Machine()
        self.errors = ErrorLog()
        self.consumer = HeartbeatConsumer()
        self.sync_watch = Watch()
        self._rpdo_watches: dict[int, Watch] = {}
        self._nmt = NmtState.INITIALISING
        self._powered = False
        self._options = sm.DEFAULT_OPTIONS
        self._controlword = 0
        self._mode = d.NO_MODE  # in force (0x6061)
        self._demand = 0.0  # Nm at the motor shaft, held over the coming period
        self._last_stop: sm.Stop | None = None
        self._current = 0.0  # A, the current command in force
        self._limit = self._amp_limit  # A, the current limit in force
        self._limited = False  # internal limit active (statusword bit 11)
        self._position = self._velocity = self._load_position = 0
        self._torque_actual = self._current_actual = 0
        self._heartbeat: HeartbeatTimer | None = None
        self._last_sync: float | None = None
        self._rpdos: dict[int, Rpdo] = {}  # CAN-ID -> RPDO
        self._tpdos: list[Tpdo] = []
        self._pdo_dirty = True
        self._injections: list[tuple[float, int, str]] = []  # scenario amplifier faults (at, code, text)
        self._params: dict[int, int] = {}
        self.scenario_running = False
        #: SYNCs processed; synchronous RPDOs discarded for arriving after the SYNC window
        self.syncs = 0
        self.rpdos_outside_window = 0
        # python-canopen: the object dictionary, the node, a network used only to send
        self.object_dictionary = d.load_object_dictionary(node_id)
        self.node = _DriveNode(node_id, self.object_dictionary, self._nmt_command, self._after_write)
        self.node.add_read_callback(self._on_read)
        self.node.add_write_callback(self._on_write)
        self.network = canopen.Network(bus)  # no notifier: the drive reads the bus itself
        self.network.add_node(self.node)
        self._live: dict[tuple[int, int], Callable[[], int]] = {
            (d.STATUSWORD, 0): lambda: self.statusword,
            (d.POSITION, 0): lambda: self._position,
            (d.VELOCITY, 0): lambda: self._velocity,
            (d.TORQUE_ACTUAL, 0): lambda: self._torque_actual,
            (d.CURRENT_ACTUAL, 0): lambda: self._current_actual,
            (d.LOAD_ENCODER, 1): lambda: self._load_position,
            (d.MODES_DISPLAY, 0): lambda: self._mode,
            (d.ERROR_REGISTER, 0): lambda: self.errors.register,
            (d.ERROR_CODE, 0): lambda: self.errors.fault_code,
        }
        self._lock = threading.RLock()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._rt_plant_clock = 0.0
        #: why the real-time thread died (None while it runs or never failed)
        self.failure: BaseException | None = None
        self._schedule_injections(scenario.faults)
        self._power_on_values()
        self._reload()

    # ------------------------------------------------------------------ public API

    def pump(self, timeout: float = 0.0) -> int:
        """Lockstep: handle every pending frame, then due heartbeats and timers; frames handled.

        ``timeout`` (s) is how long to wait for the first frame (0 = do not wait).  The first call
        powers the drive on (boot-up message).
        """
        with self._lock:
            self._ensure_powered()
        n = 0
        msg = self.bus.recv(timeout=timeout)
        with self._lock:
            while msg is not None:
                self._handle(msg, self.clock())
                n += 1
                msg = self.bus.recv(timeout=0)
            self._housekeeping(self.clock())
        return n

    def start(self) -> None:
        """Real time: power on and run the drive in a daemon thread against ``clock``."""
        if self._thread is not None:
            raise RuntimeError("virtual CiA 402 drive already running")
        with self._lock:
            self._ensure_powered()
            self._rt_plant_clock = self.clock()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="sea-hil-cia402-drive", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the real-time thread (joins it) and switch the power stage off."""
        if self._thread is not None:
            self._stop.set()
            self._thread.join()
            self._thread = None
        self.shutdown()

    def shutdown(self) -> None:
        """Power stage off at once, as on disable voltage (the state goes to SWITCH ON DISABLED)."""
        with self._lock:
            if self.machine.power_stage_on:
                step = sm.command(self.machine, sm.Command.DISABLE_VOLTAGE, self._options)
                if step.machine.power_stage_on:  # FAULT REACTION ACTIVE: the reaction ends now
                    step = sm.stop_complete(step.machine)
                self._set_machine(step, "drive shut down")

    def inject_fault(self, code: int = ErrorCode.DEVICE_HARDWARE, text: str = "injected") -> None:
        """A fault with EMCY error ``code`` (0x1000-0xFFFF) now: transition 13, the fault reaction."""
        if not 0x1000 <= code <= 0xFFFF:
            raise ValueError(f"EMCY error code must be 0x1000..0xFFFF, got 0x{code:04X}")
        with self._lock:
            self._fault(code, text)

    @property
    def drive_state(self) -> sm.State:
        """The CiA 402 state."""
        return self.machine.state

    @property
    def nmt_state(self) -> NmtState:
        """The NMT state."""
        return self._nmt

    @property
    def statusword(self) -> int:
        """0x6041 as it reads now."""
        m = self.machine
        return sm.statusword(m.state, warning=self.errors.warning,
                             target_reached=m.state is sm.State.QUICK_STOP_ACTIVE and m.stop is None,
                             internal_limit=self._limited and m.power_stage_on,
                             follows_command=m.applies_target and self._mode == d.CYCLIC_SYNCHRONOUS_TORQUE)

    @property
    def mode(self) -> int:
        """The mode of operation in force (0x6061)."""
        return self._mode

    @property
    def current_command(self) -> float:
        """The current command in force, A (0 without the power stage), before the plant's clamp."""
        return self._current

    @property
    def current_limit(self) -> float:
        """The current limit in force, A: min(0x6073 max current, amplifier current_limit)."""
        return self._limit

    def value(self, index: int, subindex: int = 0) -> int:
        """An object's value as the SDO server would answer it (integer objects)."""
        with self._lock:
            return self._value(index, subindex)

    # ------------------------------------------------------------------ object dictionary

    def _variable(self, index: int, subindex: int) -> ODVariable:
        obj = self.object_dictionary[index]
        return obj if isinstance(obj, ODVariable) else obj[subindex]

    def _value(self, index: int, subindex: int = 0) -> int:
        var = self._variable(index, subindex)
        return int(var.decode_raw(self.node.get_data(index, subindex)))

    def _store(self, index: int, subindex: int, value: int) -> None:
        """Write an object as the application (write checks included)."""
        self.node.set_data(index, subindex, self._variable(index, subindex).encode_raw(value))

    def _on_read(self, index: int, subindex: int, od: ODVariable) -> int | None:
        getter = self._live.get((index, subindex))
        if getter is not None:
            return getter()
        if index == d.ERROR_FIELD:
            history = self.errors.history
            if subindex == 0:
                return len(history)
            if subindex > len(history):
                raise SdoAbortedError(d.ABORT_NO_DATA)
            return history[subindex - 1]
        return None

    def _on_write(self, index: int, subindex: int, od: ODVariable, data: bytes) -> None:
        """Refuse a write the drive cannot accept (an SDO abort); it is stored only if this passes."""
        if od.data_type not in objectdictionary.NUMBER_TYPES:
            return
        value = od.decode_raw(data)
        assert isinstance(value, int | float)
        code = d.check_range(od, value)
        if code is None:
            code = self._check_write(index, subindex, int(value))
        if code is not None:
            raise SdoAbortedError(code)

    def _check_write(self, index: int, subindex: int, value: int) -> int | None:
        if index == d.MODES:
            return None if value in d.SUPPORTED_MODE_CODES else d.ABORT_RANGE
        if index == d.ERROR_FIELD:
            return None if value == 0 else d.ABORT_RANGE
        if index == d.CONSUMER_HEARTBEAT and subindex > 0:
            return self._check_consumer_entry(subindex, value)
        if index == d.SYNC_OVERFLOW:
            if value == 1 or value > d.SYNCHRONOUS_MAX:
                return d.ABORT_RANGE
            return d.ABORT_DEVICE_STATE if self._params.get(d.CYCLE_PERIOD, 0) else None
        if index == d.COB_ID_SYNC:
            if value & (d.NO_RTR | d.EXTENDED_FRAME) or value & d.CAN_ID_MASK == 0:
                return d.ABORT_RANGE  # the drive is no SYNC producer; 11-bit IDs only
            return None
        if index == d.COB_ID_EMCY:
            return d.ABORT_RANGE if value & d.EXTENDED_FRAME or value & d.CAN_ID_MASK == 0 else None
        if index in _PDO_PARAMETERS:
            return self._check_pdo_write(index, subindex, value)
        return None

    def _check_consumer_entry(self, subindex: int, value: int) -> int | None:
        node, time_ms = (value >> 16) & 0xFF, value & 0xFFFF
        if value >> 24 or (time_ms and node > 127):
            return d.ABORT_RANGE
        if not node or not time_ms:
            return None
        for sub in range(1, self._value(d.CONSUMER_HEARTBEAT, 0) + 1):
            other = self._value(d.CONSUMER_HEARTBEAT, sub)
            if sub != subindex and (other >> 16) & 0xFF == node and other & 0xFFFF:
                return d.ABORT_INCOMPATIBLE  # CiA 301: one entry per monitored node
        return None

    def _check_pdo_write(self, index: int, subindex: int, value: int) -> int | None:
        transmit = index >= d.TPDO_COMM
        base = d.TPDO_COMM if transmit else d.RPDO_COMM
        mapping = index >= (d.TPDO_MAP if transmit else d.RPDO_MAP)
        number = index - (d.TPDO_MAP if transmit else d.RPDO_MAP) + 1 if mapping else index - base + 1
        comm = base + number - 1
        valid = not self._value(comm, 1) & d.PDO_INVALID
        if not mapping:
            if subindex == 1:
                return d.check_cob_id(value, self._value(comm, 1))
            if subindex == 2:
                return d.check_transmission_type(value)
            return None
        if valid:
            return d.ABORT_UNSUPPORTED_ACCESS  # CiA 301: disable the PDO before changing its mapping
        if subindex == 0:
            bits = 0
            for sub in range(1, value + 1):
                entry = self._value(index, sub)
                if not entry or d.check_mapping_entry(self.object_dictionary, entry, receive=not transmit):
                    return d.ABORT_INCOMPATIBLE
                bits += entry & 0xFF
            return d.ABORT_PDO_LENGTH if bits > 64 else None
        if self._value(index, 0):
            return d.ABORT_UNSUPPORTED_ACCESS  # CiA 301: sub-index 0 = 0 before changing an entry
        return d.check_mapping_entry(self.object_dictionary, value, receive=not transmit)

    def _after_write(self, index: int, subindex: int, data: bytes) -> None:
        """Act on a stored write (SDO, RPDO or the drive's own)."""
        if index in _PDO_PARAMETERS:
            self._pdo_dirty = True
            return
        if index in _CACHED and subindex == 0:
            value = int(self._variable(index, 0).decode_raw(data))
            self._params[index] = value
            self._cached_changed(index, value)
            return
        if index == d.CONTROLWORD:
            self._apply_controlword(int(self._variable(index, 0).decode_raw(data)))
        elif index == d.CONSUMER_HEARTBEAT:
            self._configure_consumer()
        elif index == d.ERROR_FIELD and subindex == 0:
            self.errors.clear_history()

    def _cached_changed(self, index: int, value: int) -> None:
        if index in _OPTION_CODES:
            p = self._params
            self._options = sm.Options(quick_stop=p.get(d.QUICK_STOP_OPTION, 2),
                                       shutdown=p.get(d.SHUTDOWN_OPTION, 0),
                                       disable_operation=p.get(d.DISABLE_OPERATION_OPTION, 1),
                                       fault_reaction=p.get(d.FAULT_REACTION_OPTION, 2))
        elif index == d.PRODUCER_HEARTBEAT:
            self._heartbeat = None
            if value and self._powered:
                self._heartbeat = HeartbeatTimer(value / 1000.0)
                self._heartbeat.due(self.clock())  # the first one a period from now
        elif index == d.CYCLE_PERIOD:
            self.sync_watch.timeout = SYNC_LOSS_PERIODS * value * 1e-6
        elif index == d.COB_ID_EMCY:
            self.node.emcy.cob_id = value & d.CAN_ID_MASK

    def _configure_consumer(self) -> None:
        count = self._value(d.CONSUMER_HEARTBEAT, 0)
        self.consumer.configure([self._value(d.CONSUMER_HEARTBEAT, s) for s in range(1, count + 1)])

    def _power_on_values(self) -> None:
        """The values the drive derives from ``config.rig`` at power-on and reset application."""
        rig = self.config.rig
        rated_ma = self._value(d.RATED_CURRENT)
        self._store(d.RATED_TORQUE, 0, max(1, round(self._kt * rated_ma)))
        limit = scaling.saturate_int16(1e6 * self._amp_limit / rated_ma)
        self._store(d.MAX_CURRENT, 0, limit)
        self._store(d.MAX_TORQUE, 0, limit)
        value, exponent = scaling.interpolation_period(rig.period)
        self._store(d.INTERPOLATION_PERIOD, 1, value)
        self._store(d.INTERPOLATION_PERIOD, 2, exponent)

    def _reload(self) -> None:
        """Every cached value, the consumer and the PDOs from the object dictionary."""
        for index in _CACHED:
            value = self._value(index)
            self._params[index] = value
            self._cached_changed(index, value)
        self._configure_consumer()
        self._pdo_dirty = True

    # ------------------------------------------------------------------ PDOs

    def _refresh_pdos(self) -> None:
        if not self._pdo_dirty:
            return
        self._pdo_dirty = False
        rpdos: dict[int, Rpdo] = {}
        watches: dict[int, Watch] = {}
        for n in range(1, RPDO_COUNT + 1):
            cfg = read_config(self._value, n, transmit=False)
            if cfg.valid:
                rpdos[cfg.cob_id] = Rpdo(cfg)
                old = self._rpdo_watches.get(cfg.cob_id)
                watch = old if old is not None and old.timeout == cfg.event_timer * 1e-3 else Watch(
                    cfg.event_timer * 1e-3)
                watches[cfg.cob_id] = watch
        self._rpdos, self._rpdo_watches = rpdos, watches
        self._tpdos = [Tpdo(read_config(self._value, n, transmit=True)) for n in range(1, TPDO_COUNT + 1)]

    def _pack(self, config: PdoConfig) -> bytes:
        return pack(config, self.node.get_data)

    def _on_rpdo(self, rpdo: Rpdo, data: bytearray, now: float) -> None:
        cfg = rpdo.config
        if len(data) < cfg.length:
            self._condition(ErrorCode.PDO_LENGTH, f"RPDO{cfg.number}: {len(data)} bytes, mapping needs "
                            f"{cfg.length}: not processed")
            return
        if len(data) > cfg.length:
            self._condition(ErrorCode.PDO_LENGTH_EXCEEDED, f"RPDO{cfg.number}: {len(data)} bytes, mapping "
                            f"has {cfg.length}: first bytes used")
        else:
            self._clear_condition(ErrorCode.PDO_LENGTH)
            self._clear_condition(ErrorCode.PDO_LENGTH_EXCEEDED)
        watch = self._rpdo_watches.get(cfg.cob_id)
        if watch is not None and watch.feed(now):
            self._clear_condition(ErrorCode.RPDO_TIMEOUT)
        if not cfg.synchronous:
            self._apply_rpdo(cfg, bytes(data))
            return
        window = self._params[d.SYNC_WINDOW] * 1e-6
        if window > 0.0 and self._last_sync is not None and now - self._last_sync > window + TOLERANCE:
            self.rpdos_outside_window += 1
            return
        rpdo.pending = bytes(data)

    def _apply_rpdo(self, config: PdoConfig, data: bytes) -> None:
        for index, subindex, raw in unpack(config, data):
            try:
                self.node.set_data(index, subindex, raw)
            except SdoAbortedError as exc:
                self._event("warning", f"RPDO{config.number}: 0x{index:04X}:{subindex:02X} refused ({exc})")

    def _send_tpdo(self, tpdo: Tpdo, data: bytes, now: float) -> None:
        self.network.send_message(tpdo.config.cob_id, data)
        tpdo.sent(now, data)

    def _event_tpdos(self, now: float) -> None:
        if self._nmt is not NmtState.OPERATIONAL:
            return
        for tpdo in self._tpdos:
            if tpdo.config.valid and tpdo.config.event_driven:
                data = self._pack(tpdo.config)
                if tpdo.due_on_event(now, data):
                    self._send_tpdo(tpdo, data, now)

    # ------------------------------------------------------------------ NMT

    def _set_nmt(self, state: NmtState) -> None:
        self.node.nmt.state = _NMT_NAMES[state]  # INITIALISING sends the boot-up message
        if state is not self._nmt:
            self._event("info", f"NMT {state.name}")
        self._nmt = state

    def _ensure_powered(self) -> None:
        if self._powered:
            return
        self._powered = True
        self._set_machine(sm.power_up(), "power on")
        self._boot()
        self._set_machine(sm.initialised(self.machine), "initialised")

    def _boot(self) -> None:
        """Boot-up message, PRE-OPERATIONAL, the heartbeat schedule from now."""
        self._set_nmt(NmtState.INITIALISING)
        self._set_nmt(NmtState.PRE_OPERATIONAL)
        self._cached_changed(d.PRODUCER_HEARTBEAT, self._params[d.PRODUCER_HEARTBEAT])

    def _nmt_command(self, command: int) -> None:
        if command == NMT_START:
            if self._nmt is not NmtState.OPERATIONAL:
                self._set_nmt(NmtState.OPERATIONAL)
                self._clear_condition(ErrorCode.COMMUNICATION)
                self._refresh_pdos()
                for tpdo in self._tpdos:
                    tpdo.start()
        elif command == NMT_STOP:
            self._leave_operational()
            self._set_nmt(NmtState.STOPPED)
            if self.machine.power_stage_on:
                self._connection_lost(ErrorCode.COMMUNICATION, "NMT stop")
        elif command == NMT_PRE_OPERATIONAL:
            self._leave_operational()
            self._set_nmt(NmtState.PRE_OPERATIONAL)
            self._clear_condition(ErrorCode.COMMUNICATION)
        elif command in (NMT_RESET_NODE, NMT_RESET_COMMUNICATION):
            self._reset(application=command == NMT_RESET_NODE)

    def _leave_operational(self) -> None:
        """No PDOs outside OPERATIONAL: what synchronous RPDOs brought is dropped."""
        for rpdo in self._rpdos.values():
            rpdo.pending = None

    def _reset(self, *, application: bool) -> None:
        if application:
            self.node.data_store.clear()
            self.errors.reset()
            self._set_machine(sm.power_up(), "reset node")
            self._controlword = 0
            self._mode = d.NO_MODE
            self._power_on_values()
        else:
            if self.machine.power_stage_on:
                self._connection_lost(ErrorCode.COMMUNICATION, "NMT reset communication")
            for index in [i for i in self.node.data_store if 0x1000 <= i <= 0x1FFF]:
                del self.node.data_store[index]
        self._leave_operational()
        self._reload()
        # supervision starts afresh (CiA 301: a consumer waits for the first heartbeat again)
        self.consumer.disarm()
        self.sync_watch.disarm()
        for watch in self._rpdo_watches.values():
            watch.disarm()
        self._last_sync = None
        self._boot()
        for code in list(self.errors.conditions):  # every condition is about communication
            self._clear_condition(code)
        if application:
            self._set_machine(sm.initialised(self.machine), "initialised")

    # ------------------------------------------------------------------ state machine, errors

    def _event(self, level: str, text: str) -> None:
        if self.on_event is not None:
            self.on_event(self.t, level, text)

    def _set_machine(self, step: sm.Step, why: str) -> None:
        old = self.machine
        self.machine = step.machine
        if old.power_stage_on and not step.machine.power_stage_on:
            self._power_off()
        if step.transitions:
            self._event("info", f"CiA 402 transition {'+'.join(map(str, step.transitions))} ({why}): "
                                f"{old.state.value} -> {step.state.value}")

    def _power_off(self) -> None:
        """The power stage switches off: the current is 0 at once."""
        self._demand = 0.0
        self._current = 0.0
        self._limited = False
        self._last_stop = None
        if self.state.current != 0.0:
            self.state = dataclasses.replace(self.state, current=0.0)

    def _apply_controlword(self, value: int) -> None:
        cmd = sm.decode_command(value, self._controlword)
        self._controlword = value
        step = sm.command(self.machine, cmd, self._options, fault_present=self._fault_present())
        if 15 in step.transitions:
            self._send_emcy(self.errors.clear_fault())
        self._set_machine(step, f"controlword 0x{value:04X}")

    def _fault_present(self) -> bool:
        return (self.errors.fault_code == ErrorCode.OVER_VELOCITY
                and abs(self.state.theta_dot) > self._max_velocity)

    def _fault(self, code: int, text: str, data: bytes = bytes(5)) -> None:
        if self.machine.state in (sm.State.FAULT_REACTION_ACTIVE, sm.State.FAULT) \
                and self.errors.fault_code == code:
            return
        emcy = self.errors.set_fault(code, data)
        self._event("error", f"fault 0x{code:04X}: {text}")
        self._set_machine(sm.fault(self.machine, self._options), f"fault 0x{code:04X}")
        self._send_emcy(emcy)

    def _condition(self, code: int, text: str, data: bytes = bytes(5)) -> None:
        emcy = self.errors.set_condition(code, data)
        if emcy is not None:
            self._event("warning", f"error 0x{code:04X}: {text}")
            self._send_emcy(emcy)

    def _clear_condition(self, code: int) -> None:
        if code in self.errors.conditions:
            self._event("info", f"error 0x{code:04X} cleared")
            self._send_emcy(self.errors.clear_condition(code))

    def _connection_lost(self, code: int, text: str, data: bytes = bytes(5)) -> None:
        """An abort-connection event: the 0x6007 reaction while the power stage is on, and an EMCY."""
        step, is_fault = sm.abort_connection(self.machine, self._params[d.ABORT_CONNECTION], self._options)
        if is_fault:
            self._fault(code, text, data)
            return
        self._condition(code, text, data)
        self._set_machine(step, f"abort connection ({text})")

    def _send_emcy(self, emcy: Emcy | None) -> None:
        if emcy is None or self._params[d.COB_ID_EMCY] & d.PDO_INVALID:
            return
        if self._nmt in (NmtState.PRE_OPERATIONAL, NmtState.OPERATIONAL):
            self.node.emcy.send(emcy.code, emcy.register, emcy.data)

    def _schedule_injections(self, faults: tuple[FaultSpec, ...]) -> None:
        for spec in faults:
            if spec.kind is FaultKind.AMPLIFIER_FAULT:
                self._injections.append((spec.at, INJECTED_CODES[spec.fault], f"scenario {spec.fault.value}"))
            else:
                self._event("warning", f"scenario fault {spec.kind.value!r} is VirtualRig's (DBC protocol): "
                                       "ignored by the CiA 402 drive")
        self._injections.sort()

    # ------------------------------------------------------------------ plant

    def _update_demand(self, dt: float) -> None:
        """The torque demand and current command for the next ``dt`` s (ZOH), from the state machine."""
        m = self.machine
        if m.stop is not None and m.stop == self._last_stop and self._demand == 0.0:
            self._set_machine(sm.stop_complete(m), "torque is zero")
            m = self.machine
        p = self._params
        rated_torque = p[d.RATED_TORQUE]
        limited = False
        if not m.power_stage_on:
            demand = 0.0
        elif m.applies_target:
            demand = 0.0
            if self._mode == d.CYCLIC_SYNCHRONOUS_TORQUE:
                target, max_torque = p[d.TARGET_TORQUE], p[d.MAX_TORQUE]
                limited = abs(target) > max_torque
                demand = scaling.per_mille_to_si(max(-max_torque, min(max_torque, target)), rated_torque)
        elif m.stop is not None and m.stop.ramp is not sm.Ramp.ZERO:
            slope = p[d.TORQUE_SLOPE] if m.stop.ramp is sm.Ramp.SLOW_DOWN else p[d.QUICK_STOP_SLOPE]
            step = scaling.slope_to_si(slope, rated_torque) * dt
            demand = 0.0 if abs(self._demand) <= step + 1e-15 else self._demand - step * (
                1.0 if self._demand > 0.0 else -1.0)
        else:
            demand = 0.0
        self._last_stop = m.stop
        self._demand = demand
        self._limit = min(scaling.per_mille_to_si(p[d.MAX_CURRENT], p[d.RATED_CURRENT]), self._amp_limit)
        self._current = demand / self._kt
        self._limited = limited or abs(self._current) > self._limit

    def _advance_period(self) -> None:
        self._update_demand(self.dt)
        self.state = self.plant.step(self.state, self._current, self.world, self.t, self._limit)
        self.t += self.dt

    def _advance_realtime(self, now: float) -> None:
        """Whole sub-steps up to ``now`` (plant time runs from the first SYNC on)."""
        if not self.scenario_running:
            self._rt_plant_clock = now
            return
        h = self.plant.h
        n = int((now - self._rt_plant_clock) / h)
        if n <= 0:
            return
        n = min(n, round(1.0 / h))  # never more than 1 s in one go (a stalled thread)
        self._update_demand(n * h)
        self.state = self.plant.advance(self.state, self._current, self.world, self.t, n * h, self._limit)
        self.t += n * h
        self._rt_plant_clock += n * h
        if now - self._rt_plant_clock > 1.0:
            self._rt_plant_clock = now
        self._plant_monitors()

    def _sample(self) -> None:
        """The actual values of 0x6064, 0x606C, 0x6077, 0x6078, 0x2100:01 from the plant now."""
        s = self.state
        motor, load = self.encoders.sample(s.theta, s.q)
        self._position = scaling.wrap_int32(motor)
        self._load_position = scaling.wrap_int32(load)
        self._velocity = scaling.velocity_counts(s.theta_dot, self._counts_per_rad)
        self._torque_actual = scaling.si_to_per_mille(self._kt * s.current, self._params[d.RATED_TORQUE])
        self._current_actual = scaling.si_to_per_mille(s.current, self._params[d.RATED_CURRENT])

    def _plant_monitors(self) -> None:
        """Over-velocity and the scenario's injections, at plant time ``t``."""
        if abs(self.state.theta_dot) > self._max_velocity:
            self._fault(ErrorCode.OVER_VELOCITY, f"|theta_dot| = {abs(self.state.theta_dot):.1f} rad/s "
                                                 f"> {self._max_velocity} rad/s")
        while self._injections and self._injections[0][0] <= self.t + TOLERANCE:
            _, code, text = self._injections.pop(0)
            self._fault(code, text)

    def _timers(self, now: float) -> None:
        """Heartbeat consumer, SYNC and RPDO deadlines at clock ``now``."""
        for node in self.consumer.expired(now):
            self._connection_lost(ErrorCode.HEARTBEAT, f"heartbeat of node {node} lost",
                                  bytes([node, 0, 0, 0, 0]))
        if self.sync_watch.check(now):
            self._connection_lost(ErrorCode.SYNC_LOST, "SYNC lost")
        for cob_id, watch in self._rpdo_watches.items():
            if self._nmt is NmtState.OPERATIONAL and watch.check(now):
                self._connection_lost(ErrorCode.RPDO_TIMEOUT, f"RPDO 0x{cob_id:03X} timeout")

    # ------------------------------------------------------------------ receive

    def _handle(self, msg: can.Message, now: float) -> None:
        if not self.lockstep:
            self._advance_realtime(now)
        if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id:
            return
        self._refresh_pdos()
        cob = msg.arbitration_id
        data = msg.data
        if cob == 0:
            self.node.nmt.on_command(cob, data, msg.timestamp)
        elif cob == self._params[d.COB_ID_SYNC] & d.CAN_ID_MASK:
            self._on_sync(data, now)  # in every NMT state: in lockstep it is the tick of plant time
        elif cob == 0x600 + self.node_id:
            if self._nmt in (NmtState.PRE_OPERATIONAL, NmtState.OPERATIONAL):
                self.node.sdo.on_request(cob, data, msg.timestamp)
        elif 0x701 <= cob <= 0x77F:
            if self.consumer.heartbeat(cob - 0x700, now):
                self._event("info", f"heartbeat of node {cob - 0x700} back")
                if not any(w.lost for w in self.consumer.watches.values()):
                    self._clear_condition(ErrorCode.HEARTBEAT)
        elif self._nmt is NmtState.OPERATIONAL:
            rpdo = self._rpdos.get(cob)
            if rpdo is not None:
                self._on_rpdo(rpdo, data, now)

    def _on_sync(self, data: bytearray, now: float) -> None:
        overflow = self._params[d.SYNC_OVERFLOW]
        counter: int | None = None
        if len(data) != (1 if overflow else 0):
            self._condition(ErrorCode.SYNC_LENGTH, f"SYNC of {len(data)} bytes, 0x1019 = {overflow}")
        else:
            self._clear_condition(ErrorCode.SYNC_LENGTH)
            if overflow:
                counter = data[0]
        if self.sync_watch.feed(now):
            self._clear_condition(ErrorCode.SYNC_LOST)
        self._last_sync = now
        self.syncs += 1
        operational = self._nmt is NmtState.OPERATIONAL
        if operational:  # (1) the synchronous RPDOs
            for rpdo in self._rpdos.values():
                pending = rpdo.take()
                if pending is not None:
                    self._apply_rpdo(rpdo.config, pending)
        self._mode = self._params[d.MODES]  # (2)
        if self.lockstep:  # (3)
            self._advance_period()
            self._plant_monitors()
        self.scenario_running = True  # real time: the plant runs from the first SYNC on
        self._sample()  # (4)
        self._timers(self.clock())
        if operational:  # (5)
            now = self.clock()
            for tpdo in self._tpdos:
                cfg = tpdo.config
                if cfg.valid and cfg.synchronous:
                    tx = self._pack(cfg)
                    if tpdo.due_on_sync(counter, tx):
                        self._send_tpdo(tpdo, tx, now)
        self.truth = self.plant.truth(self.state, self.world, self.t)  # (6)
        if self.on_truth is not None:
            self.on_truth(self.truth)

    def _housekeeping(self, now: float) -> None:
        """Timers, event-driven TPDOs and the heartbeat at clock ``now`` (s)."""
        self._refresh_pdos()
        self._timers(now)
        self._event_tpdos(now)
        beat = self._heartbeat
        if beat is not None and self._nmt is not NmtState.INITIALISING and beat.due(now):
            self.network.send_message(0x700 + self.node_id, bytes([self._nmt]))

    # ------------------------------------------------------------------ real time

    def _run(self) -> None:
        try:
            self._serve()
        except BaseException as exc:  # a dead drive must be seen, not hang its master
            self.failure = exc
            self._event("error", f"virtual CiA 402 drive stopped: {exc!r}")
            with contextlib.suppress(Exception):
                self.shutdown()

    def _serve(self) -> None:
        while not self._stop.is_set():
            with self._lock:
                timeout = self._idle_timeout(self.clock())
            try:
                msg = self.bus.recv(timeout=timeout)
            except can.CanError as exc:
                self._event("error", f"bus receive failed: {exc}")
                self._stop.wait(0.1)
                continue
            with self._lock:
                self._advance_realtime(self.clock())
                while msg is not None:
                    self._handle(msg, self.clock())
                    msg = self.bus.recv(timeout=0)
                self._housekeeping(self.clock())

    def _idle_timeout(self, now: float) -> float:
        """s to wait for a frame before a heartbeat, deadline or event timer is due."""
        due = min([self.consumer.next_deadline, self.sync_watch.deadline]
                  + [w.deadline for w in self._rpdo_watches.values()]
                  + [t.next_event() for t in self._tpdos]) - now
        if self._heartbeat is not None:
            due = min(due, self._heartbeat.next_due - now)
        return min(MAX_IDLE, max(0.0, due + IDLE_SLACK))
