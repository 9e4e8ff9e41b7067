"""The virtual CiA 402 drive (sea_hil/rig/cia402): its state machine, its EDS, and the drive on a bus.

Lockstep tests drive it with python-canopen's own master objects (``canopen.Network``,
``RemoteNode``) over a python-can ``virtual`` bus, single-threaded: :class:`Link` is the master's
bus, and every frame the master sends runs the drive's :meth:`pump` and then hands the drive's
answers to the master's network (no notifier thread), so each exchange is deterministic.  The
conformance test runs python-canopen's ``BaseNode402`` against the drive in real time (its timeouts
are wall-clock; nothing here asserts a duration).
"""

from __future__ import annotations

import configparser
import dataclasses
import itertools
import math
import os
import time

import can
import canopen
import pytest
from canopen.profiles.p402 import State402

from sea_hil.config.loading import load_config, load_scenario, scenario_from_mapping
from sea_hil.rig.cia402 import ErrorCode, NmtState, State, VirtualCia402Drive, eds_path, scaling
from sea_hil.rig.cia402 import state_machine as sm
from sea_hil.rig.cia402.emergency import ErrorLog, register_bits
from sea_hil.rig.cia402.supervision import HeartbeatConsumer, Watch
from sea_hil.rig.plant import Plant
from sea_hil.rig.world import World

NODE = 5
HOST = 1
_channels = itertools.count()

C = sm.Command
S = sm.State
IMMEDIATE = sm.Options(quick_stop=0, shutdown=0, disable_operation=0, fault_reaction=0)


# =============================================================================== the state machine


def _spec_command(cw: int, prev: int) -> sm.Command | None:
    """CiA 402's command table, written out bit by bit (independently of the module's patterns)."""
    b = [(cw >> i) & 1 for i in range(8)]
    if b[7]:
        return C.FAULT_RESET if not (prev >> 7) & 1 else None
    if b[1] == 0:
        return C.DISABLE_VOLTAGE
    if b[2] == 0:
        return C.QUICK_STOP
    if b[0] == 0:
        return C.SHUTDOWN
    return C.ENABLE_OPERATION if b[3] else C.SWITCH_ON


def test_every_controlword_decodes_to_its_cia402_command():
    for cw in range(1 << 16):
        for prev in (0x0000, 0x0080):
            assert sm.decode_command(cw, prev) is _spec_command(cw, prev), (hex(cw), hex(prev))
    assert C.DISABLE_OPERATION is C.SWITCH_ON  # the same bits: meaning by state (3 or 5)


#: CiA 402's transitions per (state, command) with every option "disable drive function" (no ramp):
#: (target state, transitions); a pair not listed leaves the state as it is
SPEC = {
    (S.SWITCH_ON_DISABLED, C.SHUTDOWN): (S.READY_TO_SWITCH_ON, (2,)),
    (S.READY_TO_SWITCH_ON, C.SWITCH_ON): (S.SWITCHED_ON, (3,)),
    (S.READY_TO_SWITCH_ON, C.ENABLE_OPERATION): (S.OPERATION_ENABLED, (3, 4)),
    (S.READY_TO_SWITCH_ON, C.DISABLE_VOLTAGE): (S.SWITCH_ON_DISABLED, (7,)),
    (S.READY_TO_SWITCH_ON, C.QUICK_STOP): (S.SWITCH_ON_DISABLED, (7,)),
    (S.SWITCHED_ON, C.ENABLE_OPERATION): (S.OPERATION_ENABLED, (4,)),
    (S.SWITCHED_ON, C.SHUTDOWN): (S.READY_TO_SWITCH_ON, (6,)),
    (S.SWITCHED_ON, C.DISABLE_VOLTAGE): (S.SWITCH_ON_DISABLED, (10,)),
    (S.SWITCHED_ON, C.QUICK_STOP): (S.SWITCH_ON_DISABLED, (10,)),
    (S.OPERATION_ENABLED, C.DISABLE_OPERATION): (S.SWITCHED_ON, (5,)),
    (S.OPERATION_ENABLED, C.SHUTDOWN): (S.READY_TO_SWITCH_ON, (8,)),
    (S.OPERATION_ENABLED, C.DISABLE_VOLTAGE): (S.SWITCH_ON_DISABLED, (9,)),
    (S.OPERATION_ENABLED, C.QUICK_STOP): (S.SWITCH_ON_DISABLED, (11, 12)),  # option 0: no ramp
    (S.QUICK_STOP_ACTIVE, C.DISABLE_VOLTAGE): (S.SWITCH_ON_DISABLED, (12,)),
    (S.FAULT, C.FAULT_RESET): (S.SWITCH_ON_DISABLED, (15,)),
}


@pytest.mark.parametrize("state", list(S))
@pytest.mark.parametrize("cmd", [*C, None])
def test_every_command_in_every_state(state, cmd):
    target, numbers = SPEC.get((state, cmd), (state, ()))
    step = sm.command(sm.Machine(state), cmd, IMMEDIATE)
    assert (step.state, step.transitions) == (target, numbers)
    assert step.machine.stop is None
    # the transition table itself has exactly these rows (16 needs option 5-8, tested below)
    assert ((state, cmd) in sm.TRANSITIONS) == ((state, cmd) in SPEC or (state, cmd) == (
        S.QUICK_STOP_ACTIVE, C.ENABLE_OPERATION))


def test_automatic_transitions_0_1_13_14_and_16():
    assert sm.power_up() == sm.Step(sm.Machine(S.NOT_READY_TO_SWITCH_ON), (0,))
    assert sm.initialised(sm.Machine()) == sm.Step(sm.Machine(S.SWITCH_ON_DISABLED), (1,))
    assert sm.initialised(sm.Machine(S.SWITCHED_ON)).transitions == ()
    for state in S:
        step = sm.fault(sm.Machine(state), IMMEDIATE)
        if state in (S.FAULT, S.FAULT_REACTION_ACTIVE):
            assert step.transitions == () and step.state is state
        else:
            assert step == sm.Step(sm.Machine(S.FAULT), (13, 14))
    hold = sm.Machine(S.QUICK_STOP_ACTIVE)
    for option in range(9):
        step = sm.command(hold, C.ENABLE_OPERATION, sm.Options(quick_stop=option))
        assert step.transitions == ((16,) if option >= 5 else ())


def test_every_transition_number_is_reachable():
    seen = set(sm.power_up().transitions) | set(sm.initialised(sm.Machine()).transitions)
    for (state, cmd), _ in SPEC.items():
        seen |= set(sm.command(sm.Machine(state), cmd, IMMEDIATE).transitions)
    seen |= set(sm.fault(sm.Machine(S.OPERATION_ENABLED), IMMEDIATE).transitions)
    seen |= set(sm.command(sm.Machine(S.QUICK_STOP_ACTIVE), C.ENABLE_OPERATION, sm.Options(quick_stop=6))
                .transitions)
    assert seen == set(range(17))


