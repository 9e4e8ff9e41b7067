"""Reading the configuration: YAML files -> validated :class:`~sea_hil.config.model.Config`.

:func:`load_config` reads ``rig.yaml``, ``controller.yaml`` and ``supervisor.yaml`` from a
folder (default: the shipped configs, :data:`sea_hil.resources.CONFIG_DIR`), applies
``--set key=value`` overrides and validates everything; errors name the file, the key and the
allowed range.  A profile (``configs/profiles/NAME.yaml``, :func:`profile_overrides`) is a
partial config tree applied as overrides, e.g. the development-bus profile.
"""

from __future__ import annotations

import json
import typing
from pathlib import Path
from typing import Any

import yaml

from sea_hil.config.model import Config, ControllerConfig, RigConfig, SupervisorConfig
from sea_hil.config.scenario import Scenario, ScenarioConfig
from sea_hil.config.schema import from_mapping, to_mapping
from sea_hil.errors import ConfigError
from sea_hil.resources import CONFIG_DIR

_SECTIONS: dict[str, type] = {
    "rig": RigConfig,
    "controller": ControllerConfig,
    "supervisor": SupervisorConfig,
}


class _UniqueKeyLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses a key given twice in one mapping (YAML keeps the last)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    "while constructing a mapping", node.start_mark,
                    f"found the key {key!r} twice", key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


def read_yaml(path: Path) -> Any:
    """Parse a YAML file; every problem (missing, a folder, not UTF-8 text, bad syntax, a key
    given twice) is a :class:`ConfigError` naming the file and, where it has one, the line."""
    try:
        with open(path, encoding="utf-8") as f:
            return yaml.load(f, Loader=_UniqueKeyLoader)
    except FileNotFoundError:
        raise ConfigError(str(path), "", "file not found") from None
    except IsADirectoryError:
        raise ConfigError(str(path), "", "is a folder, not a YAML file") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(str(path), "<file>",
                          f"not UTF-8 text (byte {exc.start}): not a YAML file") from None
    except yaml.YAMLError as exc:
        raise ConfigError(str(path), "", f"invalid YAML: {exc}") from None
    except OSError as exc:
        raise ConfigError(str(path), "", f"cannot be read: {exc.strerror or exc}") from None


def parse_override(text: str) -> tuple[list[str], Any]:
    """``rig.friction.load_viscous=0`` -> (['rig', 'friction', 'load_viscous'], 0)."""
    if "=" not in text:
        raise ConfigError("--set", text, "expected key.path=value")
    key, raw = text.split("=", 1)
    path = [p for p in key.strip().split(".") if p]
    if not path:
        raise ConfigError("--set", text, "empty key")
    try:
        value = yaml.safe_load(raw) if raw.strip() else None
    except yaml.YAMLError as exc:
        raise ConfigError("--set", ".".join(path), f"invalid YAML value {raw!r}: {exc}") from None
    return path, value


def apply_overrides(tree: dict[str, Any], overrides: typing.Iterable[str]) -> None:
    """Apply ``--set`` overrides in place on the raw YAML trees."""
    for text in overrides:
        path, value = parse_override(text)
        if path[0] not in tree:
            raise ConfigError("--set", ".".join(path), f"unknown section; allowed: {', '.join(tree)}")
        node = tree
        for part in path[:-1]:
            nxt = node.get(part)
            if nxt is None:
                nxt = node[part] = {}
            if not isinstance(nxt, dict):
                raise ConfigError("--set", ".".join(path), f"{part!r} is not a mapping")
            node = nxt
        node[path[-1]] = value


def load_config(
    config_dir: Path | str = CONFIG_DIR,
    overrides: typing.Iterable[str] = (),
) -> Config:
    """Load and validate ``rig.yaml``, ``controller.yaml`` and ``supervisor.yaml``."""
    config_dir = Path(config_dir)
    raw = {name: read_yaml(config_dir / f"{name}.yaml") for name in _SECTIONS}
    overrides = list(overrides)
    apply_overrides(raw, overrides)
    parts = {}
    for name, cls in _SECTIONS.items():
        source = str(config_dir / f"{name}.yaml")
        touched = [o for o in overrides if o.split(".", 1)[0] == name]
        if touched:
            source += f" (with {' '.join(touched)})"  # --set on the command line, overrides= in the API
        parts[name] = from_mapping(cls, raw[name], source)
    return Config(**parts)


