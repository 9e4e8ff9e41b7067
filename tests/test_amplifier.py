"""The amplifier firmware state machine alone: no bus, no clock, inputs and times given directly."""

from __future__ import annotations

import math

import pytest

from sea_hil.config.loading import load_config
from sea_hil.config.scenario import AmplifierFaultCause, FaultKind, FaultNode, FaultSpec
from sea_hil.protocol.codec import Codec
from sea_hil.protocol.frames import (
    Ack,
    AckedMessage,
    AckResult,
    AmpCommand,
    AmpFault,
    AmpState,
    Configure,
    Emergency,
    ErrorCode,
    Node,
    NodeState,
    Rejected,
    RejectReason,
)
from sea_hil.rig.amplifier import Amplifier, ConfigureRanges, Event, Range, Reaction
from sea_hil.rig.virtual_rig import configure_ranges

CFG = load_config().rig.amplifier
RANGES = ConfigureRanges(command_timeout=Range(0.001, 1.0), host_heartbeat_timeout=Range(0.01, 10.0))
ON = AmpCommand(current=0.5, enable=True)
OFF = AmpCommand(current=0.0, enable=False)


@pytest.fixture
def amp() -> Amplifier:
    return Amplifier(CFG, RANGES)


def command(a: Amplifier, cmd: AmpCommand, now: float) -> Reaction:
    """``cmd`` as the host sends it: the first command after a valid Sync with its SyncEcho."""
    a.sync(cmd.sync_echo)
    return a.command(cmd, now)


def frames(r: Reaction, kind: type) -> list:
    return [o for o in r.outputs if isinstance(o, kind)]


def ack(r: Reaction) -> Ack:
    (a,) = frames(r, Ack)
    return a


def enabled(at: float = 0.0) -> Amplifier:
    a = Amplifier(CFG, RANGES)
    command(a, ON, at)
    assert a.state is AmpState.ENABLED
    return a


def reset(a: Amplifier, now: float, *, t: float = 0.0, theta_dot: float = 0.0, counter: int = 3) -> Reaction:
    return a.fault_reset(counter, now, t=t, theta_dot=theta_dot)


def timed_out(a: Amplifier, since: float) -> Reaction:
    """Check the watchdogs just past the command timeout after ``since``."""
    return a.check(since + a.command_timeout + 1e-6, theta_dot=0.0, current=0.0)


# ------------------------------------------------------------------ states and setpoint


def test_power_on_disabled_with_the_configured_defaults(amp):
    assert amp.state is AmpState.DISABLED and amp.faults == AmpFault.NONE
    assert amp.node_state is NodeState.PREOP
    assert amp.applied_current == 0.0 and amp.rejected_commands == 0
    assert (amp.command_timeout, amp.current_limit, amp.host_heartbeat_timeout) == (
        CFG.command_timeout, CFG.current_limit, CFG.host_heartbeat_timeout)
    # the watchdogs are not armed before the first command / heartbeat
    assert not amp.check(100.0, theta_dot=0.0, current=0.0).outputs
    assert amp.state is AmpState.DISABLED


def test_enable_holds_the_setpoint_and_disable_switches_the_power_stage_off(amp):
    r = command(amp, AmpCommand(current=0.7, enable=True), 0.0)
    assert amp.state is AmpState.ENABLED and amp.node_state is NodeState.OPERATIONAL
    assert amp.applied_current == pytest.approx(0.7) and not r.current_off
    assert [e.text for e in frames(r, Event)] == ["amplifier: enabled by host"]
    amp.check(0.5 * CFG.command_timeout, theta_dot=0.0, current=0.7)
    assert amp.applied_current == pytest.approx(0.7)  # held (ZOH) until the next command
    r = command(amp, OFF, 0.01)
    assert amp.state is AmpState.DISABLED and r.current_off
    assert amp.setpoint == 0.0 and amp.applied_current == 0.0


