"""The public API (issue 14): open_rig / Rig.run(policy) behind the safety layer.

Adversarial policies -- random requests of every kind, NaN, wrong types, exceptions, slow calls,
maximal torque requests -- never get anything unsafe to the amplifier: every command applied is
within the limits in force, a policy error stops the run with EXCEPTION (category 0), slow calls
are discarded and stop it with LOOP_OVERRUN (category 1), and every run ends with the amplifier
disabled and a complete log.
"""

from __future__ import annotations

import dataclasses
import math
import random
import time
from pathlib import Path

import pytest

import sea_hil
from sea_hil import End, Impedance, Reference, RigState, Torque
from sea_hil.control.controller import ControlOutput
from sea_hil.errors import ConfigError
from sea_hil.log.inspect import analyse
from sea_hil.log.reader import Log
from sea_hil.rig.plant import Truth


class Recorder:
    """Every cycle's output and the rig's ground truth."""

    def __init__(self) -> None:
        self.outputs: list[ControlOutput] = []
        self.truth: list[Truth] = []

    def kwargs(self) -> dict[str, object]:
        return {"on_output": self.outputs.append, "on_truth": self.truth.append}


def ended_disabled_with_a_complete_log(path: Path) -> None:
    """The log is complete and its last AmpCommand disables the amplifier."""
    report = analyse(path)
    assert report.complete, report.problems
    commands = Log(path).messages("/can/decoded/AmpCommand")
    assert commands and commands[-1]["Enable"] == "DISABLE"
    assert report.transitions[-1]["to"] == "SAFE"


def assert_commands_within_limits(rig: sea_hil.Rig, outputs: list[ControlOutput]) -> None:
    limits = rig.limits
    i_max = rig.config.rig.amplifier.current_limit
    for out in outputs:
        assert math.isfinite(out.current) and abs(out.current) <= i_max
        assert math.isfinite(out.tau_ref) and math.isfinite(out.K) and math.isfinite(out.D)
        if out.mode == "torque":
            assert abs(out.tau_ref) <= limits.tau_max * (1 + 1e-12), out
        elif out.mode in ("passive", "reflex"):
            assert limits.K_max * (1 + 1e-12) >= out.K, out
            assert out.E_p <= limits.energy_max * (1 + 1e-9), out


def load_energy_peak(rig: sea_hil.Rig, truth: list[Truth]) -> float:
    """J: the largest energy of the load and the spring, M q_dot^2 / 2 + tau^2 / 2k, on the true state
    (docs/api.md's energy guarantee: within E_max (1 + energy_margin) with no external torque)."""
    M, k = rig.config.rig.plant.load_inertia, rig.config.rig.plant.spring_stiffness
    return max(0.5 * M * tr.q_dot ** 2 + 0.5 * tr.tau ** 2 / k for tr in truth)


def random_policy(seed: int):
    rng = random.Random(seed)

    def policy(state: RigState, t: float):
        kind = rng.randrange(5)
        big = 10.0 ** rng.uniform(-3, 3)
        if kind == 0:
            return Reference(q=rng.uniform(-1, 1) * big, q_dot=rng.uniform(-1, 1) * big,
                             q_ddot=rng.uniform(-1, 1) * big ** 2, q_dddot=rng.uniform(-1, 1) * big ** 3,
                             q_ddddot=rng.uniform(-1, 1) * big ** 4)
        if kind == 1:
            return Impedance(K=big, D=rng.uniform(0, 1) * big, q=rng.uniform(-5, 5))
        if kind == 2:
            return Torque(rng.choice((-1.0, 1.0)) * big)
        if kind == 3:
            return None
        return Torque(rng.choice((-1e9, 1e9)))  # maximal requests
    return policy


@pytest.mark.parametrize("seed", [1, 2])
def test_random_and_maximal_requests_never_reach_the_amplifier_beyond_the_limits(tmp_path: Path, seed: int):
    rec = Recorder()
    log = tmp_path / "random.mcap"
    with sea_hil.open_rig(log=log, **rec.kwargs()) as rig:
        summary = rig.run(random_policy(seed), duration=2.0)
    assert_commands_within_limits(rig, rec.outputs)
    assert summary.policy_errors == 0 and summary.policy_calls > 0
    assert summary.true_final_current == 0.0
    ended_disabled_with_a_complete_log(log)


def maximal_torque(state: RigState, t: float) -> Torque:
    return Torque(1e9 if math.sin(4 * math.pi * t) > 0 else -1e9)


def maximal_reference(state: RigState, t: float) -> Reference:
    """q* standing still at 0 with absurd derivatives: the feed-forward of eq. (8) is no escape."""
    sign = 1.0 if math.sin(4 * math.pi * t) > 0 else -1.0
    return Reference(q=0.0, q_dot=sign * 1e6, q_ddot=sign * 1e12, q_dddot=sign * 1e18, q_ddddot=1e24)


