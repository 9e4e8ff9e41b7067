"""Lockstep closed loop for tests: plant + SafetyController, with a command latency."""

from __future__ import annotations

from dataclasses import dataclass

from sea_hil.config.loading import load_scenario
from sea_hil.config.model import Config
from sea_hil.control.controller import ControlOutput, SafetyController, Sample, resolve_held
from sea_hil.control.reference import ReferenceTrajectory
from sea_hil.protocol.units import EncoderScale
from sea_hil.rig.plant import Plant, Truth
from sea_hil.rig.world import World


@dataclass
class Run:
    outputs: list[ControlOutput]
    truths: list[Truth]
    release_times: list[float]


def run_scenario(config: Config, name: str = "paper-pull-release", latency: float = 0.0) -> Run:
    """Sample at t_n -> controller -> the current takes effect ``latency`` s later and is held
    until the next one does (zero-order hold), as the virtual rig applies it (latency 0) or a
    real bus (``rig.bus.command_latency`` is the longest the stability check covers); the plant
    is integrated exactly across the switch."""
    rig = config.rig
    h = rig.period
    scenario = resolve_held(load_scenario(name), config)
    env = World(scenario.config)
    reference = ReferenceTrajectory(scenario.config.reference)
    plant = Plant(rig, h)
    scale = EncoderScale.from_rig(rig)
    ctrl = SafetyController(config)
    state = env.initial_state(rig)
    acting = 0.0  # A, the command acting until the new one takes effect
    outputs, truths = [], []
    for n in range(round(scenario.duration / h)):
        t = n * h
        truths.append(plant.truth(state, env, t))
        out = ctrl.step(Sample(t, scale.motor_counts(state.theta), scale.load_counts(state.q),
                               reference=reference(t), latency=latency))
        outputs.append(out)
        if latency > 0.0:
            state = plant.advance(state, acting, env, t, latency)
            state = plant.advance(state, out.current, env, t + latency, h - latency)
        else:
            state = plant.step(state, out.current, env, t)
        acting = out.current
    return Run(outputs, truths, scenario.release_times())
