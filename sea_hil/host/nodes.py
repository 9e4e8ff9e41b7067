"""What the host knows of the rig's nodes: heartbeats, versions, states, status, acks, emergencies.

Fed with every valid, fresh frame (:class:`~sea_hil.host.link.RigLink` calls :meth:`update`);
only such a frame counts as life.  The supervisor reads the ages and texts from here.
"""

from __future__ import annotations

from collections.abc import Callable

from sea_hil.protocol.frames import Ack, AmpStatus, Emergency, Heartbeat, Node, NodeState, Received

#: Nodes whose heartbeats the host consumes.
WATCHED_NODES = (Node.ENCODER, Node.AMPLIFIER)


class NodeMonitor:
    """The latest word of each node, stamped with the host clock (s)."""

    def __init__(self, now: Callable[[], float]) -> None:
        self._now = now
        self.last_heartbeat: dict[Node, float] = {}
        self.versions: dict[Node, tuple[int, int]] = {}
        self.states: dict[Node, NodeState] = {}
        self.last_status: AmpStatus | None = None
        self.last_ack: Ack | None = None
        self.emergency = ""  # text of the latest active emergency; "" while none

    def update(self, r: Received) -> None:
        """Take in one valid, fresh frame."""
        payload = r.payload
        if isinstance(payload, Heartbeat):
            self.last_heartbeat[payload.node] = self._now()
            self.versions[payload.node] = (payload.version_major, payload.version_minor)
            self.states[payload.node] = payload.state
        elif isinstance(payload, AmpStatus):
            self.last_status = payload
        elif isinstance(payload, Ack):
            self.last_ack = payload
        elif isinstance(payload, Emergency) and payload.active:
            self.emergency = (f"emergency from {payload.node.name}: {payload.error_code.name} "
                              f"(faults {payload.faults!r})")

    def oldest_heartbeat(self, since: float) -> tuple[str, float]:
        """(node name, age in s) of the watched node heard from longest ago (``since`` if never)."""
        now = self._now()
        node_name, oldest = "", 0.0
        for node in WATCHED_NODES:
            age = now - self.last_heartbeat.get(node, since)
            if age > oldest:
                node_name, oldest = node.name, age
        return node_name, oldest
