"""A new user's first hour, item by item: each rough edge a newcomer hit, as the command line now
answers it (one line naming what was wrong, the documented exit code, nothing half-written)."""

from __future__ import annotations

from pathlib import Path

import can
import cantools
import pytest

from sea_hil.cli import EXIT_BRINGUP, EXIT_USAGE, main
from sea_hil.config.loading import load_config
from sea_hil.config.model import SafetyMode
from sea_hil.errors import BusError, ConfigError
from sea_hil.host.bus import open_bus


def _one_line_error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert err, "no error printed"
    assert not any("Traceback" in line for line in err), err
    return err[-1]


def test_a_bus_whose_driver_fails_to_load_is_one_line_and_exit_3(monkeypatch, capsys) -> None:
    # python-can's kvaser interface without Kvaser's library raises NameError from inside it
    def broken(**_kwargs: object) -> can.BusABC:
        raise NameError("name 'canGetNumberOfChannels' is not defined")

    monkeypatch.setattr(can, "Bus", broken)
    with pytest.raises(BusError, match=r"kvaser:0: cannot open the bus: NameError.*driver library"):
        open_bus("kvaser", "0")
    assert main(["run", "--bus", "kvaser:0", "--duration", "0.1", "--no-log", "--quiet"]) == EXIT_BRINGUP
    assert "bus error: kvaser:0" in _one_line_error(capsys)


def test_a_missing_interface_package_names_the_extra(monkeypatch) -> None:
    def unknown(**_kwargs: object) -> can.BusABC:
        raise can.CanInterfaceNotImplementedError("Unknown interface type \"remote\"")

    monkeypatch.setattr(can, "Bus", unknown)
    with pytest.raises(BusError, match=r"sea-hil\[remote\]"):
        open_bus("remote", "ws://127.0.0.1:1/")


def test_replay_without_a_bus_is_a_usage_error(tmp_path: Path, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["replay", str(tmp_path / "run.mcap")])
    assert exc.value.code == EXIT_USAGE
    assert "--bus" in capsys.readouterr().err


def test_numbers_in_exponent_notation_are_numbers(tmp_path: Path) -> None:
    config = load_config(overrides=["rig.bus.command_latency=1e-3", "controller.safety.energy_max=2.5e-1"])
    assert config.rig.bus.command_latency == 1e-3 and config.controller.safety.energy_max == 0.25


def test_the_command_line_spelling_of_a_law_is_accepted_in_yaml() -> None:
    config = load_config(overrides=["controller.safety.modulation=release-aware"])
    assert config.controller.safety.modulation is SafetyMode.RELEASE_AWARE


def test_the_stability_error_names_its_inputs_and_the_next_step(capsys) -> None:
    assert main(["check-config", "--rate", "200", "--set", "rig.bus.command_latency=0.002"]) == EXIT_USAGE
    line = _one_line_error(capsys)
    for part in ("operating point", "2.00 ms", "rig.control_rate (200 Hz, or --rate)",
                 "rig.bus.command_latency (2 ms)", "torque_loop (kp", "`sea-hil check-config` with the same"):
        assert part in line, (part, line)
    assert len(line) < 700


def test_check_config_takes_the_same_rate_and_law_as_run(capsys) -> None:
    assert main(["check-config", "--rate", "1000", "--safety", "on"]) == 0
    out = capsys.readouterr().out
    assert "control rate 1000 Hz" in out and "modulation on:" in out


def test_the_dbc_is_one_command_away(tmp_path: Path, capsys) -> None:
    dst = tmp_path / "rig.dbc"
    assert main(["dbc", "-o", str(dst)]) == 0
    db = cantools.database.load_file(str(dst))
    assert db.get_message_by_name("AmpCommand").frame_id == 0x100
    assert main(["dbc", "-o", str(dst)]) == EXIT_USAGE, "nothing overwrites a file"
    capsys.readouterr()
    assert main(["dbc"]) == 0 and 'BO_ 256 AmpCommand' in capsys.readouterr().out


def test_frames_fit_a_terminal_and_say_what_the_bytes_are(capsys) -> None:
    assert main(["frames"]) == 0
    out = capsys.readouterr().out
    assert max(len(line) for line in out.splitlines()) <= 100
    assert "<" not in out, "no Python enum reprs"
    assert "AmpStatus: state ENABLED" in out and "alive counter" in out and "CRC" in out


def test_errors_about_a_file_or_folder_have_no_placeholder(tmp_path: Path, capsys) -> None:
    assert main(["init", str(tmp_path / "cfg")]) == 0
    capsys.readouterr()
    assert main(["init", str(tmp_path / "cfg")]) == EXIT_USAGE
    line = _one_line_error(capsys)
    assert "<folder>" not in line and "already holds" in line
    bad = tmp_path / "bad.yaml"
    bad.write_text("a: [\n", encoding="utf-8")
    assert main(["run", "--scenario", str(bad), "--no-log", "--quiet"]) == EXIT_USAGE
    assert "<file>" not in capsys.readouterr().err
    with pytest.raises(ConfigError) as exc:
        load_config(overrides=["rig.control_rate=-5"])
    assert "--set" not in str(exc.value), "the API's errors do not speak of the command line"


def test_plot_of_a_bad_log_creates_no_folder(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap")
    out = tmp_path / "figures"
    assert main(["plot", str(bad), "-o", str(out)]) == EXIT_USAGE
    assert not out.exists()


def test_the_summary_explains_the_current_by_its_torque(capsys) -> None:
    assert main(["run", "--duration", "0.5", "--no-log", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "Nm of motor torque" in out


def test_the_shipped_law_is_release_aware_and_runs_without_a_warning(capsys) -> None:
    assert load_config().controller.safety.modulation is SafetyMode.RELEASE_AWARE
    assert main(["run", "--duration", "0.2", "--no-log", "--quiet"]) == 0
    assert "warning" not in capsys.readouterr().err.lower()
    assert main(["run", "--duration", "0.2", "--no-log", "--quiet", "--safety", "on"]) == 0
    assert "warning: this law holds up to" in capsys.readouterr().err
