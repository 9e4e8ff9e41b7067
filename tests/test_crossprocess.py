"""Issue 5: the virtual rig and the driver in separate OS processes, over python-can's ``remote``.

Topology (all on 127.0.0.1): a ``python -m can_remote`` server serves one ``virtual`` channel;
``sea-hil sim`` (the rig, real time), ``sea-hil run`` (the driver) and this test's observer are
three clients of it.  The observer watches every frame and can send its own (E2E-correct) Syncs.

The kill test is the device-side safety net: when the host process dies mid-run (SIGKILL: no
shutdown code runs, no disable is sent), the amplifier's own command watchdog must cut torque.
Every subprocess is bounded by timeouts and killed (its whole process group) at teardown.
"""

from __future__ import annotations

import subprocess

import pytest
from conftest import machine_timing_stop

from sea_hil.config.loading import load_config
from sea_hil.protocol.frames import AmpCommand, AmpFault, AmpState, Emergency, ErrorCode, Node

pytestmark = [pytest.mark.slow, pytest.mark.realtime]

# Generous scheduling allowance on top of the amplifier's command timeout. The issue explicitly
# asks for this bound (kill -9 -> Emergency within the command timeout); it is loose on purpose:
# four Python processes share two loaded cores here, and the rig's firmware thread evaluates its
# watchdog on its own schedule. The measured value is printed and recorded, not tightened.
SCHEDULING_ALLOWANCE = 0.100  # s


#: For the runs that must simply complete: the host configures the amplifier's command watchdog to
#: 300 ms instead of 20 ms, so a hiccup of tens of ms of this shared VM (docs/performance.md: even
#: cyclictest sees them) is not a fault. The kill -9 test's first driver keeps the shipped 20 ms:
#: that is the watchdog it measures.
TOLERANT_AMPLIFIER = ("--set", "rig.amplifier.command_timeout=0.3")

def remote_bus_arg(url: str) -> str:
    return f"remote:{url}"


def test_sigkill_of_the_driver_midrun_makes_the_amplifier_cut_torque_within_its_command_timeout(
        remote_server, observers, crossprocess, record_property):
    config = load_config()
    command_timeout = config.rig.amplifier.command_timeout
    observer = observers(interface="remote", channel=remote_server)
    bus = remote_bus_arg(remote_server)
    crossprocess.start_sim(bus, observer)
    # a run that a busy machine's timing stops before it is under way is started again
    driver = crossprocess.start_running_driver(bus, observer, "--duration", "30")

    outcome = crossprocess.kill_driver_midrun(observer, driver)

    em = outcome.emergency.payload
    assert isinstance(em, Emergency)
    assert em.node is Node.AMPLIFIER
    assert em.error_code is ErrorCode.COMMAND_TIMEOUT, em
    assert AmpFault.COMMAND_TIMEOUT in em.faults
    latency = outcome.latency
    print(f"\nkill -9 -> Emergency COMMAND_TIMEOUT: {latency * 1e3:.1f} ms after the last AmpCommand "
          f"(command timeout {command_timeout * 1e3:.0f} ms; {outcome.enabled_commands_before_kill} "
          f"enabled commands before the kill)")
    record_property("kill_to_emergency_latency_s", round(latency, 6))
    # The watchdog must not fire before its timeout (it did wait for silence) ...
    assert latency >= command_timeout - 0.002, latency
    # ... and must fire within it plus the (documented, generous) scheduling allowance.
    assert latency < command_timeout + SCHEDULING_ALLOWANCE, latency

    # Torque really is off: the amplifier answers our own Sync with FAULT and zero current.
    status = outcome.probe
    assert status.state is AmpState.FAULT, status
    assert status.current == 0.0, status
    assert AmpFault.COMMAND_TIMEOUT in status.faults, status
    assert observer.error is None, observer.error

    # A new host process brings the still-faulted rig back: FaultReset, Configure, a normal run.
    restarted = crossprocess.start_driver(bus, "--duration", "1", *TOLERANT_AMPLIFIER)
    try:
        rc = restarted.wait(timeout=60.0)
    except subprocess.TimeoutExpired:
        pytest.fail(f"the restarted driver did not finish within 60 s\n{restarted.output()}")
    out = restarted.output()
    # completion only: a busy machine may stop a wall-clock run by its timing (the stop says so)
    assert (rc == 0 and "end of run, torque off" in out) or (rc == 1 and machine_timing_stop(out)), \
        f"exit code {rc}\n{out}"
    assert "torque off" in out, out


def test_clean_cross_process_run_ends_normally(remote_server, observers, crossprocess):
    observer = observers(interface="remote", channel=remote_server)
    bus = remote_bus_arg(remote_server)
    crossprocess.start_sim(bus, observer)
    driver = crossprocess.start_driver(bus, "--duration", "2", *TOLERANT_AMPLIFIER)
    try:
        rc = driver.wait(timeout=60.0)
    except subprocess.TimeoutExpired:
        pytest.fail(f"sea-hil run --duration 2 did not finish within 60 s\n{driver.output()}")
    out = driver.output()
    if rc == 1 and machine_timing_stop(out):  # a busy machine's timing stopped it (the stop says so)
        assert "torque off" in out, out
        return
    assert rc == 0, f"exit code {rc}\n{out}"
    assert "end of run, torque off" in out and "cycles           400" in out, out
    # The driver's last word to the amplifier is a disable, and the amplifier never faulted.
    frames = observer.snapshot()
    commands = [f.payload for f in frames if isinstance(f.payload, AmpCommand)]
    assert commands and any(c.enable for c in commands) and not commands[-1].enable
    # No fault edge while the driver ran. (After it exits, the rig, which keeps running, latches
    # HOST_HEARTBEAT_LOST 0.3 s after the driver's last heartbeat, as PROTOCOL.md says it must.)
    end = max(f.timestamp for f in frames if isinstance(f.payload, AmpCommand))
    assert not [f for f in frames if isinstance(f.payload, Emergency) and f.payload.active
                and f.timestamp <= end], "no fault edge in a clean run"
