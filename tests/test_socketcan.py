"""Issue 5 on SocketCAN: rig and driver in separate processes on ``vcan0``.

The same end-to-end checks as ``test_crossprocess.py``, with the kernel's virtual CAN device
instead of python-can-remote: ``sea-hil sim --bus socketcan:vcan0`` and ``sea-hil run --bus
socketcan:vcan0`` in their own processes, this test as a third socket on vcan0 (vcan delivers
every frame to every other socket on the device; the observer does not see its own frames).

Needs a kernel with SocketCAN and the device up::

    sudo modprobe vcan
    sudo ip link add dev vcan0 type vcan && sudo ip link set up vcan0

Skipped (with the reason) where that is not available. Nothing else may use vcan0 meanwhile.
"""

from __future__ import annotations

import socket
import subprocess

import pytest

from sea_hil.config.loading import load_config
from sea_hil.protocol.frames import AmpCommand, AmpFault, AmpState, Emergency, ErrorCode, Node

CHANNEL = "vcan0"
BUS = f"socketcan:{CHANNEL}"
# Generous scheduling allowance on top of the command timeout; the issue explicitly asks for
# this bound and it is loose on purpose (see test_crossprocess.py). Measured values are printed.
SCHEDULING_ALLOWANCE = 0.100  # s


def _socketcan_unavailable() -> str | None:
    """None if a raw CAN socket can be bound to vcan0 here, else why not."""
    try:
        family, kind, proto = socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW
    except AttributeError as exc:
        return f"SocketCAN/{CHANNEL} not available on this kernel: {exc}"
    try:
        with socket.socket(family, kind, proto) as s:
            s.bind((CHANNEL,))
    except OSError as exc:
        return f"SocketCAN/{CHANNEL} not available on this kernel: {exc}"
    return None


UNAVAILABLE = _socketcan_unavailable()
pytestmark = [
    pytest.mark.skipif(UNAVAILABLE is not None, reason=UNAVAILABLE or ""),
    pytest.mark.slow,
    pytest.mark.realtime,
]


def test_sigkill_of_the_driver_on_vcan0_makes_the_amplifier_cut_torque(observers, crossprocess,
                                                                        record_property):
    command_timeout = load_config().rig.amplifier.command_timeout
    observer = observers(interface="socketcan", channel=CHANNEL)
    crossprocess.start_sim(BUS, observer)
    driver = crossprocess.start_driver(BUS, "--duration", "30")
    crossprocess.wait_running(observer, driver)

    outcome = crossprocess.kill_driver_midrun(observer, driver)

    em = outcome.emergency.payload
    assert isinstance(em, Emergency)
    assert em.node is Node.AMPLIFIER and em.error_code is ErrorCode.COMMAND_TIMEOUT, em
    latency = outcome.latency  # kernel receive timestamps of the observer's socket
    print(f"\nvcan0: kill -9 -> Emergency COMMAND_TIMEOUT {latency * 1e3:.1f} ms after the last AmpCommand")
    record_property("kill_to_emergency_latency_s", round(latency, 6))
    assert command_timeout - 0.002 <= latency < command_timeout + SCHEDULING_ALLOWANCE, latency
    status = outcome.probe
    assert status.state is AmpState.FAULT and status.current == 0.0, status
    assert AmpFault.COMMAND_TIMEOUT in status.faults, status


def test_clean_run_on_vcan0_ends_normally(observers, crossprocess):
    observer = observers(interface="socketcan", channel=CHANNEL)
    crossprocess.start_sim(BUS, observer)
    driver = crossprocess.start_driver(BUS, "--duration", "2")
    try:
        rc = driver.wait(timeout=60.0)
    except subprocess.TimeoutExpired:
        pytest.fail(f"sea-hil run --duration 2 did not finish within 60 s\n{driver.output()}")
    out = driver.output()
    assert rc == 0 and "end of run, torque off" in out, out
    commands = [f.payload for f in observer.snapshot() if isinstance(f.payload, AmpCommand)]
    assert commands and any(c.enable for c in commands) and not commands[-1].enable
