"""The supervisor's state machine and watchdog verdicts, on their own (pure, no bus)."""

from __future__ import annotations

import pytest

from sea_hil.config.laws import LAWS
from sea_hil.config.loading import load_config
from sea_hil.safety.supervisor import STOP_CATEGORY, Observation, Reason, State, Supervisor

HEARTBEAT = 0.1

#: the paper's law (eqs. 16-19): the shipped default is release-aware
PAPER_LAW = LAWS["on"]


@pytest.fixture()
def config():
    return load_config(overrides=PAPER_LAW)  # the paper's law: these tests are of its supervisor rules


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
    # the end of a run is a controlled stop: the spring is unloaded first (category 1) ...
    assert d.state is State.STOPPING and d.torque_enabled and d.dissipative_stop and d.stop_category == 1
    d = sup.step(Observation(t=1.005, unloaded=False))
    assert d.state is State.STOPPING and not d.changed
    # ... then torque off as soon as the controller says the load is at rest and unloaded
    d = sup.step(Observation(t=1.010, unloaded=True))
    assert d.state is State.SAFE and not d.torque_enabled and d.reason is Reason.END_OF_RUN and d.changed
    assert "controlled stop complete after 0.010 s" in d.text
    assert [s for _, s, _, _ in sup.transitions] == [State.BRINGUP, State.RUNNING, State.STOPPING, State.SAFE]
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


#: observations every limit check must judge a violation: far more delivered than available,
#: and a power excess far beyond the budget
VIOLATING = {"delivered": 9.0, "available": 0.1, "power_excess": 1.0}


@pytest.mark.parametrize(("overrides", "stops"), [
    (["controller.safety.modulation=off"], False),
    (["controller.safety.modulation=off", "supervisor.limit_action=stop"], False),
    # Table I's strictly dissipative cell (E_max = P_max = 0): no limit to judge against
    (["controller.safety.energy_max=0", "controller.safety.power_max=0", "supervisor.limit_action=stop"],
     False),
    (["supervisor.limit_action=stop"], True),  # the same observations with modulation on do stop
])
def test_energy_watchdog_is_off_without_modulation(config, overrides, stops):
    sup = running(config, overrides)
    t = 0.0
    for _ in range(400):
        t += config.rig.period
        d = sup.step(Observation(t=t, E_p=0.7, P_act=3.3, **VIOLATING))
        if stops:
            assert d.state is State.STOPPING and d.reason in (Reason.ENERGY_LIMIT, Reason.POWER_LIMIT)
            return
        assert not d.notice and d.state is State.RUNNING
    assert sup.state is State.RUNNING and not stops


def test_the_papers_law_logs_an_energy_violation_each_time_it_begins(config):
    sup = running(config)  # limit_action auto, modulation on: log
    notices = []
    for i in range(12):
        bad = 3 <= i < 6 or 9 <= i < 11
        d = sup.step(Observation(t=0.005 * (i + 1), delivered=1.0 if bad else 0.0, available=0.1))
        assert d.state is State.RUNNING
        notices += [d.notice] if d.notice else []
    assert len(notices) == 2 and all(n.startswith("ENERGY_LIMIT (limit_action log") for n in notices)


def test_limit_checks_trip_only_beyond_their_allowance(config):
    # "more than": exactly the allowance is still fine
    sup = running(config, STOP)
    margin, tol = config.supervisor.energy_margin, config.controller.monitor.tolerance
    budget = margin * config.controller.safety.power_max * config.supervisor.power_excess_window
    at = Observation(t=0.005, delivered=0.2 * (1.0 + margin) + tol, available=0.2, power_excess=budget)
    assert sup.step(at).state is State.RUNNING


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


#: The category of every stop (README, "Safety notes"): torque off at once when the rig's state
#: or the link to it cannot be trusted; a controlled stop when the control itself misbehaves.
CATEGORY_0 = {Reason.FEEDBACK_LOST, Reason.ENCODER_ERROR, Reason.IMPLAUSIBLE_ENCODER_STEP,
              Reason.IMPLAUSIBLE_TORQUE, Reason.MOMENTUM_MISMATCH, Reason.HEARTBEAT_LOST,
              Reason.NODE_STATE, Reason.DUPLICATE_NODE,
              Reason.AMPLIFIER_FAULT, Reason.AMPLIFIER_REJECTED_COMMANDS, Reason.AMPLIFIER_NOT_ENABLED,
              Reason.EMERGENCY, Reason.BUS_ERROR, Reason.STALL, Reason.EXCEPTION}
