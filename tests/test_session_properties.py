"""Property-based: random frames, random fault schedules and random configs through lockstep runs.

Whatever hypothesis draws, a lockstep session must: raise nothing, apply no command the host did
not send (or not for the current Sync), end with the amplifier disabled, and close a complete
log whose last supervisor state is SAFE.  Random frames go both ways: to the host (as if another
node sent them) and to the rig's firmware (as if the host had).  The draw is derandomized, so CI
sees the same examples every run; a failure prints the example to reproduce it (not shrunk: every
example is a whole session).
"""

from __future__ import annotations

import math
from pathlib import Path

import can
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, Phase, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from sea_hil.config.loading import load_config, scenario_from_mapping  # noqa: E402
from sea_hil.log.reader import Log  # noqa: E402
from sea_hil.protocol.frames import AmpCommand, AmpState  # noqa: E402
from sea_hil.rig import amplifier as amplifier_module  # noqa: E402
from sea_hil.rig import virtual_rig  # noqa: E402
from sea_hil.session import RunOptions, run_session  # noqa: E402

DURATION = 0.8  # s per run

frames = st.builds(
    lambda fid, data, ext, err, rtr: can.Message(
        arbitration_id=fid if ext else fid & 0x7FF, data=b"" if (err or rtr) else data,
        is_extended_id=ext, is_error_frame=err, is_remote_frame=rtr and not err, check=False),
    st.one_of(st.sampled_from([0x080, 0x100, 0x180, 0x200, 0x300, 0x310, 0x320, 0x700, 0x710, 0x720]),
              st.integers(0, 0x1FFFFFFF)),
    st.binary(min_size=0, max_size=8), st.booleans(), st.booleans(), st.booleans())

fault = st.one_of(
    st.fixed_dictionaries({"kind": st.sampled_from(["drop", "corrupt_crc"]),
                           "node": st.sampled_from(["encoder", "amplifier"]),
                           "probability": st.floats(0.05, 1.0), "seed": st.integers(0, 99)}),
    st.fixed_dictionaries({"kind": st.just("delay"), "node": st.sampled_from(["encoder", "amplifier"]),
                           "delay": st.floats(0.0005, 0.03)}),
    st.fixed_dictionaries({"kind": st.sampled_from(["freeze_counter", "silent", "duplicate_node"]),
                           "node": st.sampled_from(["encoder", "amplifier"])}),
    st.fixed_dictionaries({"kind": st.just("encoder_jump"), "node": st.just("encoder"),
                           "encoder": st.sampled_from(["motor", "load"]),
                           "counts": st.integers(-5000, 5000)}),
    st.fixed_dictionaries({"kind": st.just("amplifier_fault"), "node": st.just("amplifier"),
                           "fault": st.sampled_from(["internal", "overcurrent"])}),
    st.fixed_dictionaries({"kind": st.just("babble"), "node": st.just("encoder"),
                           "frame_id": st.integers(0, 0x7FF), "count": st.integers(1, 2000)}),
    st.fixed_dictionaries({"kind": st.just("error_frames"), "count": st.integers(1, 40)}),
    st.fixed_dictionaries({"kind": st.sampled_from(["motor_sign_flip", "torque_constant", "broken_spring",
                                                    "current_offset"]),
                           "factor": st.floats(0.01, 0.9), "offset": st.floats(-1.5, 1.5)}),
    st.fixed_dictionaries({"kind": st.just("heartbeat"), "node": st.sampled_from(["encoder", "amplifier"]),
                           "state": st.sampled_from(["boot", "fault", "preop"])}),
).flatmap(lambda f: st.fixed_dictionaries({
    **{k: st.just(v) for k, v in f.items()},
    "at": st.floats(0.0, DURATION), "duration": st.sampled_from([0.0, 0.05, 0.3])}))

configs = st.fixed_dictionaries({
    "rate": st.sampled_from([200.0, 500.0]),
    "modulation": st.sampled_from(["off", "on", "release_aware"]),
    "q0": st.floats(-2.0, 2.0),
})

injections = st.lists(st.tuples(st.integers(0, round(DURATION * 200) - 1), st.booleans(), frames),
                      max_size=12)


# no shrinking: each example is a whole session (~0.5 s); a failure prints the example as drawn
@settings(max_examples=20, deadline=None, derandomize=True, database=None,
          phases=[Phase.explicit, Phase.generate],
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(config=configs, faults=st.lists(fault, max_size=3), injected=injections)
def test_no_exception_no_foreign_command_torque_off_and_a_complete_log(tmp_path_factory, monkeypatch,
                                                                       config, faults, injected):
    tmp = tmp_path_factory.mktemp("prop")
    cfg = load_config(overrides=[f"rig.control_rate={config['rate']}",
                                 f"controller.safety.modulation={config['modulation']}"])
    scenario = scenario_from_mapping("property", {
        "duration": DURATION, "initial_state": {"q": config["q0"], "held": True}, "faults": faults})
    by_cycle: dict[int, list[tuple[bool, can.Message]]] = {}
    for cycle, to_rig, msg in injected:
        by_cycle.setdefault(cycle, []).append((to_rig, msg))

    rigs: list[virtual_rig.VirtualRig] = []
    applied: list[AmpCommand] = []  # Enable=1 commands the amplifier accepted
    sent: set[tuple[float, int]] = set()  # (current, SyncEcho) of every AmpCommand the host sent
    original_init = virtual_rig.VirtualRig.__init__
    original_on_sync = virtual_rig.VirtualRig._on_sync
    original_command = amplifier_module.Amplifier.command

    def init(self, *args, **kwargs):
        original_init(self, *args, **kwargs)
        rigs.append(self)
        self._syncs = 0

    def on_sync(self, sync, now):
        original_on_sync(self, sync, now)
        for to_rig, msg in by_cycle.get(self._syncs, ()):
            if to_rig:
                self._handle(msg, now)  # as if the host had sent it
            else:
                self.faulty_bus.transmit(msg)  # as if another node had
        self._syncs += 1

    def command(self, cmd, now):
        before = self.rejected_commands
        out = original_command(self, cmd, now)
        if cmd.enable and self.rejected_commands == before:
            applied.append(cmd)
        return out

    from sea_hil.host import link as link_module

    original_send = link_module.RigLink.send

    def host_send(self, payload):
        if isinstance(payload, AmpCommand):
            sent.add((payload.current, payload.sync_echo & 0xFF))
        return original_send(self, payload)

    monkeypatch.setattr(virtual_rig.VirtualRig, "__init__", init)
    monkeypatch.setattr(virtual_rig.VirtualRig, "_on_sync", on_sync)
    monkeypatch.setattr(amplifier_module.Amplifier, "command", command)
    monkeypatch.setattr(link_module.RigLink, "send", host_send)

    result = run_session(cfg, scenario, RunOptions(log_path=Path(tmp) / "run.mcap", log_epoch=0.0))

    (rig,) = rigs
    assert rig.amp_state is not AmpState.ENABLED and rig.amplifier.applied_current == 0.0
    for cmd in applied:  # a decoded current is the sent one within the protocol's 1 mA resolution
        assert any(abs(cmd.current - c) <= 1e-3 and cmd.sync_echo == e for c, e in sent), (
            f"the amplifier applied {cmd}, which the host never sent")
    assert result.log_path is not None and result.log_path.suffix == ".mcap" and result.log_path.exists()
    log = Log(result.log_path)
    states = log.messages("/safety/supervisor")
    assert states and states[-1]["state"] == "SAFE"
    if not result.bringup_error:
        assert result.summary.final_state == "SAFE"
        assert math.isfinite(result.summary.cycles)
