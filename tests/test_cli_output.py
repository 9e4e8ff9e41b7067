"""What a user sees in the terminal (issue 15): one-line errors with the documented exit codes,
plain progress off a terminal, lines within 80 columns, a closed pipe handled quietly, and the
development bus a second process can reach."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import can
import pytest
from conftest import dev_bus, free_port, machine_timing_stop, sea_hil_command

from sea_hil.cli import EXIT_BRINGUP, EXIT_OK, EXIT_USAGE, main
from sea_hil.cli.terminal import COLUMNS, StatusLine
from sea_hil.config.loading import load_config, profile_overrides
from sea_hil.errors import ConfigError
from sea_hil.log.replay import refusal


def sea_hil_out(*args: str, timeout: float = 120.0, **kwargs) -> subprocess.CompletedProcess[str]:
    return subprocess.run(sea_hil_command(*args), capture_output=True, text=True, timeout=timeout,
                          stdin=subprocess.DEVNULL, **kwargs)


# ------------------------------------------------------------------ buses that cannot be opened


@pytest.mark.parametrize(("bus", "cause"), [
    # this kernel: no AF_CAN; a kernel with SocketCAN: no such interface. Either way: exit 3.
    ("socketcan:seahil-none0", ("no SocketCAN (AF_CAN)", "no such CAN interface")),
    ("nosuchinterface:x", ("python-can has no interface 'nosuchinterface'",)),
    (None, ("cannot open the bus",)),  # a refused websocket server (filled in below)
])
def test_a_bus_that_cannot_be_opened_is_one_line_and_exit_3(bus, cause):
    if bus is None:
        pytest.importorskip("can_remote")
        bus = f"remote:ws://127.0.0.1:{free_port()}/"  # nothing listens there
    res = sea_hil_out("run", "--bus", bus, "--no-log", "--duration", "1")
    assert res.returncode == EXIT_BRINGUP, res
    lines = res.stderr.strip().splitlines()
    error = [line for line in lines if "bus error" in line]
    assert len(error) == 1 and any(c in error[0] for c in cause), res.stderr
    assert bus.split(":", 1)[0] in error[0] and "Traceback" not in res.stderr, res.stderr


def test_a_bad_duration_is_a_usage_error_in_sim():
    for value in ("nan", "inf", "0", "-1"):
        res = sea_hil_out("sim", "--duration", value, timeout=30)
        assert res.returncode == EXIT_USAGE, res
        assert "--duration" in res.stderr and "Traceback" not in res.stderr, res.stderr


# ------------------------------------------------------------------ terminal output


class FakeTTY:
    def __init__(self, tty: bool) -> None:
        self.text = ""
        self._tty = tty

    def isatty(self) -> bool:
        return self._tty

    def write(self, s: str) -> None:
        self.text += s

    def flush(self) -> None:
        pass


def test_status_redraws_only_on_a_terminal():
    tty, pipe = FakeTTY(True), FakeTTY(False)
    for stream in (tty, pipe):
        line = StatusLine(stream)  # type: ignore[arg-type]
        for i in range(20):
            line.update(f"status {i} " + "x" * 100)
        line.print("an event " * 20)
        line.end()
    assert tty.text.count("\r") >= 20
    assert "\r" not in pipe.text and "\033" not in pipe.text
    assert pipe.text.count("status ") == 1  # one plain line per interval, not 20 redraws
    assert "".join(pipe.text.split()).count("x") == 100, "without a terminal nothing is cut (wrapped)"
    for text in (tty.text, pipe.text):
        assert all(len(row) <= COLUMNS for row in text.replace("\r", "\n").splitlines())


def test_run_output_into_a_pipe_is_plain_and_within_80_columns(tmp_path):
    res = sea_hil_out("run", "--duration", "12", "--log", str(tmp_path / "run.mcap"))
    assert res.returncode == EXIT_OK, res
    for stream in (res.stdout, res.stderr):
        assert "\r" not in stream and "\033" not in stream
        assert all(len(row) <= 80 for row in stream.splitlines()), stream
    # a normal end is not called a stop, and lockstep reports simulated and wall time
    assert "end of run, torque off" in res.stdout and "category" not in res.stdout, res.stdout
    assert "simulated in" in res.stdout and "x real time" in res.stdout, res.stdout
    assert "lateness" not in res.stdout, res.stdout
    assert " Nm/rad D " in res.stderr and " Nms/rad" in res.stderr, res.stderr  # K and D with units


def _pipe_into_head(*args: str) -> subprocess.CompletedProcess[str]:
    """``sea-hil ARGS | head -n 1`` with pipefail: sea-hil's own exit code and stderr."""
    cmd = " ".join(f"'{a}'" for a in sea_hil_command(*args))
    return subprocess.run(["bash", "-o", "pipefail", "-c", f"{cmd} | head -n 1 > /dev/null"],
                          capture_output=True, text=True, timeout=120)


def test_a_closed_pipe_is_quiet_and_keeps_the_exit_code(tmp_path):
    log = tmp_path / "run.mcap"
    assert main(["run", "--duration", "2", "--quiet", "--log", str(log)]) == EXIT_OK
    for args in (("inspect", str(log)), ("inspect", str(log), "--json"), ("frames",)):
        res = _pipe_into_head(*args)
        assert res.returncode == EXIT_OK, (args, res)
        assert res.stderr == "", (args, res.stderr)


# ------------------------------------------------------------------ the development bus


