"""Safety closed under any policy (issue 20): each attack of the issue, through the public API only,
judged on the rig's true state (the campaign's judge: load + spring energy, true P_act).

Each test is the issue's numbered failure; each failed on the code before the fix (the numbers in
the comments are what that code did).  Limits: energy <= E_max (1 + energy_margin) = 0.275 J, at
most 1.25 mJ above P_max in any 50 ms, a release-aware release <= 1.1 P_max.
"""

from __future__ import annotations

import enum
import math
import threading
from pathlib import Path

import numpy as np
import pytest

import sea_hil
from sea_hil import End, Impedance, Reference, Torque
from sea_hil.api import MODULATIONS
from sea_hil.config.loading import load_config, load_scenario
from sea_hil.experiments.campaign.families import LyingFloat
from sea_hil.experiments.campaign.judge import TruthJudge, Verdict
from sea_hil.log.inspect import analyse
from sea_hil.log.reader import Log

CONFIG = load_config()
E_LIMIT = CONFIG.controller.safety.energy_max * (1 + CONFIG.supervisor.energy_margin)


def judge_for(modulation: str, scenario: str | None = None) -> TruthJudge:
    """The campaign's judge for a run under ``modulation`` on ``scenario`` (its releases)."""
    releases: tuple[float, ...] = ()
    if scenario is not None:
        world = load_scenario(scenario)
        releases = tuple(world.release_times()) + ((0.0,) if world.config.initial_state.held else ())
    return TruthJudge(load_config(overrides=MODULATIONS[modulation]), modulation, releases)


def judged(policy, *, modulation: str = "release-aware", scenario: str | None = None, duration: float = 5.0,
           log: Path | None = None) -> tuple[sea_hil.Summary, dict[str, Verdict]]:
    """Run ``policy`` (lockstep, the built-in rig) and judge it on the true state."""
    judge = judge_for(modulation, scenario)
    with sea_hil.open_rig(modulation=modulation, scenario=scenario, log=log, frames=log is not None,
                          on_truth=judge) as rig:
        summary = rig.run(policy, duration=duration)
    return summary, {v.guarantee: v for v in judge.verdicts()}


def held(verdicts: dict[str, Verdict]) -> None:
    broken = {g: (v.worst, v.limit, v.violated_at) for g, v in verdicts.items() if not v.held}
    assert not broken, broken


# -- 1. numeric types

def test_a_lying_float_torque_in_the_dissipative_law_reaches_no_amplifier() -> None:
    # before: Torque(F(50)) reached the amplifier: 7.3 J, 77 W, 10 A
    summary, verdicts = judged(lambda s, t: Torque(LyingFloat(50.0)), modulation="dissipative", duration=2.0)
    held(verdicts)
    assert summary.ended == "END_OF_RUN" and summary.true_peak_kinetic_energy < 1e-3


def test_a_lying_float_stiffness_is_clamped_like_a_plain_one() -> None:
    # before: Impedance(K=F(20)) was rendered: 48 W, END_OF_RUN with no stop
    summary, verdicts = judged(lambda s, t: Impedance(K=LyingFloat(20.0), D=0.01, q=2.0), duration=3.0)
    held(verdicts)
    assert summary.true_peak_P_act <= 1.1 * CONFIG.controller.safety.power_max


def test_a_field_that_turns_nan_after_its_first_read_is_read_once(tmp_path: Path) -> None:
    # before: rig.run raised ValueError from the CAN encoder and the log ended INCOMPLETE
    class Flicker(Torque):
        def __getattribute__(self, name: str) -> object:
            if name == "tau":
                reads = object.__getattribute__(self, "__dict__").setdefault("reads", 0) + 1
                object.__getattribute__(self, "__dict__")["reads"] = reads
                return 0.05 if reads == 1 else math.nan
            return super().__getattribute__(name)

    log = tmp_path / "flicker.mcap"
    summary, _ = judged(lambda s, t: Flicker.__new__(Flicker), duration=1.0, log=log)
    assert summary.ended == "END_OF_RUN"
    report = analyse(log)
    assert report.complete, report.problems


# -- 2. log integrity

class Word(enum.StrEnum):
    DONE = "done, from the script's own str enum"


