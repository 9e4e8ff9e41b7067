"""``sea-hil replay LOG --bus INTERFACE:CHANNEL``: send a recorded rig's frames back onto a bus.

By default only the rig-side frames (``/can/rx``: what the host received) are sent, with their
recorded timing (scaled by ``--speed``; ``--speed 0`` sends as fast as possible), onto a bus
that no hardware is on -- for testing a host in another process against a recorded rig:
``udp_multicast`` on an interface-local IPv6 group (``ff11::/16``: never leaves the host, e.g.
the development bus ``udp_multicast:ff11::5ea``).  (A ``virtual`` bus is safe too, but only
reaches the replaying process itself.)  Sending the host's commands (``--include-host-frames``) or
sending anything onto any other interface can move real hardware and is refused (exit 2) unless
``--i-understand-this-moves-hardware`` is given.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import can

HARDWARE_FLAG = "--i-understand-this-moves-hardware"
SAFE_INTERFACES = frozenset({"virtual"})


def host_local(interface: str, channel: str) -> bool:
    """No hardware can be on this bus: a virtual one, or UDP multicast scoped to this host."""
    if interface in SAFE_INTERFACES:
        return True
    return interface == "udp_multicast" and channel.lower().startswith("ff11:")


def refusal(interface: str, include_host_frames: bool, confirmed: bool, channel: str = "") -> str | None:
    """Why this replay is refused, or None if it may go ahead."""
    if confirmed:
        return None
    if not host_local(interface, channel):
        return (f"refusing to replay onto {interface}:{channel}: only a virtual bus or udp_multicast on "
                f"an interface-local group (ff11::...) is safe; a real bus may reach an amplifier. "
                f"Pass {HARDWARE_FLAG} if that is what you want.")
    if include_host_frames:
        return (f"refusing to send the host's recorded commands (AmpCommand, Configure, ...): a rig on the "
                f"bus would act on them. Pass {HARDWARE_FLAG} together with --include-host-frames.")
    return None


def replay_frames(frames: Sequence[can.Message], bus: can.BusABC, *, speed: float = 1.0,
                  sleep: Callable[[float], None] = time.sleep,
                  clock: Callable[[], float] = time.monotonic) -> int:
    """Send ``frames`` in order, keeping their relative timing / ``speed`` (0 = no waiting)."""
    if not frames:
        return 0
    first = frames[0].timestamp
    start = clock()
    for m in frames:
        if speed > 0:
            due = start + (m.timestamp - first) / speed
            wait = due - clock()
            if wait > 0:
                sleep(wait)
        out = can.Message(arbitration_id=m.arbitration_id, is_extended_id=m.is_extended_id,
                          is_remote_frame=m.is_remote_frame, is_error_frame=m.is_error_frame,
                          is_fd=m.is_fd, dlc=m.dlc, data=m.data, check=False)
        bus.send(out)
    return len(frames)
