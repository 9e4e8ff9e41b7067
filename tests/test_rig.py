"""Virtual rig firmware on a python-can virtual bus, lockstep (simulated) time only."""

from __future__ import annotations

import itertools
import math

import can
import pytest
from conftest import feedback_echoes

from sea_hil.config.loading import load_config, load_scenario, scenario_from_mapping
from sea_hil.control.controller import resolve_held
from sea_hil.protocol.codec import Codec, Endpoint
from sea_hil.protocol.frames import (
    Ack,
    AckResult,
    AmpCommand,
    AmpFault,
    AmpState,
    AmpStatus,
    Configure,
    Emergency,
    EncoderFeedback,
    ErrorCode,
    FaultReset,
    Heartbeat,
    Node,
    NodeState,
    Received,
    Rejected,
    RejectReason,
    Sync,
)
from sea_hil.protocol.units import EncoderScale
from sea_hil.rig.virtual_rig import VirtualRig
from sea_hil.rig.world import World

_channels = itertools.count()


class Host:
    """A minimal lockstep host: simulated clock, Sync / AmpCommand / heartbeat, frame capture."""

    def __init__(self, scenario="free-release", faults=(), lockstep=True, config=None, **scenario_over):
        self.config = config or load_config()
        self.codec = Codec(self.config.rig.bus.axis)
        ch = f"test-rig-{next(_channels)}"
        self.bus = can.Bus(interface="virtual", channel=ch)
        self.rig_bus = can.Bus(interface="virtual", channel=ch)
        if isinstance(scenario, str):
            sc = resolve_held(load_scenario(scenario), self.config)
            w = World(sc.config)
            if faults or scenario_over:
                init = w.initial_state(self.config.rig)
                data = {"duration": sc.duration, "initial_state": {"q": init.q, "theta": init.theta},
                        "faults": list(faults), **scenario_over}
                sc = scenario_from_mapping(scenario, data)
                w = World(sc.config)
        else:
            sc = scenario
        self.events: list[tuple[float, str, str]] = []
        self.truths = []
        self.t = 0.0
        self.rig = VirtualRig(self.rig_bus, self.config, sc, clock=lambda: self.t,
                              on_truth=self.truths.append, on_event=lambda *e: self.events.append(e))
        self.ep = Endpoint(self.codec)
        self.cycle = 0
        self.dt = self.config.rig.period
        self.frames: list[can.Message] = []
        self.last_hb = -1.0
        self.heartbeat = True

    def close(self):
        self.bus.shutdown()
        self.rig_bus.shutdown()

    def send(self, payload):
        self.bus.send(self.ep.make(payload, self.t))
        self.rig.pump()

    def send_raw(self, msg):
        self.bus.send(msg)
        self.rig.pump()

    def collect(self):
        out = []
        while (m := self.bus.recv(timeout=0)) is not None:
            self.frames.append(m)
            out.append(m)
        return out

    def decoded(self, msgs, check_counter=False):
        dec = self.ep.receive if check_counter else self.codec.decode
        return [dec(m) for m in msgs]

    def cycle_once(self, current=None, enable=True):
        """One control cycle at time t: Sync, collect feedback, optional AmpCommand; t += dt."""
        if self.heartbeat and self.t - self.last_hb >= 0.1 - 1e-9:
            self.send(Heartbeat(Node.HOST, NodeState.OPERATIONAL, *self.codec.version, self.t))
            self.last_hb = self.t
        self.send(Sync(self.cycle))
        fb = self.collect()
        if current is not None:
            self.send(AmpCommand(current=current, enable=enable, sync_echo=self.cycle & 0xFF))
            fb += self.collect()
        self.cycle += 1
        self.t = round(self.t + self.dt, 12)
        return self.decoded(fb)

    def payloads(self, results, kind):
        return [r.payload for r in results if isinstance(r, Received) and isinstance(r.payload, kind)]


@pytest.fixture
def host():
    h = Host()
    yield h
    h.close()


def make_host(*args, **kw):
    return Host(*args, **kw)


