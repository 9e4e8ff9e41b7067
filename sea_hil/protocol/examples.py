"""``sea-hil frames``: one control cycle of the rig protocol, encoded and decoded again.

Useful to a firmware engineer as byte-level reference (the examples in
firmware_protocol/PROTOCOL.md are checked against this output by the tests).
"""

from __future__ import annotations

from sea_hil.protocol.codec import Codec
from sea_hil.protocol.frames import (
    Ack,
    AckedMessage,
    AckResult,
    AmpCommand,
    AmpState,
    AmpStatus,
    Configure,
    EncoderFeedback,
    FaultReset,
    Heartbeat,
    Node,
    NodeState,
    Payload,
    Sync,
)
from sea_hil.protocol.units import EncoderScale


def example_cycle(codec: Codec, scale: EncoderScale, cycle: int = 1) -> list[tuple[str, Payload]]:
    """A representative set of frames: bring-up, then one control cycle (load at 0.5 rad)."""
    major, minor = codec.version
    echo = codec.sync_echo(cycle)
    return [
        ("host heartbeat", Heartbeat(Node.HOST, NodeState.OPERATIONAL, major, minor, 1.0)),
        ("amplifier heartbeat", Heartbeat(Node.AMPLIFIER, NodeState.PREOP, major, minor, 1.0)),
        ("configure amplifier", Configure(command_timeout=0.020, current_limit=10.0,
                                          host_heartbeat_timeout=0.3)),
        ("acknowledge", Ack(AckedMessage.CONFIGURE, AckResult.ACCEPTED, 0)),
        ("fault reset", FaultReset()),
        ("start cycle", Sync(cycle)),
        ("encoder sample", EncoderFeedback(echo, scale.motor_counts(0.6), scale.load_counts(0.5))),
        ("amplifier status", AmpStatus(AmpState.ENABLED, 1.25, sync_echo=echo, bus_voltage=24.0)),
        ("current command", AmpCommand(current=-0.75, enable=True, sync_echo=echo)),
    ]
