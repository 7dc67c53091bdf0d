"""The serial path: fc-sim's --gcs on one end of a pseudo-terminal pair (socat), a GCS on the other."""
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import mavutil

ROOT = Path(__file__).resolve().parents[2]
BAUD = 57600
pytestmark = pytest.mark.skipif(shutil.which("socat") is None,
                                reason="socat not installed (.ci/run installs it)")


@pytest.fixture
def pty_pair(tmp_path):
    a, b = tmp_path / "ttyFC", tmp_path / "ttyGCS"
    proc = subprocess.Popen(["socat", f"pty,raw,echo=0,link={a}", f"pty,raw,echo=0,link={b}"],
                            stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 10
        while not (a.exists() and b.exists()):
            assert time.time() < deadline and proc.poll() is None, "socat did not make the ptys"
            time.sleep(0.05)
        yield str(a), str(b)
    finally:
        proc.terminate()
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def test_telemetry_fits_a_57600_baud_radio_at_high_speedup(pty_pair, sitl_factory):
    fc_end, gcs_end = pty_pair
    sitl_factory("--speedup", "0", "--gcs", f"{fc_end},{BAUD}")
    m = mavutil.mavlink_connection(gcs_end, baud=BAUD, source_system=255)
    assert m.wait_heartbeat(timeout=20)
    t0, n_bytes, times = time.time(), 0, []
    while time.time() - t0 < 4.0:
        msg = m.recv_match(blocking=True, timeout=1.0)
        if msg is not None:
            n_bytes += len(msg.get_msgbuf())
            if msg.get_type() == "ATTITUDE":
                times.append(msg.time_boot_ms)
    rate = n_bytes / (time.time() - t0)
    # at --speedup 0 (~5x real time) the sim-time streams would ask ~10 kB/s; the link gets
    # at most 80 % of 57600/10 = 4608 B/s (plus half a second of burst)
    assert 1000 < rate < 0.8 * BAUD / 10 * 1.15, rate
    # and the vehicle still answers: a parameter read round trip over the busy link
    m.mav.param_request_read_send(m.target_system, m.target_component, b"RTL_ALT", -1)
    assert m.recv_match(type="PARAM_VALUE", blocking=True, timeout=5) is not None


def test_mission_runner_flies_the_square_over_serial(pty_pair, sitl_factory):
    fc_end, gcs_end = pty_pair
    sitl_factory("--speedup", "2", "--gcs", f"{fc_end},{BAUD}")
    r = subprocess.run([sys.executable, str(ROOT / "tools" / "mission.py"), "fly",
                        str(ROOT / "examples" / "square.plan"), "--connect", gcs_end,
                        "--baud", str(BAUD), "--timeout", "150"],
                       capture_output=True, text=True, timeout=200)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]
    assert "waypoints reached: 6 of 6" in r.stdout
