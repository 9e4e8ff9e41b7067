"""The rig's fault injector: which :class:`~sea_hil.config.scenario.FaultSpec` is in force when.

The schedule is the scenario's ``faults`` plus every :meth:`FaultInjector.inject` (``at`` is plant
time; an ``at`` already past starts at once); ``docs/scenarios.md`` describes each kind. An
injection starts when the plant time reaches ``at`` and ends at ``at + duration`` (``duration``
0: never; an ``amplifier_fault`` is one-shot, a ``babble`` also ends when its ``count`` frames
are out). Every start and end is reported through ``on_event(level, text)``.

Who applies the kinds: the amplifier latches ``amplifier_fault`` (``on_amplifier_fault``), the
encoder board applies ``encoder_jump`` / ``encoder_stuck`` (:meth:`FaultInjector.encoder_offsets`,
:meth:`FaultInjector.stuck_encoders`), :class:`~sea_hil.rig.faulty_bus.FaultyBus` the
transmit-side kinds (:meth:`FaultInjector.active`, :meth:`FaultInjector.bus_free_at`); the
injector itself generates the babble: ``count`` frames (payload 0xFF...) at the bus's frame rate,
and ``error_frames``: ``count`` CAN error frames spread evenly over the injection's window (all at
once without one). The virtual rig applies the physical kinds (``motor_sign_flip``,
``torque_constant``, ``current_offset``, ``broken_spring``: :meth:`FaultInjector.first_active`),
``clock_drift``, ``heartbeat`` and ``duplicate_node``.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import random
from collections.abc import Callable, Iterable

import can

from sea_hil.config.scenario import EncoderChannel, FaultKind, FaultNode, FaultSpec
from sea_hil.protocol.frames import Node
from sea_hil.rig.timing import TOLERANCE

#: bits of one classic 8-byte standard-ID frame without stuff bits (incl. 3 bits interframe space)
FRAME_BITS = 111


@dataclasses.dataclass
class Injection:
    """A scheduled or injected fault and its run-time state."""

    spec: FaultSpec
    rng: random.Random  # the per-frame draws (drop, corrupt_crc), seeded by the spec
    started: bool = False
    ended: bool = False
    sent: int = 0  # babble frames sent
    babble_t0: float = 0.0  # clock at the start, s

    @classmethod
    def of(cls, spec: FaultSpec) -> Injection:
        return cls(spec=spec, rng=random.Random(spec.seed))

    @property
    def active(self) -> bool:
        """Started and not yet ended."""
        return self.started and not self.ended

    def applies_to(self, node: Node) -> bool:
        """Whether the injection acts on rig node ``node``."""
        n = self.spec.node
        return n is FaultNode.ALL or (n is FaultNode.ENCODER) == (node is Node.ENCODER)

    def hits(self) -> bool:
        """One seeded draw: whether this frame is affected (with the spec's probability)."""
        return self.rng.random() < self.spec.probability


class FaultInjector:
    """The schedule of fault injections and what is in force now.

    ``bitrate`` (bit/s) sets the babble's frame rate; ``on_event(level, text)`` reports every
    start and end; ``on_amplifier_fault(spec)`` is called when an ``amplifier_fault`` starts.
    """

    def __init__(self, faults: Iterable[FaultSpec], bitrate: float, *,
                 on_event: Callable[[str, str], None],
                 on_amplifier_fault: Callable[[FaultSpec], None]) -> None:
        self.frame_rate = bitrate / FRAME_BITS  # frames/s of a flooded bus
        self.injections = [Injection.of(f) for f in faults]
        self.on_event = on_event
        self.on_amplifier_fault = on_amplifier_fault
        self._pending: collections.deque[Injection] = collections.deque()

    def inject(self, spec: FaultSpec) -> None:
        """Add an injection (thread-safe); it starts at ``max(spec.at, t)`` of the next update."""
        self._pending.append(Injection.of(spec))

    def update(self, t: float, now: float, transmit: Callable[[can.Message], None]) -> None:
        """Start and end the injections due at plant time ``t`` (s); babble at clock ``now`` (s).

        ``transmit`` puts a babble frame on the bus.
        """
        while self._pending:
            inj = self._pending.popleft()
            if inj.spec.at < t:
                inj.spec = dataclasses.replace(inj.spec, at=t)
            self.injections.append(inj)
        for inj in self.injections:
            spec = inj.spec
            if not inj.started and t >= spec.at - TOLERANCE:
                inj.started = True
                inj.babble_t0 = now
                self.on_event("warning", f"inject: {describe(spec)}")
                if spec.kind is FaultKind.AMPLIFIER_FAULT:
                    self.on_amplifier_fault(spec)
                    if spec.duration == 0.0:  # one-shot: latched once, like a real trip
                        inj.ended = True
            if inj.active and t >= spec.end - TOLERANCE:
                inj.ended = True
                self.on_event("info", f"inject end: {spec.kind.value} ({spec.node.value})")
            if inj.active and spec.kind is FaultKind.BABBLE:
                self._babble(inj, now, transmit)
            if inj.active and spec.kind is FaultKind.ERROR_FRAMES:
                self._error_frames(inj, t, now, transmit)

    def _error_frames(self, inj: Injection, t: float, now: float,
                      transmit: Callable[[can.Message], None]) -> None:
        """``count`` error frames spread evenly over [at, at + duration) (plant time ``t``)."""
        spec = inj.spec
        share = 1.0 if spec.duration <= 0.0 else min(1.0, (t - spec.at) / spec.duration + TOLERANCE)
        due = min(spec.count, 1 + int(share * (spec.count - 1)))
        while inj.sent < due:
            transmit(can.Message(arbitration_id=0, is_error_frame=True, is_extended_id=False, dlc=0,
                                 timestamp=now))
            inj.sent += 1
        if inj.sent >= spec.count:
            inj.ended = True
            self.on_event("info", f"inject end: {inj.sent} error frames sent")

    def _babble(self, inj: Injection, now: float, transmit: Callable[[can.Message], None]) -> None:
        """Flood at the bus's frame rate until ``count`` frames are out."""
        due = min(inj.spec.count, 1 + int((now - inj.babble_t0) * self.frame_rate))
        data = bytes([0xFF] * 8)
        while inj.sent < due:
            transmit(can.Message(arbitration_id=inj.spec.frame_id, data=data, is_extended_id=False,
                                 dlc=8, timestamp=now))
            inj.sent += 1
        if inj.sent >= inj.spec.count:
            inj.ended = True
            self.on_event("info", f"inject end: babble, {inj.sent} frames sent")

    # ------------------------------------------------------------------ what is in force

    def active(self, kind: FaultKind, node: Node) -> Injection | None:
        """The first active injection of ``kind`` acting on ``node``, or None."""
        for inj in self.injections:
            if inj.active and inj.spec.kind is kind and inj.applies_to(node):
                return inj
        return None

    def first_active(self, kind: FaultKind) -> Injection | None:
        """The first active injection of ``kind``, whichever node it names (the physical kinds)."""
        for inj in self.injections:
            if inj.active and inj.spec.kind is kind:
                return inj
        return None

    def encoder_offsets(self) -> dict[EncoderChannel, int]:
        """Counts added to each encoder by the active ``encoder_jump`` injections."""
        offsets = dict.fromkeys(EncoderChannel, 0)
        for inj in self.injections:
            if inj.active and inj.spec.kind is FaultKind.ENCODER_JUMP:
                offsets[inj.spec.encoder] += inj.spec.counts
        return offsets

    def stuck_encoders(self) -> set[EncoderChannel]:
        """The encoders an active ``encoder_stuck`` injection holds."""
        return {inj.spec.encoder for inj in self.injections
                if inj.active and inj.spec.kind is FaultKind.ENCODER_STUCK}

    def bus_free_at(self, frame_id: int) -> float | None:
        """When a babbling node with a lower (winning) ID than ``frame_id`` stops flooding (clock,
        s), or None if none floods."""
        for inj in self.injections:
            spec = inj.spec
            if spec.kind is FaultKind.BABBLE and inj.active and spec.frame_id < frame_id:
                return inj.babble_t0 + spec.count / self.frame_rate
        return None


def _heartbeat_text(spec: FaultSpec, until: str) -> str:
    what = [f"state {spec.state.value}"] if spec.state.value != "unchanged" else []
    if spec.version_major >= 0:
        what.append(f"protocol version {spec.version_major}")
    return f"{spec.node.value} heartbeat reports {' and '.join(what)}, {until}"


#: each fault kind's line for the event log, from its spec and "until ..." (one entry per kind;
#: tests/test_rig_faults.py checks that every kind has one and docs/scenarios.md lists it)
DESCRIPTIONS: dict[FaultKind, Callable[[FaultSpec, str], str]] = {
    FaultKind.DROP: lambda s, until: (f"drop {s.node.value} frames, p = {s.probability}, seed {s.seed}, "
                                      f"{until}"),
    FaultKind.CORRUPT_CRC: lambda s, until: (f"corrupt_crc {s.node.value} frames, p = {s.probability}, "
                                             f"seed {s.seed}, {until}"),
    FaultKind.DELAY: lambda s, until: f"delay {s.node.value} frames by {s.delay} s, {until}",
    FaultKind.FREEZE_COUNTER: lambda s, until: f"{s.node.value} alive counter frozen, {until}",
    FaultKind.ENCODER_JUMP: lambda s, _until: f"{s.encoder.value} encoder jumps by {s.counts} counts",
    FaultKind.ENCODER_STUCK: lambda s, until: f"{s.encoder.value} encoder stuck, {until}",
    FaultKind.SILENT: lambda s, until: f"{s.node.value} silent (no frames at all), {until}",
    FaultKind.AMPLIFIER_FAULT: lambda s, _until: f"amplifier fault {s.fault.value}",
    FaultKind.BABBLE: lambda s, _until: (f"{s.node.value} babbles {s.count} frames of ID "
                                         f"0x{s.frame_id:03X}"),
    FaultKind.ERROR_FRAMES: lambda s, _until: f"{s.count} CAN error frames over {s.duration:g} s",
    FaultKind.HEARTBEAT: _heartbeat_text,
    FaultKind.DUPLICATE_NODE: lambda s, until: (f"a second {s.node.value} node answers with the same "
                                                f"frame IDs, {until}"),
    FaultKind.CLOCK_DRIFT: lambda s, until: f"the rig's clock runs {s.rate * 100:+.2f} % fast, {until}",
    FaultKind.MOTOR_SIGN_FLIP: lambda _s, until: f"motor wired backwards (torque sign flipped), {until}",
    FaultKind.TORQUE_CONSTANT: lambda s, until: f"motor torque constant x {s.factor:g}, {until}",
    FaultKind.CURRENT_OFFSET: lambda s, until: f"current sensor reads {s.offset:+g} A off, {until}",
    FaultKind.BROKEN_SPRING: lambda s, until: f"spring broken: stiffness x {s.factor:g}, {until}",
}


def describe(spec: FaultSpec) -> str:
    """One line for the event log (:data:`DESCRIPTIONS`)."""
    until = f"until {spec.end:.3f} s" if math.isfinite(spec.end) else "until the end"
    return DESCRIPTIONS[spec.kind](spec, until)
