"""``sea-hil replay LOG --bus INTERFACE:CHANNEL``: send a recorded rig's frames back onto a bus.

By default only the rig-side frames (``/can/rx``: what the host received) are sent, with their
recorded timing (scaled by ``--speed``; ``--speed 0`` sends as fast as possible), onto a
``virtual`` bus -- for testing a host against a recorded rig.  Sending the host's commands
(``--include-host-frames``) or sending anything onto a non-virtual interface can move real
hardware and is refused (exit 2) unless ``--i-understand-this-moves-hardware`` is given.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import can

HARDWARE_FLAG = "--i-understand-this-moves-hardware"
SAFE_INTERFACES = frozenset({"virtual"})


def refusal(interface: str, include_host_frames: bool, confirmed: bool) -> str | None:
    """Why this replay is refused, or None if it may go ahead."""
    if confirmed:
        return None
    if interface not in SAFE_INTERFACES:
        return (f"refusing to replay onto interface {interface!r}: only 'virtual' buses are safe; a real "
                f"bus may reach an amplifier. Pass {HARDWARE_FLAG} if that is what you want.")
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