def status_of(results) -> AmpStatus:
    (s,) = [r.payload for r in results if isinstance(r, Received) and isinstance(r.payload, AmpStatus)]
    return s


def test_answers_sync_with_quantised_positions_and_status(host):
    host.cycle = 250  # SyncEcho wraps mod 256
    scale = EncoderScale.from_rig(host.config.rig)
    modulo = host.codec.counts_modulo
    for _ in range(12):
        res = host.cycle_once()
        (fb,) = host.payloads(res, EncoderFeedback)
        assert fb.sync_echo == (host.cycle - 1) % 256
        tr = host.rig.truth
        assert fb.motor_counts == math.floor(tr.theta / scale.rad_per_motor_count) % modulo
        assert fb.load_counts == math.floor(tr.q / scale.rad_per_load_count) % modulo
        st = status_of(res)
        assert st.state is AmpState.DISABLED and st.faults == AmpFault.NONE
        assert st.sync_echo == fb.sync_echo
    # the plant advanced one period per Sync: truth time = (n - 1) dt
    assert host.truths[-1].t == pytest.approx(11 * host.dt)
    assert len(host.truths) == 12


def test_invalid_sync_is_ignored(host):
    host.cycle_once()
    t0 = host.rig.t
    bad = host.ep.make(Sync(1), 0.0)
    bad.data[0] ^= 0x01
    host.send_raw(bad)
    assert [m for m in host.collect() if m.arbitration_id != host.codec.frame_id("HeartbeatEncoder")
            and m.arbitration_id != host.codec.frame_id("HeartbeatAmplifier")] == []
    assert host.rig.t == t0


def _closed_loop_frames(name):
    h = make_host(name)
    try:
        scale = EncoderScale.from_rig(h.config.rig)
        cur = 0.0
        for _ in range(400):
            res = h.cycle_once(current=cur)
            (fb,) = h.payloads(res, EncoderFeedback)
            q = scale.q(fb.load_counts if fb.load_counts < h.codec.counts_modulo // 2
                        else fb.load_counts - h.codec.counts_modulo)
            cur = -2.0 * q  # a crude P law, enough to exercise the current path
        return [(m.arbitration_id, bytes(m.data)) for m in h.frames], h.rig.state
    finally:
        h.close()


def test_lockstep_runs_are_bit_identical():
    a, sa = _closed_loop_frames("paper-pull-release")
    b, sb = _closed_loop_frames("paper-pull-release")
    assert len(a) >= 800  # 400 x (EncoderFeedback + AmpStatus) + heartbeats
    assert a == b and sa == sb


def _enable(h, n=5, current=0.5):
    for _ in range(n):
        h.cycle_once(current=current)
    assert h.rig.amp_state is AmpState.ENABLED


def test_command_watchdog_cuts_current_latches_and_resets_only_when_commands_return(host):
    timeout = host.config.rig.amplifier.command_timeout
    _enable(host)
    t_last = host.t - host.dt  # time of the last command
    assert host.rig.state.current != 0.0
    tripped_at = None
    emergencies = []
    for _ in range(10):
        res = host.cycle_once()  # Syncs continue, commands stop
        st = status_of(res)
        emergencies += host.payloads(res, Emergency)
        if st.current == 0.0 and tripped_at is None:
            tripped_at = host.t - host.dt
            assert st.state is AmpState.FAULT and st.faults & AmpFault.COMMAND_TIMEOUT
    assert tripped_at is not None and tripped_at - t_last <= timeout + host.dt + 1e-9
    assert host.rig.state.current == 0.0
    assert [(e.error_code, e.active) for e in emergencies] == [(ErrorCode.COMMAND_TIMEOUT, True)]
    # reset while commands are still absent: refused
    host.send(FaultReset())
    (ack,) = host.payloads(host.decoded(host.collect()), Ack)
    assert ack.result is AckResult.CAUSE_ACTIVE and host.rig.amp_state is AmpState.FAULT
    # valid commands again: ignored while FAULT (current stays 0) but they remove the cause
    for _ in range(2):
        assert status_of(host.cycle_once(current=0.5)).current == 0.0
    host.send(FaultReset())
    res = host.decoded(host.collect())
    (ack,) = host.payloads(res, Ack)
    assert ack.result is AckResult.ACCEPTED
    (em,) = host.payloads(res, Emergency)
    assert em.error_code is ErrorCode.COMMAND_TIMEOUT and not em.active and em.faults == AmpFault.NONE
    host.cycle_once(current=0.5)  # this cycle's status was sent before its command
    st = status_of(host.cycle_once(current=0.5))
    assert st.state is AmpState.ENABLED and st.current != 0.0