def test_a_non_finite_setpoint_commands_zero_current():
    a = enabled()
    command(a, AmpCommand(current=math.nan, enable=True), 0.001)
    assert a.state is AmpState.ENABLED and a.applied_current == 0.0


def test_status_reports_state_faults_rejected_count_and_supply_voltage():
    a = enabled()
    a.reject(Rejected(0x100, RejectReason.BAD_CRC, "bad", 0.0, AmpCommand.DBC_NAME))
    st = a.status(current=0.25, sync_echo=7)
    assert (st.state, st.current, st.faults, st.rejected_commands, st.sync_echo, st.bus_voltage) == (
        AmpState.ENABLED, 0.25, AmpFault.NONE, 1, 7, CFG.supply_voltage)


def test_shutdown_disables_but_keeps_a_latched_fault():
    a = enabled()
    r = a.shutdown()
    assert a.state is AmpState.DISABLED and r.current_off and a.applied_current == 0.0
    a = enabled()
    timed_out(a, 0.0)
    assert a.shutdown().current_off and a.state is AmpState.FAULT


# ------------------------------------------------------------------ watchdogs


def test_command_watchdog_latches_after_command_timeout():
    a = enabled(at=1.0)
    assert not a.check(1.0 + a.command_timeout, theta_dot=0.0, current=0.5).outputs  # not yet
    r = timed_out(a, 1.0)
    assert a.state is AmpState.FAULT and a.faults == AmpFault.COMMAND_TIMEOUT
    assert a.node_state is NodeState.FAULT
    assert r.current_off and a.applied_current == 0.0
    assert frames(r, Emergency) == [Emergency(Node.AMPLIFIER, ErrorCode.COMMAND_TIMEOUT,
                                              AmpFault.COMMAND_TIMEOUT, True)]
    assert not a.check(10.0, theta_dot=0.0, current=0.0).outputs  # latched once: one Emergency per edge


def test_command_watchdog_is_armed_only_while_enabled(amp):
    command(amp, OFF, 0.0)
    assert not amp.check(10.0, theta_dot=0.0, current=0.0).outputs
    assert amp.faults == AmpFault.NONE


def test_fault_ignores_enable_commands_until_fault_reset():
    a = enabled()
    timed_out(a, 0.0)
    for k in range(3):
        r = command(a, ON, 1.0 + k * 0.005)
        assert a.state is AmpState.FAULT and a.applied_current == 0.0 and not r.outputs
    command(a, AmpCommand(current=0.0, enable=False), 1.009)  # nor does Enable=0 leave FAULT
    assert a.state is AmpState.FAULT and a.setpoint == 0.0
    # the commands removed the cause: the reset is accepted, and it leaves the amplifier DISABLED
    r = reset(a, 1.011)
    assert ack(r) == Ack(AckedMessage.FAULT_RESET, AckResult.ACCEPTED, 3)
    assert frames(r, Emergency) == [Emergency(Node.AMPLIFIER, ErrorCode.COMMAND_TIMEOUT,
                                              AmpFault.NONE, False)]
    assert a.state is AmpState.DISABLED and a.faults == AmpFault.NONE and a.applied_current == 0.0
    command(a, ON, 1.012)
    assert a.state is AmpState.ENABLED


def test_fault_reset_refused_while_the_command_timeout_cause_is_active():
    a = enabled()
    timed_out(a, 0.0)
    r = reset(a, 1.0)  # no command for 1 s
    assert ack(r).result is AckResult.CAUSE_ACTIVE
    assert a.state is AmpState.FAULT and a.faults == AmpFault.COMMAND_TIMEOUT
    assert frames(r, Emergency) == []