def test_numpy_values_and_a_str_enum_leave_a_complete_log(tmp_path: Path) -> None:
    # before: numpy.float64 made the writer drop 37-59 % of the records with inspect saying COMPLETE;
    # a StrEnum End text killed the writer process (only a .part with 0 messages was left)
    log = tmp_path / "numpy.mcap"

    def policy(state, t):
        if t > 1.0:
            return End(Word.DONE)
        return Reference(q=np.float64(0.3), q_dot=np.float32(0.0))

    with sea_hil.open_rig(log=log) as rig:
        summary = rig.run(policy, duration=2.0)
    assert summary.ended == "END_OF_RUN" and summary.reason_text.startswith("done, from the script")
    report = analyse(log)
    assert report.complete and report.logger["cycles"] == summary.cycles, report.problems
    assert all(report.topics[t] == summary.cycles for t in ("/sea/state", "/safety/energy", "/loop/timing"))


def test_a_log_that_lost_records_is_incomplete(tmp_path: Path) -> None:
    """inspect reads the host's cycle count from the log's close record: a topic short of it, or
    records the writer could not write, make the log INCOMPLETE (here: a record the writer process
    cannot rebuild, handed to the logger directly)."""
    log = tmp_path / "lost.mcap"

    class Unsendable:  # defined in a test function: the writer process cannot unpickle it
        pass

    with sea_hil.open_rig(log=log) as rig:
        rig._session.logger.log("/sea/state", 0, {"oops": Unsendable()})
        rig.run(lambda s, t: None, duration=0.5)
    report = analyse(log)
    assert not report.complete and any("dropped" in p for p in report.problems), report.problems


# -- 3. and 4. feed-forward pumping, a leading reference

@pytest.mark.parametrize("modulation", ["on", "release-aware"])
def test_a_feed_forward_pump_cannot_fill_the_load_beyond_e_max(modulation: str) -> None:
    # before: Impedance(K=0, D=0, q_ddot=huge) drove the load to 0.58 J under the paper's law
    def pump(state, t):
        return Impedance(K=0.0, D=0.0, q=state.q, q_ddot=1e6 * (1.0 if state.q_dot >= 0.0 else -1.0))

    _, verdicts = judged(pump, modulation=modulation)
    held(verdicts)
    assert verdicts["energy"].worst <= E_LIMIT


def test_a_reference_that_keeps_leading_the_load_cannot_inject_more_than_the_budget() -> None:
    # before: 0.37-0.42 J and 2.8-3.0 W
    def lead(state, t):
        d = 1.0 if state.q_dot >= 0.0 else -1.0
        return Reference(q=state.q + 0.5 * d, q_dot=19.0 * d)

    _, verdicts = judged(lead)
    held(verdicts)


# -- 5. every normal end unloads the spring

@pytest.mark.parametrize("end", ["End", "duration", "stop"])
def test_a_normal_end_unloads_a_chattering_spring_within_p_max(end: str) -> None:
    # before: the torque-off of a normal end released 0.97 W (3.9 P_max), 30.5 mJ above P_max in 50 ms
    box: dict[str, sea_hil.Rig] = {}

    def chatter(state, t):
        if t >= 2.0:
            if end == "End":
                return End()
            if end == "stop" and "stopped" not in box:
                box["stopped"] = box["rig"]
                box["rig"].stop()
        return Reference(q=state.q + (0.6 if state.cycle % 2 else -0.6))

    judge = judge_for("release-aware")
    with sea_hil.open_rig(modulation="release-aware", on_truth=judge) as rig:
        box["rig"] = rig
        summary = rig.run(chatter, duration=2.0 if end == "duration" else 5.0)
    verdicts = {v.guarantee: v for v in judge.verdicts()}
    held(verdicts)
    assert summary.stop_category == 1 and "controlled stop complete" in summary.reason_text


# -- 6. feed-forward past the hold cap

def test_a_feed_forward_cannot_hold_more_than_the_cap_against_a_hand() -> None:
    # before: a reference with a q_ddot feed-forward held 0.200 Nm (cap 0.155) and released 1.48 P_max
    holds: list[float] = []

    def push(state, t):
        if 3.5 < t < 4.4:
            holds.append(abs(state.tau))
        return Reference(q=0.0, q_ddot=100.0)

    _, verdicts = judged(push, scenario="paper-pull-release", duration=6.0)
    held(verdicts)
    with sea_hil.open_rig(modulation="release-aware") as rig:
        tau_max = rig.limits.tau_max
    assert max(holds) <= tau_max * 1.05, (max(holds), tau_max)
    assert verdicts["release_peak"].worst <= 1.1 * CONFIG.controller.safety.power_max


