"""Where sea-hil's data files are: the DBC, the default configs and scenarios, the Foxglove layout.

The sources are the checkout's top-level ``firmware_protocol/sea_rig.dbc`` and ``configs/``.
A wheel carries them inside the package (``sea_hil/_data/...``: the build maps those folders
into it, see ``pyproject.toml``), so an installed sea-hil runs from any folder; a source
checkout or an editable install reads the top-level files themselves.  Either way there is
one copy of each file.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

_CHECKOUT = Path(__file__).resolve().parent.parent


def _data_root(name: str) -> Path:
    """``sea_hil/_data/<name>`` in an installed package, else the checkout's top-level folder."""
    packaged = Path(str(files("sea_hil"))) / "_data" / name
    if packaged.is_dir():
        return packaged
    return _CHECKOUT / {"configs": "configs", "firmware": "firmware_protocol"}[name]


def config_dir() -> Path:
    """The default configuration folder: rig.yaml, controller.yaml, supervisor.yaml, scenarios/."""
    return _data_root("configs")


def dbc_path() -> Path:
    """The rig protocol's DBC file."""
    return _data_root("firmware") / "sea_rig.dbc"


def layout_path() -> Path:
    """The Foxglove layout (configs/foxglove/sea-hil.json)."""
    return config_dir() / "foxglove" / "sea-hil.json"


#: resolved once at import; the single place every module reads these paths from
CONFIG_DIR = config_dir()
DBC_PATH = dbc_path()