def test_statusword_of_each_state_is_the_one_p402_recognises():
    for state in S:
        word = sm.statusword(state)
        matches = [name for name, (mask, bits) in State402.SW_MASK.items() if word & mask == bits]
        assert matches == [state.value], (state, hex(word))
        assert sm.state_of(word) is state
        assert bool(word & sm.REMOTE_BIT) == (state is not S.NOT_READY_TO_SWITCH_ON)
        assert bool(word & sm.VOLTAGE_ENABLED_BIT) == (state is not S.NOT_READY_TO_SWITCH_ON)
        assert bool(word & sm.QUICK_STOP_BIT) == (state in (S.READY_TO_SWITCH_ON, S.SWITCHED_ON,
                                                             S.OPERATION_ENABLED))
    assert {s: hex(sm.statusword(s)) for s in S} == {
        S.NOT_READY_TO_SWITCH_ON: "0x0", S.SWITCH_ON_DISABLED: "0x250", S.READY_TO_SWITCH_ON: "0x231",
        S.SWITCHED_ON: "0x233", S.OPERATION_ENABLED: "0x237", S.QUICK_STOP_ACTIVE: "0x217",
        S.FAULT_REACTION_ACTIVE: "0x21f", S.FAULT: "0x218"}
    flags = sm.statusword(S.OPERATION_ENABLED, warning=True, target_reached=True, internal_limit=True,
                          follows_command=True)
    assert flags == 0x0237 | 0x0080 | 0x0400 | 0x0800 | 0x1000


def test_power_stage_is_on_only_where_torque_may_be_applied():
    assert {s for s in S if sm.power_stage_on(s)} == {S.OPERATION_ENABLED, S.QUICK_STOP_ACTIVE,
                                                      S.FAULT_REACTION_ACTIVE}
    assert sm.Machine(S.OPERATION_ENABLED).applies_target
    pending = sm.command(sm.Machine(S.OPERATION_ENABLED), C.SHUTDOWN, sm.Options(shutdown=1)).machine
    assert pending.state is S.OPERATION_ENABLED and not pending.applies_target


QUICK_STOP_EXPECTED = {  # option -> (ramp, state when the torque is 0, transitions then)
    0: (None, S.SWITCH_ON_DISABLED, ()),
    1: (sm.Ramp.SLOW_DOWN, S.SWITCH_ON_DISABLED, (12,)),
    2: (sm.Ramp.QUICK_STOP, S.SWITCH_ON_DISABLED, (12,)),
    3: (sm.Ramp.ZERO, S.SWITCH_ON_DISABLED, (12,)),
    4: (sm.Ramp.ZERO, S.SWITCH_ON_DISABLED, (12,)),
    5: (sm.Ramp.SLOW_DOWN, S.QUICK_STOP_ACTIVE, ()),
    6: (sm.Ramp.QUICK_STOP, S.QUICK_STOP_ACTIVE, ()),
    7: (sm.Ramp.ZERO, S.QUICK_STOP_ACTIVE, ()),
    8: (sm.Ramp.ZERO, S.QUICK_STOP_ACTIVE, ()),
}


@pytest.mark.parametrize("option", range(9))
def test_quick_stop_option_codes(option):
    ramp, final, then = QUICK_STOP_EXPECTED[option]
    options = sm.Options(quick_stop=option)
    step = sm.command(sm.Machine(S.OPERATION_ENABLED), C.QUICK_STOP, options)
    if ramp is None:
        assert step == sm.Step(sm.Machine(S.SWITCH_ON_DISABLED), (11, 12))
        return
    assert step.transitions == (11,) and step.state is S.QUICK_STOP_ACTIVE
    assert step.machine.stop is not None and step.machine.stop.ramp is ramp
    assert step.machine.power_stage_on
    # during the ramp: enable operation only with 5-8; disable voltage always ends it at once
    assert sm.command(step.machine, C.ENABLE_OPERATION, options).transitions == ((16,) if option >= 5 else ())
    assert sm.command(step.machine, C.DISABLE_VOLTAGE, options) == sm.Step(sm.Machine(S.SWITCH_ON_DISABLED),
                                                                           (12,))
    assert sm.command(step.machine, C.QUICK_STOP, options).machine == step.machine  # held: nothing new
    done = sm.stop_complete(step.machine)
    assert (done.state, done.transitions) == (final, then)
    assert done.machine.stop is None
    if final is S.QUICK_STOP_ACTIVE:
        assert done.machine.power_stage_on and not done.machine.applies_target


@pytest.mark.parametrize("option", range(5))
def test_fault_reaction_option_codes(option):
    ramps = {0: None, 1: sm.Ramp.SLOW_DOWN, 2: sm.Ramp.QUICK_STOP, 3: sm.Ramp.ZERO, 4: sm.Ramp.ZERO}
    options = sm.Options(fault_reaction=option)
    for powered in (S.OPERATION_ENABLED, S.QUICK_STOP_ACTIVE):
        step = sm.fault(sm.Machine(powered), options)
        if ramps[option] is None:
            assert step == sm.Step(sm.Machine(S.FAULT), (13, 14))
            continue
        assert step.transitions == (13,) and step.state is S.FAULT_REACTION_ACTIVE
        assert step.machine.stop is not None and step.machine.stop.ramp is ramps[option]
        assert all(sm.command(step.machine, c, options).machine == step.machine for c in C)  # ignored
        assert sm.stop_complete(step.machine) == sm.Step(sm.Machine(S.FAULT), (14,))
    for unpowered in (S.SWITCH_ON_DISABLED, S.READY_TO_SWITCH_ON, S.SWITCHED_ON, S.NOT_READY_TO_SWITCH_ON):
        assert sm.fault(sm.Machine(unpowered), options) == sm.Step(sm.Machine(S.FAULT), (13, 14))


@pytest.mark.parametrize(("command", "option_name", "target", "number"), [
    (C.SHUTDOWN, "shutdown", S.READY_TO_SWITCH_ON, 8),
    (C.DISABLE_OPERATION, "disable_operation", S.SWITCHED_ON, 5),
])
def test_shutdown_and_disable_operation_option_codes(command, option_name, target, number):
    oe = sm.Machine(S.OPERATION_ENABLED)
    assert sm.command(oe, command, sm.Options(**{option_name: 0})) == sm.Step(sm.Machine(target), (number,))
    options = sm.Options(**{option_name: 1})
    pending = sm.command(oe, command, options)
    assert pending.transitions == () and pending.state is S.OPERATION_ENABLED  # ramping, still enabled
    assert pending.machine.stop == sm.Stop(sm.Ramp.SLOW_DOWN, target, (number,))
    assert sm.command(pending.machine, command, options) == pending  # the same command again: same stop
    assert sm.command(pending.machine, C.ENABLE_OPERATION, options) == sm.Step(oe)  # cancelled
    assert sm.command(pending.machine, C.DISABLE_VOLTAGE, options).transitions == (9,)
    assert sm.command(pending.machine, C.QUICK_STOP, options).transitions == (11,)
    assert sm.stop_complete(pending.machine) == sm.Step(sm.Machine(target), (number,))