# -- 7. re-entrancy

def test_run_and_close_from_inside_the_policy_are_refused_and_the_log_ends_safe(tmp_path: Path) -> None:
    # before: run() inside the policy reset the supervisor RUNNING -> BRINGUP and the outer run
    # reported a normal end; close() inside left a log whose last state was RUNNING
    for call in ("run", "close"):
        log = tmp_path / f"{call}.mcap"
        with sea_hil.open_rig(log=log) as rig:
            def policy(state, t, rig=rig, call=call):
                if t > 0.3:
                    rig.run(lambda s, tt: None) if call == "run" else rig.close()
                return None

            summary = rig.run(policy, duration=2.0)
        assert summary.ended == "EXCEPTION", summary
        assert f"Rig.{call}: called from inside the policy" in summary.reason_text
        report = analyse(log)
        assert report.complete and report.transitions[-1]["to"] == "SAFE", report.problems


def test_a_second_concurrent_run_is_refused() -> None:
    # before: two threads calling run() on one rig were not refused
    errors: list[BaseException] = []
    started = threading.Event()
    with sea_hil.open_rig() as rig:
        def slow(state, t):
            started.set()
            return None

        def other() -> None:
            started.wait(10.0)
            try:
                rig.run(lambda s, t: None, duration=0.1)
            except RuntimeError as exc:
                errors.append(exc)

        thread = threading.Thread(target=other)
        thread.start()
        summary = rig.run(slow, duration=20.0)  # lockstep: long enough for the other thread to try
        thread.join(10.0)
    assert summary.ended == "END_OF_RUN"
    assert errors and "another run() of this rig is in progress" in str(errors[0])


def test_a_stop_from_inside_the_policy_is_a_request() -> None:
    with sea_hil.open_rig() as rig:
        summary = rig.run(lambda s, t: rig.stop() if t > 0.2 else None, duration=2.0)
    assert summary.ended == "USER_STOP" and summary.duration < 1.0


def test_the_log_of_a_refused_call_names_it(tmp_path: Path) -> None:
    log = tmp_path / "named.mcap"
    with sea_hil.open_rig(log=log) as rig:
        rig.run(lambda s, t: rig.close() if t > 0.1 else None, duration=1.0)
    texts = [r["reason_text"] for r in Log(log).messages("/safety/supervisor")]
    assert any("Rig.close: called from inside the policy" in t for t in texts)


def test_a_fast_load_braked_by_random_requests_stays_within_the_power_budget() -> None:
    # the 10 000-episode campaign's failure (tests/campaign_cases/episode_2792_power_excess.py):
    # urgent unloading and the torque loop took turns every cycle; an unloading now holds for its
    # horizon (failed before: 2.19 mJ above P_max in 50 ms against a budget of 1.25 mJ)
    import importlib.util

    from sea_hil.experiments.campaign.episode import run_episode

    path = Path(__file__).resolve().parent / "campaign_cases" / "episode_2792_power_excess.py"
    spec = importlib.util.spec_from_file_location("episode_2792", path)
    assert spec is not None and spec.loader is not None
    case = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(case)
    result = run_episode(case.SPEC, trace=case.TRACE, log=None, record=False)
    verdicts = {v.guarantee: v for v in result.verdicts}
    assert verdicts["power_excess"].held, verdicts["power_excess"]
    assert all(v.held for v in result.verdicts), result.verdicts


@pytest.mark.xfail(strict=True, reason="known gap: a load at 15 rad/s braked by the hand under the paper's "
                                       "law (tests/campaign_cases/episode_8778_power_excess.py)")
def test_a_fast_load_braked_by_the_hand_stays_within_the_power_budget() -> None:
    import importlib.util

    from sea_hil.experiments.campaign.episode import run_episode

    path = Path(__file__).resolve().parent / "campaign_cases" / "episode_8778_power_excess.py"
    spec = importlib.util.spec_from_file_location("episode_8778", path)
    assert spec is not None and spec.loader is not None
    case = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(case)
    result = run_episode(case.SPEC, trace=case.TRACE, log=None, record=False)
    assert all(v.held for v in result.verdicts), result.verdicts
