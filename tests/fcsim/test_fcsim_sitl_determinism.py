"""Two processes in lockstep: a scenario commanded by simulation time is bit-identical at any speedup."""
import json
import subprocess
import sys

import pytest

SCENARIO = [
    {"t": 0.2, "cmd": "mode", "mode": "GUIDED"},
    {"t": 1.5, "cmd": "arm"},                       # the estimator ready (about 1 s)
    {"t": 1.7, "cmd": "takeoff", "alt": 2.0},
    {"t": 4.0, "cmd": "goto", "ned": [2.0, 1.0, -2.0], "yaw": 0.4},
]


def _fly(tmp_path, name, speedup, duration=6.0, extra=()):
    """Fly SCENARIO with fc-sim (+ ``extra`` options); (flight.csv text, stderr)."""
    scen = tmp_path / "scenario.json"
    scen.write_text(json.dumps(SCENARIO))
    log_dir = tmp_path / name
    proc = subprocess.Popen([sys.executable, "-m", "fcsim.cli", "--speedup", str(speedup),
                             "--duration", str(duration), "--scenario", str(scen),
                             "--log", str(log_dir), *extra], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    return (log_dir / "flight.csv").read_text(), err


def test_same_flight_to_the_last_bit_at_two_speedups(tmp_path):
    fast, err_fast = _fly(tmp_path, "fast", 0)
    slow, err_slow = _fly(tmp_path, "slow", 2)
    assert fast.count("\n") == 3001  # header + 6 s at 500 Hz
    assert fast == slow
    last = fast.strip().splitlines()[-1].split(",")
    n, e, d = (float(x) for x in last[1:4])
    assert n > 0.5 and d < -1.5  # it took off and moved towards (2, 1, -2)
    assert "missed deadlines" in err_slow


def test_same_flight_to_the_last_bit_on_both_backends(tmp_path):
    """--backend numba (compiled laws and plant) flies the pure-Python reference's flight."""
    pytest.importorskip("numba")
    ref, err_ref = _fly(tmp_path, "python", 0, 3.0, ("--backend", "python"))
    fast, err_fast = _fly(tmp_path, "numba", 0, 3.0, ("--backend", "numba"))
    assert "backends: laws python, plant python" in err_ref
    assert "backends: laws numba, plant numba" in err_fast
    assert ref.count("\n") == 1501
    assert fast == ref


def test_unknown_backend_is_a_usage_error():
    proc = subprocess.run([sys.executable, "-m", "fcsim.cli", "--backend", "fortran",
                           "--duration", "1"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "--backend" in proc.stderr and "fortran" in proc.stderr
