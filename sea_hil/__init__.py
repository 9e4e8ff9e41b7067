"""sea-hil: hardware-in-the-loop driver for series-elastic actuator rigs, safe by energy and power limits.

Implements "Energy-based Safety in Series Elastic Actuation" (Roozing, Groothuis,
Stramigioli) on a CAN rig: see README.md and docs/architecture.md.

The public Python API (docs/api.md)::

    import sea_hil
    with sea_hil.open_rig() as rig:
        rig.run(lambda state, t: sea_hil.Reference(q=0.5), duration=2.0)

Its names are loaded on first use (``import sea_hil`` alone stays light, and the package's own
modules can import ``sea_hil.__version__`` without the API).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

__all__ = [
    "End",
    "Impedance",
    "Limits",
    "Reference",
    "Rig",
    "RigState",
    "SeaHilError",
    "Summary",
    "Torque",
    "open_rig",
]

if TYPE_CHECKING:
    from sea_hil.api import Limits, Rig, Summary, open_rig
    from sea_hil.control.command import End, Impedance, RigState, Torque
    from sea_hil.control.reference import Reference
    from sea_hil.errors import SeaHilError

#: where each public name lives
_HOME = {
    "open_rig": "sea_hil.api", "Rig": "sea_hil.api", "Summary": "sea_hil.api", "Limits": "sea_hil.api",
    "RigState": "sea_hil.control.command", "Impedance": "sea_hil.control.command",
    "Torque": "sea_hil.control.command", "End": "sea_hil.control.command",
    "Reference": "sea_hil.control.reference", "SeaHilError": "sea_hil.errors",
}


def __getattr__(name: str) -> Any:
    home = _HOME.get(name)
    if home is None:
        raise AttributeError(f"module 'sea_hil' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(home), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
