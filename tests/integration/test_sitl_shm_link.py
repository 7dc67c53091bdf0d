"""fc-sim with --plant-link shm as real processes: the plant-lost failsafe, and nothing left
in /dev/shm whichever process dies."""
import os
import re
import signal

import pytest

from conftest import client, free_udp_port, mavutil, wait_for
from test_sitl_processes import _wait_gone
from vehicle.shm_file import SHM_DIR, shm_supported

MAV = mavutil.mavlink

pytestmark = pytest.mark.skipif(not shm_supported(), reason="shm link needs x86-64 and /dev/shm")


def _shm_files(fc_pid):
    return [f for f in os.listdir(SHM_DIR) if f.startswith(f"qdst-link-{fc_pid}-")]


def _start(sitl_factory, *extra, link="shm"):
    port = free_udp_port()
    sitl = sitl_factory("--speedup", "1", "--gcs", f"udpout:127.0.0.1:{port}",
                        "--plant-link", link, *extra)
    where = r"plant over shm /dev/shm/qdst-link-" if link == "shm" else r"plant at 127\.0\.0\.1:"
    assert sitl.plant_pid and re.search(where, sitl.banner), sitl.banner
    m = client(port)
    m.wait_heartbeat(timeout=20)
    assert _shm_files(sitl.proc.pid) == []  # unlinked as soon as the plant attached
    return sitl, m


@pytest.mark.parametrize("link", ["shm", "udp"])  # fc-sim's default is shm: keep udp covered
def test_plant_killed_gives_failsafe_not_a_hang(sitl_factory, link):
    sitl, m = _start(sitl_factory, link=link)
    os.kill(sitl.plant_pid, signal.SIGKILL)
    text = wait_for(m, lambda t: "Plant link lost" in t.text, "STATUSTEXT", 15)
    assert text.severity <= MAV.MAV_SEVERITY_CRITICAL
    wait_for(m, lambda h: h.system_status == MAV.MAV_STATE_CRITICAL, "HEARTBEAT", 10)
    # still serving the ground station
    m.mav.param_request_read_send(m.target_system, m.target_component, b"RTL_ALT", -1)
    wait_for(m, lambda p: p.param_id == "RTL_ALT", "PARAM_VALUE", 10)
    assert sitl.proc.poll() is None
    err = sitl.stop()
    assert sitl.proc.returncode == 0, err
    assert _shm_files(sitl.proc.pid) == []


def test_fc_killed_plant_exits_and_nothing_is_left(sitl_factory):
    sitl, _m = _start(sitl_factory, "--cpu-affinity", "none")
    sitl.proc.kill()
    sitl.proc.wait()
    assert _wait_gone(sitl.plant_pid, 30)  # its idle timeout (3 s) ends it
    assert _shm_files(sitl.proc.pid) == []


def test_fc_terminated_stops_plant_and_nothing_is_left(sitl_factory):
    sitl, _m = _start(sitl_factory)
    err = sitl.stop()
    assert sitl.proc.returncode == 0, err
    assert "shm plant link:" in err and "missed deadlines" in err
    assert _wait_gone(sitl.plant_pid, 10)
    assert _shm_files(sitl.proc.pid) == []