CATEGORY_1 = {Reason.LOOP_OVERRUN, Reason.HOST_TIMING, Reason.ENERGY_LIMIT, Reason.POWER_LIMIT,
              Reason.ACTIVE_BEHAVIOUR}


def test_every_fault_reason_has_a_stop_category():
    faults = {r for r in Reason if r.value >= 10}
    assert faults == CATEGORY_0 | CATEGORY_1
    assert all(STOP_CATEGORY[r] == 0 for r in CATEGORY_0)
    assert all(STOP_CATEGORY[r] == 1 for r in CATEGORY_1)


@pytest.mark.parametrize("reason", sorted(CATEGORY_0 | CATEGORY_1))
def test_each_stop_reason_takes_its_category(config, reason):
    sup = running(config)
    d = sup.trip(0.5, reason, "stop")
    assert d.changed and d.reason is reason and d.text == "stop"
    seen = (d.state, d.stop_category, d.torque_enabled, d.dissipative_stop)
    if reason in CATEGORY_0:
        assert seen == (State.SAFE, 0, False, False)
    else:
        assert seen == (State.STOPPING, 1, True, True)


def test_a_stop_for_a_reason_without_a_category_is_torque_off_at_once(config):
    sup = running(config)  # fail safe: an unlisted reason is not a controlled stop
    d = sup.trip(0.5, Reason.BRINGUP_STARTED, "odd")
    assert (d.state, d.stop_category, d.torque_enabled) == (State.SAFE, 0, False)


def test_a_fresh_supervisor_has_no_reason_and_no_state(config):
    sup = Supervisor(config, HEARTBEAT)
    assert (sup.state, sup.reason, sup.text, sup.stop_category, sup.transitions) == (
        State.INIT, Reason.NONE, "", None, [])
    d = sup.step(Observation(t=0.0, amp_fault=True))  # no watchdog before running
    assert d.state is State.INIT and not d.changed and not d.torque_enabled
    d = sup.start_bringup(0.0)
    assert d.changed and d.state is State.BRINGUP and not d.torque_enabled


def test_no_watchdog_judges_during_bring_up(config):
    # bring-up has its own checks with named errors; the run's watchdogs start when it is complete
    sup = Supervisor(config, HEARTBEAT)
    sup.start_bringup(0.0)
    for obs in (Observation(t=0.005, amp_fault=True), Observation(t=0.01, feedback_ok=False),
                Observation(t=0.015, tau=10.0)):
        d = sup.step(obs)
        assert d.state is State.BRINGUP and not d.changed
    d = sup.bringup_complete(0.02)
    assert d.changed and d.state is State.RUNNING and d.torque_enabled and not d.dissipative_stop


def test_safe_keeps_its_first_reason(config):
    sup = running(config)
    sup.trip(0.5, Reason.HEARTBEAT_LOST, "first")
    for reason in (Reason.AMPLIFIER_FAULT, Reason.LOOP_OVERRUN, Reason.END_OF_RUN):
        d = sup.trip(0.6, reason, "later")
        assert (d.state, d.reason, d.text, d.changed) == (State.SAFE, Reason.HEARTBEAT_LOST, "first", False)
    assert sup.torque_off_now(0.7, "now").changed is False
    assert sup.state is State.SAFE and sup.text == "first"


def test_a_category_1_request_during_a_stop_is_ignored(config):
    sup = running(config)
    dur = config.supervisor.category1_duration
    sup.trip(1.0, Reason.LOOP_OVERRUN, "overruns")
    d = sup.trip(1.2, Reason.POWER_LIMIT, "power")
    assert (d.state, d.reason, d.text, d.stop_category, d.changed) == (
        State.STOPPING, Reason.LOOP_OVERRUN, "overruns", 1, False)
    # the stop keeps the first request's timing: torque off category1_duration after it
    d = sup.step(Observation(t=1.0 + 0.5 * dur))
    assert d.state is State.STOPPING and not d.changed and d.dissipative_stop
    d = sup.step(Observation(t=1.0 + dur))
    assert d.state is State.SAFE and d.changed and d.reason is Reason.LOOP_OVERRUN
    assert d.stop_category == 1 and "controlled stop ended after category1_duration" in d.text
    assert not sup.step(Observation(t=1.0 + dur + 0.005)).changed


def test_a_category_1_request_outside_running_turns_torque_off_at_once(config):
    # a controlled stop needs a running control loop; without one torque goes off
    sup = Supervisor(config, HEARTBEAT)
    sup.start_bringup(0.0)
    d = sup.trip(0.1, Reason.LOOP_OVERRUN, "overruns")
    assert (d.state, d.stop_category, d.torque_enabled) == (State.SAFE, 1, False)


