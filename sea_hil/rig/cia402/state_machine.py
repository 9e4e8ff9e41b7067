"""The CiA 402 drive state machine (IEC 61800-7-201) as data tables: pure, no bus, clock or thread.

The tables are read like python-canopen's ``canopen/profiles/p402.py`` (the master side), from the
drive's side: which controlword bit pattern is which command (:data:`COMMAND_PATTERNS`), which
command takes which state where (:data:`TRANSITIONS`, transitions 2-12, 15, 16 and the combined
3+4), the statusword bits of each state (:data:`STATE_BITS`), and what the option codes mean in
cyclic synchronous torque mode (:data:`QUICK_STOP_OPTIONS` for 0x605A, :data:`SHUTDOWN_OPTIONS`
0x605B, :data:`DISABLE_OPERATION_OPTIONS` 0x605C, :data:`FAULT_REACTION_OPTIONS` 0x605E,
:data:`ABORT_CONNECTION_OPTIONS` 0x6007).  The automatic transitions are functions:
:func:`power_up` (0), :func:`initialised` (1), :func:`fault` (13, and 14 when there is nothing to
ramp down), :func:`stop_complete` (12 after a quick stop with option 1-4, 14, and a pending 5 or 8).

Controlword (0x6040) commands, bits 7 3 2 1 0 (x = any):

========================================  =========  ==========================
command                                   bits       transitions
========================================  =========  ==========================
shutdown                                  0 x 1 1 0  2, 6, 8
switch on = disable operation             0 0 1 1 1  3 (READY), 5 (OPERATION ENABLED)
enable operation = switch on + enable     0 1 1 1 1  4, 16; 3+4 from READY TO SWITCH ON
disable voltage                           0 x x 0 x  7, 9, 10, 12
quick stop                                0 x 0 1 x  7, 10, 11
fault reset                               0 -> 1     15 (rising edge of bit 7)
========================================  =========  ==========================

While bit 7 stays 1 no command is decoded (a held fault reset is not a new one); a command that has
no transition in the present state is ignored.  Bits 4-6 and 8 (halt) have no meaning in cyclic
synchronous torque mode and are ignored.

Power stage and torque.  The power stage is on exactly in OPERATION ENABLED, QUICK STOP ACTIVE and
FAULT REACTION ACTIVE (:func:`power_stage_on`).  In OPERATION ENABLED the drive applies the
target torque, unless a stop is pending; a :class:`Stop` is torque going to zero with the power
stage still on: its :class:`Ramp` is the slow-down ramp (the torque slope 0x6087), the quick-stop
ramp (the drive's quick-stop torque slope, vendor object 0x2101) or ZERO (torque demand 0 at once:
what "slow down on current / voltage limit" can mean without a speed loop).  Ramp OFF is "disable
drive function": the power stage switches off at once and the motor is free to turn.  When the
drive reports the torque demand is 0 (:func:`stop_complete`), the stop's transition completes:

* 0x605A quick stop option: 0 disable drive (11 then 12 at once), 1 slow-down ramp, 2 quick-stop
  ramp, 3 and 4 torque 0 at once, each then SWITCH ON DISABLED (12); 5, 6, 7, 8 the same ramps
  but staying in QUICK STOP ACTIVE with torque 0 (power stage on) until enable operation (16) or
  disable voltage (12);
* 0x605B shutdown option (transition 8) and 0x605C disable operation option (transition 5): 0
  disable drive at once; 1 slow-down ramp, the drive stays OPERATION ENABLED until the torque is
  0, then the transition completes (enable operation meanwhile cancels it);
* 0x605E fault reaction option (13 -> 14): 0 disable drive, 1 slow-down ramp, 2 quick-stop ramp,
  3 and 4 torque 0 at once; FAULT follows when the torque is 0 (at once from a state without
  power);
* 0x6007 abort connection option (heartbeat, SYNC, RPDO timeout, NMT stop or reset while the
  power stage is on): 0 no action, 1 fault, 2 disable voltage command, 3 quick stop command.

Transition 16 (QUICK STOP ACTIVE -> OPERATION ENABLED) needs quick stop option 5-8; disable
voltage ends a quick stop in every option (12), at once.  Fault reset (15) leaves FAULT only when
the cause of the fault is gone (``fault_present=False``); the drive never resets itself.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass


class State(enum.Enum):
    """The eight states of the CiA 402 drive; values are the names p402.py uses."""

    NOT_READY_TO_SWITCH_ON = "NOT READY TO SWITCH ON"
    SWITCH_ON_DISABLED = "SWITCH ON DISABLED"
    READY_TO_SWITCH_ON = "READY TO SWITCH ON"
    SWITCHED_ON = "SWITCHED ON"
    OPERATION_ENABLED = "OPERATION ENABLED"
    QUICK_STOP_ACTIVE = "QUICK STOP ACTIVE"
    FAULT_REACTION_ACTIVE = "FAULT REACTION ACTIVE"
    FAULT = "FAULT"


class Command(enum.Enum):
    """A controlword command (the table of the module docstring)."""

    SHUTDOWN = "shutdown"
    SWITCH_ON = "switch on / disable operation"
    DISABLE_OPERATION = "switch on / disable operation"  # alias: the same bits, meaning by state
    ENABLE_OPERATION = "enable operation / switch on + enable operation"
    DISABLE_VOLTAGE = "disable voltage"
    QUICK_STOP = "quick stop"
    FAULT_RESET = "fault reset"


#: controlword bit 7: fault reset (its rising edge)
FAULT_RESET_BIT = 0x0080

#: (mask, value, command) in the order of decoding (bit 7 = 0 in each)
COMMAND_PATTERNS: tuple[tuple[int, int, Command], ...] = (
    (0x0082, 0x0000, Command.DISABLE_VOLTAGE),   # 0 x x 0 x
    (0x0086, 0x0002, Command.QUICK_STOP),        # 0 x 0 1 x
    (0x0087, 0x0006, Command.SHUTDOWN),          # 0 x 1 1 0
    (0x008F, 0x0007, Command.SWITCH_ON),         # 0 0 1 1 1
    (0x008F, 0x000F, Command.ENABLE_OPERATION),  # 0 1 1 1 1
)


def decode_command(controlword: int, previous: int) -> Command | None:
    """The command a controlword carries, given the one in force before it (None: no command).

    Fault reset is the 0 -> 1 edge of bit 7; while bit 7 is 1 no other command is decoded.
    """
    if controlword & FAULT_RESET_BIT:
        return Command.FAULT_RESET if not previous & FAULT_RESET_BIT else None
    for mask, value, command in COMMAND_PATTERNS:
        if controlword & mask == value:
            return command
    raise AssertionError(f"controlword 0x{controlword:04X} matched no pattern")  # the patterns cover all


class Ramp(enum.Enum):
    """How a stop takes the torque to zero."""

    OFF = "off"                  # disable drive function: power stage off at once, the motor coasts
    SLOW_DOWN = "slow down"      # torque ramped to 0 at the torque slope 0x6087 (per mille/s)
    QUICK_STOP = "quick stop"    # torque ramped to 0 at the quick-stop torque slope 0x2101 (per mille/s)
    ZERO = "zero"                # torque demand 0 at once, power stage on ("current/voltage limit")


class AbortReaction(enum.Enum):
    """What 0x6007 (abort connection option code) makes the drive do."""

    NONE = "no action"
    FAULT = "fault"
    DISABLE_VOLTAGE = "disable voltage"
    QUICK_STOP = "quick stop"


#: 0x605A: value -> (ramp, stay in QUICK STOP ACTIVE)
QUICK_STOP_OPTIONS: dict[int, tuple[Ramp, bool]] = {
    0: (Ramp.OFF, False), 1: (Ramp.SLOW_DOWN, False), 2: (Ramp.QUICK_STOP, False),
    3: (Ramp.ZERO, False), 4: (Ramp.ZERO, False), 5: (Ramp.SLOW_DOWN, True),
    6: (Ramp.QUICK_STOP, True), 7: (Ramp.ZERO, True), 8: (Ramp.ZERO, True),
}
#: 0x605B (transition 8): value -> ramp
SHUTDOWN_OPTIONS: dict[int, Ramp] = {0: Ramp.OFF, 1: Ramp.SLOW_DOWN}
#: 0x605C (transition 5): value -> ramp
DISABLE_OPERATION_OPTIONS: dict[int, Ramp] = {0: Ramp.OFF, 1: Ramp.SLOW_DOWN}
#: 0x605E (transition 13 -> 14): value -> ramp
FAULT_REACTION_OPTIONS: dict[int, Ramp] = {
    0: Ramp.OFF, 1: Ramp.SLOW_DOWN, 2: Ramp.QUICK_STOP, 3: Ramp.ZERO, 4: Ramp.ZERO,
}
#: 0x6007: value -> reaction
ABORT_CONNECTION_OPTIONS: dict[int, AbortReaction] = {
    0: AbortReaction.NONE, 1: AbortReaction.FAULT, 2: AbortReaction.DISABLE_VOLTAGE,
    3: AbortReaction.QUICK_STOP,
}


@dataclass(frozen=True, slots=True)
class Options:
    """The option codes in force (values of 0x605A, 0x605B, 0x605C, 0x605E; CiA 402 defaults)."""

    quick_stop: int = 2
    shutdown: int = 0
    disable_operation: int = 1
    fault_reaction: int = 2


#: the CiA 402 default option codes
DEFAULT_OPTIONS = Options()


class StopKind(enum.Enum):
    """Which option code decides how a transition stops the power stage."""

    NONE = "none"                            # the power stage is off before and after
    AT_ONCE = "at once"                      # disable voltage: off at once
    SHUTDOWN = "0x605B"
    DISABLE_OPERATION = "0x605C"
    QUICK_STOP = "0x605A"


@dataclass(frozen=True, slots=True)
class Transition:
    """One row of the transition table: CiA 402 transition number(s), target state, how it stops."""

    numbers: tuple[int, ...]
    target: State
    stop: StopKind = StopKind.NONE


S = State
C = Command
#: (state, command) -> transition; a pair not listed is ignored (no transition)
TRANSITIONS: dict[tuple[State, Command], Transition] = {
    (S.SWITCH_ON_DISABLED, C.SHUTDOWN): Transition((2,), S.READY_TO_SWITCH_ON),
    (S.READY_TO_SWITCH_ON, C.SWITCH_ON): Transition((3,), S.SWITCHED_ON),
    (S.READY_TO_SWITCH_ON, C.ENABLE_OPERATION): Transition((3, 4), S.OPERATION_ENABLED),
    (S.READY_TO_SWITCH_ON, C.DISABLE_VOLTAGE): Transition((7,), S.SWITCH_ON_DISABLED),
    (S.READY_TO_SWITCH_ON, C.QUICK_STOP): Transition((7,), S.SWITCH_ON_DISABLED),
    (S.SWITCHED_ON, C.ENABLE_OPERATION): Transition((4,), S.OPERATION_ENABLED),
    (S.SWITCHED_ON, C.SHUTDOWN): Transition((6,), S.READY_TO_SWITCH_ON),
    (S.SWITCHED_ON, C.DISABLE_VOLTAGE): Transition((10,), S.SWITCH_ON_DISABLED),
    (S.SWITCHED_ON, C.QUICK_STOP): Transition((10,), S.SWITCH_ON_DISABLED),
    (S.OPERATION_ENABLED, C.DISABLE_OPERATION): Transition((5,), S.SWITCHED_ON, StopKind.DISABLE_OPERATION),
    (S.OPERATION_ENABLED, C.SHUTDOWN): Transition((8,), S.READY_TO_SWITCH_ON, StopKind.SHUTDOWN),
    (S.OPERATION_ENABLED, C.DISABLE_VOLTAGE): Transition((9,), S.SWITCH_ON_DISABLED, StopKind.AT_ONCE),
    (S.OPERATION_ENABLED, C.QUICK_STOP): Transition((11,), S.QUICK_STOP_ACTIVE, StopKind.QUICK_STOP),
    (S.QUICK_STOP_ACTIVE, C.DISABLE_VOLTAGE): Transition((12,), S.SWITCH_ON_DISABLED, StopKind.AT_ONCE),
    (S.QUICK_STOP_ACTIVE, C.ENABLE_OPERATION): Transition((16,), S.OPERATION_ENABLED),  # QS option 5-8
    (S.FAULT, C.FAULT_RESET): Transition((15,), S.SWITCH_ON_DISABLED),  # the fault's cause gone
}
del S, C

#: statusword bits
READY_TO_SWITCH_ON_BIT = 0x0001
SWITCHED_ON_BIT = 0x0002
OPERATION_ENABLED_BIT = 0x0004
FAULT_BIT = 0x0008
VOLTAGE_ENABLED_BIT = 0x0010
QUICK_STOP_BIT = 0x0020  # 1 = quick stop NOT active
SWITCH_ON_DISABLED_BIT = 0x0040
WARNING_BIT = 0x0080
REMOTE_BIT = 0x0200
TARGET_REACHED_BIT = 0x0400
INTERNAL_LIMIT_BIT = 0x0800
FOLLOWS_COMMAND_BIT = 0x1000  # cyclic synchronous modes: the drive follows the command value

#: statusword bits 0-6 of each state (voltage enabled: the virtual supply is always there once
#: initialised); they match p402.py's State402.SW_MASK
STATE_BITS: dict[State, int] = {
    State.NOT_READY_TO_SWITCH_ON: 0x0000,
    State.SWITCH_ON_DISABLED: SWITCH_ON_DISABLED_BIT | VOLTAGE_ENABLED_BIT,
    State.READY_TO_SWITCH_ON: READY_TO_SWITCH_ON_BIT | QUICK_STOP_BIT | VOLTAGE_ENABLED_BIT,
    State.SWITCHED_ON: READY_TO_SWITCH_ON_BIT | SWITCHED_ON_BIT | QUICK_STOP_BIT | VOLTAGE_ENABLED_BIT,
    State.OPERATION_ENABLED: READY_TO_SWITCH_ON_BIT | SWITCHED_ON_BIT | OPERATION_ENABLED_BIT
    | QUICK_STOP_BIT | VOLTAGE_ENABLED_BIT,
    State.QUICK_STOP_ACTIVE: READY_TO_SWITCH_ON_BIT | SWITCHED_ON_BIT | OPERATION_ENABLED_BIT
    | VOLTAGE_ENABLED_BIT,
    State.FAULT_REACTION_ACTIVE: READY_TO_SWITCH_ON_BIT | SWITCHED_ON_BIT | OPERATION_ENABLED_BIT
    | FAULT_BIT | VOLTAGE_ENABLED_BIT,
    State.FAULT: FAULT_BIT | VOLTAGE_ENABLED_BIT,
}

#: (mask, value) of bits 0-6 that identify each state (CiA 402's statusword table)
STATE_MASKS: dict[State, tuple[int, int]] = {
    State.NOT_READY_TO_SWITCH_ON: (0x4F, 0x00),
    State.SWITCH_ON_DISABLED: (0x4F, 0x40),
    State.READY_TO_SWITCH_ON: (0x6F, 0x21),
    State.SWITCHED_ON: (0x6F, 0x23),
    State.OPERATION_ENABLED: (0x6F, 0x27),
    State.QUICK_STOP_ACTIVE: (0x6F, 0x07),
    State.FAULT_REACTION_ACTIVE: (0x4F, 0x0F),
    State.FAULT: (0x4F, 0x08),
}

POWERED_STATES = frozenset({State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE, State.FAULT_REACTION_ACTIVE})


def statusword(state: State, *, warning: bool = False, target_reached: bool = False,
               internal_limit: bool = False, follows_command: bool = False) -> int:
    """The statusword (0x6041) of ``state`` with the given flags; remote (bit 9) once initialised."""
    word = STATE_BITS[state]
    if state is not State.NOT_READY_TO_SWITCH_ON:
        word |= REMOTE_BIT
    if warning:
        word |= WARNING_BIT
    if target_reached:
        word |= TARGET_REACHED_BIT
    if internal_limit:
        word |= INTERNAL_LIMIT_BIT
    if follows_command:
        word |= FOLLOWS_COMMAND_BIT
    return word


def state_of(word: int) -> State | None:
    """The state a statusword reports (None if it matches none)."""
    for state, (mask, value) in STATE_MASKS.items():
        if word & mask == value:
            return state
    return None


@dataclass(frozen=True, slots=True)
class Stop:
    """A stop in progress: the power stage stays on while the torque demand goes to zero.

    ``then`` is the state entered once it is zero (None: stay, torque 0, power stage on) and
    ``numbers`` the transition(s) that completes.
    """

    ramp: Ramp
    then: State | None
    numbers: tuple[int, ...]


@dataclass(frozen=True, slots=True)
class Machine:
    """The state machine's state: the CiA 402 state and a stop in progress, if any."""

    state: State = State.NOT_READY_TO_SWITCH_ON
    stop: Stop | None = None

    @property
    def power_stage_on(self) -> bool:
        """Whether the power stage is on (torque may be applied)."""
        return power_stage_on(self.state)

    @property
    def applies_target(self) -> bool:
        """Whether the drive applies the target torque (OPERATION ENABLED, no stop pending)."""
        return self.state is State.OPERATION_ENABLED and self.stop is None


