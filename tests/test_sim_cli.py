"""``sea-hil sim`` in-process on a python-can virtual channel (completion only, never timing)."""

from __future__ import annotations

import argparse
import threading
import time

import can
from conftest import feedback_echoes

from sea_hil.cli.sim import configure_parser, run
from sea_hil.config.loading import load_config
from sea_hil.protocol.codec import Codec, Endpoint


def _args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    configure_parser(parser)
    return parser.parse_args(list(argv))


def _drive(channel: str, done: threading.Event) -> set[int]:
    ep = Endpoint(Codec(load_config().rig.bus.axis))
    bus = can.Bus(interface="virtual", channel=channel)
    try:
        return feedback_echoes(bus, ep, 5, lambda: not done.is_set())
    finally:
        bus.shutdown()


def _run_sim(*extra: str) -> tuple[int, set[int]]:
    channel = f"sim-cli-{time.monotonic_ns()}"
    args = _args("--bus", f"virtual:{channel}", "--duration", "3", "--quiet", "--scenario", "impulse", *extra)
    result: dict[str, int] = {}
    t = threading.Thread(target=lambda: result.setdefault("rc", run(args)))
    t.start()
    time.sleep(0.3)  # let the rig open its bus (no timing is asserted)
    done = threading.Event()
    got = _drive(channel, done)
    done.set()
    t.join(timeout=30)
    assert not t.is_alive()
    return result["rc"], got


def test_sim_answers_sync_in_real_time():
    rc, got = _run_sim()
    assert rc == 0 and len(got) >= 5


def test_sim_answers_sync_in_lockstep():
    rc, got = _run_sim("--lockstep", "--set", "rig.encoders.noise_counts=0.5")
    assert rc == 0 and len(got) >= 5


def test_bad_override_is_a_config_error():
    import pytest

    from sea_hil.errors import ConfigError

    with pytest.raises(ConfigError, match="noise_counts"):
        run(_args("--bus", "virtual:x", "--duration", "0.1", "--set", "rig.encoders.noise_counts=-1"))
