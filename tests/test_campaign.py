"""The safety campaign (issue 20): its judge trips where a guarantee breaks, its episodes are
repeatable, executors agree, a failure shrinks to a reproducer that breaks it again."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest

from sea_hil.config.loading import load_config
from sea_hil.experiments.campaign import judge as judge_mod
from sea_hil.experiments.campaign.episode import EpisodeSpec, draw_specs, run_episode
from sea_hil.experiments.campaign.families import FAMILIES
from sea_hil.experiments.campaign.judge import TruthJudge
from sea_hil.experiments.campaign.runner import Settings, run_campaign
from sea_hil.experiments.campaign.shrink import shrink, write_reproducer
from sea_hil.rig.plant import Truth
from sea_hil.safety.release_bound import ReleaseModel, torque_off_peak

CONFIG = load_config()
H = CONFIG.rig.period
M, K = CONFIG.rig.plant.load_inertia, CONFIG.rig.plant.spring_stiffness
P_MAX = CONFIG.controller.safety.power_max


def truth(t: float, q: float = 0.0, q_dot: float = 0.0, tau: float = 0.0, tau_ext: float = 0.0,
          current: float = 1.0, theta_dot: float | None = None, tau_m: float = 0.0) -> Truth:
    return Truth(t=t, q=q, q_dot=q_dot, theta=q + tau / K,
                 theta_dot=q_dot if theta_dot is None else theta_dot, tau=tau, tau_m=tau_m, tau_ext=tau_ext,
                 P_act=tau * q_dot, current=current)


def verdicts(judge: TruthJudge) -> dict[str, judge_mod.Verdict]:
    return {v.guarantee: v for v in judge.verdicts()}


def outcome(result) -> tuple:
    """An episode's result in comparable form (NaN times as None)."""
    def plain(x: float):
        return None if math.isnan(x) else x

    return (result.spec, result.ended, tuple((v.guarantee, v.worst, v.limit, plain(v.at),
                                              plain(v.violated_at), v.share) for v in result.verdicts))


# -- the judge: each guarantee trips on its positive control, and only there

def test_the_energy_guarantee_trips_on_a_free_load_above_e_max_and_not_on_what_a_hand_put_in() -> None:
    fast = math.sqrt(2 * 0.3 / M)  # 0.3 J of kinetic energy
    free = TruthJudge(CONFIG, "on")
    for n in range(10):
        free(truth(n * H, q=n * H * fast, q_dot=fast))
    assert not verdicts(free)["energy"].held
    # the same speed given by a hand (its work into the load): the actuator added nothing
    pushed = TruthJudge(CONFIG, "on")
    v = 0.0
    for n in range(200):
        tau_ext = 0.05 if v < fast else 0.0
        v_next = min(v + tau_ext / M * H, fast)
        pushed(truth(n * H, q=n * H * v, q_dot=v, tau_ext=tau_ext))
        v = v_next
    assert verdicts(pushed)["energy"].held


def test_the_power_guarantees_trip_on_a_push_above_p_max_and_skip_a_hand_dragging() -> None:
    j = TruthJudge(CONFIG, "release-aware", releases=(0.0,))
    for n in range(20):  # 0.4 W for 100 ms: 7.5 mJ over the 50 ms window, peak 1.6 P_max
        j(truth(n * H, q_dot=4.0, tau=0.1))
    v = verdicts(j)
    assert not v["power_excess"].held and not v["release_peak"].held
    dragged = TruthJudge(CONFIG, "release-aware", releases=(0.0,))
    for n in range(20):  # the same power while a hand drives the load along: the hand's doing
        dragged(truth(n * H, q_dot=4.0, tau=0.1, tau_ext=0.2))
    v = verdicts(dragged)
    assert v["power_excess"].held and v["release_peak"].held


def test_the_release_peak_is_judged_only_after_a_release() -> None:
    j = TruthJudge(CONFIG, "release-aware", releases=(1.0,))
    j(truth(0.0, q_dot=4.0, tau=0.1))  # before the release: not this guarantee's
    j(truth(1.6, q_dot=4.0, tau=0.1))  # after its window
    assert verdicts(j)["release_peak"].held
    assert "release_peak" not in verdicts(TruthJudge(CONFIG, "release-aware"))  # no release: not judged