def test_the_development_profile_is_valid_and_only_widens_timing():
    overrides = profile_overrides("development-bus")
    shipped, dev = load_config(), load_config(overrides=overrides)
    keys = {o.split("=", 1)[0] for o in overrides}
    assert keys <= {"supervisor.feedback_deadline", "supervisor.max_missed_samples",
                    "supervisor.stall_timeout_periods", "supervisor.max_consecutive_overruns",
                    "rig.amplifier.command_timeout", "rig.bus.timing_uncertainty",
                    "supervisor.host_timing_action"}, keys
    s, d = shipped.supervisor, dev.supervisor
    assert d.host_timing_action.value == "log"  # the transport is slower than any verified latency
    assert d.feedback_deadline >= s.feedback_deadline
    assert d.max_missed_samples >= s.max_missed_samples
    assert d.stall_timeout_periods >= s.stall_timeout_periods
    # nothing about the safety controller or the plant changes
    assert dev.controller == shipped.controller and dev.rig.plant == shipped.rig.plant


def test_a_profile_with_an_unknown_section_names_the_file(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("supervisr:\n  max_missed_samples: 3\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml: supervisr: unknown section"):
        profile_overrides(str(bad))
    with pytest.raises(ConfigError, match="no profile 'nope'"):
        profile_overrides("nope")


def test_sim_without_a_bus_serves_the_development_bus_and_says_so():
    config = load_config()
    assert config.rig.bus.interface == "virtual"
    res = sea_hil_out("sim", "--duration", "1.5", timeout=60)
    assert res.returncode == EXIT_OK, res
    out = res.stdout
    assert f"sea-hil run --bus {config.rig.bus.development_bus}" in out.replace("\n    ", " "), out
    assert "\r" not in out and "\033" not in out and all(len(r) <= 80 for r in out.splitlines()), out


@pytest.mark.realtime
def test_sim_in_lockstep_answers_a_host_on_the_development_bus(tmp_path):
    # `sea-hil sim --lockstep`: heartbeats and watchdogs on the wall clock, so `run --bus` brings
    # it up; the plant advances one period per Sync.
    bus_args, _ = dev_bus()
    # A quiet world (the load at rest, no hand): this test is about the lockstep rig answering,
    # and a busy machine's bus latency tail can make a moving load's torque loop ring until the
    # passivity monitor stops the run (docs: the development-bus profile).
    quiet = tmp_path / "quiet.yaml"
    quiet.write_text("name: quiet\nduration: 3600\n", encoding="utf-8")
    sim = subprocess.Popen(sea_hil_command("sim", *bus_args, "--lockstep", "--quiet", "--duration", "60",
                                           "--scenario", str(quiet)),
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                           stdin=subprocess.DEVNULL, start_new_session=True)
    try:
        time.sleep(1.0)  # let it join the group (no timing is asserted)
        for _attempt in range(3):  # a shared machine's hiccup may stop a wall-clock run first
            res = sea_hil_out("run", *bus_args, "--duration", "2", "--no-log", "--quiet",
                              "--profile", "development-bus")
            if machine_timing_stop(res.stdout) is None:
                break
        assert res.returncode == EXIT_OK, res
        assert "end of run, torque off" in res.stdout and "cycles           400" in res.stdout, res.stdout
    finally:
        sim.terminate()
        out, _ = sim.communicate(timeout=20)
    assert sim.returncode == 128 + signal.SIGTERM, out  # the README's exit codes: stopped by SIGTERM
    assert "scenario 'quiet' starts" in out, out
    assert "connect with `sea-hil run --bus udp_multicast:" in out and "--profile development-bus" in out, out
    assert "--scenario quiet" in out, out


def test_replay_reaches_another_listener_on_the_development_bus(tmp_path):
    log = tmp_path / "run.mcap"
    assert main(["run", "--duration", "0.5", "--quiet", "--log", str(log)]) == EXIT_OK
    bus_args, bus_kwargs = dev_bus()
    listener = can.Bus(**bus_kwargs)
    got: list[can.Message] = []
    done = threading.Event()

    def listen() -> None:
        while not done.is_set():
            m = listener.recv(timeout=0.1)
            if m is not None:
                got.append(m)

    t = threading.Thread(target=listen, daemon=True)
    t.start()
    try:
        assert main(["replay", str(log), *bus_args, "--speed", "0"]) == EXIT_OK
        time.sleep(0.5)
    finally:
        done.set()
        t.join(timeout=5)
        listener.shutdown()
    assert len(got) > 100  # the rig's feedback, status and heartbeats of 0.5 s


def test_replay_refuses_a_multicast_group_that_leaves_the_host():
    assert refusal("udp_multicast", False, False, "ff11::5ea") is None
    assert refusal("virtual", False, False, "x") is None
    why = refusal("udp_multicast", False, False, "ff15:7079:7468:6f6e:6465:6d6f:6d63:6173")
    assert why is not None and "interface-local" in why


def test_the_readme_starts_can_remote_with_the_venvs_python():
    # a bare `python -m can_remote` fails outside the venv ("No module named can_remote")
    readme = (Path(__file__).parents[1] / "README.md").read_text()
    uses = readme.count("python -m can_remote")
    assert uses and readme.count(".venv/bin/python -m can_remote") == uses
    pytest.importorskip("can_remote")
    res = subprocess.run([sys.executable, "-m", "can_remote", "--help"], capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 0, res
