"""Defects found by adversarial use, each pinned by a test that failed before its fix.

The numbers refer to the reliability issue's list: 3 (a lost AmpStatus stream), 4 (frames the
host filters out), 2 (stale repeats of rig frames beyond the alive counter's window: heartbeats),
9 (heartbeat contents once running), 10 (error frames).  The rig-level cases (a replayed
AmpCommand, the fault kinds) are in test_rig.py, test_amplifier.py and test_rig_faults.py.
"""

from __future__ import annotations

import can
import pytest

from sea_hil.config.loading import load_config
from sea_hil.host.clock import RealTimeClock
from sea_hil.host.link import RigLink
from sea_hil.host.nodes import DRIFT_MIN_SPAN, NodeMonitor
from sea_hil.protocol.codec import Codec, Endpoint
from sea_hil.protocol.frames import Heartbeat, Node, NodeState, Received
from sea_hil.safety.supervisor import Observation, Reason, State, Supervisor

CONFIG = load_config()
PERIOD = CONFIG.rig.period


def running_supervisor(config=CONFIG) -> Supervisor:
    sup = Supervisor(config, heartbeat_period=0.1)
    sup.start_bringup(0.0)
    sup.bringup_complete(0.0)
    assert sup.state is State.RUNNING
    return sup


def received(hb: Heartbeat) -> Received:
    return Received(frame_id=0, name=hb.dbc_name, counter=0, payload=hb, timestamp=0.0)


# ---------------------------------------------------------------- 3: the AmpStatus stream


def test_a_lost_amp_status_stream_stops_like_lost_feedback():
    sup = running_supervisor()
    n = CONFIG.supervisor.max_missed_samples
    for k in range(n):
        d = sup.step(Observation(t=k * PERIOD, amp_status_ok=False))
        assert d.state is State.RUNNING, "max_missed_samples cycles without AmpStatus are bridged"
    d = sup.step(Observation(t=n * PERIOD, amp_status_ok=False))
    assert d.state is State.SAFE and d.reason is Reason.FEEDBACK_LOST and d.stop_category == 0
    assert "AmpStatus" in d.text


def test_one_fresh_amp_status_restarts_the_count():
    sup = running_supervisor()
    n = CONFIG.supervisor.max_missed_samples
    t = 0.0
    for _ in range(3):
        for _ in range(n):
            assert sup.step(Observation(t=t, amp_status_ok=False)).state is State.RUNNING
            t += PERIOD
        assert sup.step(Observation(t=t)).state is State.RUNNING
        t += PERIOD


# ---------------------------------------------------------------- 10: error frames


def test_error_frames_stop_only_above_the_configured_rate():
    sup = running_supervisor()
    limit = CONFIG.supervisor.max_error_frames
    window = CONFIG.supervisor.error_frame_window
    t = 0.0
    # the limit's worth per window, spread out: never more than `limit` within any window
    spacing = window / limit * 1.01
    for _ in range(3 * limit):
        assert sup.step(Observation(t=t, error_frames=1)).state is State.RUNNING
        t += spacing
    d = sup.step(Observation(t=t, error_frames=limit + 1))
    assert d.reason is Reason.BUS_ERROR and d.stop_category == 0 and "error frames" in d.text


def test_error_passive_stops_at_once():
    d = running_supervisor().step(Observation(t=0.0, bus_passive=True))
    assert d.reason is Reason.BUS_ERROR and "error-passive" in d.text


# ---------------------------------------------------------------- 9: heartbeat contents


@pytest.mark.parametrize("state", [NodeState.BOOT, NodeState.FAULT])
def test_a_heartbeat_reporting_boot_or_fault_while_running_is_a_problem(state):
    now = [0.0]
    nodes = NodeMonitor(lambda: now[0])
    nodes.update(received(Heartbeat(Node.ENCODER, NodeState.BOOT, 1, 0, 0.1)))  # bring-up: fine
    nodes.running = True
    nodes.update(received(Heartbeat(Node.ENCODER, NodeState.OPERATIONAL, 1, 0, 0.2)))
    assert nodes.problem == ""
    nodes.update(received(Heartbeat(Node.ENCODER, state, 1, 0, 0.3)))
    assert state.name in nodes.problem and "ENCODER" in nodes.problem


def test_another_protocol_version_while_running_is_a_problem():
    nodes = NodeMonitor(lambda: 0.0)
    nodes.update(received(Heartbeat(Node.AMPLIFIER, NodeState.PREOP, 1, 0, 0.1)))
    nodes.running = True
    nodes.update(received(Heartbeat(Node.AMPLIFIER, NodeState.OPERATIONAL, 2, 0, 0.2)))
    assert "version 2.0" in nodes.problem and "1.0" in nodes.problem


