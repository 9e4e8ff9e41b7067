"""Ctrl-C and SIGTERM stop a run in every mode (issue 15): USER_STOP, torque off, a finished log.

Each test starts ``sea-hil run`` as a subprocess in its own session (so the signal goes to it
alone, as the terminal's ^C goes to its foreground job), signals it once the control loop runs,
and checks what a user relies on: the documented exit code (128 + signal number), the summary on
stdout, no traceback, a finished ``.mcap`` (no ``.part``) whose last supervisor state is SAFE for
USER_STOP with the configured stop category, and a disable as the last AmpCommand.  The time to
exit is printed and recorded, and bounded only loosely (a hang, not a slow machine, fails).
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from conftest import Proc, Processes, dev_bus, machine_timing_stop, sea_hil_command

from sea_hil.config.loading import load_config, load_scenario
from sea_hil.host.clock import LockstepClock
from sea_hil.host.signals import StopRequest
from sea_hil.log.reader import Log
from sea_hil.protocol.frames import AmpCommand, AmpState
from sea_hil.session import RunOptions, Session

pytestmark = pytest.mark.slow

#: a hang fails the test; exits are printed (the issue asks for < 1 s, measured in the note)
EXIT_BOUND = 15.0  # s
START_TIMEOUT = 60.0  # s until the control loop runs


#: a wall-clock run that a scheduling hiccup of this shared machine stopped before the signal is
#: started again, this many times in all; the watchdogs themselves are tested in lockstep
ATTEMPTS = 3


class EndedEarly(Exception):
    """The run ended by itself on a machine-timing watchdog before it was signalled."""


def wait_until_running(proc: Proc, log: Path, timeout: float = START_TIMEOUT) -> None:
    """The log is open and has grown past bring-up: the control loop runs.

    Raises :class:`EndedEarly` when the run stopped first on a timing watchdog (a hiccup of the
    machine, not of the signal path); any other early end fails the test.
    """
    part = log.with_name(log.name + ".part")
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not proc.alive():
            out = proc.output()
            reason = machine_timing_stop(out) if proc.popen.returncode == 1 else None
            if reason is not None:
                raise EndedEarly(reason)
            pytest.fail(f"the run ended before it was signalled\n{out}")
        if part.exists() and part.stat().st_size > 64_000:
            return
        time.sleep(0.05)
    pytest.fail(f"the run did not start within {timeout} s\n{proc.output()}")


def signal_and_wait(proc: Proc, sig: int, record_property, *, second_after: float | None = None) -> float:
    """Send ``sig`` (and a second one ``second_after`` s later); the seconds until the exit."""
    t0 = time.monotonic()
    os.kill(proc.pid, sig)
    if second_after is not None:
        time.sleep(second_after)
        if proc.alive():
            os.kill(proc.pid, sig)
    try:
        proc.wait(timeout=EXIT_BOUND)
    except subprocess.TimeoutExpired:
        pytest.fail(f"no exit within {EXIT_BOUND} s of {signal.Signals(sig).name}\n{proc.output()}")
    took = time.monotonic() - t0
    print(f"\n{signal.Signals(sig).name} -> exit {proc.popen.returncode} after {took * 1e3:.0f} ms")
    record_property("signal_to_exit_s", round(took, 3))
    return took


#: the shipped operator stop's category (1: a controlled stop; docs/api.md, "How a run ends")
SHIPPED_CATEGORY = load_config().supervisor.user_stop_category


def check_stopped_by_the_operator(proc: Proc, log_path: Path, sig: int,
                                  category: int = SHIPPED_CATEGORY) -> Log:
    out = proc.output()
    assert proc.popen.returncode == 128 + sig, out
    assert "Traceback" not in out, out
    assert f"operator stop (category {category}), torque off" in out, out
    assert log_path.exists() and not log_path.with_name(log_path.name + ".part").exists(), out
    log = Log(log_path)
    assert log.complete, out
    last = log.messages("/safety/supervisor")[-1]
    assert (last["state"], last["reason"]) == ("SAFE", "USER_STOP"), last
    stops = [m for m in log.messages("/safety/supervisor") if m["reason"] == "USER_STOP"]
    assert stops[0]["stop_category"] == category, stops[0]
    commands = [m for m in log.messages("/can/decoded/AmpCommand")]
    assert commands and commands[-1]["Enable"] == "DISABLE", commands[-1]
    return log


def start_run(processes: Processes, tmp_path: Path, *args: str) -> tuple[Proc, Path]:
    """Start ``sea-hil run ARGS`` and return it once its control loop runs.

    A run that a machine-timing watchdog stopped before the signal is started again (up to
    :data:`ATTEMPTS` in all, each with its own log); when every attempt was stopped so, the test
    is skipped, saying so, since the signal path was never reached.
    """
    early: list[str] = []
    for attempt in range(1, ATTEMPTS + 1):
        log = tmp_path / f"run-{attempt}.mcap"
        proc = processes.start(f"run-{attempt}",
                               sea_hil_command("run", "--quiet", "--log", str(log), *args))
        try:
            wait_until_running(proc, log)
        except EndedEarly as ended:
            print(f"\nattempt {attempt}: the run stopped before the signal: {ended}")
            early.append(str(ended))
            continue
        return proc, log
    pytest.skip(f"all {ATTEMPTS} runs stopped on a machine-timing watchdog before the signal "
                f"(a shared machine's hiccups): {early}")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_lockstep_run_stops_on_a_signal(processes, tmp_path, record_property, sig):
    proc, log = start_run(processes, tmp_path, "--duration", "3600")
    signal_and_wait(proc, sig, record_property)
    check_stopped_by_the_operator(proc, log, sig)


@pytest.mark.realtime
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_realtime_in_process_run_stops_on_a_signal(processes, tmp_path, record_property, sig):
    # the development profile's wider watchdogs: a hiccup of this shared machine must not end
    # the run before the signal does
    proc, log = start_run(processes, tmp_path, "--realtime", "--duration", "120",
                          "--profile", "development-bus")
    signal_and_wait(proc, sig, record_property)
    check_stopped_by_the_operator(proc, log, sig)


def test_a_second_sigint_cuts_a_controlled_stop_short(processes, tmp_path, record_property):
    # A category-1 operator stop damps for category1_duration before torque off; a second ^C
    # turns torque off at once: the log shows SAFE long before that duration (in log time).
    proc, log_path = start_run(processes, tmp_path, "--realtime", "--duration", "120",
                               "--profile", "development-bus",
                               "--set", "supervisor.user_stop_category=1",
                               "--set", "supervisor.category1_duration=5.0")
    signal_and_wait(proc, signal.SIGINT, record_property, second_after=0.3)
    log = check_stopped_by_the_operator(proc, log_path, signal.SIGINT, category=1)
    records = log.messages("/safety/supervisor")
    first = next(m for m in records if m["reason"] == "USER_STOP")
    safe = records[-1]
    assert safe["t"] - first["t"] < 2.5, (first, safe)  # far less than the 5 s controlled stop


@pytest.mark.realtime
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_run_on_a_bus_stops_on_a_signal_and_the_rig_ends_disabled(processes, observers, tmp_path,
                                                                   record_property, sig):
    bus_args, bus_kwargs = dev_bus()  # this test's own port
    observer = observers(**bus_kwargs)
    # A quiet world (the load at rest, no hand): this test is about the signal path, and the
    # development bus's latency tail on a loaded machine can make the pulled load's torque loop
    # ring until the passivity monitor stops the run on its own (docs: development-bus profile).
    quiet = tmp_path / "quiet.yaml"
    quiet.write_text("name: quiet\nduration: 3600\n", encoding="utf-8")
    processes.start("sim", sea_hil_command("sim", *bus_args, "--quiet", "--scenario", str(quiet)))
    proc, log = start_run(processes, tmp_path, *bus_args, "--duration", "120",
                          "--profile", "development-bus")
    signal_and_wait(proc, sig, record_property)
    check_stopped_by_the_operator(proc, log, sig)

    # The host's last word to the amplifier was a disable, and the amplifier's own answer to a
    # Sync afterwards: no current (DISABLED, or FAULT once it noticed the host's heartbeat gone).
    commands = [f.payload for f in observer.snapshot() if isinstance(f.payload, AmpCommand)]
    assert commands and not commands[-1].enable, commands[-1:]
    status, _ = observer.probe_status()
    assert status is not None, "the rig did not answer the observer's Sync"
    assert status.state in (AmpState.DISABLED, AmpState.FAULT) and status.current == 0.0, status


@pytest.mark.parametrize("cycles_after_stop", [1, 7, 30])
def test_a_hurried_stop_is_the_operators_even_when_the_rig_reports_the_disable_first(cycles_after_stop):
    # The shell answers a second ^C by disabling the amplifier from its own thread at once
    # (session._run_in_thread). The control thread may then read the amplifier's DISABLED status
    # before it sees the request: that is the operator's stop (USER_STOP, exit 130), not a fault
    # (AMPLIFIER_NOT_ENABLED). Lockstep, with the shell's two steps run from the clock's hook,
    # i.e. between the loop's top and its exchange with the rig: the worst moment.
    config = load_config(overrides=["supervisor.user_stop_category=1",
                                    "supervisor.category1_duration=5.0"])
    request = StopRequest()
    fired: list[float] = []
    with Session(config, load_scenario("paper-pull-release"),
                 RunOptions(lockstep=True, stop=request, log_epoch=0.0)) as session:
        clock, driver = session.clock, session.driver
        assert isinstance(clock, LockstepClock) and driver is not None
        stop_at = 0.5  # s of simulated time
        hurry_at = stop_at + cycles_after_stop * config.rig.period

        def shell() -> None:
            now = clock.now() - driver.transport.t0
            if not fired and now >= stop_at:
                request.request()  # the first ^C: a category-1 (controlled) stop
                fired.append(now)
            elif len(fired) == 1 and now >= hurry_at:
                request.request()  # the second ^C ...
                driver.torque_off_now()  # ... and the shell's immediate disable
                fired.append(now)

        clock.on_advance.insert(0, shell)  # before the rig is pumped: it answers with DISABLED
        summary = session.run(duration=10.0)
    assert len(fired) == 2, fired
    assert (summary.final_state, summary.reason) == ("SAFE", "USER_STOP"), summary.reason_text
    assert summary.stop_category == 1 and not summary.fault
    states = [(s, r) for _, s, r, _ in summary.transitions]
    assert states[-2:] == [("STOPPING", "USER_STOP"), ("SAFE", "USER_STOP")], states