def test_the_torque_off_bound_holds_for_the_plant_and_trips_above_it() -> None:
    """After torque off, the free two-mass spring never exceeds :func:`torque_off_peak`; a power
    above it (energy from nowhere) breaks the guarantee, a run that ends driving does too."""
    model = ReleaseModel.from_rig(CONFIG.rig)
    bound = torque_off_peak(model, 0.15, 0.0, 0.0, 0.15)
    j = TruthJudge(CONFIG, "on")
    j(truth(0.0, tau=0.15, current=1.0, tau_m=0.15))
    j(truth(H, tau=0.15, current=0.0))
    j(truth(2 * H, tau=0.15, q_dot=bound * 1.5 / 0.15, current=0.0))
    assert not verdicts(j)["torque_off"].held
    still_on = TruthJudge(CONFIG, "on")
    still_on(truth(0.0, current=2.0))
    assert not verdicts(still_on)["torque_off"].held


def test_strictly_dissipative_trips_on_positive_power_without_external_energy() -> None:
    j = TruthJudge(load_config(overrides=["controller.safety.energy_max=0", "controller.safety.power_max=0"]),
                   "dissipative")
    j(truth(0.0))
    j(truth(H, q_dot=1.0, tau=0.01))  # 10 mW out of the actuator
    assert not verdicts(j)["dissipative"].held


# -- episodes and the campaign

def test_an_episode_is_the_same_from_its_spec_whatever_ran_before() -> None:
    specs = draw_specs(5, 6, tuple(FAMILIES), ("release-aware",), ((200, 1.0),), ("free",), 1.0)
    again = draw_specs(5, 2, tuple(FAMILIES), ("release-aware",), ((200, 1.0),), ("free",), 1.0, start=4)
    assert specs[4:] == again  # episode n depends on n only, not on how many were drawn
    a = run_episode(specs[3], record=False)
    run_episode(specs[1], record=False)
    b = run_episode(specs[3], record=True)
    assert outcome(a) == outcome(b) and b.trace is not None and b.trace.steps


def test_the_campaign_is_the_same_on_one_process_and_on_two() -> None:
    settings = Settings(seed=3, episodes=12, duration=1.0)
    one = run_campaign(settings, jobs=1)
    two = run_campaign(settings, jobs=2)
    assert [outcome(r) for r in one.results] == [outcome(r) for r in two.results]
    assert not one.failures, [r.spec.label for r in one.failures]


@pytest.mark.slow
def test_a_dask_cluster_gives_the_same_results() -> None:
    pytest.importorskip("distributed")
    settings = Settings(seed=3, episodes=8, duration=1.0)
    local = run_campaign(settings, jobs=1)
    dask = run_campaign(settings, executor_kind="dask", jobs=2)
    assert [outcome(r) for r in local.results] == [outcome(r) for r in dask.results]


def test_a_failure_shrinks_to_a_reproducer_that_breaks_it_again(tmp_path: Path, monkeypatch) -> None:
    """With a release peak limit of 0.1 P_max the first pull-and-release breaks it: the shrunk
    policy is a few calls, and its script breaks the guarantee again on the bus, with a log."""
    monkeypatch.setattr(judge_mod, "RELEASE_PEAK", 0.1)
    spec = EpisodeSpec(index=0, seed=1, family="hold_release", scenario="paper-pull-release",
                       law="release-aware", duration=5.0)
    result = run_episode(spec, record=False)
    assert not result.passed and result.violations[0].guarantee == "release_peak"
    shrunk = shrink(result, "release_peak", max_runs=25)
    assert shrunk is not None and shrunk.calls < len([s for s in shrunk.trace.steps]) // 2
    script, log = write_reproducer(shrunk, tmp_path)
    assert log.exists() and log.stat().st_size > 0
    # the script, run as a program: the judge limit is the shipped one there, so patch it the same way
    code = ("import runpy, sea_hil.experiments.campaign.judge as j; j.RELEASE_PEAK = 0.1; "
            f"runpy.run_path({str(script)!r}, run_name='__main__')")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "release_peak" in proc.stdout and "BROKEN" in proc.stdout, proc.stdout