def test_corrupt_and_stale_commands_are_rejected_counted_and_do_not_feed_the_watchdog(host):
    _enable(host, current=0.3)
    timeout = host.config.rig.amplifier.command_timeout
    n_bad = 0
    t_good = host.t - host.dt
    last_good = None
    for i in range(12):
        host.send(Sync(host.cycle))
        res = host.decoded(host.collect())
        st = status_of(res)
        assert st.rejected_commands == n_bad
        if i % 2:
            msg = host.ep.make(AmpCommand(current=1.0, enable=True))
            msg.data[0] ^= 0xFF  # corrupt CRC
            last_good = msg
        else:
            # stale: repeat the last counter (resend an identical, previously valid frame)
            msg = last_good if last_good is not None else host.ep.make(AmpCommand(current=1.0, enable=True))
            if last_good is None:
                msg.data[0] ^= 0xFF
        host.send_raw(msg)
        n_bad += 1
        host.cycle += 1
        host.t = round(host.t + host.dt, 12)
        if st.state is AmpState.FAULT:
            break
    assert host.rig.faults & AmpFault.COMMAND_TIMEOUT
    assert host.rig.setpoint == 0.0 and host.rig.state.current == 0.0
    assert host.rig.rejected_commands == n_bad
    assert host.t - t_good <= timeout + 3 * host.dt


def test_repeated_counter_command_is_rejected(host):
    _enable(host, current=0.3)
    host.send(Sync(host.cycle))
    host.collect()
    echo = host.cycle & 0xFF
    good = host.ep.make(AmpCommand(current=0.7, enable=True, sync_echo=echo))
    host.send_raw(good)
    assert host.rig.setpoint == pytest.approx(0.7)
    host.send(Sync(host.cycle + 1))  # a new cycle, so only the counter makes the repeat stale
    host.collect()
    again = host.codec.encode(AmpCommand(current=1.5, enable=True, sync_echo=(echo + 1) & 0xFF),
                              host.ep.counters._next["AmpCommand"] - 1)
    host.send_raw(again)
    assert host.rig.setpoint == pytest.approx(0.7)
    assert host.rig.rejected_commands == 1


def test_configure_only_when_disabled_and_sets_the_watchdog(host):
    host.cycle_once()
    host.send(Configure(command_timeout=0.05, current_limit=2.0, host_heartbeat_timeout=0.5))
    (ack,) = host.payloads(host.decoded(host.collect()), Ack)
    assert ack.result is AckResult.ACCEPTED
    host.send(Configure(command_timeout=0.05, current_limit=20.0, host_heartbeat_timeout=0.5))
    (ack,) = host.payloads(host.decoded(host.collect()), Ack)
    assert ack.result is AckResult.OUT_OF_RANGE
    _enable(host, current=8.0)
    assert host.rig.state.current == pytest.approx(2.0, abs=1e-6)  # configured limit clamps
    host.send(Configure(command_timeout=0.02, current_limit=2.0, host_heartbeat_timeout=0.5))
    (ack,) = host.payloads(host.decoded(host.collect()), Ack)
    assert ack.result is AckResult.WRONG_STATE
    t_last = host.t - host.dt
    while host.rig.amp_state is not AmpState.FAULT:
        host.cycle_once()
    assert 0.05 < host.t - host.dt - t_last <= 0.05 + host.dt + 1e-9


