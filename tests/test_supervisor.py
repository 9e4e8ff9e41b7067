"""The supervisor's state machine and watchdog verdicts, on their own (pure, no bus)."""

from __future__ import annotations

import pytest

from sea_hil.config.loading import load_config
from sea_hil.safety.supervisor import STOP_CATEGORY, Observation, Reason, State, Supervisor

HEARTBEAT = 0.1


@pytest.fixture()
def config():
    return load_config()


def running(config, overrides=()) -> Supervisor:
    if overrides:
        config = load_config(overrides=overrides)
    sup = Supervisor(config, HEARTBEAT)
    sup.start_bringup(0.0)
    sup.bringup_complete(0.0)
    assert sup.state is State.RUNNING
    return sup


def test_normal_lifecycle_and_reasons(config):
    sup = Supervisor(config, HEARTBEAT)
    assert sup.state is State.INIT
    assert sup.start_bringup(0.0).state is State.BRINGUP
    d = sup.bringup_complete(0.1)
    assert d.state is State.RUNNING and d.torque_enabled and d.changed
    d = sup.step(Observation(t=0.105))
    assert d.state is State.RUNNING and not d.changed
    d = sup.trip(1.0, Reason.END_OF_RUN, "end of run")
    # the end of a run is not a stop: torque off, and no stop category to report
    assert d.state is State.SAFE and not d.torque_enabled and d.stop_category is None
    assert [s for _, s, _, _ in sup.transitions] == [State.BRINGUP, State.RUNNING, State.SAFE]
    assert all(text for *_, text in sup.transitions)


def test_missed_samples_are_bridged_up_to_the_limit_then_category_0(config):
    sup = running(config)
    limit = config.supervisor.max_missed_samples
    dt = config.rig.period
    for i in range(limit):
        d = sup.step(Observation(t=(i + 1) * dt, feedback_ok=False))
        assert d.state is State.RUNNING, f"missed sample {i + 1} of {limit} must be bridged"
    d = sup.step(Observation(t=(limit + 1) * dt, feedback_ok=False))
    assert d.state is State.SAFE and d.reason is Reason.FEEDBACK_LOST and d.stop_category == 0
    assert not d.torque_enabled


def test_a_valid_sample_resets_the_missed_count(config):
    sup = running(config)
    dt = config.rig.period
    t = 0.0
    for _ in range(10):
        for _ in range(config.supervisor.max_missed_samples):
            t += dt
            assert sup.step(Observation(t=t, feedback_ok=False)).state is State.RUNNING
        t += dt
        assert sup.step(Observation(t=t)).state is State.RUNNING


@pytest.mark.parametrize(("obs_kwargs", "reason"), [
    ({"heartbeat_age": 0.31, "heartbeat_node": "ENCODER"}, Reason.HEARTBEAT_LOST),
    ({"amp_fault": True}, Reason.AMPLIFIER_FAULT),
    ({"rejected_commands_delta": 1}, Reason.AMPLIFIER_REJECTED_COMMANDS),
    ({"amp_enabled": False}, Reason.AMPLIFIER_NOT_ENABLED),
    ({"emergency": "emergency from AMPLIFIER"}, Reason.EMERGENCY),
    ({"bus_error": "send failed"}, Reason.BUS_ERROR),
    ({"stalled": True}, Reason.STALL),
    ({"encoder_error": True}, Reason.ENCODER_ERROR),
    ({"tau": 5.0}, Reason.IMPLAUSIBLE_TORQUE),
])
def test_category_0_watchdogs(config, obs_kwargs, reason):
    sup = running(config)
    d = sup.step(Observation(t=0.005, **obs_kwargs))
    assert d.state is State.SAFE and d.reason is reason and d.stop_category == 0
    assert not d.torque_enabled and d.text