def test_a_node_problem_stops_the_run_at_category_0():
    d = running_supervisor().step(Observation(t=0.0, node_problem="heartbeat of ENCODER reports BOOT"))
    assert d.reason is Reason.NODE_STATE and d.stop_category == 0 and "BOOT" in d.text


# ---------------------------------------------------------------- 2: stale heartbeats


def test_a_repeated_older_heartbeat_is_stale_and_no_sign_of_life():
    now = [0.0]
    nodes = NodeMonitor(lambda: now[0])
    assert nodes.update(received(Heartbeat(Node.ENCODER, NodeState.OPERATIONAL, 1, 0, 5.0)))
    now[0] = 0.25
    # a heartbeat recorded earlier and re-sent (its alive counter may well look fresh)
    assert not nodes.update(received(Heartbeat(Node.ENCODER, NodeState.OPERATIONAL, 1, 0, 4.9)))
    assert not nodes.update(received(Heartbeat(Node.ENCODER, NodeState.OPERATIONAL, 1, 0, 5.0)))
    assert nodes.last_heartbeat[Node.ENCODER] == 0.0, "a stale heartbeat does not count as life"
    assert nodes.update(received(Heartbeat(Node.ENCODER, NodeState.OPERATIONAL, 1, 0, 5.1)))


def test_uptime_wraps_at_2_to_the_32_ms():
    nodes = NodeMonitor(lambda: 0.0)
    top = ((1 << 32) - 50) / 1000.0
    assert nodes.update(received(Heartbeat(Node.AMPLIFIER, NodeState.PREOP, 1, 0, top)))
    assert nodes.update(received(Heartbeat(Node.AMPLIFIER, NodeState.PREOP, 1, 0, 0.05)))


def test_a_node_that_restarts_while_running_is_a_problem():
    nodes = NodeMonitor(lambda: 0.0)
    nodes.update(received(Heartbeat(Node.AMPLIFIER, NodeState.OPERATIONAL, 1, 0, 30.0)))
    nodes.running = True
    assert not nodes.update(received(Heartbeat(Node.AMPLIFIER, NodeState.BOOT, 1, 0, 0.0)))
    assert "restarted" in nodes.problem


def test_clock_drift_is_judged_over_heartbeats_against_the_host_clock():
    now = [0.0]
    nodes = NodeMonitor(lambda: now[0], max_clock_drift=0.02)
    nodes.running = True
    for k in range(int(DRIFT_MIN_SPAN / 0.1) + 2):
        now[0] = k * 0.1
        nodes.update(received(Heartbeat(Node.ENCODER, NodeState.OPERATIONAL, 1, 0, 10.0 + k * 0.1 * 1.01)))
    assert nodes.problem == "", "1 % is within max_clock_drift"
    nodes = NodeMonitor(lambda: now[0], max_clock_drift=0.02)
    nodes.running = True
    for k in range(int(DRIFT_MIN_SPAN / 0.1) + 2):
        now[0] = k * 0.1
        nodes.update(received(Heartbeat(Node.ENCODER, NodeState.OPERATIONAL, 1, 0, 10.0 + k * 0.1 * 1.03)))
    assert "+3.0 %" in nodes.problem


# ---------------------------------------------------------------- 4: filtered frames


def test_a_late_receive_finds_a_wanted_frame_behind_a_filtered_one():
    # python-can's software filtering: recv(timeout=0) returns None for a filtered frame even when
    # a wanted one is queued behind it.  After the deadline the link must still find it.
    codec = Codec()
    channel = f"reliability-{id(codec)}"
    host = can.Bus(interface="virtual", channel=channel)
    rig = can.Bus(interface="virtual", channel=channel)
    try:
        link = RigLink(host, codec, RealTimeClock(), PERIOD)
        rig.send(can.Message(arbitration_id=0x7FF, data=bytes(8), is_extended_id=False))  # not for us
        rig.send(Endpoint(codec).make(Heartbeat(Node.ENCODER, NodeState.PREOP, 1, 0, 1.0)))
        got = link.receive_until(link.clock.now() - 1.0, lambda r: True)  # the deadline has passed
        assert got is not None and isinstance(got.payload, Heartbeat)
    finally:
        host.shutdown()
        rig.shutdown()


# ---------------------------------------------------------------- 5, 6, 7: logs and file names


def test_default_log_names_are_unique_even_within_a_second(tmp_path):
    from sea_hil.cli.run import default_log_path

    first = default_log_path("paper", tmp_path)
    first.write_bytes(b"taken")
    second = default_log_path("paper", tmp_path)
    assert second != first and second.parent == tmp_path and not second.exists()


