"""The rig's world: what the scenario's hand, walls and pulses do to the load (pure).

:class:`World` is the plant's external torque (``tau_ext`` of eq. 4) from a
:class:`~sea_hil.config.scenario.ScenarioConfig`: a deterministic function of time and load state.
It remembers one thing: where a grab without ``from`` closed on the load (latched when the hand
first touches it).  Units: s, rad, rad/s, Nm.
"""

from __future__ import annotations

import math

from sea_hil.config.model import RigConfig
from sea_hil.config.scenario import PulseShape, ScenarioConfig, WallSide, smoothstep, step_polynomial
from sea_hil.errors import ConfigError
from sea_hil.rig.plant import PlantState, max_contact_damping, max_contact_stiffness


class World:
    """External torque on the load from the scenario's hand, walls and pulses."""

    def __init__(self, config: ScenarioConfig, source: str = "<scenario>") -> None:
        self.config = config
        self.source = source
        hand = config.hand
        self._hand = hand
        self._grabs = tuple((g.start, g.from_, g.target, g.reach_time, g.release)
                            for g in (hand.grabs if hand else ()))
        self._anchors: dict[int, float] = {}  # grab index -> q when a 'from'-less grab closed
        self._walls = tuple((w.position, w.side is WallSide.UPPER, w.stiffness, w.damping)
                            for w in config.walls)
        self._pulses = tuple((p.start, p.duration, p.torque, p.shape is PulseShape.HALF_SINE)
                             for p in config.pulses)
        #: no hand, wall or pulse: the plant need not ask for the external torque
        self.empty = not (self._grabs or self._walls or self._pulses)

    def check(self, rig: RigConfig) -> None:
        """Refuse contacts stiffer than the plant's sub-step integrates stably (ConfigError)."""
        kmax, cmax = max_contact_stiffness(rig), max_contact_damping(rig)
        items = []
        if self._hand is not None:
            items.append(("hand", self._hand.stiffness, self._hand.damping))
        items += [(f"walls[{i}]", w.stiffness, w.damping) for i, w in enumerate(self.config.walls)]
        for key, k, c in items:
            if k > kmax:
                raise ConfigError(self.source, f"{key}.stiffness", (
                    f"{k} Nm/rad is too stiff for plant.integration_step {rig.plant.integration_step} s; "
                    f"allowed up to {kmax:.4g} Nm/rad (or shorten the integration step)"))
            if c > cmax:
                raise ConfigError(self.source, f"{key}.damping", (
                    f"{c} Nm s/rad is too high for plant.integration_step {rig.plant.integration_step} s; "
                    f"allowed up to {cmax:.4g} Nm s/rad"))

    def initial_state(self, rig: RigConfig) -> PlantState:
        """The plant state at t = 0 (amplifier current 0)."""
        s = self.config.initial_state
        if s.held:
            raise ConfigError(self.source, "initial_state.held", (
                "needs the controller's law to know the hold torque: resolve it with "
                "sea_hil.control.controller.resolve_held(scenario, config) before the rig starts"))
        if s.theta is not None:
            theta = s.theta
        else:
            theta = s.q + (s.spring_torque or 0.0) / rig.plant.spring_stiffness
        self._anchors.clear()  # a new run: the hand has not touched the load yet
        return PlantState(theta=theta, theta_dot=s.theta_dot, q=s.q, q_dot=s.q_dot, current=0.0)

    def _active_grab(self, t: float) -> int | None:
        hand = self._hand
        if hand is None:
            return None
        for i, (start, _p0, _p1, _reach, release) in enumerate(self._grabs):
            if start <= t < release + hand.release_time:
                return i
        return None

    def hand_position(self, t: float) -> tuple[float, float, float] | None:
        """(weight 0..1, p, p_dot) of the hand at ``t``, or None when no hand touches the load."""
        hand = self._hand
        if hand is None:
            return None
        for i, (start, p0, p1, reach, release) in enumerate(self._grabs):
            if start <= t < release + hand.release_time:
                if p0 is None:  # closes where the load is (target until it has touched the load)
                    p0 = self._anchors.get(i, p1)
                w = smoothstep((t - start) / hand.engage_time)
                if t > release:
                    w *= 1.0 - smoothstep((t - release) / hand.release_time)
                x = (t - start) / reach
                if x >= 1.0:
                    return w, p1, 0.0
                s, ds = step_polynomial(x, 1)
                return w, p0 + (p1 - p0) * s, (p1 - p0) * ds / reach
        return None

    def hand_torque(self, t: float, q: float, q_dot: float) -> float:
        """Torque of the hand on the load, Nm (a grab without ``from`` latches q when it starts)."""
        i = self._active_grab(t)
        if i is not None and self._grabs[i][1] is None and i not in self._anchors:
            self._anchors[i] = q
        hp = self.hand_position(t)
        if hp is None:
            return 0.0
        w, p, p_dot = hp
        hand = self._hand
        assert hand is not None
        return w * (hand.stiffness * (p - q) + hand.damping * (p_dot - q_dot))

    def wall_torque(self, q: float, q_dot: float) -> float:
        """Torque of the walls on the load, Nm (push only)."""
        total = 0.0
        for pos, upper, k, c in self._walls:
            if upper:
                d, dd = q - pos, q_dot
            else:
                d, dd = pos - q, -q_dot
            if d > 0.0:
                f = k * d + c * dd
                if f > 0.0:
                    total += -f if upper else f
        return total

    def pulse_torque(self, t: float) -> float:
        """Torque of the pulses at ``t``, Nm."""
        total = 0.0
        for start, dur, peak, half_sine in self._pulses:
            if start <= t < start + dur:
                total += peak * math.sin(math.pi * (t - start) / dur) if half_sine else peak
        return total

    def external_torque(self, t: float, q: float, q_dot: float) -> float:
        """tau_ext on the load (Nm) at time ``t`` (s), load angle ``q`` (rad), speed ``q_dot`` (rad/s)."""
        tau = 0.0
        if self._grabs:
            tau += self.hand_torque(t, q, q_dot)
        if self._walls:
            tau += self.wall_torque(q, q_dot)
        if self._pulses:
            tau += self.pulse_torque(t)
        return tau

    torque = external_torque  # a World is a plant.ExternalTorque

    # -- host side