def test_rejected_commands_are_counted_and_do_not_feed_the_watchdog():
    a = enabled()
    for k in range(5):
        bad = Rejected(0x100, RejectReason.REPEATED_COUNTER, "repeated", 0.005 * k, AmpCommand.DBC_NAME)
        assert not a.reject(bad).outputs
    assert a.rejected_commands == 5
    timed_out(a, 0.0)  # timed from the last valid command
    assert a.faults & AmpFault.COMMAND_TIMEOUT


def test_host_heartbeat_watchdog_arms_on_the_first_heartbeat_and_latches_in_any_state(amp):
    timeout = amp.host_heartbeat_timeout
    assert not amp.check(10.0 * timeout, theta_dot=0.0, current=0.0).outputs  # not armed yet
    amp.host_heartbeat(1.0)
    assert not amp.check(1.0 + timeout, theta_dot=0.0, current=0.0).outputs
    r = amp.check(1.0 + timeout + 1e-6, theta_dot=0.0, current=0.0)
    assert amp.state is AmpState.FAULT and amp.faults == AmpFault.HOST_HEARTBEAT_LOST  # was DISABLED
    assert [e.error_code for e in frames(r, Emergency)] == [ErrorCode.HOST_HEARTBEAT_LOST]
    now = 1.0 + 2 * timeout
    assert ack(reset(amp, now)).result is AckResult.CAUSE_ACTIVE
    amp.host_heartbeat(now)
    assert ack(reset(amp, now + 0.5 * timeout)).result is AckResult.ACCEPTED


def test_overvelocity_latches_and_resets_only_below_the_limit():
    a = enabled()
    fast = 1.1 * CFG.max_velocity
    a.check(0.001, theta_dot=-fast, current=0.5)
    assert a.faults == AmpFault.OVERVELOCITY and a.state is AmpState.FAULT
    command(a, ON, 0.002)  # ignored, but feeds the command watchdog
    assert ack(reset(a, 0.003, theta_dot=fast)).result is AckResult.CAUSE_ACTIVE
    assert ack(reset(a, 0.004, theta_dot=0.5 * CFG.max_velocity)).result is AckResult.ACCEPTED


def test_overcurrent_latches_above_the_configured_limit():
    a = enabled()
    assert not a.check(0.001, theta_dot=0.0, current=-a.current_limit).outputs
    r = a.check(0.002, theta_dot=0.0, current=a.current_limit + 0.01)
    assert a.faults == AmpFault.OVERCURRENT and r.current_off


def test_no_overcurrent_once_another_fault_switched_the_current_off():
    a = enabled()
    r = a.check(0.001, theta_dot=2.0 * CFG.max_velocity, current=2.0 * a.current_limit)
    assert a.faults == AmpFault.OVERVELOCITY
    assert [e.error_code for e in frames(r, Emergency)] == [ErrorCode.OVERVELOCITY]


def test_fault_reset_clears_the_faults_whose_cause_is_gone_and_keeps_the_others():
    a = enabled()
    a.host_heartbeat(0.0)
    a.check(0.001, theta_dot=2.0 * CFG.max_velocity, current=0.0)
    a.check(1.0, theta_dot=0.0, current=0.0)  # host heartbeat lost as well (the command watchdog is off)
    assert a.faults == AmpFault.OVERVELOCITY | AmpFault.HOST_HEARTBEAT_LOST
    r = reset(a, 1.0, theta_dot=0.0)  # speed is back, the heartbeat is not
    assert ack(r).result is AckResult.CAUSE_ACTIVE
    assert frames(r, Emergency) == [Emergency(Node.AMPLIFIER, ErrorCode.OVERVELOCITY,
                                              AmpFault.HOST_HEARTBEAT_LOST, False)]
    assert a.faults == AmpFault.HOST_HEARTBEAT_LOST and a.state is AmpState.FAULT


# ------------------------------------------------------------------ Configure