def test_fault_reset_needs_a_rising_edge_and_the_cause_gone():
    faulted = sm.Machine(S.FAULT)
    assert sm.decode_command(0x0080, 0x0000) is C.FAULT_RESET
    assert sm.decode_command(0x0080, 0x0080) is None  # held: no new reset
    assert sm.decode_command(0x008F, 0x0080) is None  # bit 7 held masks the other bits
    assert sm.command(faulted, C.FAULT_RESET, fault_present=True) == sm.Step(faulted)
    assert sm.command(faulted, C.FAULT_RESET).transitions == (15,)
    for cmd in C:
        if cmd is not C.FAULT_RESET:
            assert sm.command(faulted, cmd) == sm.Step(faulted)


@pytest.mark.parametrize(("option", "state", "is_fault"), [
    (0, S.OPERATION_ENABLED, False), (1, S.FAULT_REACTION_ACTIVE, True), (2, S.SWITCH_ON_DISABLED, False),
    (3, S.QUICK_STOP_ACTIVE, False)])
def test_abort_connection_option_codes(option, state, is_fault):
    step, fault = sm.abort_connection(sm.Machine(S.OPERATION_ENABLED), option)
    assert (step.state, fault) == (state, is_fault)
    # without the power stage on there is nothing to react to
    idle = sm.Machine(S.SWITCHED_ON)
    assert sm.abort_connection(idle, option) == (sm.Step(idle), False)


# =============================================================================== pure helpers


def test_scaling_helpers():
    assert scaling.interpolation_period(0.005) == (5, -3)
    assert scaling.interpolation_period(0.001) == (1, -3)
    assert scaling.interpolation_period(0.0025) == (25, -4)
    assert scaling.wrap_int32((1 << 31) + 5) == -(1 << 31) + 5
    assert scaling.saturate_int16(1e9) == 32767 and scaling.saturate_int16(float("nan")) == 0
    assert scaling.per_mille_to_si(1000, 151) == pytest.approx(0.151)
    assert scaling.si_to_per_mille(2.5, 5000) == 500


def test_error_log_register_history_and_resets():
    log = ErrorLog()
    assert register_bits(0x2310) == 0x03 and register_bits(0x8130) == 0x11 and register_bits(0x8400) == 0x21
    emcy = log.set_condition(0x8130)
    assert emcy is not None and (emcy.code, emcy.register) == (0x8130, 0x11)
    assert log.set_condition(0x8130) is None  # one EMCY per occurrence
    assert log.set_fault(0x5000).register == 0x11
    assert log.clear_condition(0x8130) is None  # the fault is still there: no error reset yet
    reset = log.clear_fault()
    assert reset is not None and (reset.code, reset.register) == (0, 0)
    assert log.history == [0x5000, 0x8130]


def test_watch_and_heartbeat_consumer():
    watch = Watch(0.05)
    assert not watch.check(10.0)  # not armed before the first event
    watch.feed(1.0)
    assert not watch.check(1.05) and watch.check(1.0501) and not watch.check(2.0)  # once
    assert watch.feed(2.0)  # back
    consumer = HeartbeatConsumer()
    consumer.configure([HOST << 16 | 100, 0, 7 << 16])  # an unused entry, a node with time 0
    assert list(consumer.watches) == [HOST]
    consumer.heartbeat(HOST, 0.0)
    assert consumer.expired(0.1) == [] and consumer.expired(0.11) == [HOST]


# =============================================================================== the EDS


def test_eds_is_valid_cia306_and_python_canopen_imports_it():
    path = eds_path()
    assert path.name == "sea_hil_drive.eds" and path.parent.name == "firmware_protocol"
    od = canopen.import_od(str(path), NODE)
    for index in (0x1000, 0x1001, 0x1003, 0x1005, 0x1006, 0x1007, 0x1014, 0x1016, 0x1017, 0x1018, 0x1400,
                  0x1401, 0x1600, 0x1601, 0x1800, 0x1801, 0x1802, 0x1803, 0x1A00, 0x1A01, 0x1A02, 0x1A03,
                  0x2100, 0x603F, 0x6040, 0x6041, 0x605A, 0x605B, 0x605C, 0x605E, 0x6007, 0x6060, 0x6061,
                  0x6064, 0x606C, 0x6071, 0x6072, 0x6073, 0x6075, 0x6076, 0x6077, 0x6078, 0x60C2, 0x6502):
        assert index in od, hex(index)
    assert od[0x1000].default == 0x00020192 and od[0x1005].default == 0x80
    assert od[0x1014].default == 0x80 + NODE and od[0x6502].default & 0x200
    assert od[0x1800][1].default & 0x7FF == 0x180 + NODE and od[0x1800][2].default == 1
    assert od[0x1A00][1].default == 0x60410010 and od[0x1A00][2].default == 0x60640020
    assert od[0x1600][1].default == 0x60400010 and od[0x1600][2].default == 0x60710010
    assert od[0x1A01][1].default == 0x606C0020 and od[0x1A01][2].default == 0x60770010
    assert od[0x1A02][1].default == 0x21000120
    for index in (0x1600, 0x1A00, 0x1A03):
        assert all(od[index][sub].writable for sub in range(9))  # a master can remap
    # CiA 306: every object listed once in its section, every listed object described, SubNumber right
    eds = configparser.RawConfigParser(inline_comment_prefixes=(";",))
    eds.optionxform = str  # type: ignore[assignment,method-assign]
    eds.read(path)
    listed = []
    for section, lo, hi in (("MandatoryObjects", 0x1000, 0x1FFF), ("OptionalObjects", 0x1000, 0xFFFF),
                            ("ManufacturerObjects", 0x2000, 0x5FFF)):
        n = int(eds.get(section, "SupportedObjects"))
        entries = [int(eds.get(section, str(i)), 16) for i in range(1, n + 1)]
        assert all(lo <= e <= hi for e in entries)
        listed += entries
    described = sorted(int(s, 16) for s in eds.sections() if len(s) == 4 and s[0].isdigit())
    assert sorted(listed) == described and len(set(listed)) == len(listed)
    for index in described:
        section = f"{index:04X}"
        if eds.has_option(section, "SubNumber"):
            subs = [s for s in eds.sections() if s.upper().startswith(section + "SUB")]
            assert len(subs) == int(eds.get(section, "SubNumber")), section
        for sub in [section] + [s for s in eds.sections() if s.upper().startswith(section + "SUB")]:
            if not eds.has_option(sub, "SubNumber"):
                for key in ("ParameterName", "DataType", "AccessType", "DefaultValue", "PDOMapping"):
                    assert eds.has_option(sub, key), (sub, key)


# =============================================================================== the drive in lockstep


class Link:
    """The master's bus in lockstep: each frame it sends runs the drive, then the drive's frames are
    handed to the master's network (python-canopen's Network without a notifier thread)."""

    channel_info = "lockstep link to the virtual CiA 402 drive"

    def __init__(self, bus: can.BusABC, drive: VirtualCia402Drive) -> None:
        self.bus = bus
        self.drive = drive
        self.network: canopen.Network | None = None
        self.frames: list[can.Message] = []  # everything the drive sent, in order

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.bus.send(msg)
        self.drive.pump()
        self.deliver()

    def deliver(self) -> None:
        while (msg := self.bus.recv(0)) is not None:
            self.frames.append(msg)
            assert self.network is not None
            self.network.notify(msg.arbitration_id, msg.data, msg.timestamp)

    def shutdown(self) -> None:
        self.bus.shutdown()