def test_torque_off_now_ends_a_controlled_stop_only(config):
    sup = running(config)
    d = sup.torque_off_now(0.1, "hurry")  # nothing in progress: no change
    assert d.state is State.RUNNING and not d.changed
    sup.trip(0.2, Reason.ACTIVE_BEHAVIOUR, "active")
    d = sup.torque_off_now(0.3, "hurry")
    assert (d.state, d.reason, d.stop_category, d.changed, d.torque_enabled) == (
        State.SAFE, Reason.ACTIVE_BEHAVIOUR, 1, True, False)
    assert d.text == "active; hurry"
    assert sup.transitions[-1] == (0.3, State.SAFE, Reason.ACTIVE_BEHAVIOUR, "active; hurry")


def test_reset_clears_the_stop_and_a_new_bring_up_starts_fresh(config):
    sup = running(config)
    sup.trip(0.5, Reason.LOOP_OVERRUN, "overruns")
    sup.torque_off_now(0.6, "hurry")
    d = sup.reset(1.0, cause_gone=True)
    assert d.changed and d.stop_category is None and d.state is State.BRINGUP
    assert d.text == "reset after LOOP_OVERRUN" and not d.torque_enabled
    assert not sup.reset(1.1, cause_gone=True).changed  # only from SAFE


def test_a_restart_forgets_the_samples_before_the_stop(config):
    # after a stop, reset and bring-up the first samples start new histories: the flywheel and the
    # load may have moved while torque was off (no encoder step, no momentum imbalance)
    sup = running(config)
    h = config.rig.period
    t = 0.0
    for _ in range(30):
        t += h
        assert sup.step(Observation(t=t)).state is State.RUNNING
    sup.trip(t, Reason.AMPLIFIER_FAULT, "fault")
    sup.reset(t + 0.5, cause_gone=True)
    sup.bringup_complete(t + 0.6)
    t += 1.0
    v = 30.0  # rad/s, coasting: no torque, constant speed
    for n in range(40):
        theta = 2.0 + v * n * h
        d = sup.step(Observation(t=t + n * h, q=theta, theta=theta))
        assert d.state is State.RUNNING, d.text


def test_a_missed_sample_restarts_the_momentum_window(config):
    # what happened in a gap is not judged: the flywheel may have been accelerated by the command
    # of the bridged period, which no sample shows; the window starts again after the gap
    sup = running(config)
    h = config.rig.period
    for n in range(1, 20):
        assert sup.step(Observation(t=n * h)).state is State.RUNNING  # at rest
    t = 20 * h
    assert sup.step(Observation(t=t, feedback_ok=False)).state is State.RUNNING
    v = 30.0
    for n in range(1, 40):
        theta = v * n * h
        d = sup.step(Observation(t=t + n * h, q=theta, theta=theta))
        assert d.state is State.RUNNING, d.text


def test_a_stuck_motor_encoder_under_torque_is_a_momentum_mismatch(config):
    # eq. (3): a net torque of 0.3 Nm must move the flywheel; an encoder that shows no motion is wrong
    sup = running(config)
    h = config.rig.period
    for n in range(1, 40):
        d = sup.step(Observation(t=n * h, tau_m_applied=0.3))
        if d.state is not State.RUNNING:
            break
    assert (d.state, d.reason, d.stop_category) == (State.SAFE, Reason.MOMENTUM_MISMATCH, 0)
    assert "momentum" in d.text
    window = round(config.supervisor.model_check_window / h)
    assert n <= window + 2, "judged as soon as the window is full"


def test_the_momentum_balance_holds_for_a_flywheel_accelerated_by_its_torque(config):
    sup = running(config)
    h, B = config.rig.period, config.rig.plant.motor_inertia
    u = 0.05  # Nm: theta = u t^2 / (2 B), sampled at t = n h; the mean torque over each period is u
    for n in range(1, 60):
        t = n * h
        d = sup.step(Observation(t=t, theta=u * t * t / (2 * B), tau_m_applied=u))
        assert d.state is State.RUNNING, d.text


@pytest.mark.parametrize("tau", [-3.01, 3.01, -5.0])
def test_implausible_torque_is_judged_on_its_magnitude(config, tau):
    sup = running(config)
    d = sup.step(Observation(t=0.005, tau=tau))
    assert (d.state, d.reason, d.stop_category) == (State.SAFE, Reason.IMPLAUSIBLE_TORQUE, 0)