@dataclass(frozen=True, slots=True)
class Step:
    """The result of an input: the new machine and the transitions taken now, in order."""

    machine: Machine
    transitions: tuple[int, ...] = ()

    @property
    def state(self) -> State:
        """The state after the step."""
        return self.machine.state


def power_stage_on(state: State) -> bool:
    """Whether the power stage is on in ``state``."""
    return state in POWERED_STATES


def power_up() -> Step:
    """Transition 0: power on or reset application -> NOT READY TO SWITCH ON."""
    return Step(Machine(State.NOT_READY_TO_SWITCH_ON), (0,))


def initialised(machine: Machine) -> Step:
    """Transition 1: initialisation done -> SWITCH ON DISABLED (only from NOT READY TO SWITCH ON)."""
    if machine.state is not State.NOT_READY_TO_SWITCH_ON:
        return Step(machine)
    return Step(Machine(State.SWITCH_ON_DISABLED), (1,))


def _stopping(ramp: Ramp, then: State | None, numbers: tuple[int, ...], stay_in: State,
              before: tuple[int, ...] = ()) -> Step:
    """Enter ``stay_in`` with a stop by ``ramp``; OFF completes it at once (power stage off)."""
    if ramp is Ramp.OFF:
        return Step(Machine(then if then is not None else stay_in), before + numbers)
    return Step(Machine(stay_in, Stop(ramp, then, numbers)), before)


