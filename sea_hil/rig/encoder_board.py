"""The encoder board's firmware: both encoders sampled on Sync, with injected effects (pure).

On each valid Sync the board answers ``EncoderFeedback``: counts = floor of the true angle
(:class:`~sea_hil.rig.plant.EncoderModel`, ``protocol.EncoderScale``), plus the offset of an
active ``encoder_jump``; an encoder under ``encoder_stuck`` repeats the count it reported last
before the fault; SyncEcho = CycleCounter mod 256. Heartbeat state: PREOP until the first valid
Sync, then OPERATIONAL. The emulated board has no error sources of its own, so it never sends
``EmergencyEncoder``.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping

from sea_hil.config.model import RigConfig
from sea_hil.config.scenario import EncoderChannel
from sea_hil.protocol.frames import EncoderFeedback, NodeState
from sea_hil.rig.plant import EncoderModel


class EncoderBoard:
    """The encoder node: samples motor and load encoders on Sync."""

    def __init__(self, rig: RigConfig) -> None:
        self.model = EncoderModel(rig)
        self.operational = False  # PREOP until the first valid Sync
        self._last = {EncoderChannel.MOTOR: 0, EncoderChannel.LOAD: 0}  # last counts reported
        self._held: dict[EncoderChannel, int] = {}  # counts a stuck encoder repeats

    @property
    def node_state(self) -> NodeState:
        """The heartbeat's NodeState (after BOOT)."""
        return NodeState.OPERATIONAL if self.operational else NodeState.PREOP

    def on_sync(self) -> None:
        """A valid Sync arrived: the node is OPERATIONAL from now on."""
        self.operational = True

    def feedback(self, theta: float, q: float, sync_echo: int, *,
                 offsets: Mapping[EncoderChannel, int] | None = None,
                 stuck: Collection[EncoderChannel] = ()) -> EncoderFeedback:
        """The answer to a Sync for flywheel angle ``theta`` and load angle ``q`` (rad).

        ``offsets`` are counts added per encoder (``encoder_jump``); the encoders in ``stuck``
        repeat the counts they reported last before they stuck.
        """
        motor, load = self.model.sample(theta, q)
        counts = {EncoderChannel.MOTOR: motor, EncoderChannel.LOAD: load}
        for channel in counts:
            if offsets:
                counts[channel] += offsets.get(channel, 0)
            if channel in stuck:
                counts[channel] = self._held.setdefault(channel, self._last[channel])
            else:
                self._held.pop(channel, None)
        self._last = counts
        return EncoderFeedback(sync_echo=sync_echo, motor_counts=counts[EncoderChannel.MOTOR],
                               load_counts=counts[EncoderChannel.LOAD])