def test_configure_accepted_only_when_disabled_and_in_range(amp):
    c = Configure(command_timeout=0.05, current_limit=0.5 * CFG.current_limit, host_heartbeat_timeout=0.5)
    r = amp.configure(c, 9)
    assert ack(r) == Ack(AckedMessage.CONFIGURE, AckResult.ACCEPTED, 9)
    assert (amp.command_timeout, amp.current_limit, amp.host_heartbeat_timeout) == (
        c.command_timeout, c.current_limit, c.host_heartbeat_timeout)
    a = enabled()
    assert ack(a.configure(c, 1)).result is AckResult.WRONG_STATE
    assert a.command_timeout == CFG.command_timeout
    timed_out(a, 0.0)
    assert ack(a.configure(c, 2)).result is AckResult.WRONG_STATE  # FAULT


@pytest.mark.parametrize("change", [
    {"current_limit": 0.0},
    {"current_limit": CFG.current_limit + 0.1},  # above the hardware limit
    {"command_timeout": 1.5},
    {"command_timeout": 0.0005},
    {"host_heartbeat_timeout": 0.005},
    {"host_heartbeat_timeout": 11.0},
])
def test_configure_out_of_range_changes_nothing(amp, change):
    values = {"command_timeout": 0.05, "current_limit": 1.0, "host_heartbeat_timeout": 0.5, **change}
    r = amp.configure(Configure(**values), 4)
    assert ack(r) == Ack(AckedMessage.CONFIGURE, AckResult.OUT_OF_RANGE, 4)
    assert (amp.command_timeout, amp.current_limit, amp.host_heartbeat_timeout) == (
        CFG.command_timeout, CFG.current_limit, CFG.host_heartbeat_timeout)  # no partial update


def test_the_rigs_configure_ranges_are_the_dbcs():
    ranges = configure_ranges(Codec())
    assert 0.02 in ranges.command_timeout and 1.5 not in ranges.command_timeout
    assert 0.3 in ranges.host_heartbeat_timeout and 0.001 not in ranges.host_heartbeat_timeout


def test_rejected_requests_get_bad_e2e_with_their_counter(amp):
    r = amp.reject(Rejected(0x300, RejectReason.BAD_CRC, "crc", 0.0, Configure.DBC_NAME), counter=11)
    assert ack(r) == Ack(AckedMessage.CONFIGURE, AckResult.BAD_E2E, 11)
    r = amp.reject(Rejected(0x310, RejectReason.WRONG_SEQUENCE, "jump", 0.0, "FaultReset"), counter=5)
    assert ack(r) == Ack(AckedMessage.FAULT_RESET, AckResult.BAD_E2E, 5)
    assert not amp.reject(Rejected(0x000, RejectReason.UNKNOWN_ID, "?", 0.0)).outputs
    assert amp.rejected_commands == 0 and amp.command_timeout == CFG.command_timeout


# ------------------------------------------------------------------ injected faults


def _injected(cause: AmplifierFaultCause, at: float, duration: float) -> FaultSpec:
    return FaultSpec(kind=FaultKind.AMPLIFIER_FAULT, node=FaultNode.AMPLIFIER, fault=cause, at=at,
                     duration=duration)


def test_an_injected_fault_latches_like_a_trip_and_resets_once_its_window_ended():
    a = enabled()
    r = a.inject(_injected(AmplifierFaultCause.OVERTEMPERATURE, at=1.0, duration=0.5))
    assert a.state is AmpState.FAULT and a.faults == AmpFault.OVERTEMPERATURE and r.current_off
    assert [e.error_code for e in frames(r, Emergency)] == [ErrorCode.OVERTEMPERATURE]
    command(a, OFF, 1.2)
    assert ack(reset(a, 1.2, t=1.2)).result is AckResult.CAUSE_ACTIVE
    command(a, OFF, 1.6)
    assert ack(reset(a, 1.6, t=1.6)).result is AckResult.ACCEPTED
    assert a.state is AmpState.DISABLED


