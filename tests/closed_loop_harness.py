"""Lockstep closed loop for tests: plant + SafetyController, one-period transport delay."""

from __future__ import annotations

from dataclasses import dataclass

from sea_hil.config import Config
from sea_hil.controller import ControlOutput, SafetyController, Sample
from sea_hil.plant import Plant, Truth
from sea_hil.protocol import EncoderScale
from sea_hil.scenario import load_scenario


class _Env:
    def __init__(self, scenario) -> None:
        self.scenario = scenario

    def torque(self, t: float, q: float, q_dot: float) -> float:
        return self.scenario.external_torque(t, q, q_dot)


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
    env = _Env(scenario)
    plant = Plant(rig, h)
    scale = EncoderScale.from_rig(rig)
    ctrl = SafetyController(config)
    state = scenario.initial_state(rig)
    applied = 0.0  # with delay=1: the command acting during the current period
    outputs, truths = [], []
    for n in range(round(scenario.duration / h)):
        t = n * h
        truths.append(plant.truth(state, env, t))
        out = ctrl.step(Sample(t, scale.motor_counts(state.theta), scale.load_counts(state.q),
                               reference=scenario.reference(t), latency=delay * h))
        outputs.append(out)
        state = plant.step(state, out.current if delay == 0 else applied, env, t)
        applied = out.current
    releases = [g.release for g in scenario.config.hand.grabs] if scenario.config.hand else []
    return Run(outputs, truths, releases)
