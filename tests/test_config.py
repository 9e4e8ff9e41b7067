"""The config loader: shipped defaults load; every bad input is refused with file, key and range."""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml

from sea_hil.config.loading import dump_config, load_config
from sea_hil.config.model import Config
from sea_hil.errors import ConfigError
from sea_hil.resources import CONFIG_DIR

Edit = Callable[[dict[str, Any]], None]


@pytest.fixture
def config_dir(tmp_path: Path) -> Path:
    """A private copy of configs/ that a test may break."""
    return Path(shutil.copytree(CONFIG_DIR, tmp_path / "configs"))


def edit(config_dir: Path, name: str, change: Edit) -> Path:
    """Load ``name``.yaml from the copy, apply ``change`` to the tree, write it back."""
    path = config_dir / f"{name}.yaml"
    tree = yaml.safe_load(path.read_text(encoding="utf-8"))
    change(tree)
    path.write_text(yaml.safe_dump(tree), encoding="utf-8")
    return path


def refused(config_dir: Path, overrides: tuple[str, ...] = ()) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        load_config(config_dir, overrides)
    return info.value


def test_shipped_defaults_load() -> None:
    config = load_config()
    assert isinstance(config, Config)
    assert config.rig.period == pytest.approx(1.0 / config.rig.control_rate)
    assert config.rig.amplifier.command_timeout >= 2 * config.rig.period, "watchdog spans >1 cycle"
    assert load_config(overrides=["rig.control_rate=400"]).rig.control_rate == 400.0


def test_dump_round_trips(config_dir: Path) -> None:
    config = load_config(config_dir)
    tree = yaml.safe_load(dump_config(config))
    for name in ("rig", "controller", "supervisor"):
        (config_dir / f"{name}.yaml").write_text(yaml.safe_dump(tree[name]), encoding="utf-8")
    assert load_config(config_dir) == config


def set_key(path: list[str], value: Any) -> Edit:
    def change(tree: dict[str, Any]) -> None:
        node = tree
        for part in path[:-1]:
            node = node[part]
        node[path[-1]] = value
    return change


def del_key(path: list[str]) -> Edit:
    def change(tree: dict[str, Any]) -> None:
        node = tree
        for part in path[:-1]:
            node = node[part]
        del node[path[-1]]
    return change


# (file, edit, key path in the message, words the message must contain)
BAD = {
    "wrong type": ("rig", set_key(["plant", "spring_stiffness"], "stiff"),
                   "plant.spring_stiffness", ["expected a number", "'stiff'"]),
    "bool for a number": ("rig", set_key(["encoders", "motor_counts_per_rev"], True),
                          "encoders.motor_counts_per_rev", ["expected an integer"]),
    "float for an integer": ("supervisor", set_key(["max_missed_samples"], 2.5),
                             "max_missed_samples", ["expected an integer"]),
    "not a mapping": ("rig", set_key(["plant", "friction"], 3), "plant.friction", ["expected a mapping"]),
    "unknown key": ("controller", set_key(["torque_loop", "ki"], 1.0),
                    "torque_loop.ki", ["unknown key", "kd", "kp"]),
    "unknown top-level key": ("supervisor", set_key(["max_speed"], 1.0), "max_speed", ["unknown key"]),
    "missing key": ("rig", del_key(["amplifier", "torque_constant"]),
                    "amplifier.torque_constant", ["missing"]),
    "missing section": ("controller", del_key(["monitor"]), "monitor.window", ["missing"]),
    "below range": ("rig", set_key(["control_rate"], 5), "control_rate",
                    ["out of range", "[10.0, 10000.0]", "Hz"]),
    "above range": ("rig", set_key(["amplifier", "command_timeout"], 2.0), "amplifier.command_timeout",
                    ["out of range", "[0.001, 1.0]"]),
    "open bound": ("rig", set_key(["plant", "load_inertia"], 0.0), "plant.load_inertia",
                   ["out of range", "(0.0, 10.0]"]),
    "bad enum": ("controller", set_key(["impedance", "torque_law"], "magic"), "impedance.torque_law",
                 ["'magic'", "cascaded", "intrinsic"]),
    "infinite": ("rig", set_key(["control_rate"], float("inf")), "control_rate", ["not a finite number"]),
    "nan": ("supervisor", set_key(["max_torque"], float("nan")), "max_torque", ["not a finite number"]),
    "negative infinity": ("rig", set_key(["amplifier", "max_velocity"], float("-inf")),
                          "amplifier.max_velocity", ["not a finite number"]),
}


@pytest.mark.parametrize("case", BAD)
def test_bad_value_is_refused_naming_file_and_key(config_dir: Path, case: str) -> None:
    name, change, key, words = BAD[case]
    path = edit(config_dir, name, change)
    err = refused(config_dir)
    assert err.source == str(path)
    assert err.key == key
    text = str(err)
    assert str(path) in text and key in text
    for word in words:
        assert word in text