@pytest.mark.parametrize("tau", [-3.0, 3.0, -2.9])
def test_torque_up_to_max_torque_is_plausible(config, tau):
    assert config.supervisor.max_torque == 3.0
    sup = running(config)
    assert sup.step(Observation(t=0.005, tau=tau)).state is State.RUNNING


def test_heartbeat_of_exactly_the_timeout_is_not_lost(config):
    sup = running(config)
    assert sup.step(Observation(t=0.005, heartbeat_age=sup.heartbeat_timeout)).state is State.RUNNING


@pytest.mark.parametrize("which", ["q", "theta"])
@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_encoder_steps_are_judged_both_ways_and_at_most_the_physical_limit(config, which, direction):
    sup = running(config)
    dt = config.rig.period
    limit = config.supervisor.max_velocity * dt
    start = {"q": 1.0, "theta": 1.0}
    assert sup.step(Observation(t=dt, **start)).state is State.RUNNING
    assert sup.step(Observation(t=2 * dt, **start)).state is State.RUNNING  # away from zero, at rest
    moved = {**start, which: start[which] + direction * limit}  # exactly the limit: possible
    assert sup.step(Observation(t=3 * dt, **moved)).state is State.RUNNING
    jumped = {**moved, which: moved[which] + direction * 1.01 * limit}
    d = sup.step(Observation(t=4 * dt, **jumped))
    assert (d.state, d.reason) == (State.SAFE, Reason.IMPLAUSIBLE_ENCODER_STEP)
    assert ("load encoder" if which == "q" else "motor encoder") in d.text


def test_the_stop_names_the_encoder_that_jumped(config):
    # the load encoder moved exactly its limit (possible), the motor encoder beyond: the motor's
    sup = running(config)
    dt = config.rig.period
    limit = config.supervisor.max_velocity * dt
    sup.step(Observation(t=dt))
    d = sup.step(Observation(t=2 * dt, q=limit, theta=1.5 * limit))
    assert d.reason is Reason.IMPLAUSIBLE_ENCODER_STEP and "motor encoder" in d.text


def test_a_failed_bring_up_is_safe_without_a_stop_category(config):
    sup = Supervisor(config, HEARTBEAT)
    sup.start_bringup(0.0)
    d = sup.bringup_failed(0.5, "amplifier did not answer Configure")
    assert (d.state, d.reason, d.text, d.stop_category, d.changed, d.torque_enabled) == (
        State.SAFE, Reason.BRINGUP_FAILED, "amplifier did not answer Configure", None, True, False)
    sup = running(config)
    sup.trip(0.1, Reason.LOOP_OVERRUN, "overruns")
    sup.torque_off_now(0.2, "now")
    sup.start_bringup(0.3)  # a new bring-up straight after an earlier stop (Driver.bring_up again)
    assert sup.bringup_failed(0.4, "again").stop_category is None


def test_a_second_node_with_a_rig_nodes_frame_id_is_a_category_0_stop(config):
    d = running(config).step(Observation(t=0.005, duplicate_node="two EncoderFeedback per Sync"))
    assert (d.state, d.reason, d.stop_category, d.text) == (
        State.SAFE, Reason.DUPLICATE_NODE, 0, "two EncoderFeedback per Sync")


def test_error_frames_are_counted_over_a_sliding_window(config):
    # at most max_error_frames within any error_frame_window; older ones drop out of it
    limit, window = config.supervisor.max_error_frames, config.supervisor.error_frame_window
    sup = running(config)
    assert sup.step(Observation(t=0.0, error_frames=limit)).state is State.RUNNING  # exactly the limit
    assert sup.step(Observation(t=0.5 * window)).state is State.RUNNING
    assert sup.step(Observation(t=window, error_frames=1)).state is State.RUNNING  # the first ones left
    d = sup.step(Observation(t=1.5 * window, error_frames=limit))
    assert (d.state, d.reason, d.stop_category) == (State.SAFE, Reason.BUS_ERROR, 0)
    assert f"{limit + 1} CAN error frames within {window:g} s" in d.text


def test_error_frames_just_within_the_window_count(config):
    limit, window = config.supervisor.max_error_frames, config.supervisor.error_frame_window
    sup = running(config)
    sup.step(Observation(t=0.0, error_frames=limit))
    d = sup.step(Observation(t=0.999 * window, error_frames=1))
    assert d.reason is Reason.BUS_ERROR