def test_a_one_shot_injected_fault_resets_at_once():
    a = enabled()
    a.inject(_injected(AmplifierFaultCause.INTERNAL, at=1.0, duration=0.0))
    assert a.faults == AmpFault.INTERNAL
    command(a, OFF, 1.0)
    assert ack(reset(a, 1.0, t=1.0)).result is AckResult.ACCEPTED


# ---------------------------------------------------------------- freshness (PROTOCOL.md section 4)


def test_an_enable_needs_the_syncecho_of_the_latest_sync_and_counts_as_rejected_otherwise(amp):
    r = amp.command(ON, 0.0)  # before any Sync
    assert amp.state is AmpState.DISABLED and amp.rejected_commands == 1
    assert any("stale" in e.text for e in frames(r, Event))
    amp.sync(7)
    amp.command(AmpCommand(current=0.5, enable=True, sync_echo=6), 0.001)  # the previous cycle's
    assert amp.state is AmpState.DISABLED and amp.rejected_commands == 2
    amp.command(AmpCommand(current=0.5, enable=True, sync_echo=7), 0.002)
    assert amp.state is AmpState.ENABLED and amp.setpoint == 0.5 and amp.rejected_commands == 2


def test_only_one_enable_per_sync_and_a_disable_is_always_accepted(amp):
    amp.sync(1)
    amp.command(AmpCommand(current=0.5, enable=True, sync_echo=1), 0.0)
    amp.command(AmpCommand(current=2.0, enable=True, sync_echo=1), 0.001)  # a second one: stale
    assert amp.setpoint == 0.5 and amp.rejected_commands == 1
    amp.command(AmpCommand(current=0.0, enable=False, sync_echo=200), 0.002)  # any SyncEcho
    assert amp.state is AmpState.DISABLED and amp.rejected_commands == 1


def test_a_replayed_enable_after_a_disable_never_turns_torque_back_on(amp):
    # The defect: a command recorded 13-15 commands earlier passes the 4-bit alive counter; its
    # SyncEcho is that of an old cycle, so it is stale whatever its counter.
    recorded = []
    for k in range(20):
        amp.sync(k)
        cmd = AmpCommand(current=0.8, enable=True, sync_echo=k)
        recorded.append(cmd)
        amp.command(cmd, k * 0.005)
    amp.sync(20)
    amp.command(OFF, 0.1)
    for k, old in enumerate(recorded[-15:-12]):
        amp.sync(21 + k)
        amp.command(old, 0.105 + k * 0.005)
        assert amp.state is AmpState.DISABLED and amp.applied_current == 0.0
    assert amp.rejected_commands == 3
    # the stale commands did not feed the command watchdog either (nothing to feed while DISABLED)
    amp.sync(30)
    amp.command(AmpCommand(current=0.4, enable=True, sync_echo=30), 0.2)  # a fresh enable does
    assert amp.state is AmpState.ENABLED and amp.applied_current == 0.4

# ------------------------------------------------------------------ edges the firmware must hold


def events(r: Reaction) -> list[tuple[str, str]]:
    return [(e.level, e.text) for e in frames(r, Event)]


def test_power_on_setpoint_is_zero(amp):
    assert amp.setpoint == 0.0


def test_disable_events_only_when_it_was_enabled(amp):
    assert events(amp.command(OFF, 0.0)) == []  # already disabled: nothing to report
    assert amp.state is AmpState.DISABLED
    a = enabled()
    r = a.command(OFF, 0.001)
    assert events(r) == [("info", "amplifier: disabled by host")] and a.state is AmpState.DISABLED
    a = enabled()
    assert events(a.shutdown()) == [("info", "amplifier: disabled (shutdown)")]
    assert events(Amplifier(CFG, RANGES).shutdown()) == []


