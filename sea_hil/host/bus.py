"""Opening a python-can bus, with one clear error when it cannot be opened.

Any python-can interface works (``socketcan``, ``pcan``, ``kvaser``, ``udp_multicast``,
``remote``, ``virtual``, ...); a :class:`BusSpec` names one (interface, channel and any further
``can.Bus`` keyword arguments, e.g. ``port`` of ``udp_multicast``).  A bus that cannot be opened raises
:class:`~sea_hil.errors.BusError` naming the bus and the cause -- e.g. a kernel without
SocketCAN, an unknown interface, a server that refuses the connection -- instead of a
traceback from deep inside python-can.
"""

from __future__ import annotations

import errno
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import can

from sea_hil.errors import BusError

#: interfaces that take no bit rate (they are not CAN controllers)
NO_BITRATE = frozenset({"virtual", "remote", "udp_multicast"})
#: interfaces that come from a package of their own, and the sea-hil extra that installs it
EXTRAS = {"remote": ": it comes with python-can-remote, `pip install 'sea-hil[remote]'`"}


@dataclass(frozen=True)
class BusSpec:
    """A python-can bus: ``can.Bus(interface=..., channel=..., **options)``."""

    interface: str
    channel: str
    options: Mapping[str, Any] = field(default_factory=dict)

    def __str__(self) -> str:
        extra = "".join(f" {k}={v}" for k, v in self.options.items())
        return f"{self.interface}:{self.channel}{extra}"

    def open(self, bitrate: int | None = None) -> can.BusABC:
        """The bus, or :class:`BusError` saying why it cannot be opened."""
        return open_bus(self.interface, self.channel, bitrate, **self.options)


def open_bus(interface: str, channel: str, bitrate: int | None = None, **kwargs: Any) -> can.BusABC:
    """``can.Bus(interface, channel, ...)``, or :class:`BusError` saying why it cannot be opened."""
    options = dict(kwargs)
    if bitrate is not None and interface not in NO_BITRATE:
        options["bitrate"] = bitrate
    where = f"{interface}:{channel}" + "".join(f" {k}={v}" for k, v in kwargs.items())
    try:
        return can.Bus(interface=interface, channel=channel, **options)
    except OSError as exc:
        if exc.errno == errno.EAFNOSUPPORT and interface == "socketcan":
            raise BusError(f"{where}: this kernel has no SocketCAN (AF_CAN); see 'Without SocketCAN' "
                           "in the README") from None
        if exc.errno in (errno.ENODEV, errno.ENXIO):
            raise BusError(f"{where}: no such CAN interface (is it up? `ip link show {channel}`)") from None
        raise BusError(f"{where}: cannot open the bus: {exc.strerror or exc}") from None
    except Exception as exc:  # an adapter's driver may raise anything (kvaser: NameError)
        text = str(exc).strip() or type(exc).__name__
        if "unknown interface" in text.lower() or "not implemented" in text.lower():
            known = ", ".join(sorted(can.VALID_INTERFACES))
            hint = EXTRAS.get(interface, "")
            raise BusError(f"{where}: python-can has no interface {interface!r}{hint} "
                           f"(known: {known})") from None
        if not isinstance(exc, can.CanError | ValueError | ImportError):
            # a vendor interface whose native library is missing fails inside python-can
            text = (f"{type(exc).__name__}: {text} (python-can's {interface!r} interface needs the "
                    "adapter's driver library installed; see python-can's documentation of it)")
        raise BusError(f"{where}: cannot open the bus: {text}") from None