class Bench:
    """The drive and a python-canopen master on one virtual bus, in lockstep."""

    def __init__(self, *, config=None, scenario="impulse", clock=None, node_id=NODE) -> None:
        channel = f"test-cia402-{os.getpid()}-{next(_channels)}"
        self.config = config or load_config()
        self.scenario = load_scenario(scenario) if isinstance(scenario, str) else scenario
        self.master_bus = can.Bus(interface="virtual", channel=channel)
        self.drive_bus = can.Bus(interface="virtual", channel=channel)
        self.events: list[tuple[float, str, str]] = []
        self.truths = []
        self.drive = VirtualCia402Drive(self.drive_bus, self.config, self.scenario, node_id=node_id,
                                        clock=clock, on_truth=self.truths.append,
                                        on_event=lambda *e: self.events.append(e))
        self.link = Link(self.master_bus, self.drive)
        self.network = canopen.Network(self.link)
        self.link.network = self.network
        self.node = canopen.RemoteNode(node_id, str(eds_path()))
        self.network.add_node(self.node)
        self.drive.pump()  # power on
        self.link.deliver()

    @property
    def frames(self) -> list[can.Message]:
        return self.link.frames

    def frames_of(self, cob_id: int) -> list[bytes]:
        return [bytes(f.data) for f in self.frames if f.arbitration_id == cob_id]

    def pump(self) -> None:
        self.drive.pump()
        self.link.deliver()

    def start(self, read_pdos: bool = True) -> None:
        if read_pdos:
            self.node.tpdo.read()
            self.node.rpdo.read()
        self.node.nmt.state = "OPERATIONAL"

    def sync(self, n: int = 1, *, heartbeat: bool = False, count: int | None = None) -> None:
        for _ in range(n):
            self.network.sync.transmit(count)
            if heartbeat:
                self.heartbeat()

    def heartbeat(self, state: int = 5) -> None:
        self.network.send_message(0x700 + HOST, [state])

    def command(self, controlword: int, torque: int = 0) -> None:
        rpdo = self.node.rpdo[1]
        rpdo["Controlword"].raw = controlword
        rpdo["Target torque"].raw = torque
        rpdo.transmit()

    def enable(self, torque: int = 0, *, heartbeat: bool = False, check: bool = True) -> None:
        """Mode 10 by SDO, then shutdown, switch on, enable operation through RPDO1, one per SYNC."""
        self.node.sdo[0x6060].raw = 10
        for cw in (0x06, 0x07, 0x0F):
            self.command(cw, torque)
            self.sync(heartbeat=heartbeat)
        assert not check or self.drive.drive_state is State.OPERATION_ENABLED

    @property
    def statusword(self) -> int:
        return self.node.tpdo[1]["Statusword"].raw

    def close(self) -> None:
        self.network.disconnect()
        self.drive_bus.shutdown()


@pytest.fixture
def bench():
    benches: list[Bench] = []

    def make(**kwargs) -> Bench:
        b = Bench(**kwargs)
        benches.append(b)
        return b

    yield make
    for b in benches:
        b.close()


def test_boots_to_pre_operational_and_sends_pdos_only_in_operational(bench):
    b = bench()
    assert b.frames_of(0x700 + NODE)[0] == b"\x00"  # boot-up first
    assert b.drive.nmt_state is NmtState.PRE_OPERATIONAL
    assert b.drive.drive_state is State.SWITCH_ON_DISABLED
    b.sync(3)
    assert b.frames_of(0x180 + NODE) == []  # no PDO in PRE-OPERATIONAL
    b.start()
    b.sync()
    assert b.frames_of(0x180 + NODE) == [b"\x50\x02\x00\x00\x00\x00"]  # SWITCH ON DISABLED, position 0
    assert len(b.frames_of(0x280 + NODE)) == 1 and len(b.frames_of(0x380 + NODE)) == 1
    assert b.frames_of(0x480 + NODE) == []  # TPDO4 disabled
    b.node.nmt.state = "STOPPED"
    b.frames.clear()
    b.network.send_message(0x600 + NODE, b"\x40\x00\x10\x00\x00\x00\x00\x00")  # SDO upload 0x1000
    b.sync()
    assert b.frames_of(0x580 + NODE) == [] and b.frames_of(0x180 + NODE) == []  # STOPPED: NMT only
    b.node.nmt.state = "PRE-OPERATIONAL"
    assert b.node.sdo[0x1000].raw == 0x00020192


def test_nmt_resets_restore_power_on_values_and_boot_again(bench):
    b = bench()
    b.node.sdo[0x1017].raw = 250
    b.node.sdo[0x6060].raw = 10
    b.node.sdo[0x605A].raw = 6
    b.frames.clear()
    b.node.nmt.state = "RESET COMMUNICATION"
    assert b.frames_of(0x700 + NODE) == [b"\x00"] and b.drive.nmt_state is NmtState.PRE_OPERATIONAL
    assert b.node.sdo[0x1017].raw == 100  # communication parameters back to power-on values
    assert b.node.sdo[0x6060].raw == 10 and b.node.sdo[0x605A].raw == 6  # the application's kept
    b.drive.inject_fault()
    b.frames.clear()
    b.node.nmt.state = "RESET"
    assert b.frames_of(0x700 + NODE) == [b"\x00"]
    assert b.node.sdo[0x6060].raw == 0 and b.node.sdo[0x605A].raw == 2 and b.node.sdo[0x603F].raw == 0
    assert b.drive.drive_state is State.SWITCH_ON_DISABLED  # 0, 1 again: the fault is gone with the reset


#: (index, subindex, value) a host configures: each is written by SDO and read back
HOST_CONFIGURATION = [
    (0x1800, 1, 0x80000185), (0x1A00, 0, 0), (0x1A00, 1, 0x60410010), (0x1A00, 2, 0x60610008),
    (0x1A00, 3, 0x60770010), (0x1A00, 0, 3), (0x1800, 2, 5), (0x1800, 3, 10), (0x1800, 5, 20),
    (0x1800, 6, 0), (0x1800, 1, 0x40000185),
    (0x1400, 1, 0x80000205), (0x1600, 0, 0), (0x1600, 1, 0x60400010), (0x1600, 2, 0x60710010),
    (0x1600, 3, 0x60600008), (0x1600, 0, 3), (0x1400, 2, 255), (0x1400, 5, 50), (0x1400, 1, 0x205),
    (0x6060, 0, 10), (0x60C2, 1, 2), (0x60C2, 2, -3), (0x6072, 0, 1500), (0x6073, 0, 1200),
    (0x6075, 0, 4000), (0x6076, 0, 121), (0x605A, 0, 6), (0x605B, 0, 1), (0x605C, 0, 0), (0x605E, 0, 1),
    (0x6007, 0, 3), (0x6087, 0, 5000), (0x2101, 0, 50000), (0x1016, 1, HOST << 16 | 100),
    (0x1016, 2, 7 << 16 | 300), (0x1017, 0, 20), (0x1019, 0, 8), (0x1006, 0, 5000), (0x1007, 0, 2000),
    (0x1005, 0, 0x81), (0x1014, 0, 0x85), (0x1003, 0, 0),
]