def test_bad_crc_configure_gets_bad_e2e_ack(host):
    msg = host.ep.make(Configure(command_timeout=0.05, current_limit=2.0, host_heartbeat_timeout=0.5))
    msg.data[0] ^= 0x55
    host.send_raw(msg)
    (ack,) = host.payloads(host.decoded(host.collect()), Ack)
    assert ack.result is AckResult.BAD_E2E
    assert host.rig.command_timeout == host.config.rig.amplifier.command_timeout


def test_heartbeats_at_dbc_cycle_time_and_node_states(host):
    period = host.codec.cycle_time("HeartbeatEncoder")
    for _ in range(round(1.0 / host.dt)):
        host.cycle_once()
    hbs = [r for r in host.decoded(host.frames)
           if isinstance(r, Received) and isinstance(r.payload, Heartbeat)]
    for node in (Node.ENCODER, Node.AMPLIFIER):
        mine = [r for r in hbs if r.payload.node is node]
        assert len(mine) == round(1.0 / period)  # t = 0, 0.1, ..., 0.9
        assert mine[0].payload.state is NodeState.BOOT
        assert mine[2].payload.uptime == pytest.approx(2 * period)
    assert [r.payload.state for r in hbs if r.payload.node is Node.ENCODER][-1] is NodeState.OPERATIONAL
    assert [r.payload.state for r in hbs if r.payload.node is Node.AMPLIFIER][-1] is NodeState.PREOP


def test_host_heartbeat_loss_latches(host):
    timeout = host.config.rig.amplifier.host_heartbeat_timeout
    _enable(host)
    host.heartbeat = False
    t_hb = host.last_hb
    while not host.rig.faults & AmpFault.HOST_HEARTBEAT_LOST:
        host.cycle_once(current=0.5)
        assert host.t < 2.0
    assert host.t - host.dt - t_hb <= timeout + host.dt + 1e-9
    host.send(FaultReset())
    (ack,) = host.payloads(host.decoded(host.collect()), Ack)
    assert ack.result is AckResult.CAUSE_ACTIVE
    host.heartbeat = True
    host.cycle_once(current=0.5)
    host.send(FaultReset())
    (ack,) = host.payloads(host.decoded(host.collect()), Ack)
    assert ack.result is AckResult.ACCEPTED


# ------------------------------------------------------------------ fault injection


def _run(h, seconds, current=None):
    out = []
    for _ in range(round(seconds / h.dt)):
        out.append((h.t, h.cycle_once(current=current)))
    return out


def _by_name(h, res, name):
    return [r for r in res if h.codec.frame_id(name) == r.frame_id]


def test_drop_burst_and_probability():
    h = make_host("free-release", faults=[
        {"kind": "drop", "node": "encoder", "at": 0.5, "duration": 0.5},
        {"kind": "drop", "node": "amplifier", "at": 1.0, "duration": 1.0, "probability": 0.5, "seed": 4},
    ])
    try:
        rows = _run(h, 2.5)
        enc = [(t, len(_by_name(h, r, "EncoderFeedback"))) for t, r in rows]
        assert all(n == 0 for t, n in enc if 0.5 <= t < 1.0)
        assert all(n == 1 for t, n in enc if t < 0.5 or t >= 1.0)
        amp = [len(_by_name(h, r, "AmpStatus")) for t, r in rows if 1.0 <= t < 2.0]
        assert 0.35 < 1 - sum(amp) / len(amp) < 0.65
        assert any("inject: drop encoder" in e[2] for e in h.events)
    finally:
        h.close()


def test_delay_holds_frames_until_the_clock_passes():
    h = make_host("free-release", faults=[{"kind": "delay", "node": "encoder", "at": 0.1, "duration": 0.2,
                                           "delay": 0.012}])
    try:
        rows = _run(h, 0.5)
        lags = []
        for t, res in rows:
            cycle = round(t / h.dt)
            for r in _by_name(h, res, "EncoderFeedback"):
                lags.append((cycle - r.payload.sync_echo) % 256)
        assert 0 in lags and max(lags) == math.ceil(0.012 / h.dt)  # released on the first cycle after
    finally:
        h.close()