def profile_path(name_or_path: str, config_dir: Path | str = CONFIG_DIR) -> Path:
    """``NAME`` -> config_dir/profiles/NAME.yaml if it exists, else ``name_or_path`` as a path."""
    return _named_file("profile", "profiles", name_or_path, config_dir)


def _named_file(what: str, folder: str, name_or_path: str, config_dir: Path | str) -> Path:
    """config_dir/folder/NAME.yaml if it exists, else ``name_or_path`` as a path; else a
    :class:`ConfigError` listing what ``folder`` has."""
    candidate = Path(config_dir) / folder / f"{name_or_path}.yaml"
    if candidate.is_file():
        return candidate
    path = Path(name_or_path)
    if path.is_file():
        return path
    available = sorted(p.stem for p in (Path(config_dir) / folder).glob("*.yaml"))
    raise ConfigError(str(name_or_path), "", (
        f"no {what} {name_or_path!r}: neither {candidate} nor a file of that path exists; "
        f"available: {', '.join(available) or 'none'}"))


def profile_overrides(name_or_path: str, config_dir: Path | str = CONFIG_DIR) -> list[str]:
    """A profile's settings as ``key.path=value`` overrides, in file order.

    A profile is a partial tree of the three config files (sections ``rig``, ``controller``,
    ``supervisor``); every leaf becomes one override, so it is validated, reported and logged
    exactly as ``--set`` would be.
    """
    path = profile_path(name_or_path, config_dir)
    data = read_yaml(path)
    if not isinstance(data, dict) or not data:
        raise ConfigError(str(path), "<top level>", "expected a mapping of config sections "
                                                    f"({', '.join(_SECTIONS)})")
    out: list[str] = []

    def walk(node: object, key: list[str]) -> None:
        if isinstance(node, dict):
            if not node:
                raise ConfigError(str(path), ".".join(key), "empty mapping")
            for k, v in node.items():
                walk(v, [*key, str(k)])
        else:
            out.append(f"{'.'.join(key)}={json.dumps(node)}")

    for section, tree in data.items():
        if section not in _SECTIONS:
            raise ConfigError(str(path), str(section), f"unknown section; allowed: {', '.join(_SECTIONS)}")
        walk(tree, [str(section)])
    return out


def list_profiles(config_dir: Path | str = CONFIG_DIR) -> list[str]:
    """Names of the profiles in config_dir/profiles."""
    return sorted(p.stem for p in (Path(config_dir) / "profiles").glob("*.yaml"))


def dump_config(config: Config) -> str:
    """The fully resolved configuration as YAML (for logs and reports)."""
    return yaml.safe_dump(to_mapping(config), sort_keys=False)


# --------------------------------------------------------------------------- scenarios


def scenario_path(name_or_path: str, config_dir: Path | str = CONFIG_DIR) -> Path:
    """``NAME`` -> config_dir/scenarios/NAME.yaml if it exists, else ``name_or_path`` as a path."""
    return _named_file("scenario", "scenarios", name_or_path, config_dir)


def _rename_from(data: object) -> object:
    """YAML key ``from`` (a Python keyword) -> field ``from_`` in hand grabs."""
    if isinstance(data, dict) and isinstance(data.get("hand"), dict):
        hand = dict(data["hand"])
        grabs = hand.get("grabs")
        if isinstance(grabs, list):
            hand["grabs"] = [
                {("from_" if k == "from" else k): v for k, v in g.items()} if isinstance(g, dict) else g
                for g in grabs
            ]
        data = {**data, "hand": hand}
    return data


def scenario_from_mapping(name: str, data: object, source: str = "<scenario>") -> Scenario:
    """Validate a parsed scenario mapping into a :class:`Scenario`."""
    if isinstance(data, dict) and "name" in data:
        data = {k: v for k, v in data.items() if k != "name"}
    cfg = from_mapping(ScenarioConfig, _rename_from(data), source)
    return Scenario(name, cfg, source)


def load_scenario(name_or_path: str, config_dir: Path | str = CONFIG_DIR) -> Scenario:
    """Load and validate a scenario by name (configs/scenarios/NAME.yaml) or path."""
    path = scenario_path(name_or_path, config_dir)
    data = read_yaml(path)
    name = data.get("name", path.stem) if isinstance(data, dict) else path.stem
    return scenario_from_mapping(str(name), data, str(path))


def list_scenarios(config_dir: Path | str = CONFIG_DIR) -> list[str]:
    """Names of the scenarios in config_dir/scenarios."""
    return sorted(p.stem for p in (Path(config_dir) / "scenarios").glob("*.yaml"))