def sdo_variable(node: canopen.RemoteNode, index: int, sub: int):
    """The SDO variable of index:sub (a plain variable has no sub-index)."""
    if isinstance(node.object_dictionary[index], canopen.objectdictionary.ODVariable):
        return node.sdo[index]
    return node.sdo[index][sub]


def test_sdo_write_and_read_back_of_what_a_host_configures(bench):
    b = bench()
    for index, sub, value in HOST_CONFIGURATION:
        var = sdo_variable(b.node, index, sub)
        var.raw = value
        assert var.raw == value, (hex(index), sub)
    assert b.drive.value(0x6076) == 121 and b.drive.value(0x1016, 2) == 7 << 16 | 300
    assert b.node.sdo[0x1A00][0].raw == 3 and b.node.sdo[0x1600][3].raw == 0x60600008


#: (index, subindex, value, abort code): writes the drive refuses
REFUSED_WRITES = [
    (0x605A, 0, 9, 0x06090031),          # quick stop option above 8
    (0x605A, 0, -1, 0x06090032),
    (0x6007, 0, 4, 0x06090031),
    (0x605E, 0, 5, 0x06090031),
    (0x6060, 0, 8, 0x06090030),          # CSP: not supported
    (0x6060, 0, -1, 0x06090030),
    (0x6075, 0, 0, 0x06090032),          # rated current 0 mA
    (0x6072, 0, 40000, 0x06090031),
    (0x60C2, 2, 64, 0x06090031),
    (0x1019, 0, 1, 0x06090030),          # 1 is reserved
    (0x1003, 0, 3, 0x06090030),          # only 0 (clear) may be written
    (0x1400, 2, 252, 0x06090030),        # RTR transmission types
    (0x1800, 2, 253, 0x06090030),
    (0x1800, 1, 0x40000186, 0x06090030),  # a valid PDO's CAN-ID cannot change
    (0x1800, 1, 0x20000185, 0x06090030),  # 29-bit
    (0x1A00, 1, 0x60410010, 0x06010000),  # mapping a valid PDO
    (0x1A00, 0, 2, 0x06010000),
    (0x1005, 0, 0x40000080, 0x06090030),  # the drive is no SYNC producer
    (0x6041, 0, 0, 0x06010002),          # read-only
    (0x1018, 1, 1, 0x06010002),
    (0x7000, 0, 1, 0x06020000),          # no such object
]


@pytest.mark.parametrize(("index", "sub", "value", "code"), REFUSED_WRITES,
                         ids=[f"{i:04X}sub{s}={v:#x}" for i, s, v, _ in REFUSED_WRITES])
def test_out_of_range_and_impossible_writes_are_refused_with_sdo_aborts(bench, index, sub, value, code):
    b = bench()
    if index == 0x7000:
        with pytest.raises(canopen.SdoAbortedError) as info:
            b.node.sdo.download(0x7000, 0, b"\x01\x00")
    else:
        var = sdo_variable(b.node, index, sub)
        before = b.drive.value(index, sub) if var.od.readable else None
        with pytest.raises(canopen.SdoAbortedError) as info:
            var.raw = value
        assert before is None or b.drive.value(index, sub) == before  # nothing stored
    assert info.value.code == code


def test_mapping_rules_of_cia301(bench):
    b = bench()
    sdo = b.node.sdo
    # TPDO4 is disabled with nothing mapped: its entries may be written, with objects a TPDO can carry
    for value, code in ((0x60C20108, 0x06040041),   # 0x60C2:01 is not PDO-mappable
                        (0x00050008, 0x06040041),   # a dummy entry: RPDO only
                        (0x60410008, 0x06040043),   # a statusword of 8 bits
                        (0x70000010, 0x06020000)):  # no such object
        with pytest.raises(canopen.SdoAbortedError) as info:
            sdo[0x1A03][1].raw = value
        assert info.value.code == code, hex(value)
    for sub, value in enumerate((0x60640020, 0x606C0020, 0x60410010), start=1):
        sdo[0x1A03][sub].raw = value
    with pytest.raises(canopen.SdoAbortedError) as info:
        sdo[0x1A03][0].raw = 3  # 80 bits
    assert info.value.code == 0x06040042
    sdo[0x1A03][0].raw = 2  # 64 bits fit
    # RPDO2 (disabled): sub-index 0 first to 0, then entries naming writable objects (or dummies)
    with pytest.raises(canopen.SdoAbortedError) as info:
        sdo[0x1601][1].raw = 0x60710010
    assert info.value.code == 0x06010000
    sdo[0x1601][0].raw = 0
    with pytest.raises(canopen.SdoAbortedError) as info:
        sdo[0x1601][1].raw = 0x60410010  # the statusword is read-only
    assert info.value.code == 0x06040041
    sdo[0x1601][1].raw = 0x00050008  # a dummy byte
    sdo[0x1601][2].raw = 0x60710010
    sdo[0x1601][0].raw = 2
    with pytest.raises(canopen.SdoAbortedError) as info:
        sdo[0x1401][1].raw = 0x00000705  # enabling on a restricted CAN-ID (CiA 301: heartbeats)
    assert info.value.code == 0x06090030
    sdo[0x1401][1].raw = 0x300 + NODE
    sdo[0x1401][2].raw = 254
    b.start()
    b.network.send_message(0x300 + NODE, b"\xAA\x2C\x01")  # dummy byte, target torque 300
    assert b.drive.value(0x6071) == 300


def test_a_master_remaps_a_tpdo_with_python_canopen_and_gets_it(bench):
    b = bench()
    b.node.tpdo.read()
    tpdo = b.node.tpdo[4]
    tpdo.clear()
    tpdo.add_variable(0x2100, 1)
    tpdo.add_variable(0x6061)
    tpdo.add_variable(0x6041)
    tpdo.trans_type = 2
    tpdo.enabled = True
    tpdo.save()  # python-canopen's own CiA 301 sequence: disable, sub 0 = 0, entries, sub 0 = n, enable
    b.node.rpdo.read()
    b.node.nmt.state = "OPERATIONAL"
    b.node.sdo[0x6060].raw = 10
    b.sync(4)
    assert len(b.frames_of(0x480 + NODE)) == 2  # every 2nd SYNC
    assert tpdo["Modes of operation display"].raw == 10 and tpdo["Statusword"].raw == 0x0250
    assert tpdo["Load encoder.Load position actual value"].raw == b.drive.value(0x2100, 1)


def _reference_run(config, scenario, currents, limit):
    """The plant alone, fed the given current per period, from the scenario's initial state."""
    rig = config.rig
    plant = Plant(rig, rig.period)
    world = World(scenario.config, scenario.source)
    state, t, truths = world.initial_state(rig), 0.0, []
    for current in currents:
        state = plant.step(state, current, world, t, limit)
        t += rig.period
        truths.append(plant.truth(state, world, t))
    return truths


