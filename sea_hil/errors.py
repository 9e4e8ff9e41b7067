"""sea-hil's errors: one root, one subclass per kind of trouble.

::

    SeaHilError                  everything sea-hil raises on purpose
     +-- ConfigError             a config, scenario or command-line value is missing, unknown,
     |                           of the wrong type or out of range (names file, key, range)
     +-- ProtocolError           the DBC does not describe the protocol sea-hil speaks
     +-- BusError                a CAN bus cannot be opened or used (names the bus and the cause)
     +-- BringupError            a rig did not come up (names the node, frame ID, time waited)
     +-- LogError                a log file cannot be read, written or would be overwritten
     +-- RigError                the virtual rig cannot go on (e.g. its firmware thread died)

The command line maps each kind to one documented exit code (:mod:`sea_hil.cli`); code that
embeds sea-hil catches :class:`SeaHilError`.
"""

from __future__ import annotations


class SeaHilError(Exception):
    """Root of every error sea-hil raises on purpose."""


class ConfigError(SeaHilError, ValueError):
    """A configuration value is missing, unknown, of the wrong type or out of range."""

    def __init__(self, source: str, key: str, problem: str) -> None:
        self.source = source
        self.key = key
        self.problem = problem
        super().__init__(f"{source}: {key}: {problem}" if key else f"{source}: {problem}")


class ProtocolError(SeaHilError):
    """The DBC does not describe the protocol this version of sea-hil expects."""


class BusError(SeaHilError):
    """A CAN bus cannot be opened or used; the message names the bus and the cause."""


class BringupError(SeaHilError):
    """A bring-up step failed; the message names the node, frame ID and time waited."""


class LogError(SeaHilError):
    """A log cannot be read or written, or an output would overwrite an input."""


class RigError(SeaHilError):
    """The virtual rig cannot go on (its firmware stopped)."""