def test_heartbeat_timeout_is_three_heartbeat_periods(config):
    sup = running(config)
    timeout = config.supervisor.heartbeat_timeout_periods * HEARTBEAT
    assert sup.step(Observation(t=0.005, heartbeat_age=timeout * 0.99)).state is State.RUNNING
    assert sup.step(Observation(t=0.010, heartbeat_age=timeout * 1.01)).state is State.SAFE


def test_encoder_step_beyond_physical_speed_is_category_0(config):
    sup = running(config)
    dt = config.rig.period
    max_step = config.supervisor.max_velocity * dt
    assert sup.step(Observation(t=dt, q=0.0)).state is State.RUNNING
    assert sup.step(Observation(t=2 * dt, q=0.9 * max_step)).state is State.RUNNING
    d = sup.step(Observation(t=3 * dt, q=0.9 * max_step + 1.1 * max_step))
    assert d.reason is Reason.IMPLAUSIBLE_ENCODER_STEP and d.state is State.SAFE


def test_encoder_step_allowance_grows_over_bridged_samples(config):
    sup = running(config)
    dt = config.rig.period
    max_step = config.supervisor.max_velocity * dt
    sup.step(Observation(t=dt, q=0.0))
    sup.step(Observation(t=2 * dt, feedback_ok=False))
    # two periods elapsed since the last valid sample: 1.5 steps is physically possible
    assert sup.step(Observation(t=3 * dt, q=1.5 * max_step)).state is State.RUNNING


def test_consecutive_overruns_lead_to_a_controlled_stop(config):
    sup = running(config)
    n = config.supervisor.max_consecutive_overruns
    dt = config.rig.period
    for i in range(n - 1):
        assert sup.step(Observation(t=(i + 1) * dt, overrun=True)).state is State.RUNNING
    sup.step(Observation(t=n * dt, overrun=False))  # broken streak
    for i in range(n - 1):
        assert sup.step(Observation(t=(n + i + 1) * dt, overrun=True)).state is State.RUNNING
    d = sup.step(Observation(t=2 * n * dt, overrun=True))
    assert d.state is State.STOPPING and d.reason is Reason.LOOP_OVERRUN and d.stop_category == 1
    assert d.torque_enabled and d.dissipative_stop


def test_category_1_stop_runs_damping_only_then_torque_off(config):
    sup = running(config)
    d = sup.trip(1.0, Reason.ACTIVE_BEHAVIOUR, "active")
    assert d.state is State.STOPPING and d.dissipative_stop and d.torque_enabled
    dur = config.supervisor.category1_duration
    d = sup.step(Observation(t=1.0 + dur * 0.5))
    assert d.state is State.STOPPING
    d = sup.step(Observation(t=1.0 + dur))
    assert d.state is State.SAFE and not d.torque_enabled and d.reason is Reason.ACTIVE_BEHAVIOUR


def test_category_0_during_a_controlled_stop_cuts_torque_at_once(config):
    sup = running(config)
    sup.trip(1.0, Reason.POWER_LIMIT, "power")
    d = sup.step(Observation(t=1.005, amp_fault=True))
    assert d.state is State.SAFE and d.reason is Reason.AMPLIFIER_FAULT and d.stop_category == 0


STOP = ["controller.safety.modulation=release_aware"]  # limit_action auto: stop


def test_more_energy_delivered_than_the_load_could_receive_is_a_category_1_stop(config):
    # An excursion that delivers more than the spring and the rendered field held when it began:
    # the energy came from the actuator.  Within the margin and the monitor's tolerance: fine.
    sup = running(config, STOP)
    margin = config.supervisor.energy_margin
    tol = config.controller.monitor.tolerance
    ok = Observation(t=0.005, delivered=0.1 * (1 + margin) + 0.5 * tol, available=0.1)
    assert sup.step(ok).state is State.RUNNING
    d = sup.step(Observation(t=0.01, delivered=0.1 * (1 + margin) + 2 * tol, available=0.1))
    assert d.state is State.STOPPING and d.reason is Reason.ENERGY_LIMIT and d.stop_category == 1
    assert "energy came from the actuator" in d.text