def test_a_restart_forgets_missed_amp_status_and_error_frames(config):
    n, limit = config.supervisor.max_missed_samples, config.supervisor.max_error_frames
    sup = running(config)
    for k in range(n):
        sup.step(Observation(t=k * 0.005, amp_status_ok=False))
    sup.trip(0.1, Reason.AMPLIFIER_FAULT, "fault")
    sup.reset(0.2, cause_gone=True)
    sup.bringup_complete(0.3)
    for k in range(n):  # a fresh count: max_missed_samples are bridged again
        assert sup.step(Observation(t=0.3 + k * 0.005, amp_status_ok=False)).state is State.RUNNING
    fresh = running(config)
    assert fresh.step(Observation(t=0.0, error_frames=limit)).state is State.RUNNING


def test_the_encoder_step_allowance_counts_bridged_periods_after_a_late_sample(config):
    # the previous sample came 4 ms late, one sample is missing: two periods have passed since the
    # previous Sync was due, although the measured interval since that late sample is only 6 ms
    sup = running(config)
    h = config.rig.period
    v = config.supervisor.max_velocity
    sup.step(Observation(t=0.0))
    sup.step(Observation(t=h + 0.004))
    sup.step(Observation(t=2 * h, feedback_ok=False))
    d = sup.step(Observation(t=3 * h, q=0.9 * v * 2 * h))
    assert d.state is State.RUNNING, d.text


def test_the_end_of_the_run_during_a_controlled_stop_keeps_the_stops_reason(config):
    # The run's duration can end while a category-1 stop runs its damping phase: torque off at
    # once, and the run still reports the stop (a safety stop, not a normal end).
    sup = running(config)
    d = sup.trip(1.0, Reason.LOOP_OVERRUN, "5 consecutive loop overruns")
    assert d.state is State.STOPPING and d.stop_category == 1
    d = sup.trip(1.2, Reason.END_OF_RUN, "end of run")
    assert d.state is State.SAFE and not d.torque_enabled
    assert d.reason is Reason.LOOP_OVERRUN and d.stop_category == 1 and "end of run" in d.text


# ------------------------------------------------------------- host timing against the verified range


def test_a_latency_beyond_the_verified_range_is_a_controlled_stop_naming_both_figures(config):
    sup = running(config)
    h, verified, n = config.rig.period, config.rig.bus.command_latency, config.supervisor.host_timing_cycles
    inside = dict(latency=verified, interval=h)  # the edge of the range is inside it
    for i in range(20):
        assert sup.step(Observation(t=(i + 1) * h, **inside)).state is State.RUNNING
    late = dict(latency=verified * 1.6, interval=h)
    for i in range(n - 1):
        assert sup.step(Observation(t=(21 + i) * h, **late)).state is State.RUNNING
    d = sup.step(Observation(t=(21 + n) * h, **late))
    assert d.state is State.STOPPING and d.reason is Reason.HOST_TIMING and d.stop_category == 1
    assert f"{verified * 1.6e3:.2f} ms" in d.text and f"{verified * 1e3:.2f} ms" in d.text


def test_a_late_sample_counts_its_lateness_and_isolated_ones_do_not_stop_the_run(config):
    sup = running(config)
    h, verified, n = config.rig.period, config.rig.bus.command_latency, config.supervisor.host_timing_cycles
    t = 0.0
    # one late sample in every 2n cycles (each 1 ms late): fewer than n of any 2n, the run goes on
    for i in range(10 * n):
        interval = h + (1e-3 if i % (2 * n) == 0 else 0.0)
        t += interval
        assert sup.step(Observation(t=t, latency=0.0, interval=interval)).state is State.RUNNING
    # samples late by more than the verified latency, n in a row: the stop
    for _ in range(n):
        t += h + 2 * verified
        d = sup.step(Observation(t=t, latency=0.0, interval=h + 2 * verified))
    assert d.reason is Reason.HOST_TIMING and "late" in d.text


def test_a_stop_while_the_timing_was_out_of_range_says_so_next_to_its_own_reason(config):
    sup = running(config)
    h, verified = config.rig.period, config.rig.bus.command_latency
    sup.step(Observation(t=h, latency=3 * verified, interval=h))
    d = sup.step(Observation(t=2 * h, feedback_ok=True, encoder_error=True))
    assert d.reason is Reason.ENCODER_ERROR and d.state is State.SAFE
    assert "host timing out of range for 1 cycle(s) in the second before this stop" in d.text
    # long after: nothing to say
    sup2 = running(config)
    sup2.step(Observation(t=h, latency=3 * verified, interval=h))
    d = sup2.step(Observation(t=2.0, encoder_error=True))
    assert "host timing" not in d.text