def test_cst_constant_target_torque_matches_the_plant_fed_the_same_current(bench):
    b = bench(scenario="impulse")  # a 0.3 Nm pulse on the load at 1 s
    rig = b.config.rig
    b.start()
    target = 400  # per mille of the rated torque 151 mNm (Kt x 5 A): 2 A
    b.enable(target)  # SYNCs 1-3: the torque applies from the 3rd on
    positions, velocities, torques, loads = [], [], [], []
    for _ in range(297):
        b.sync()
        positions.append(b.node.tpdo[1]["Position actual value"].raw)
        velocities.append(b.node.tpdo[2]["Velocity actual value"].raw)
        torques.append(b.node.tpdo[2]["Torque actual value"].raw)
        loads.append(b.node.tpdo[3]["Load encoder.Load position actual value"].raw)
    current = target * 151 * 1e-6 / rig.amplifier.torque_constant
    assert current == pytest.approx(2.0)
    assert b.drive.current_command == current and b.drive.current_limit == 10.0
    expected = _reference_run(b.config, b.scenario, [0.0, 0.0] + [current] * 298, 10.0)
    assert len(b.truths) == len(expected) == 300
    for got, want in zip(b.truths, expected, strict=True):
        for name in got._fields:
            assert abs(getattr(got, name) - getattr(want, name)) <= 1e-9, name
    truths = b.truths[3:]
    assert truths[10].theta > 0.0 and truths[10].tau > 0.0  # the flywheel accelerates against the spring
    assert max(abs(t.tau_ext) for t in truths) > 0.0  # the pulse acted
    cpr = rig.encoders.motor_counts_per_rev * rig.plant.belt_ratio / (2 * math.pi)
    for i, t in enumerate(truths):
        assert positions[i] == math.floor(t.theta * cpr + 1e-9)
        assert velocities[i] == round(t.theta_dot * cpr)
        assert torques[i] == round(rig.amplifier.torque_constant * t.current * 1e6 / 151)
        assert loads[i] == math.floor(t.q * rig.encoders.load_counts_per_rev / (2 * math.pi) + 1e-9)
    assert torques[-1] == target  # the current lag has settled
    assert b.statusword & 0x1000  # follows the command value


def _scripted_run() -> tuple[list[tuple[int, bytes]], list]:
    bench_ = Bench(scenario="collision")
    try:
        bench_.node.sdo[0x1016][1].raw = HOST << 16 | 30
        bench_.start()
        bench_.enable(700, heartbeat=True)
        bench_.sync(40, heartbeat=True)
        bench_.command(0x02, 700)  # quick stop
        bench_.sync(10)  # and the host's heartbeat stops
        return [(f.arbitration_id, bytes(f.data)) for f in bench_.frames], list(bench_.truths)
    finally:
        bench_.close()


def test_lockstep_runs_are_deterministic():
    first, second = _scripted_run(), _scripted_run()
    assert first == second
    assert any(cob == 0x80 + NODE for cob, _ in first[0])  # the heartbeat loss was an EMCY


@pytest.mark.parametrize(("option", "reaction", "then"), [
    (0, State.OPERATION_ENABLED, State.OPERATION_ENABLED),
    (1, State.FAULT_REACTION_ACTIVE, State.FAULT),  # the fault reaction (0x605E = 2) ramps, then FAULT
    (2, State.SWITCH_ON_DISABLED, State.SWITCH_ON_DISABLED),
    (3, State.QUICK_STOP_ACTIVE, State.SWITCH_ON_DISABLED)])  # quick stop option 2
def test_lost_host_heartbeat_takes_the_abort_connection_reaction_and_sends_emcy_8130(bench, option, reaction,
                                                                                     then):
    b = bench()
    b.node.sdo[0x1016][1].raw = HOST << 16 | 50  # 50 ms = 10 periods
    b.node.sdo[0x6007].raw = option
    b.start()
    b.enable(300, heartbeat=True)
    b.sync(5, heartbeat=True)
    lost_at = None
    for k in range(1, 20):
        b.sync()  # no heartbeat any more
        if b.node.emcy.active:
            lost_at = k
            break
    assert lost_at == 11  # after the consumer time (10 periods), within one more period
    assert b.drive.drive_state is reaction
    assert State402.SW_MASK[reaction.value][1] == b.statusword & State402.SW_MASK[reaction.value][0]
    frame = b.frames_of(0x80 + NODE)[-1]  # on the bus: code 0x8130 little-endian, register, node ID
    assert frame[:2] == b"\x30\x81" and frame[3] == HOST
    emcy = b.node.emcy.active[0]  # decoded by python-canopen's EMCY consumer
    assert (emcy.code, emcy.register & 0x11, emcy.data[0]) == (0x8130, 0x11, HOST)
    b.sync(3)
    assert b.drive.drive_state is then
    if option == 1:
        assert b.node.sdo[0x603F].raw == 0x8130 and not b.statusword & 0x80
    else:
        assert b.statusword & 0x80  # warning: a condition, not a fault
        b.heartbeat()  # the host is back: the error is reset
        assert b.node.emcy.log[-1].code == 0 and b.node.emcy.active == []
        assert b.node.sdo[0x1001].raw == 0