def test_a_scenario_name_cannot_put_the_log_outside_the_runs_folder(tmp_path):
    from sea_hil.cli.run import default_log_path

    path = default_log_path("../../../x", tmp_path / "runs")
    assert path.parent == tmp_path / "runs" and ".." not in path.name and "/" not in path.name


def test_the_writer_never_overwrites_a_log(tmp_path):
    from sea_hil.errors import LogError
    from sea_hil.log.writer import McapLogger

    path = tmp_path / "run.mcap"
    path.write_bytes(b"an earlier run's log")
    with pytest.raises(LogError, match="nothing overwrites a log"):
        McapLogger(path).start()
    assert path.read_bytes() == b"an earlier run's log"


def test_a_log_being_written_is_not_written_twice(tmp_path):
    # Two runs with the same name at once: the second is refused at open, the first completes.
    from sea_hil.errors import LogError
    from sea_hil.log.reader import Log
    from sea_hil.log.writer import McapLogger

    path = tmp_path / "run.mcap"
    first = McapLogger(path)
    first.start()
    with pytest.raises(LogError, match="exists"):
        McapLogger(path).start()
    first.event(1, "INFO", "the first run's record")
    assert first.close() == path
    assert [m["message"] for m in Log(path).messages("/log")] == ["the first run's record"]


def test_a_file_that_appears_meanwhile_is_not_replaced_at_close(tmp_path):
    from sea_hil.errors import LogError
    from sea_hil.log.writer import McapLogger, part_path

    path = tmp_path / "run.mcap"
    logger = McapLogger(path)
    logger.start()
    path.write_bytes(b"another writer's file")
    with pytest.raises(LogError, match="nothing overwrites a log"):
        logger.close()
    assert path.read_bytes() == b"another writer's file"
    assert part_path(path).exists(), "this run's log is kept as .part (sea-hil recover)"


# ---------------------------------------------------------------- 8: bad input, one line each


def _cli(argv: list[str], capsys) -> tuple[int, str]:
    from sea_hil.cli import main

    try:
        code = main(argv)
    except SystemExit as exc:  # argparse usage errors
        code = int(exc.code or 0)
    err = capsys.readouterr().err
    return code, err


@pytest.mark.parametrize("argv, says", [
    (["run", "--rate", "0", "--no-log"], "--rate"),
    (["run", "--rate", "-200", "--no-log"], "--rate"),
    (["run", "--duration", "0", "--no-log"], "--duration"),
    (["run", "--duration", "-1", "--no-log"], "--duration"),
    (["run", "--duration", "nan", "--no-log"], "--duration"),
    (["run", "--duration", "inf", "--no-log"], "--duration"),
    (["sim", "--duration", "nan"], "--duration"),
    (["run", "--rate", "5", "--no-log"], "control_rate"),  # a number, out of the config's range
])
def test_bad_numbers_on_the_command_line_are_usage_errors(argv, says, capsys):
    code, err = _cli(argv, capsys)
    assert code == 2 and says in err and "Traceback" not in err, err


def test_yaml_input_that_is_not_a_config_names_the_file(tmp_path, capsys):
    dup = tmp_path / "dup.yaml"
    dup.write_text("name: x\nduration: 1\nduration: 2\n")
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(bytes(range(256)))
    folder = tmp_path / "cfg"
    (folder / "rig.yaml").mkdir(parents=True)
    for argv, says in [
        (["run", "--scenario", str(dup), "--no-log"], "twice"),
        (["run", "--scenario", str(binary), "--no-log"], "not UTF-8"),
        (["run", "--config-dir", str(folder), "--no-log"], "is a folder"),
    ]:
        code, err = _cli(argv, capsys)
        assert code == 2 and "Traceback" not in err, err
        assert says in err and str(tmp_path) in err, err


def test_an_output_file_where_a_folder_is_meant_and_the_reverse(tmp_path, capsys):
    a_file = tmp_path / "file.mcap"
    a_file.write_bytes(b"x")
    a_folder = tmp_path / "folder"
    a_folder.mkdir()
    for argv, says in [
        (["plot", str(a_file), "-o", str(a_file)], "is a file"),
        (["experiment", "paper", "--short", "--out", str(a_file)], "is a file"),
        (["run", "--duration", "0.1", "--log", str(a_folder)], "is a folder"),
        (["run", "--duration", "0.1", "--log", str(a_file)], "exists"),
    ]:
        code, err = _cli(argv, capsys)
        assert code == 2 and says in err and "Traceback" not in err, (argv, err)
    assert a_file.read_bytes() == b"x"