def test_corrupt_crc_and_freeze_counter():
    h = make_host("free-release", faults=[
        {"kind": "corrupt_crc", "node": "encoder", "at": 0.1, "duration": 0.1},
        {"kind": "freeze_counter", "node": "amplifier", "at": 0.3, "duration": 0.1},
    ])
    try:
        verdicts = []
        for _ in range(round(0.5 / h.dt)):
            t = h.t
            h.send(Sync(h.cycle))
            for m in h.collect():
                name = h.codec.message(m.arbitration_id).name
                # CRC check alone for the feedback; with the alive counter for the status
                r = h.ep.receive(m) if name == "AmpStatus" else h.codec.decode(m)
                verdicts.append((t, name, r))
            h.cycle += 1
            h.t = round(h.t + h.dt, 12)
        enc = [(t, r) for t, n, r in verdicts if n == "EncoderFeedback"]
        bad = [r for t, r in enc if 0.1 <= t < 0.2]
        assert bad and all(isinstance(r, Rejected) and r.reason is RejectReason.BAD_CRC for r in bad)
        assert all(isinstance(r, Received) for t, r in enc if t < 0.1 or t >= 0.2)
        amp = [(t, r) for t, n, r in verdicts if n == "AmpStatus" and 0.3 < t < 0.4 - 1e-9]
        assert amp
        assert all(isinstance(r, Rejected) and r.reason is RejectReason.REPEATED_COUNTER for _, r in amp)
    finally:
        h.close()


def test_encoder_jump_and_stuck():
    h = make_host("free-release", faults=[
        {"kind": "encoder_jump", "node": "encoder", "encoder": "load", "counts": 500, "at": 0.2},
        {"kind": "encoder_stuck", "node": "encoder", "encoder": "motor", "at": 0.3, "duration": 0.2},
    ])
    try:
        scale = EncoderScale.from_rig(h.config.rig)
        rows = _run(h, 0.7)
        motors = []
        for (t, res), tr in zip(rows, h.truths, strict=True):
            (fb,) = h.payloads(res, EncoderFeedback)
            true_load = math.floor(tr.q / scale.rad_per_load_count)
            assert fb.load_counts == (true_load + (500 if t >= 0.2 - 1e-9 else 0)) % h.codec.counts_modulo
            motors.append((t, fb.motor_counts, math.floor(tr.theta / scale.rad_per_motor_count)))
        stuck = [m for t, m, _ in motors if 0.3 <= t < 0.5]
        assert len(set(stuck)) == 1
        moving = {true for t, _, true in motors if 0.3 <= t < 0.5}
        assert len(moving) > 10  # the flywheel moved meanwhile (free release)
        assert all(m == true % h.codec.counts_modulo for t, m, true in motors if t >= 0.5)
    finally:
        h.close()


def test_silent_node_sends_nothing():
    h = make_host("free-release",
                  faults=[{"kind": "silent", "node": "amplifier", "at": 0.2, "duration": 0.5}])
    try:
        rows = _run(h, 1.0)
        amp_frames = ("AmpStatus", "HeartbeatAmplifier", "EmergencyAmplifier", "Ack")
        amp_ids = {h.codec.frame_id(n) for n in amp_frames}
        # the window is in plant time; heartbeats fall due on the host's clock up to a period earlier
        quiet = [r for t, res in rows if 0.2 + h.dt <= t < 0.7 for r in res if r.frame_id in amp_ids]
        assert quiet == []
        hb = h.codec.frame_id("HeartbeatAmplifier")
        assert any(r.frame_id == hb for t, res in rows if t >= 0.7 for r in res)
        assert all(len(_by_name(h, res, "EncoderFeedback")) == 1 for _, res in rows)
    finally:
        h.close()