def command(machine: Machine, cmd: Command | None, options: Options = DEFAULT_OPTIONS, *,
            fault_present: bool = False) -> Step:
    """Apply one controlword command (None: no command) with the option codes in force.

    ``fault_present``: the cause of the latched fault is still there (fault reset refused).
    """
    if cmd is None:
        return Step(machine)
    state = machine.state
    if state is State.OPERATION_ENABLED and machine.stop is not None and cmd is Command.ENABLE_OPERATION:
        return Step(Machine(State.OPERATION_ENABLED))  # enable operation cancels a pending 5 or 8
    row = TRANSITIONS.get((state, cmd))
    if row is None:
        return Step(machine)
    if row.numbers == (16,) and QUICK_STOP_OPTIONS[options.quick_stop][1] is False:
        return Step(machine)  # 16 only with quick stop option 5-8
    if row.numbers == (15,) and fault_present:
        return Step(machine)
    if row.stop is StopKind.SHUTDOWN:
        return _stopping(SHUTDOWN_OPTIONS[options.shutdown], row.target, row.numbers, state)
    if row.stop is StopKind.DISABLE_OPERATION:
        return _stopping(DISABLE_OPERATION_OPTIONS[options.disable_operation], row.target, row.numbers,
                         state)
    if row.stop is StopKind.QUICK_STOP:
        ramp, stay = QUICK_STOP_OPTIONS[options.quick_stop]
        if stay:
            return _stopping(ramp, None, (), State.QUICK_STOP_ACTIVE, row.numbers)
        return _stopping(ramp, State.SWITCH_ON_DISABLED, (12,), State.QUICK_STOP_ACTIVE, row.numbers)
    return Step(Machine(row.target), row.numbers)