def test_export_refuses_to_write_over_its_input(tmp_path, capsys):
    log = tmp_path / "run.log"
    log.write_bytes(b"not overwritten")
    code, err = _cli(["export", str(log), str(log)], capsys)
    assert code == 2 and "refusing to write over it" in err
    assert log.read_bytes() == b"not overwritten"


# ---------------------------------------------------------------- 11: kill -9 of a lockstep run


def test_a_host_that_dies_loses_at_most_the_ship_interval_of_simulated_time(tmp_path):
    # Lockstep ships from the control thread; a host killed with kill -9 loses what it had not
    # shipped yet.  Simulate the death (the writer's stdin closes without a goodbye) after 3 s of
    # log time at 200 Hz, fewer records than a full batch: the child must have most of it.
    from sea_hil.log.process import SHIP_LOG_INTERVAL_NS, ProcessMcapLogger
    from sea_hil.log.reader import LOG_TIME, Log

    path = tmp_path / "killed.mcap"
    logger = ProcessMcapLogger(path, backpressure=True, start_time_ns=0)
    logger.start()
    last = 0
    for k in range(600):
        last = k * 5_000_000
        logger.event(last, "INFO", f"cycle {k}")
    assert logger._process is not None and logger._process.stdin is not None
    logger._process.stdin.close()  # the host is gone
    assert logger._process.wait(timeout=30) is not None
    logged = Log(path).messages("/log")
    assert logged and logged[-1][LOG_TIME] >= last - SHIP_LOG_INTERVAL_NS


# ---------------------------------------------------------------- a second node with the same ID


def _feedback_link():
    from sea_hil.protocol.frames import EncoderFeedback

    codec = Codec()
    channel = f"duplicate-{id(codec)}"
    bus = can.Bus(interface="virtual", channel=channel)
    link = RigLink(bus, codec, RealTimeClock(), PERIOD)

    def frame(ep: Endpoint, echo: int) -> can.Message:
        return ep.make(EncoderFeedback(sync_echo=echo, motor_counts=0, load_counts=0))

    return bus, link, frame


def test_late_replies_are_not_a_second_node():
    # Replies arriving a cycle late sit next to the next cycle's: two per cycle, but each SyncEcho once.
    bus, link, frame = _feedback_link()
    try:
        node = Endpoint(link.codec)
        for echo in range(1, 40):
            link.handle(frame(node, echo))
        assert link.duplicate == ""
    finally:
        bus.shutdown()


def test_two_nodes_answering_each_sync_are_seen():
    # the second node's alive counters run alongside the first's: its frames are rejected as
    # repeated or out of sequence, but their contents (the same SyncEcho) still show it
    bus, link, frame = _feedback_link()
    try:
        node, second = Endpoint(link.codec), Endpoint(link.codec)
        for echo in range(1, 4):
            link.handle(frame(node, echo))
            link.handle(frame(second, echo))
        assert "two nodes answer with EncoderFeedback" in link.duplicate
    finally:
        bus.shutdown()


# ---------------------------------------------------------------- the encoder step over real time


def test_the_encoder_step_limit_uses_the_measured_interval_of_a_late_host():
    # A real-time host that overran samples 3 periods apart although it counts one cycle: a load
    # at max_velocity moves 3 periods' worth, which is physical; in one period it would not be.
    v = CONFIG.supervisor.max_velocity * 0.9
    sup = running_supervisor()
    assert sup.step(Observation(t=0.0, q=0.0)).state is State.RUNNING
    assert sup.step(Observation(t=3 * PERIOD, q=v * 3 * PERIOD)).state is State.RUNNING
    d = sup.step(Observation(t=4 * PERIOD, q=v * 3 * PERIOD + v * 3 * PERIOD))
    assert d.reason is Reason.IMPLAUSIBLE_ENCODER_STEP and "load" in d.text


def test_a_node_problem_of_one_run_does_not_stop_the_next_run_of_the_same_rig():
    # Rig.run twice: the first run stops when the amplifier's heartbeat reports FAULT (0.2-0.3 s
    # of each run's world); the second, shorter than that, must come up and end normally.
    import sea_hil
    from sea_hil.config.loading import scenario_from_mapping

    world = scenario_from_mapping("hb", {"duration": 1.0, "faults": [
        {"kind": "heartbeat", "node": "amplifier", "state": "fault", "at": 0.2, "duration": 0.1}]})
    with sea_hil.open_rig(scenario=world) as rig:
        first = rig.run(lambda state, t: None, duration=0.6)
        assert first.ended == "NODE_STATE", first.reason_text
        second = rig.run(lambda state, t: None, duration=0.1)
        assert second.ended == "END_OF_RUN", second.reason_text