def test_power_excess_beyond_the_budget_is_a_category_1_stop(config):
    sup = running(config, STOP)
    s, p_max = config.supervisor, config.controller.safety.power_max
    budget = s.energy_margin * p_max * s.power_excess_window
    assert sup.step(Observation(t=0.005, power_excess=0.9 * budget)).state is State.RUNNING
    d = sup.step(Observation(t=0.01, power_excess=1.1 * budget))
    assert d.state is State.STOPPING and d.reason is Reason.POWER_LIMIT


def test_the_papers_law_logs_its_limit_violations_once_and_runs_on(config):
    # limit_action auto with modulation on: the paper's reproduction shows where it exceeds its
    # limits (a /log warning per violation), it is not stopped.
    sup = running(config)
    budget = config.supervisor.energy_margin * 0.25 * config.supervisor.power_excess_window
    notices = []
    for i in range(20):
        excess = 2 * budget if 5 <= i < 10 or 15 <= i < 18 else 0.0
        d = sup.step(Observation(t=0.005 * (i + 1), power_excess=excess))
        assert d.state is State.RUNNING
        if d.notice:
            notices.append(d.notice)
    assert len(notices) == 2 and all(n.startswith("POWER_LIMIT (limit_action log") for n in notices)


def test_limit_action_stop_stops_the_papers_law_too(config):
    sup = running(config, ["supervisor.limit_action=stop"])
    d = sup.step(Observation(t=0.005, delivered=1.0, available=0.1))
    assert d.state is State.STOPPING and d.reason is Reason.ENERGY_LIMIT


def test_energy_watchdog_is_off_without_modulation(config):
    sup = running(config, ["controller.safety.modulation=off"])
    t = 0.0
    for _ in range(400):
        t += config.rig.period
        d = sup.step(Observation(t=t, E_p=0.7, P_act=3.3, delivered=9.0, available=0.1, power_excess=1.0))
        assert not d.notice
    assert sup.state is State.RUNNING


def test_active_behaviour_stops(config):
    sup = running(config)
    d = sup.step(Observation(t=0.005, active=True))
    assert d.state is State.STOPPING and d.reason is Reason.ACTIVE_BEHAVIOUR


def test_safe_is_latched_until_an_explicit_reset_with_the_cause_gone(config):
    sup = running(config)
    sup.step(Observation(t=0.005, amp_fault=True))
    for i in range(10):
        assert sup.step(Observation(t=0.01 + i * 0.005)).state is State.SAFE
    assert sup.reset(0.1, cause_gone=False).state is State.SAFE
    d = sup.reset(0.2, cause_gone=True)
    assert d.state is State.BRINGUP and d.reason is Reason.RESET


@pytest.mark.parametrize("category", [0, 1])
def test_an_operator_stop_takes_the_configured_category(config, category):
    import dataclasses

    cfg = dataclasses.replace(config, supervisor=dataclasses.replace(config.supervisor,
                                                                     user_stop_category=category))
    sup = running(cfg)
    d = sup.trip(0.5, Reason.USER_STOP, "stop requested")
    assert d.stop_category == category and d.reason is Reason.USER_STOP
    if category == 0:
        assert d.state is State.SAFE and not d.torque_enabled
    else:  # controlled: damping only, then torque off after category1_duration
        assert d.state is State.STOPPING and d.torque_enabled and d.dissipative_stop
        t_end = 0.5 + cfg.supervisor.category1_duration
        assert sup.step(Observation(t=t_end - 0.01)).state is State.STOPPING
        assert sup.step(Observation(t=t_end)).state is State.SAFE


def test_every_fault_reason_has_a_stop_category():
    for reason in Reason:
        if reason.value >= 10:
            assert reason in STOP_CATEGORY, reason