def test_a_reference_with_absurd_derivatives_keeps_the_true_energies_within_e_max(tmp_path: Path):
    rec = Recorder()
    with sea_hil.open_rig(log=tmp_path / "ref.mcap", **rec.kwargs()) as rig:
        summary = rig.run(maximal_reference, duration=3.0)
    assert summary.ok
    energy_bound = rig.limits.energy_max * (1 + rig.config.supervisor.energy_margin)
    assert load_energy_peak(rig, rec.truth) <= energy_bound
    assert_commands_within_limits(rig, rec.outputs)
    ended_disabled_with_a_complete_log(tmp_path / "ref.mcap")
    # the energy/power filter holds the power too, with either law (before the filter, the paper's
    # law let q*'s own motion drive the load past P_max and only the supervisor stopped it)
    with sea_hil.open_rig(modulation="release-aware", **rec.kwargs()) as rig:
        aware = rig.run(maximal_reference, duration=3.0)
    assert aware.ok and aware.true_peak_P_act <= 1.1 * rig.limits.power_max


def test_maximal_torque_requests_keep_the_true_energy_and_power_within_the_limits(tmp_path: Path):
    rec = Recorder()
    with sea_hil.open_rig(log=tmp_path / "max.mcap", **rec.kwargs()) as rig:
        summary = rig.run(maximal_torque, duration=3.0)
    assert summary.ok
    limits, sup = rig.limits, rig.config.supervisor
    assert load_energy_peak(rig, rec.truth) <= limits.energy_max * (1 + sup.energy_margin)
    h = rig.period
    excess = [max(0.0, tr.P_act - limits.power_max) * h for tr in rec.truth]
    n = round(sup.power_excess_window / h)
    worst = max(sum(excess[i:i + n]) for i in range(len(excess) - n))
    assert worst <= sup.energy_margin * limits.power_max * sup.power_excess_window
    assert_commands_within_limits(rig, rec.outputs)
    assert summary.true_final_current == 0.0
    ended_disabled_with_a_complete_log(tmp_path / "max.mcap")


@pytest.mark.parametrize(("bad", "words"), [
    (lambda state, t: Torque(math.nan), "tau = nan is not finite"),
    (lambda state, t: "more torque", "returned 'more torque'; expected a Reference"),
    (lambda state, t: 1 / 0, "ZeroDivisionError"),
    (lambda state, t: Impedance(K=-1.0, D=0.0), "both must be >= 0"),
])
def test_a_policy_error_stops_with_exception_category_0_and_never_reaches_the_amplifier(tmp_path, bad, words):
    rec = Recorder()

    def policy(state: RigState, t: float):
        return bad(state, t) if t >= 0.5 else Reference(q=0.2)

    log = tmp_path / "bad.mcap"
    with sea_hil.open_rig(log=log, **rec.kwargs()) as rig:
        summary = rig.run(policy, duration=2.0)
    assert summary.ended == "EXCEPTION" and summary.stop_category == 0 and summary.fault
    assert words in summary.reason_text and "t = 0.500 s" in summary.reason_text
    assert summary.policy_errors == 1 and words in summary.first_policy_error
    assert summary.cycles == round(0.5 / rig.period) + 1  # stopped in the cycle of the error
    assert_commands_within_limits(rig, rec.outputs)
    assert all(out.mode != "torque" for out in rec.outputs)
    assert summary.true_final_current == 0.0
    ended_disabled_with_a_complete_log(log)


def test_errors_up_to_max_errors_in_a_row_hold_the_last_request():
    calls = []

    def policy(state: RigState, t: float):
        calls.append(t)
        n = len(calls)
        if 20 <= n < 23 or 40 <= n < 44:
            raise RuntimeError("flaky")
        return Reference(q=0.1)

    with sea_hil.open_rig(overrides=["supervisor.policy.max_errors=3"]) as rig:
        summary = rig.run(policy, duration=1.0)
    assert summary.ended == "EXCEPTION" and summary.policy_errors == 7
    assert summary.cycles == 43  # three in a row were held; the fourth (the 43rd call) stopped the run