def test_amplifier_fault_injection_from_python(host):
    _enable(host)
    host.rig.inject(_spec(kind="amplifier_fault", fault="overcurrent"))
    res = host.cycle_once(current=0.5)
    st = status_of(res)
    assert st.state is AmpState.FAULT and st.faults & AmpFault.OVERCURRENT and st.current == 0.0
    (em,) = host.payloads(res, Emergency)
    assert em.error_code is ErrorCode.OVERCURRENT and em.active
    assert any("inject: amplifier fault overcurrent" in e[2] for e in host.events)
    assert any("FAULT OVERCURRENT" in e[2] for e in host.events)
    host.send(FaultReset())
    (ack,) = host.payloads(host.decoded(host.collect()), Ack)
    assert ack.result is AckResult.ACCEPTED


def _spec(**kw):
    return scenario_from_mapping("x", {"duration": 1.0, "faults": [kw]}).faults[0]


def test_babble_floods_a_bounded_count_at_bus_rate():
    h = make_host("free-release", faults=[{"kind": "babble", "node": "encoder", "at": 0.1, "count": 300}])
    try:
        rows = _run(h, 0.5)
        per_cycle = [sum(1 for m in res if isinstance(m, Rejected) and m.frame_id == 0) for _, res in rows]
        assert sum(per_cycle) == 300
        frames_per_cycle = h.config.rig.bus.bitrate / 111 * h.dt
        assert max(per_cycle) <= frames_per_cycle + 2
        # The flood wins arbitration (ID 0): the rig's own frames wait until it ends, then go out.
        flood_cycles = 300 / frames_per_cycle
        fed = [len(_by_name(h, res, "EncoderFeedback")) for _, res in rows]
        silent = [i for i, n in enumerate(fed) if n == 0]
        assert len(silent) >= int(flood_cycles) - 1, "no feedback gets through during the flood"
        assert silent == list(range(silent[0], silent[-1] + 1)), "one contiguous gap"
        assert sum(fed) >= len(rows) - 1, "held frames go out after the flood (late, not lost)"
        assert all(n >= 1 for n in fed[silent[-1] + 1:])
    finally:
        h.close()


def test_overvelocity_trips():
    cfg = load_config()
    vmax = cfg.rig.amplifier.max_velocity
    sc = scenario_from_mapping("fast", {"duration": 1.0, "initial_state": {"theta_dot": 1.2 * vmax,
                                                                           "q_dot": 1.2 * vmax}})
    h = Host(sc)
    try:
        res = h.cycle_once()
        assert status_of(res).faults & AmpFault.OVERVELOCITY
    finally:
        h.close()


def test_real_time_mode_answers_syncs():
    """Completion only, never timing: the thread answers Syncs and stops cleanly."""
    import time

    cfg = load_config()
    ch = f"test-rig-rt-{next(_channels)}"
    host_bus = can.Bus(interface="virtual", channel=ch)
    rig_bus = can.Bus(interface="virtual", channel=ch)
    rig = VirtualRig(rig_bus, cfg, resolve_held(load_scenario("free-release"), cfg), lockstep=False)
    ep = Endpoint(Codec(cfg.rig.bus.axis))
    rig.start()
    try:
        deadline = time.monotonic() + 5.0
        got = feedback_echoes(host_bus, ep, 3, lambda: time.monotonic() < deadline, poll=0.2)
        assert len(got) >= 3
    finally:
        rig.stop()
        host_bus.shutdown()
        rig_bus.shutdown()
    assert rig.amp_state is AmpState.DISABLED


