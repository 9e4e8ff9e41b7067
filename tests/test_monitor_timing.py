"""The passivity monitor and timing jitter: a late sample is not active behaviour (issue 15).

On a loaded machine the rig (an in-process thread, another process) can handle a Sync
milliseconds late, so its nodes sample later than the Sync time the host stamps the sample with.
The velocity, a difference quotient over the Sync times, is then off, and so is the storage V it
feeds into the energy balance.  The host measures each Sync's round trip; its change between
samples bounds how far the sampling moments moved, and the monitor allows for exactly that.

Exact simulation (no wall clock): the plant is integrated between the true sampling and
command moments of a real-time loop.
"""

from __future__ import annotations

import pytest

from sea_hil.config.loading import load_config, load_scenario
from sea_hil.control.controller import SafetyController, Sample
from sea_hil.control.reference import ReferenceTrajectory
from sea_hil.protocol.units import EncoderScale
from sea_hil.rig.plant import Plant
from sea_hil.rig.world import World
from sea_hil.safety.energy_monitor import ACTIVE, EnergyMonitor

CONFIG = load_config()
H = CONFIG.rig.period
REPLY = 0.15e-3  # s, feedback transit back to the host
COMPUTE = 0.2e-3  # s, feedback arrival to command send


def active_times(late: float, every: float, report_round_trips: bool,
                 scenario: str = "paper-pull-release") -> list[float]:
    """Sync times (s) at which the monitor said ACTIVE.

    The rig answers every Sync 0.1 ms after it went out, except every ``every`` s, when it handles
    it ``late`` s after; the host sends its command ``COMPUTE`` after the feedback arrives.
    """
    rig = CONFIG.rig
    sc = load_scenario(scenario)
    world, reference = World(sc.config), ReferenceTrajectory(sc.config.reference)
    plant, scale, ctrl = Plant(rig, H), EncoderScale.from_rig(rig), SafetyController(CONFIG)
    state = world.initial_state(rig)
    t_true = 0.0  # s, how far the plant has been integrated
    current = latency = 0.0
    stride = round(every / H)
    active = []
    for k in range(round(sc.duration / H)):
        t_sync = k * H
        handled = late if k and k % stride == 0 else 0.1e-3
        state = plant.advance(state, current, world, t_true, t_sync + handled - t_true)
        t_true = t_sync + handled
        round_trip = handled + REPLY
        out = ctrl.step(Sample(t_sync, scale.motor_counts(state.theta), scale.load_counts(state.q),
                               reference=reference(t_sync), latency=latency,
                               round_trip=round_trip if report_round_trips else 0.0))
        if out.behaviour == ACTIVE:
            active.append(t_sync)
        t_send = t_sync + round_trip + COMPUTE
        state = plant.advance(state, current, world, t_true, t_send - t_true)
        t_true = t_send
        current, latency = out.current, t_send - t_sync
    return active


def test_late_samples_without_their_round_trips_look_active():
    # The jitter is real: withheld, the round trips' information is missing and the balance of
    # the fast releases is off by more than the tolerance.
    assert active_times(4.0e-3, 0.037, report_round_trips=False)


@pytest.mark.parametrize("late", [2.4e-3, 4.0e-3])
@pytest.mark.parametrize("every", [0.037, 0.113])
def test_late_samples_are_not_active_behaviour(late, every):
    # Told, the monitor allows for the moved sampling moments: no false "active" in the whole
    # pull-and-release experiment, in every one of its four releases.
    assert active_times(late, every, report_round_trips=True) == []


def test_energy_from_nowhere_is_still_active_under_the_same_jitter():
    # The allowance must not blind the monitor: a deflection that grows while no work enters
    # either port (load fixed, no motor torque) is active, with round trips jumping between
    # 0.25 ms and 2.55 ms every other sample.
    mon = EnergyMonitor(CONFIG.rig, CONFIG.controller.monitor)
    k = CONFIG.rig.plant.spring_stiffness
    verdicts = []
    for i in range(400):
        theta = 0.2 * i * H
        verdicts.append(mon.update(theta, 0.0, k * theta, 0.0, True,
                                   round_trip=(2.4e-3 if i % 2 else 0.1e-3) + REPLY))
    assert verdicts[-1] == ACTIVE
    assert mon.balance() > CONFIG.controller.monitor.tolerance