def test_fault_events_and_reset_events():
    a = enabled()
    r = timed_out(a, 0.0)
    assert [lvl for lvl, _ in events(r)] == ["error"] and "FAULT COMMAND_TIMEOUT" in events(r)[0][1]
    r = reset(a, 1.0)
    assert events(r)[0][0] == "warning" and "FaultReset refused" in events(r)[0][1]
    a.command(OFF, 1.0)
    r = reset(a, 1.001)
    assert events(r) == [("info", "amplifier: fault COMMAND_TIMEOUT cleared"),
                         ("info", "amplifier: faults reset, DISABLED")]


def test_configure_events_say_the_result(amp):
    good = Configure(command_timeout=0.05, current_limit=1.0, host_heartbeat_timeout=0.5)
    assert [lvl for lvl, _ in events(amp.configure(good, 1))] == ["info"]
    bad = Configure(command_timeout=5.0, current_limit=1.0, host_heartbeat_timeout=0.5)
    (level, text), = events(amp.configure(bad, 2))
    assert level == "warning" and text.endswith("OUT_OF_RANGE")


def test_rejected_requests_are_reported_and_acked_with_counter_0_when_unreadable(amp):
    r = amp.reject(Rejected(0x300, RejectReason.BAD_CRC, "crc", 0.0, Configure.DBC_NAME))
    assert ack(r) == Ack(AckedMessage.CONFIGURE, AckResult.BAD_E2E, 0)
    assert events(r)[0][0] == "warning" and "Configure rejected" in events(r)[0][1]


def test_configure_ranges_are_closed_intervals(amp):
    # the DBC ranges' ends are valid values, and so is the hardware's current limit
    lo = Configure(command_timeout=RANGES.command_timeout.minimum, current_limit=CFG.current_limit,
                   host_heartbeat_timeout=RANGES.host_heartbeat_timeout.maximum)
    assert ack(amp.configure(lo, 1)).result is AckResult.ACCEPTED
    assert amp.current_limit == CFG.current_limit
    hi = Configure(command_timeout=RANGES.command_timeout.maximum, current_limit=0.5,
                   host_heartbeat_timeout=RANGES.host_heartbeat_timeout.minimum)
    assert ack(amp.configure(hi, 2)).result is AckResult.ACCEPTED
    assert amp.current_limit == 0.5  # a small limit below 1 A is a valid limit
    assert 0.001 in Range(0.001, 1.0) and 1.0 in Range(0.001, 1.0) and 5.0 in Range(None, None)
    assert 0.0009 not in Range(0.001, 1.0) and 1.0001 not in Range(0.001, 1.0)


def test_overvelocity_at_exactly_the_limit_is_no_fault_and_either_direction_beyond_is():
    a = enabled()
    assert not a.check(0.001, theta_dot=CFG.max_velocity, current=0.0).outputs
    assert not a.check(0.002, theta_dot=-CFG.max_velocity, current=0.0).outputs
    a.check(0.003, theta_dot=1.01 * CFG.max_velocity, current=0.0)
    assert a.faults == AmpFault.OVERVELOCITY


def test_overvelocity_reset_is_refused_while_too_fast_in_the_negative_direction():
    a = enabled()
    fast = 1.1 * CFG.max_velocity
    a.check(0.001, theta_dot=fast, current=0.0)
    a.command(OFF, 0.002)
    assert ack(reset(a, 0.003, theta_dot=-fast)).result is AckResult.CAUSE_ACTIVE
    assert a.state is AmpState.FAULT
    assert ack(reset(a, 0.004, theta_dot=-0.5 * CFG.max_velocity)).result is AckResult.ACCEPTED


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_overcurrent_is_judged_on_the_measured_magnitude(sign):
    # beyond the configured limit by more than the MeasuredCurrent resolution (1 mA), either way
    a = enabled()
    assert not a.check(0.001, theta_dot=0.0, current=sign * (a.current_limit + 0.5e-3)).outputs
    r = a.check(0.002, theta_dot=0.0, current=sign * (a.current_limit + 1.5e-3))  # 1.5 LSB: beyond
    assert a.faults == AmpFault.OVERCURRENT and r.current_off
    a.command(OFF, 0.003)  # the power stage is off: the measured current is gone
    assert ack(reset(a, 0.004)).result is AckResult.ACCEPTED


