"""What the host knows of the rig's nodes: heartbeats, versions, states, status, acks, emergencies.

Fed with every valid, fresh frame (:class:`~sea_hil.host.link.RigLink` calls :meth:`update`);
only such a frame counts as life.  A heartbeat must also advance its node's Uptime (modulo the
signal's 2^32 ms wrap): a repeat of an older one, beyond what the 4-bit alive counter can tell,
is stale and dropped.  Once the run is up (:attr:`NodeMonitor.running`), a heartbeat that reports
BOOT or FAULT, or a protocol major version other than at bring-up, is a problem that ends the run;
so is a node that restarted (its Uptime went back, with state BOOT) and a node whose clock runs
off the host's by more than ``max_clock_drift`` (Uptime against the host clock, over at least
:data:`DRIFT_MIN_SPAN` s of heartbeats since bring-up).  The supervisor reads the ages and texts
from here.
"""

from __future__ import annotations

from collections.abc import Callable

from sea_hil.protocol.frames import Ack, AmpStatus, Emergency, Heartbeat, Node, NodeState, Received

#: Nodes whose heartbeats the host consumes.
WATCHED_NODES = (Node.ENCODER, Node.AMPLIFIER)
#: the Uptime signal wraps at 2^32 ms
UPTIME_MODULO_MS = 1 << 32
#: node states that end a running session when a heartbeat reports them
PROBLEM_STATES = (NodeState.BOOT, NodeState.FAULT)
#: s of heartbeats (host clock) before a node's clock drift is judged (1 ms Uptime resolution and
#: the host's receive jitter then stay well below a per cent)
DRIFT_MIN_SPAN = 2.0


class NodeMonitor:
    """The latest word of each node, stamped with the host clock (s)."""

    def __init__(self, now: Callable[[], float], max_clock_drift: float = 0.02) -> None:
        """``now()``: the host clock, s; ``max_clock_drift``: the share a node's clock may run off."""
        self._now = now
        self.max_clock_drift = max_clock_drift
        self._drift_ref: dict[Node, tuple[float, int]] = {}  # first (host time, uptime ms) while running
        self.last_heartbeat: dict[Node, float] = {}
        self.versions: dict[Node, tuple[int, int]] = {}
        self.states: dict[Node, NodeState] = {}
        self.last_status: AmpStatus | None = None
        self.last_ack: Ack | None = None
        self.emergency = ""  # text of the latest active emergency; "" while none
        self.problem = ""  # what a heartbeat reported while running that ends the run; "" while none
        self.running = False  # bring-up is complete: the versions seen so far are the run's
        self._uptime_ms: dict[Node, int] = {}

    def update(self, r: Received) -> bool:
        """Take in one frame that passed the E2E checks; False if it is stale by its contents."""
        payload = r.payload
        if isinstance(payload, Heartbeat):
            node = payload.node
            uptime = round(payload.uptime * 1000.0) % UPTIME_MODULO_MS
            last = self._uptime_ms.get(node)
            now = self._now()
            if last is not None and not 0 < (uptime - last) % UPTIME_MODULO_MS < UPTIME_MODULO_MS // 2:
                if self.running and not self.problem and payload.state is NodeState.BOOT:
                    self.problem = (f"{node.name} restarted while running: heartbeat Uptime "
                                    f"{uptime / 1000:.3f} s after {last / 1000:.3f} s, state BOOT")
                return False
            self._uptime_ms[node] = uptime
            if self.running and not self.problem:
                self.problem = self._problem(payload) or self._drift(node, now, uptime)
            self.last_heartbeat[node] = now
            self.versions[node] = (payload.version_major, payload.version_minor)
            self.states[node] = payload.state
        elif isinstance(payload, AmpStatus):
            self.last_status = payload
        elif isinstance(payload, Ack):
            self.last_ack = payload
        elif isinstance(payload, Emergency) and payload.active:
            self.emergency = (f"emergency from {payload.node.name}: {payload.error_code.name} "
                              f"(faults {payload.faults!r})")
        return True

    def start_bringup(self) -> None:
        """A (new) bring-up: what a heartbeat reports is judged again from its end on."""
        self.running = False
        self.problem = ""
        self._drift_ref.clear()

    def _drift(self, node: Node, now: float, uptime: int) -> str:
        """A problem text when the node's clock runs off the host's by more than allowed."""
        ref = self._drift_ref.setdefault(node, (now, uptime))
        span = now - ref[0]
        if span < DRIFT_MIN_SPAN:
            return ""
        node_span = ((uptime - ref[1]) % UPTIME_MODULO_MS) / 1000.0
        drift = node_span / span - 1.0
        if abs(drift) <= self.max_clock_drift:
            return ""
        return (f"clock of {node.name} runs {drift * 100:+.1f} % against the host's over {span:.1f} s "
                f"(max_clock_drift {self.max_clock_drift * 100:g} %): its watchdog times are off")

    def _problem(self, hb: Heartbeat) -> str:
        """Why this heartbeat of a running session ends it ("" if it does not)."""
        if hb.state in PROBLEM_STATES:
            return f"heartbeat of {hb.node.name} reports {hb.state.name} while running"
        known = self.versions.get(hb.node)
        if known is not None and hb.version_major != known[0]:
            return (f"heartbeat of {hb.node.name} reports protocol version {hb.version_major}."
                    f"{hb.version_minor}, was {known[0]}.{known[1]} at bring-up")
        return ""

    def oldest_heartbeat(self, since: float) -> tuple[str, float]:
        """(node name, age in s) of the watched node heard from longest ago (``since`` if never)."""
        now = self._now()
        node_name, oldest = "", 0.0
        for node in WATCHED_NODES:
            age = now - self.last_heartbeat.get(node, since)
            if age > oldest:
                node_name, oldest = node.name, age
        return node_name, oldest