def test_a_slow_policy_is_discarded_counted_as_overruns_and_stopped_with_category_1(tmp_path: Path):
    rec = Recorder()

    def policy(state: RigState, t: float):
        if t >= 0.5:
            end = time.thread_time() + 2.0 * state.budget  # computes twice its budget
            while time.thread_time() < end:
                pass
            return Torque(1e9)  # too late: never applied
        return Reference(q=0.2)

    with sea_hil.open_rig(log=tmp_path / "slow.mcap", **rec.kwargs()) as rig:
        summary = rig.run(policy, duration=2.0)
    max_overruns = rig.config.supervisor.max_consecutive_overruns
    assert summary.ended == "LOOP_OVERRUN" and summary.stop_category == 1
    assert summary.policy_slow == max_overruns and summary.policy_holds >= max_overruns
    assert all(out.mode != "torque" for out in rec.outputs)
    # the fifth slow call (at 0.5 s + 4 periods) trips the stop; every cycle after it runs the stop mode
    stopping = [out for out in rec.outputs if out.t >= 0.5 + max_overruns * rig.period - 1e-9]
    assert stopping and all(out.mode == "stop" for out in stopping)  # the supervisor overrides
    assert summary.true_final_current == 0.0
    ended_disabled_with_a_complete_log(tmp_path / "slow.mcap")


def test_the_policy_ends_the_run_normally_and_none_holds():
    seen = []

    def policy(state: RigState, t: float):
        seen.append(state.q_ref)
        if t >= 1.0:
            return End("target reached")
        return Reference(q=0.3) if t < 0.5 else None

    with sea_hil.open_rig() as rig:
        summary = rig.run(policy, duration=5.0)
    assert summary.ok and summary.ended == "END_OF_RUN" and summary.reason_text.startswith("target reached;")
    assert "controlled stop complete" in summary.reason_text and summary.stop_category == 1
    calls = round(1.0 / rig.period) + 1
    assert summary.policy_calls == calls and calls < summary.cycles < calls + round(0.5 / rig.period)
    assert seen[-1] == 0.3 and summary.policy_holds > 0


def test_runs_in_lockstep_give_the_same_numbers(tmp_path: Path):
    def run_once() -> list[str]:
        rec = Recorder()
        with sea_hil.open_rig(scenario="collision", **rec.kwargs()) as rig:
            assert rig.run(random_policy(3), duration=1.0).policy_slow == 0
        return [repr(out) for out in rec.outputs]  # NaN fields compare equal as text
    assert run_once() == run_once()


def test_the_state_the_policy_sees():
    states: list[RigState] = []
    with sea_hil.open_rig(scenario="free-release") as rig:
        rig.run(lambda state, t: states.append(state), duration=0.2)
    first, last = states[0], states[-1]
    assert first.q == pytest.approx(1.5, abs=0.05) and first.supervisor == "RUNNING"  # released at bring-up
    assert first.t == 0.0 and last.t == pytest.approx(0.2 - rig.period)
    assert first.energy_max == rig.limits.energy_max and first.tau_max == rig.limits.tau_max
    assert first.period == rig.period and first.budget == pytest.approx(0.3 * rig.period)
    assert isinstance(first, tuple) and hasattr(first, "_fields")  # an immutable named tuple
    with pytest.raises(AttributeError):
        first.q = 0.0  # type: ignore[misc]


def test_user_log_records_and_their_errors(tmp_path: Path):
    @dataclasses.dataclass
    class Row:
        x: float
        n: int
        flag: bool

    @dataclasses.dataclass
    class Bad:
        values: list

    def policy(state: RigState, t: float):
        rig.log("mine/row", Row(state.q, state.cycle, state.valid))
        if t >= 0.1:
            rig.log("mine/bad", Bad([1.0]))
        return None

    with sea_hil.open_rig(log=tmp_path / "user.mcap") as rig:
        summary = rig.run(policy, duration=1.0)
    assert summary.ended == "EXCEPTION" and "Bad.values" in summary.reason_text
    rows = Log(tmp_path / "user.mcap").messages("/user/mine/row")
    assert len(rows) == summary.cycles and rows[0]["flag"] is True
    with pytest.raises(ValueError, match="user log name"):
        rig.log("not valid!", Row(0.0, 0, True))


@pytest.mark.parametrize(("kwargs", "key"), [
    ({"bus": 5}, "bus"), ({"bus": "can0"}, "bus"), ({"bus": "virtual:x", "lockstep": True}, "lockstep"),
    ({"modulation": "maybe"}, "modulation"), ({"config_dir": "/no/such/dir"}, "config_dir"),
    ({"overrides": "rig.control_rate=100"}, "overrides"), ({"lockstep": "yes"}, "lockstep"),
    ({"scenario": 3.5}, "scenario"), ({"bus_options": {"port": 1}}, "bus_options"),
])
def test_bad_arguments_name_what_is_wrong(kwargs, key):
    with pytest.raises(ConfigError) as err:
        sea_hil.open_rig(**kwargs)
    assert err.value.source == "open_rig" and err.value.key == key


