"""The safety laws by name, as configuration overrides: the one table behind ``sea-hil run
--safety``, ``open_rig(modulation=...)``, the release envelope and the safety campaign."""

from __future__ import annotations

#: law name -> the ``key=value`` overrides that select it (applied after the user's own)
LAWS: dict[str, tuple[str, ...]] = {
    "on": ("controller.safety.modulation=on",),  # the paper's eqs. (16)-(19)
    "off": ("controller.safety.modulation=off",),  # nominal K and D
    "release-aware": ("controller.safety.modulation=release_aware",),  # + hold cap and reflex
    "dissipative": ("controller.safety.modulation=on", "controller.safety.energy_max=0",
                    "controller.safety.power_max=0"),  # strictly dissipative (Table I)
}
