"""Lockstep closed loop for tests: plant + SafetyController, one-period transport delay."""

from __future__ import annotations

from dataclasses import dataclass

from sea_hil.config.loading import load_scenario
from sea_hil.config.model import Config
from sea_hil.control.controller import ControlOutput, SafetyController, Sample
from sea_hil.control.reference import ReferenceTrajectory
from sea_hil.protocol.units import EncoderScale
from sea_hil.rig.plant import Plant, Truth
from sea_hil.rig.world import World


@dataclass
class Run:
    outputs: list[ControlOutput]
    truths: list[Truth]
    release_times: list[float]


def run_scenario(config: Config, name: str = "paper-pull-release", delay: int = 0) -> Run:
    """Sample at t_n -> controller -> current applied during [t_n, t_n+1), as the virtual rig does
    (zero-order hold, the command of cycle n acts until the next one); ``delay=1`` applies it one
    period later, [t_n+1, t_n+2): the worst case of a real bus, as the stability check assumes."""
    rig = config.rig
    h = rig.period
    scenario = load_scenario(name)
    env = World(scenario.config)
    reference = ReferenceTrajectory(scenario.config.reference)
    plant = Plant(rig, h)
    scale = EncoderScale.from_rig(rig)
    ctrl = SafetyController(config)
    state = env.initial_state(rig)
    applied = 0.0  # with delay=1: the command acting during the current period
    outputs, truths = [], []
    for n in range(round(scenario.duration / h)):
        t = n * h
        truths.append(plant.truth(state, env, t))
        out = ctrl.step(Sample(t, scale.motor_counts(state.theta), scale.load_counts(state.q),
                               reference=reference(t), latency=delay * h))
        outputs.append(out)
        state = plant.step(state, out.current if delay == 0 else applied, env, t)
        applied = out.current
    return Run(outputs, truths, scenario.release_times())
