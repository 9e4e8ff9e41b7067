"""sea-hil: hardware-in-the-loop driver for series-elastic actuator rigs, safe by energy and power limits.

Implements "Energy-based Safety in Series Elastic Actuation" (Roozing, Groothuis,
Stramigioli) on a CAN rig: see README.md and docs/architecture.md.
"""

__version__ = "0.1.0"
