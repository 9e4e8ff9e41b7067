"""The driver's control loop on its own, over a fake :class:`~sea_hil.host.transport.Transport`.

The loop has libfranka's shape: each cycle reads the rig's state (one exchange: Sync out, this
cycle's feedback and status back), computes (the pure cycle), sends one command for that cycle,
and keeps the host's heartbeat going; a stop ends it with the amplifier disabled.  The fake is a
rig at rest that answers what it is told: the tests check the order of calls, the pairing of each
command with its Sync, and how the loop ends (duration, missing feedback, a failing transport),
in lockstep time.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import pytest

from sea_hil.config.loading import load_config
from sea_hil.host.clock import LockstepClock
from sea_hil.host.cycle import ControlCycle
from sea_hil.host.driver import Driver
from sea_hil.host.transport import Exchange, Health
from sea_hil.protocol.codec import Codec
from sea_hil.protocol.frames import AmpCommand, AmpFault, AmpState, AmpStatus, EncoderFeedback
from sea_hil.safety.supervisor import State

CODEC = Codec()


class FakeRig:
    """A :class:`Transport` whose rig is at rest: zero counts, the amplifier in the state the
    host's commands put it in.  ``silent_from``: from that cycle on no feedback comes back;
    ``fail_at``: that cycle's exchange raises."""

    def __init__(self, clock: LockstepClock, silent_from: int | None = None,
                 fail_at: int | None = None) -> None:
        self.clock = clock
        self.calls: list[tuple[str, int]] = []  # (what, cycle)
        self.commands: list[AmpCommand] = []
        self.cycle = 0
        self.t0 = 0.0
        self.counts_modulo = CODEC.counts_modulo
        self.rejected_modulo = CODEC.rejected_modulo
        self.heartbeat_timeout = 0.3
        self.rejected_frames: dict[str, int] = {}
        self.enabled = False
        self.silent_from = silent_from
        self.fail_at = fail_at

    def begin_bringup(self) -> None:
        self.t0 = self.clock.now()

    def bring_up(self, cycle: ControlCycle, event: Callable[[str, str], None],
                 before_enable: Callable[[], None] | None) -> None:
        if before_enable is not None:
            before_enable()
        self.command(AmpCommand(current=0.0, enable=True, sync_echo=CODEC.sync_echo(self.cycle)))
        exchange = self.exchange(self.clock.now(), self.clock.now())
        assert exchange.feedback is not None and exchange.status is not None
        cycle.take_counts(exchange.feedback)
        cycle.set_rejected_baseline(0)
        self.calls.clear()  # the loop's calls only
        self.commands.clear()

    def running(self) -> None:
        self.calls.append(("running", self.cycle))

    def exchange(self, deadline: float, since: float) -> Exchange:
        self.cycle += 1
        self.calls.append(("exchange", self.cycle))
        if self.fail_at is not None and self.cycle >= self.fail_at:
            raise OSError("the bus went away")
        echo = CODEC.sync_echo(self.cycle)
        if self.silent_from is not None and self.cycle >= self.silent_from:
            return Exchange(self.cycle, self.clock.now(), None, None, math.nan)
        feedback = EncoderFeedback(sync_echo=echo, motor_counts=0, load_counts=0)
        status = AmpStatus(state=AmpState.ENABLED if self.enabled else AmpState.DISABLED, current=0.0,
                           faults=AmpFault.NONE, rejected_commands=0, sync_echo=echo, bus_voltage=24.0)
        return Exchange(self.cycle, self.clock.now(), feedback, status, 0.0, 0.0)

    def command(self, command: AmpCommand) -> None:
        self.calls.append(("command", self.cycle))
        self.commands.append(command)
        self.enabled = command.enable

    def disable(self) -> None:
        self.command(AmpCommand(current=0.0, enable=False, sync_echo=CODEC.sync_echo(self.cycle)))

    def disable_from_watchdog(self) -> None:
        self.disable()

    def heartbeat(self, force: bool = False) -> None:
        self.calls.append(("heartbeat", self.cycle))

    def health(self) -> Health:
        return Health()

    def check_bus(self) -> None:
        pass

    def settle(self, deadline: float) -> None:
        pass

    def shut_down(self) -> None:
        self.disable()

    def drain(self, timeout: float) -> None:
        pass


def _driver(**fake: Any) -> tuple[Driver, FakeRig]:
    config = load_config()
    clock = LockstepClock()
    rig = FakeRig(clock, **fake)
    driver = Driver(rig, config, clock=clock)
    driver.bring_up()
    return driver, rig


def test_each_cycle_reads_then_commands_that_cycle_then_beats() -> None:
    driver, rig = _driver()
    summary = driver.run(duration=0.05)  # 10 cycles at 200 Hz, then the controlled stop
    assert summary.reason == "END_OF_RUN" and driver.state is State.SAFE
    loop = [c for c in rig.calls if c[0] != "running"]
    exchanges = [i for i, c in enumerate(loop) if c[0] == "exchange"]
    for i in exchanges[:10]:
        cycle = loop[i][1]
        assert loop[i + 1] == ("command", cycle) and loop[i + 2] == ("heartbeat", cycle), loop[i:i + 3]
    # every command answers its own Sync, and the last word is a disable
    assert all(c.sync_echo == CODEC.sync_echo(n) for c, (what, n) in
               zip(rig.commands, [x for x in loop if x[0] == "command"], strict=False))
    assert not rig.commands[-1].enable
    assert summary.cycles - summary.stop_cycles == 10


def test_missing_feedback_stops_the_loop_with_torque_off_in_that_cycle() -> None:
    driver, rig = _driver(silent_from=5)
    summary = driver.run(duration=1.0)
    assert summary.reason == "FEEDBACK_LOST" and summary.stop_category == 0
    assert "consecutive cycles without" in summary.reason_text
    limit = load_config().supervisor.max_missed_samples
    stopped_at = 5 + limit  # the cycle in which one sample too many was missing
    disables = [n for (what, n), c in zip([x for x in rig.calls if x[0] == "command"], rig.commands,
                                           strict=False) if not c.enable]
    assert disables and disables[0] == stopped_at, (disables[:3], stopped_at)


def test_a_failing_transport_stops_with_torque_off_and_the_error_is_raised() -> None:
    driver, rig = _driver(fail_at=3)
    with pytest.raises(OSError, match="the bus went away"):
        driver.run(duration=1.0)
    assert driver.state is State.SAFE
    assert not rig.commands[-1].enable, "the control thread disabled the amplifier itself"