# Wrong-type, missing-key and non-finite messages state the allowed range too.
RANGE_MISSING = {
    "wrong type": ("rig", set_key(["control_rate"], "fast"), "[10.0, 10000.0]"),
    "missing key": ("rig", del_key(["control_rate"]), "[10.0, 10000.0]"),
    "non-finite": ("rig", set_key(["control_rate"], float("inf")), "[10.0, 10000.0]"),
}


@pytest.mark.parametrize("case", RANGE_MISSING)
def test_every_message_states_the_allowed_range(config_dir: Path, case: str) -> None:
    name, change, allowed = RANGE_MISSING[case]
    edit(config_dir, name, change)
    assert allowed in str(refused(config_dir))


@pytest.mark.parametrize("text", ["control_rate: [200", "plant:\n  k: 1\n   m: 2\n", "a: b: c\n"])
def test_invalid_yaml_syntax_names_the_file(config_dir: Path, text: str) -> None:
    path = config_dir / "rig.yaml"
    path.write_text(text, encoding="utf-8")
    err = refused(config_dir)
    assert err.source == str(path) and "invalid YAML" in str(err)


def test_top_level_not_a_mapping(config_dir: Path) -> None:
    (config_dir / "supervisor.yaml").write_text("- 1\n- 2\n", encoding="utf-8")
    assert "expected a mapping" in str(refused(config_dir))


def test_missing_file(config_dir: Path) -> None:
    (config_dir / "controller.yaml").unlink()
    err = refused(config_dir)
    assert "controller.yaml" in err.source and "not found" in str(err)


# ------------------------------------------------------------------------ --set


@pytest.mark.parametrize("override,key,words", [
    ("rig.control_rate", "rig.control_rate", ["key.path=value"]),
    ("=3", "=3", ["empty key"]),
    ("nope.x=1", "nope.x", ["unknown section", "rig", "controller", "supervisor"]),
    ("rig.control_rate.x=1", "rig.control_rate.x", ["not a mapping"]),
])
def test_bad_override_syntax(config_dir: Path, override: str, key: str, words: list[str]) -> None:
    err = refused(config_dir, (override,))
    assert err.source == "--set" and err.key == key
    for word in words:
        assert word in str(err)


@pytest.mark.parametrize("override,key,words", [
    ("rig.control_rate=1", "control_rate", ["out of range", "[10.0, 10000.0]"]),
    ("rig.plant.frob=1", "plant.frob", ["unknown key"]),
    ("supervisor.max_velocity=.nan", "max_velocity", ["not a finite number"]),
    ("rig.bus.axis=16", "bus.axis", ["out of range", "[0, 15]"]),
])
def test_bad_override_value_names_file_override_and_key(config_dir: Path, override: str, key: str,
                                                        words: list[str]) -> None:
    err = refused(config_dir, (override,))
    section = override.split(".", 1)[0]
    assert err.source.startswith(str(config_dir / f"{section}.yaml")) and override in err.source
    assert err.key == key
    for word in words:
        assert word in str(err)


def test_override_value_with_invalid_yaml_is_a_config_error(config_dir: Path) -> None:
    err = refused(config_dir, ("rig.control_rate=[",))
    assert err.source == "--set" and "rig.control_rate" in err.key


# -------------------------------------------------------------------- Table I


@pytest.mark.parametrize("energy,power,quote", [
    (0.0, 0.25, "No energy is stored, but may be released"),
    (0.25, 0.0, "Energy may be stored but not released"),
])
def test_table1_mixed_combinations(config_dir: Path, energy: float, power: float, quote: str) -> None:
    def limits(allow: bool) -> Edit:
        def change(tree: dict[str, Any]) -> None:
            tree["safety"].update(energy_max=energy, power_max=power,
                                  allow_unsafe_table1_combination=allow)
        return change

    path = edit(config_dir, "controller", limits(False))
    err = refused(config_dir)
    assert err.source == str(path) and "safety.energy_max/power_max" in err.key
    assert "Table I" in str(err) and quote in str(err) and "allow_unsafe_table1_combination" in str(err)
    edit(config_dir, "controller", limits(True))
    if power == 0.0:  # E_max > 0, P_max = 0: (19) has no finite D, refused even when allowed
        err = refused(config_dir)
        assert "without bound" in str(err) and "safety.energy_max/power_max" in err.key
        return
    safety = load_config(config_dir).controller.safety
    assert (safety.energy_max, safety.power_max) == (energy, power)


@pytest.mark.parametrize("energy,power", [(0.0, 0.0), (0.5, 0.1)])
def test_table1_desirable_combinations_load(energy: float, power: float) -> None:
    config = load_config(overrides=[f"controller.safety.energy_max={energy}",
                                    f"controller.safety.power_max={power}"])
    assert config.controller.safety.energy_max == energy