def test_the_scenario_starts_when_a_host_brings_the_rig_up_not_when_the_rig_starts():
    # Issue 15: a host that comes 7 s after `sea-hil sim` must see the scenario from t = 0, not
    # join it mid-pull. The rig idles (heartbeats, watchdogs) on its clock; the world does not run.
    h = make_host("paper-pull-release")
    try:
        initial = World(h.rig.scenario.config).initial_state(h.config.rig)
        for _ in range(70):  # 7 s of rig time with no host: only housekeeping
            h.t = round(h.t + 0.1, 12)
            h.rig.pump()
        assert not h.rig.scenario_running and h.rig.state == initial
        assert h.rig.t == 0.0
        h.cycle_once()  # the host's first Sync samples t = 0
        assert h.truths[-1].t == 0.0 and h.truths[-1].q == initial.q
        for _ in range(300):  # 1.5 s into the pull
            h.cycle_once()
        assert h.rig.t == pytest.approx(300 * h.dt) and h.rig.state.q != initial.q
        # A new host's bring-up (its accepted Configure) starts the scenario again from t = 0,
        # with the fault schedule from its start.
        h.send(Configure(command_timeout=0.02, current_limit=10.0, host_heartbeat_timeout=0.3))
        (ack,) = h.payloads(h.decoded(h.collect()), Ack)
        assert ack.result is AckResult.ACCEPTED
        h.cycle_once()
        assert h.truths[-1].t == 0.0 and h.rig.state.q == initial.q
        assert any("starts again" in text for _t, _level, text in h.events)
    finally:
        h.close()


@pytest.mark.parametrize("back", [13, 14, 15])
def test_a_command_replayed_after_the_disable_is_rejected_even_when_its_counter_looks_fresh(host, back):
    # Record the AmpCommand frames as they went on the bus, disable, then re-send the one sent
    # `back` commands before the disable: its 4-bit alive counter is within the accepted advance
    # (1..3) again, but its SyncEcho is an old cycle's.
    sent = []
    for _ in range(20):
        host.send(Sync(host.cycle))
        host.collect()
        msg = host.ep.make(AmpCommand(current=0.6, enable=True, sync_echo=host.cycle & 0xFF), host.t)
        sent.append(msg)
        host.send_raw(msg)
        host.cycle += 1
        host.t = round(host.t + host.dt, 12)
    assert host.rig.amp_state is AmpState.ENABLED
    host.send(Sync(host.cycle))
    host.collect()
    host.send(AmpCommand(current=0.0, enable=False, sync_echo=host.cycle & 0xFF))
    assert host.rig.amp_state is AmpState.DISABLED
    host.cycle += 1
    host.send(Sync(host.cycle))
    host.collect()
    before = host.rig.rejected_commands
    host.send_raw(sent[len(sent) - back])
    assert host.rig.amp_state is AmpState.DISABLED and host.rig.setpoint == 0.0
    assert host.rig.rejected_commands == before + 1


def test_any_frame_of_any_length_on_any_id_is_rejected_and_counted_never_raised(host):
    # The firmware must survive whatever arrives: short and long frames, remote, error, extended
    # and FD frames, on the host's IDs and on foreign ones.  A request with a bad frame gets its
    # Ack BAD_E2E; a bad AmpCommand is counted.
    ids = [host.codec.frame_id(n) for n in ("Sync", "AmpCommand", "Configure", "FaultReset", "HeartbeatHost")]
    before = host.rig.rejected_commands
    for frame_id in [*ids, 0x000, 0x123, 0x7FF]:
        for n in range(9):
            host.send_raw(can.Message(arbitration_id=frame_id, data=bytes(n), is_extended_id=False,
                                      check=False))
        host.send_raw(can.Message(arbitration_id=frame_id, is_remote_frame=True, dlc=8, is_extended_id=False))
        host.send_raw(can.Message(arbitration_id=frame_id, is_error_frame=True, is_extended_id=False))
        host.send_raw(can.Message(arbitration_id=frame_id | 0x10000000, data=bytes(8), is_extended_id=True))
        host.send_raw(can.Message(arbitration_id=frame_id, data=bytes(64), is_fd=True, is_extended_id=False))
    assert host.rig.amp_state is AmpState.DISABLED and host.rig.setpoint == 0.0
    assert host.rig.rejected_commands > before, "the bad AmpCommands were counted"
    acks = host.payloads(host.decoded(host.collect()), Ack)
    assert acks and all(a.result is AckResult.BAD_E2E for a in acks)
    host.cycle_once()  # and it still answers a Sync
    assert status_of(host.cycle_once()).state is AmpState.DISABLED
