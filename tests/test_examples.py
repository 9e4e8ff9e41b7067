"""examples/*.py run on the virtual rig in lockstep and show what they say (issue 14).

Each example's ``main()`` returns its numbers and ``check()`` asserts its claims; the assertions
live next to the code that explains them.  One example also writes its log, which is complete,
holds the example's own ``/user/tracking`` topic, and passes the viewer's channel rules.
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path
from types import ModuleType

import pytest

from sea_hil.log.reader import Log, scan
from sea_hil.log.viewer_rules import channel_error

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def load(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(f"examples_{name}", EXAMPLES / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses resolve their annotations through sys.modules
    spec.loader.exec_module(module)
    return module


def test_every_example_is_tested():
    tested = {"sine_tracking", "stiffness_sweep", "naive_torque", "collision"}
    assert {p.stem for p in EXAMPLES.glob("*.py")} == tested


@pytest.mark.parametrize("name", ["stiffness_sweep", "naive_torque", "collision"])
def test_example_holds_the_limits_it_shows(name: str) -> None:
    module = load(name)
    module.check(module.main())


def test_sine_tracking_tracks_within_the_friction_bound_and_logs_its_own_topic(tmp_path: Path) -> None:
    module = load("sine_tracking")
    numbers = module.main(log=tmp_path / "sine.mcap")
    module.check(numbers)
    assert numbers["rms_error"] < numbers["peak_error"]
    log = Log(tmp_path / "sine.mcap")
    assert log.complete
    rows = log.messages("/user/tracking")
    assert len(rows) == numbers["policy_cycles"]  # one record per cycle the policy ran
    assert {"t", "q_ref", "q", "error"} <= set(rows[0])
    found = scan(tmp_path / "sine.mcap")
    for channel in found.channels.values():
        schema = found.schemas[channel.schema_id]
        assert channel_error(channel.message_encoding, schema.encoding, schema.data) is None, channel.topic
    user = next(c for c in found.channels.values() if c.topic == "/user/tracking")
    assert json.loads(found.schemas[user.schema_id].data)["properties"]["error"]["type"] == "number"


def test_examples_are_deterministic_in_lockstep() -> None:
    module = load("naive_torque")
    assert module.main() == module.main()