class ManualClock:
    """A clock the test sets (s), for timer tests in lockstep without SYNC."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_lost_sync_in_operation_enabled_faults_with_8700(bench):
    clock = ManualClock()
    b = bench(clock=clock)
    b.node.sdo[0x1006].raw = 5000  # us: SYNC lost after 15 ms
    b.node.sdo[0x605E].raw = 0  # fault reaction: disable drive (without SYNC, lockstep time stands still)
    b.start()
    b.node.sdo[0x6060].raw = 10
    for cw in (0x06, 0x07, 0x0F):
        b.command(cw, 200)
        clock.now += 0.005
        b.sync()
    assert b.drive.drive_state is State.OPERATION_ENABLED
    clock.now += 0.015
    b.pump()
    assert b.drive.drive_state is State.OPERATION_ENABLED  # exactly 3 periods: not yet
    clock.now += 0.001
    b.pump()
    assert b.drive.drive_state is State.FAULT and b.drive.value(0x603F) == ErrorCode.SYNC_LOST
    assert b.node.emcy.active[-1].code == 0x8700


def test_injected_fault_emcy_error_objects_and_reset_only_on_a_rising_edge(bench):
    b = bench()
    b.start()
    b.enable(500)
    b.drive.inject_fault(0x5000, "test")
    b.sync()
    assert b.drive.drive_state is State.FAULT_REACTION_ACTIVE  # quick-stop ramp (0x605E = 2)
    b.sync(3)
    assert b.drive.drive_state is State.FAULT and b.drive.current_command == 0.0
    assert [(e.code, e.register) for e in b.node.emcy.active] == [(0x5000, 0x01)]
    assert b.node.sdo[0x603F].raw == 0x5000 and b.node.sdo[0x1001].raw == 0x01
    assert b.node.sdo[0x1003][0].raw == 1 and b.node.sdo[0x1003][1].raw == 0x5000
    b.sync(50)
    assert b.drive.drive_state is State.FAULT  # never resets itself
    b.node.sdo[0x6040].raw = 0x0080  # rising edge
    assert b.drive.drive_state is State.SWITCH_ON_DISABLED
    assert b.node.emcy.log[-1].code == 0 and b.node.sdo[0x603F].raw == 0
    b.drive.inject_fault(0x2310)
    assert b.drive.drive_state is State.FAULT  # no power stage on: 13 + 14 at once
    b.node.sdo[0x6040].raw = 0x0080  # bit 7 still 1: no edge
    assert b.drive.drive_state is State.FAULT
    b.node.sdo[0x6040].raw = 0x0000
    b.node.sdo[0x6040].raw = 0x0080
    assert b.drive.drive_state is State.SWITCH_ON_DISABLED
    assert b.node.sdo[0x1003][0].raw == 2 and b.node.sdo[0x1003][1].raw == 0x2310
    b.node.sdo[0x1003][0].raw = 0
    with pytest.raises(canopen.SdoAbortedError):
        _ = b.node.sdo[0x1003][1].raw
    with pytest.raises(ValueError, match=r"0x1000\.\.0xFFFF"):
        b.drive.inject_fault(0x0001)


def test_over_velocity_faults_and_refuses_reset_while_it_lasts(bench):
    base = load_config()
    config = dataclasses.replace(base, rig=dataclasses.replace(base.rig, amplifier=dataclasses.replace(
        base.rig.amplifier, max_velocity=2.0)))
    b = bench(config=config)
    b.node.sdo[0x605E].raw = 0  # disable drive at once
    b.start()
    b.enable(1000, check=False)  # 5 A: the flywheel passes 2 rad/s within the first period
    assert b.drive.drive_state is State.FAULT
    assert b.drive.value(0x603F) == ErrorCode.OVER_VELOCITY
    assert abs(b.drive.state.theta_dot) > 2.0
    b.node.sdo[0x6040].raw = 0x0080
    assert b.drive.drive_state is State.FAULT  # the flywheel still spins too fast
    for _ in range(2000):
        b.sync()
        if abs(b.drive.state.theta_dot) < 2.0:
            break
    b.node.sdo[0x6040].raw = 0x0000
    b.node.sdo[0x6040].raw = 0x0080
    assert b.drive.drive_state is State.SWITCH_ON_DISABLED


def test_quick_stop_ramps_the_torque_down_then_switches_on_disabled(bench):
    b = bench()
    b.start()
    b.enable(1000)  # 5 A
    b.sync()
    assert b.drive.current_command == pytest.approx(5.0)
    b.command(0x02, 1000)  # quick stop, option 2: 0x2101 = 100000 per mille/s, 500 per mille a period
    currents, states = [], []
    for _ in range(4):
        b.sync()
        currents.append(b.drive.current_command)
        states.append(sm.state_of(b.statusword))
    assert currents == pytest.approx([2.5, 0.0, 0.0, 0.0])
    assert states == [State.QUICK_STOP_ACTIVE, State.QUICK_STOP_ACTIVE, State.SWITCH_ON_DISABLED,
                      State.SWITCH_ON_DISABLED]
    # shutdown with the slow-down ramp (0x605B = 1, 0x6087 = 10000 per mille/s): enabled until torque 0
    b.node.sdo[0x605B].raw = 1
    b.enable(1000)
    b.sync()
    b.command(0x06, 1000)
    seen = []
    for _ in range(25):
        b.sync()
        seen.append((sm.state_of(b.statusword), round(b.drive.current_command, 9)))
    assert seen[0] == (State.OPERATION_ENABLED, 4.75)
    ramp_end = seen.index((State.OPERATION_ENABLED, 0.0))
    assert ramp_end == 19 and seen[ramp_end + 1][0] is State.READY_TO_SWITCH_ON
    assert all(s is State.OPERATION_ENABLED for s, _ in seen[:ramp_end + 1])


def test_mode_display_follows_the_mode_at_the_next_sync(bench):
    b = bench()
    b.start()
    b.node.sdo[0x6060].raw = 10
    assert b.node.sdo[0x6061].raw == 0
    b.sync()
    assert b.node.sdo[0x6061].raw == 10 and b.node.tpdo[3]["Modes of operation display"].raw == 10
    b.enable(500)
    b.node.sdo[0x6060].raw = 0  # no mode: no torque
    b.sync(2)
    assert b.drive.current_command == 0.0 and b.drive.drive_state is State.OPERATION_ENABLED


def test_sync_counter_and_sync_start_value(bench):
    b = bench()
    b.node.sdo[0x1006].raw = 5000
    with pytest.raises(canopen.SdoAbortedError) as info:
        b.node.sdo[0x1019].raw = 4  # only while 0x1006 is 0
    assert info.value.code == 0x08000022
    b.node.sdo[0x1006].raw = 0
    b.node.sdo[0x1019].raw = 4
    b.node.sdo[0x1801][2].raw = 2
    b.node.sdo[0x1801][6].raw = 3
    b.start()
    sent_at = []
    for counter in [1, 2, 3, 4] * 3:
        n = len(b.frames_of(0x280 + NODE))
        b.sync(count=counter)
        if len(b.frames_of(0x280 + NODE)) > n:
            sent_at.append(counter)
    assert sent_at == [3, 1, 3, 1, 3]
    b.sync()  # no counter byte although 0x1019 > 0
    assert b.node.emcy.active[-1].code == 0x8240
    b.sync(count=1)
    assert b.node.emcy.active == []


def test_rpdo_after_the_sync_window_is_not_applied_that_cycle(bench):
    clock = ManualClock()
    b = bench(clock=clock)
    b.node.sdo[0x1007].raw = 1000  # us
    b.start()
    b.sync()
    clock.now += 0.002
    b.command(0x06)  # 2 ms after the SYNC
    b.sync()
    assert b.drive.drive_state is State.SWITCH_ON_DISABLED and b.drive.rpdos_outside_window == 1
    clock.now += 0.0005
    b.command(0x06)
    b.sync()
    assert b.drive.drive_state is State.READY_TO_SWITCH_ON


def test_asynchronous_rpdo_applies_at_once_and_a_short_one_is_refused(bench):
    b = bench()
    b.node.sdo[0x1400][2].raw = 255
    b.start()
    b.command(0x06)
    assert b.drive.drive_state is State.READY_TO_SWITCH_ON  # no SYNC needed
    b.network.send_message(0x200 + NODE, b"\x07\x00")  # 2 bytes, the mapping has 4
    assert b.drive.drive_state is State.READY_TO_SWITCH_ON
    assert b.node.emcy.active[-1].code == 0x8210
    b.command(0x07)
    assert b.drive.drive_state is State.SWITCHED_ON and b.node.emcy.active == []


def test_rpdo_deadline_monitoring_takes_the_abort_connection_reaction(bench):
    b = bench()
    b.node.sdo[0x1400][5].raw = 20  # ms
    b.node.sdo[0x6007].raw = 2  # disable voltage
    b.start()
    b.enable(300)
    b.command(0x0F, 300)
    b.sync(4)  # 20 ms
    assert b.drive.drive_state is State.OPERATION_ENABLED
    b.sync()
    assert b.drive.drive_state is State.SWITCH_ON_DISABLED
    assert b.node.emcy.active[-1].code == 0x8250


def test_nmt_stop_in_operation_enabled_takes_the_abort_connection_reaction(bench):
    b = bench()
    b.start()
    b.enable(300)
    b.node.nmt.state = "STOPPED"  # 0x6007 = 1 (fault) by default
    assert b.drive.drive_state is State.FAULT_REACTION_ACTIVE
    assert b.drive.value(0x603F) == ErrorCode.COMMUNICATION
    b.sync(2)  # a SYNC still advances plant time in STOPPED: the fault reaction ends
    assert b.drive.drive_state is State.FAULT


def test_event_driven_and_synchronous_acyclic_tpdos(bench):
    b = bench()
    b.node.sdo[0x1800][2].raw = 255  # TPDO1 (statusword, position): on change, at least every 50 ms
    b.node.sdo[0x1800][5].raw = 50
    b.node.sdo[0x1800][3].raw = 100  # inhibit time 10 ms (100 us units)
    b.node.sdo[0x1801][2].raw = 0  # TPDO2 (velocity, torque): at a SYNC, when changed
    b.start()
    tpdo1, tpdo2 = 0x180 + NODE, 0x280 + NODE
    assert len(b.frames_of(tpdo1)) == 1  # the first one on entering OPERATIONAL
    b.sync()
    assert len(b.frames_of(tpdo1)) == 1 and len(b.frames_of(tpdo2)) == 1  # the first sample is a change
    b.sync(2)
    assert len(b.frames_of(tpdo2)) == 1  # nothing moves: no TPDO2
    b.node.sdo[0x6040].raw = 0x06  # a statusword change, 15 ms after the last TPDO1: out at once
    assert [f[:2] for f in b.frames_of(tpdo1)] == [b"\x50\x02", b"\x31\x02"]
    b.node.sdo[0x6040].raw = 0x00
    assert len(b.frames_of(tpdo1)) == 2  # within the inhibit time: held back ...
    b.sync(2)
    assert b.frames_of(tpdo1)[-1][:2] == b"\x50\x02"  # ... and sent once it has passed
    n = len(b.frames_of(tpdo1))
    b.sync(10)  # 50 ms without a change: the event timer sends it again
    assert len(b.frames_of(tpdo1)) == n + 1
    b.enable(300)
    b.sync(2)
    assert len(b.frames_of(tpdo2)) > 1  # moving: TPDO2 at the SYNCs with new values


def test_heartbeat_producer_runs_in_the_drive_clock(bench):
    b = bench()
    b.node.sdo[0x1017].raw = 20
    b.start()
    b.frames.clear()
    b.sync(40)  # 200 ms of plant time
    beats = b.frames_of(0x700 + NODE)
    assert len(beats) == 10 and set(beats) == {b"\x05"}


def test_power_on_values_follow_the_configured_rig(bench):
    base = load_config()
    rig = dataclasses.replace(base.rig, control_rate=1000.0, amplifier=dataclasses.replace(
        base.rig.amplifier, torque_constant=0.05, current_limit=7.5))
    b = bench(config=dataclasses.replace(base, rig=rig))
    assert b.node.sdo[0x6076].raw == 250  # mNm = Kt x 5000 mA
    assert b.node.sdo[0x6073].raw == 1500 and b.node.sdo[0x6072].raw == 1500  # 7.5 A of 5 A
    assert (b.node.sdo[0x60C2][1].raw, b.node.sdo[0x60C2][2].raw) == (1, -3)


def test_scenario_amplifier_fault_is_injected_at_its_time(bench):
    data = {"duration": 2.0, "initial_state": {"q": 0.0, "theta": 0.0},
            "faults": [{"kind": "amplifier_fault", "at": 0.1, "fault": "overtemperature"},
                       {"kind": "drop", "at": 0.0, "node": "encoder"}]}
    b = bench(scenario=scenario_from_mapping("cia402-fault", data))
    assert any("ignored" in text for _, _, text in b.events)
    b.start()
    b.enable(200)
    b.sync(16)
    assert b.drive.drive_state is State.OPERATION_ENABLED
    b.sync(5)
    assert b.drive.value(0x603F) == 0x4310 and b.drive.drive_state is not State.OPERATION_ENABLED


# =============================================================================== conformance


@pytest.mark.realtime
def test_python_canopen_basenode402_drives_the_drive_through_every_state():
    """python-canopen's own CiA 402 master against the drive in real time.

    What BaseNode402 needs: a TPDO with the statusword that it can wait for (TPDO1, transmission
    type 1, so SYNCs must flow: the master's SYNC producer), the controlword through an RPDO it
    transmits periodically (RPDO1 has type 1, so BaseNode402 only updates its data and relies on
    ``rpdo[1].start()``), 0x6502 for ``op_mode`` and 0x6061 in a periodic TPDO (TPDO3), and a
    heartbeat or boot-up so that its NMT state is known before ``setup_402_state_machine``.
    """
    config, scenario = load_config(), load_scenario("impulse")
    channel = f"test-cia402-rt-{os.getpid()}-{next(_channels)}"
    master_bus = can.Bus(interface="virtual", channel=channel)
    drive_bus = can.Bus(interface="virtual", channel=channel)
    drive = VirtualCia402Drive(drive_bus, config, scenario, node_id=NODE, lockstep=False)
    network = canopen.Network(master_bus)
    network.connect()
    node = canopen.BaseNode402(NODE, str(eds_path()))
    network.add_node(node)
    deadline = time.monotonic() + 20.0  # a bound on the whole exchange, never a timing assertion
    try:
        drive.start()
        node.nmt.wait_for_heartbeat(timeout=2.0)
        assert node.nmt.state == "PRE-OPERATIONAL"
        node.sdo[0x605A].raw = 6  # quick stop stays in QUICK STOP ACTIVE, so the master can see it
        node.setup_402_state_machine()
        node.nmt.state = "OPERATIONAL"
        network.sync.start(0.01)
        node.rpdo[1].start(0.01)
        for target in ("SWITCH ON DISABLED", "READY TO SWITCH ON", "SWITCHED ON", "OPERATION ENABLED",
                       "QUICK STOP ACTIVE", "OPERATION ENABLED", "SWITCHED ON", "READY TO SWITCH ON",
                       "SWITCH ON DISABLED", "OPERATION ENABLED"):
            node.state = target
            assert node.state == target and drive.drive_state.value == target
            assert time.monotonic() < deadline
        node.op_mode = "CYCLIC SYNCHRONOUS TORQUE"
        assert node.op_mode == "CYCLIC SYNCHRONOUS TORQUE" and drive.mode == 10
        drive.inject_fault(0x5000, "conformance test")
        while node.state != "FAULT" and time.monotonic() < deadline:
            node.check_statusword()
        assert node.state == "FAULT"
        node.reset_from_fault()
        assert node.state == "OPERATION ENABLED" and drive.drive_state is State.OPERATION_ENABLED
        assert [e.code for e in node.emcy.log] == [0x5000, 0x0000] and node.emcy.active == []
        assert drive.failure is None
    finally:
        node.rpdo[1].stop()
        network.sync.stop()
        drive.stop()
        network.disconnect()
        drive_bus.shutdown()