def fault(machine: Machine, options: Options = DEFAULT_OPTIONS) -> Step:
    """A fault occurred: 13 -> FAULT REACTION ACTIVE by 0x605E, 14 at once without power or a ramp.

    In FAULT REACTION ACTIVE or FAULT a further fault changes nothing here (the drive records it).
    """
    state = machine.state
    if state in (State.FAULT_REACTION_ACTIVE, State.FAULT):
        return Step(machine)
    ramp = FAULT_REACTION_OPTIONS[options.fault_reaction] if power_stage_on(state) else Ramp.OFF
    return _stopping(ramp, State.FAULT, (14,), State.FAULT_REACTION_ACTIVE, (13,))


def stop_complete(machine: Machine) -> Step:
    """The torque demand of the stop in progress reached zero: its transition completes."""
    stop = machine.stop
    if stop is None:
        return Step(machine)
    return Step(Machine(stop.then if stop.then is not None else machine.state), stop.numbers)


def abort_connection(machine: Machine, option: int, options: Options = DEFAULT_OPTIONS) -> tuple[Step, bool]:
    """The 0x6007 reaction to a lost connection while the power stage is on.

    Returns the step and whether it is a fault (the caller records the error code).  Without the
    power stage on there is nothing to react to.
    """
    if not power_stage_on(machine.state):
        return Step(machine), False
    reaction = ABORT_CONNECTION_OPTIONS[option]
    if reaction is AbortReaction.FAULT:
        return fault(machine, options), True
    if reaction is AbortReaction.DISABLE_VOLTAGE:
        return command(machine, Command.DISABLE_VOLTAGE, options), False
    if reaction is AbortReaction.QUICK_STOP:
        return command(machine, Command.QUICK_STOP, options), False
    return Step(machine), False