def test_overcurrent_uses_the_configured_limit():
    a = Amplifier(CFG, RANGES)
    a.configure(Configure(command_timeout=0.05, current_limit=0.5, host_heartbeat_timeout=0.5), 1)
    command(a, ON, 0.0)
    a.check(0.001, theta_dot=0.0, current=0.6)
    assert a.faults == AmpFault.OVERCURRENT


def test_no_overcurrent_below_1_a_once_another_fault_switched_the_current_off():
    # the current is 0 at once when a fault above switched the power stage off, whatever the limit
    a = Amplifier(CFG, RANGES)
    a.configure(Configure(command_timeout=0.05, current_limit=0.5, host_heartbeat_timeout=0.5), 1)
    command(a, ON, 0.0)
    a.check(0.001, theta_dot=2.0 * CFG.max_velocity, current=0.4)
    assert a.faults == AmpFault.OVERVELOCITY


def test_a_fault_latched_in_any_state_sends_one_emergency_per_edge(amp):
    amp.host_heartbeat(0.0)
    first = amp.check(1.0, theta_dot=0.0, current=0.0)
    assert len(frames(first, Emergency)) == 1
    assert not amp.check(2.0, theta_dot=0.0, current=0.0).outputs  # still lost: no new edge


def test_a_cleared_injection_does_not_hold_a_later_fault_of_the_same_kind():
    # an injected OVERCURRENT in [1.0, 1.5) s, reset after it; a real one later (measured) resets
    # as soon as its cause is gone, even at a plant time inside the old window (a new scenario)
    a = enabled()
    a.inject(_injected(AmplifierFaultCause.OVERCURRENT, at=1.0, duration=0.5))
    a.command(OFF, 1.6)
    assert ack(reset(a, 1.6, t=1.6)).result is AckResult.ACCEPTED
    command(a, ON, 1.7)
    a.check(1.71, theta_dot=0.0, current=2 * a.current_limit)
    assert a.faults == AmpFault.OVERCURRENT
    a.command(OFF, 1.72)
    assert ack(reset(a, 1.72, t=1.2)).result is AckResult.ACCEPTED


def test_a_stale_enable_says_why_it_was_stale(amp):
    amp.sync(7)
    (text,) = [e.text for e in frames(amp.command(AmpCommand(0.5, True, 6), 0.0), Event)]
    assert "SyncEcho 6 is not the SyncEcho of the latest Sync (7)" in text
    amp.command(AmpCommand(0.5, True, 7), 0.001)
    (text,) = [e.text for e in frames(amp.command(AmpCommand(0.5, True, 7), 0.002), Event)]
    assert "SyncEcho 7 is a second enable for the latest Sync (7)" in text
    assert amp.rejected_commands == 2


def test_next_deadline_is_the_first_watchdog_to_expire(amp):
    assert amp.next_deadline() == math.inf  # nothing armed
    command(amp, OFF, 1.0)
    assert amp.next_deadline() == math.inf  # the command watchdog is armed only while enabled
    command(amp, ON, 2.0)
    assert amp.next_deadline() == pytest.approx(2.0 + amp.command_timeout)
    amp.host_heartbeat(1.9)
    first = min(2.0 + amp.command_timeout, 1.9 + amp.host_heartbeat_timeout)
    assert first == 2.0 + amp.command_timeout and amp.next_deadline() == pytest.approx(first)
    amp.command_timeout = 1.0  # the heartbeat watchdog first
    assert amp.next_deadline() == pytest.approx(1.9 + amp.host_heartbeat_timeout)
    command(amp, OFF, 2.1)
    assert amp.next_deadline() == pytest.approx(1.9 + amp.host_heartbeat_timeout)
