"""fc-sim against ArduCopter's own answers (tools/conformance.py).

The recording in tests/data/conformance/ was made against ArduCopter 4.7.0-dev (2598e9d4)
SITL (docs/mavlink.md, "Conformance with ArduCopter"); here the same scenarios fly a
fresh fc-sim process (ArduCopter's defaults: examples/arducopter_defaults.parm) over
127.0.0.1, and every observation must equal the recording's or be a known difference
with its reason (tools/conformance_known.py).
"""
import json
import sys
from pathlib import Path

import pytest

TOOLS = Path(__file__).resolve().parents[2] / "tools"
sys.path.insert(0, str(TOOLS))

import conformance as conf  # noqa: E402
from conformance_known import KNOWN_DIFFERENCES, known_pattern, known_reason  # noqa: E402


def reference() -> dict:
    return json.loads(conf.REFERENCE.read_text())


def test_the_recording_is_arducopters_and_complete():
    ref = reference()
    assert ref["vehicle"]["banner"] == "ArduCopter V4.7.0-dev (2598e9d4)"
    assert ref["vehicle"]["flight_sw_version"] == "4.7.0"
    names = [fn.__name__ for fn in conf.cs.ordered()]
    assert sorted(ref["observations"]) == sorted(names)
    assert not any("error" in v for v in ref["observations"].values())


def test_compare_flags_every_unexplained_difference():
    ref = {"a": {"x": 1, "y": [1, 2]}, "parameters": {"set_nan": None}}
    seen = {"a": {"x": 1, "y": [1, 3], "z": 0}, "parameters": {"set_nan": 500.0}}
    unexplained, known = conf.compare(ref, seen)
    assert [k for k, *_ in unexplained] == ["a.y", "a.z"]
    assert [k for k, *_ in known] == ["parameters.set_nan"]
    assert known_reason("mission_bad_items.unknown_command.count_after")   # a pattern
    assert known_reason("mission_bad_items.unknown_command.acks") is None
    assert all(reason for reason in KNOWN_DIFFERENCES.values())


@pytest.mark.slow
def test_fc_sim_answers_as_the_arducopter_recording():
    port = conf.free_port()
    proc = conf.start_fc_sim(port, 10.0, ())   # the tool's default; unpaced runs outrun the probe
    try:
        got = conf.record(f"udpout:127.0.0.1:{port}", set(), conf.HOME, log=lambda *_: None)
    finally:
        conf.stop(proc)
    assert proc.returncode is not None
    errors = {k: v["error"] for k, v in got["observations"].items() if "error" in v}
    assert not errors, errors
    unexplained, known = conf.compare(reference()["observations"], got["observations"])
    assert not unexplained, "\n".join(f"{k}: ArduCopter {a!r}, fc-sim {b!r}"
                                      for k, a, b, _ in unexplained)
    # every known difference still exists (a fixed one must leave the list)
    used = {known_pattern(k) for k, *_ in known}
    assert used == set(KNOWN_DIFFERENCES), set(KNOWN_DIFFERENCES) - used