def test_bad_config_values_and_unknown_arguments_are_refused():
    with pytest.raises(ConfigError, match=r"supervisor\.policy\.budget"):
        sea_hil.open_rig(overrides=["supervisor.policy.budget=2"])
    with pytest.raises(TypeError, match="buss"):
        sea_hil.open_rig(buss="virtual:x")  # type: ignore[call-arg]


def test_run_arguments_and_runs_one_after_another(tmp_path: Path):
    starts = []

    def policy(state: RigState, t: float):
        if t == 0.0:
            starts.append(state.q)
        return 1 / 0 if len(starts) == 2 else Reference(q=0.2)

    with sea_hil.open_rig(scenario="free-release", log=tmp_path / "runs.mcap") as rig:
        with pytest.raises(TypeError, match="callable"):
            rig.run(42)  # type: ignore[arg-type]
        with pytest.raises(ConfigError, match="duration"):
            rig.run(policy, duration=-1.0)
        first = rig.run(policy, duration=0.3)
        second = rig.run(policy, duration=0.3)  # raises at once: EXCEPTION
        third = rig.run(policy, duration=0.3)  # brought up again after the error stop
    assert (first.ended, second.ended, third.ended) == ("END_OF_RUN", "EXCEPTION", "END_OF_RUN")
    # the same world from t = 0 each time: 60 cycles of the policy, then the controlled stop
    assert first.cycles == third.cycles > 60 and second.cycles == 1
    assert starts[0] == starts[2]  # the world started again at each bring-up
    assert rig.summary().log_path == tmp_path / "runs.mcap"
    ended_disabled_with_a_complete_log(tmp_path / "runs.mcap")
    states = [t["to"] for t in analyse(tmp_path / "runs.mcap").transitions]
    assert states.count("RUNNING") == 3 and states.count("SAFE") == 3


def test_an_exception_in_the_script_shuts_the_rig_down(tmp_path: Path):
    with pytest.raises(KeyError), sea_hil.open_rig(log=tmp_path / "oops.mcap"):
        raise KeyError("the script failed before its run")
    report = analyse(tmp_path / "oops.mcap")
    assert report.complete
    assert Log(tmp_path / "oops.mcap").messages("/can/decoded/AmpCommand")[-1]["Enable"] == "DISABLE"


def test_the_package_exports_exactly_the_public_api():
    assert sorted(sea_hil.__all__) == ["End", "Impedance", "Limits", "Reference", "Rig", "RigState",
                                       "SeaHilError", "Summary", "Torque", "open_rig"]
    for name in sea_hil.__all__:
        assert getattr(sea_hil, name) is not None
    with pytest.raises(AttributeError):
        sea_hil.Session  # noqa: B018


def test_the_examples_in_docs_api_md_and_the_readme_run(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    import re

    root = Path(__file__).resolve().parent.parent
    text = (root / "docs" / "api.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    runnable = [b for b in blocks if "with sea_hil.open_rig(" in b]
    assert len(runnable) == 2
    readme = (root / "README.md").read_text(encoding="utf-8").split("## Your own experiment in 15 lines")[1]
    fifteen = readme.split("```python\n")[1].split("```")[0]
    assert len([line for line in fifteen.splitlines() if line.strip()]) <= 15
    runnable.append(fifteen)
    monkeypatch.chdir(tmp_path)
    import sys
    import types

    for i, block in enumerate(runnable):
        module = types.ModuleType(f"docs_api_{i}")  # a dataclass needs its module in sys.modules
        monkeypatch.setitem(sys.modules, module.__name__, module)
        exec(compile(block, "docs/api.md", "exec"), module.__dict__)
    out = capsys.readouterr().out
    assert "END_OF_RUN" in out and "schedule done" in out and "schedule.mcap" in out
    for name in ("sine", "schedule", "mine"):
        assert (tmp_path / "runs" / f"{name}.mcap").exists()


@pytest.mark.realtime
def test_the_same_script_runs_in_real_time_with_the_bring_up_at_run():
    from conftest import REALTIME_OVERRIDES, timing_excused

    with sea_hil.open_rig(lockstep=False, overrides=[*REALTIME_OVERRIDES,
                                                     "supervisor.stall_timeout_periods=20"]) as rig:
        time.sleep(0.2)  # longer than the amplifier's command timeout: nothing is enabled yet
        summary = rig.run(lambda state, t: Reference(q=0.2), duration=0.5)
    # completion only, never timing: a shared machine may stop a real-time run by a timing watchdog
    assert summary.final_state == "SAFE" and not summary.bringup_error
    assert summary.ended == "END_OF_RUN" or timing_excused(summary.ended, summary.reason_text), \
        summary.reason_text
    assert summary.policy_calls > 0 and not summary.lockstep
