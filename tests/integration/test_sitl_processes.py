"""Process life cycle: the plant on its own, the plant stopping with the FC, .parm files."""
import os
import re
import signal
import subprocess
import sys
import time

from conftest import Sitl, client, free_udp_port, mavutil, wait_for

MAV = mavutil.mavlink


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie child of a dead parent is reaped by init; treat "exists" as alive
    return True


def _wait_gone(pid, timeout_s):
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        if not _alive(pid):
            return True
        time.sleep(0.1)
    return False


def test_plant_stops_when_fc_is_terminated(sitl_factory):
    port = free_udp_port()
    sitl = sitl_factory("--speedup", "1", "--gcs", f"udpout:127.0.0.1:{port}")
    client(port).wait_heartbeat(timeout=20)
    err = sitl.stop()
    assert sitl.proc.returncode == 0, err
    assert "ticks" in err and "missed deadlines" in err  # timing report at exit
    assert _wait_gone(sitl.plant_pid, 5)


def test_plant_stops_by_itself_when_fc_is_killed(sitl_factory):
    port = free_udp_port()
    sitl = sitl_factory("--speedup", "1", "--gcs", f"udpout:127.0.0.1:{port}")
    client(port).wait_heartbeat(timeout=20)
    sitl.proc.kill()
    sitl.proc.wait()
    assert _wait_gone(sitl.plant_pid, 10)


def test_fc_attaches_to_a_plant_started_elsewhere(sitl_factory):
    plant = subprocess.Popen([sys.executable, "-m", "sitl.server", "--bind", "127.0.0.1:0",
                              "--idle-timeout", "5"], stdout=subprocess.PIPE, text=True)
    try:
        line = plant.stdout.readline()
        addr = re.search(r"listening on (127\.0\.0\.1:\d+)", line).group(1)
        port = free_udp_port()
        sitl = sitl_factory("--speedup", "0", "--plant-addr", addr, "--gcs",
                            f"udpout:127.0.0.1:{port}", "--duration", "3")
        m = client(port)
        m.wait_heartbeat(timeout=20)
        sitl.proc.wait(30)
        assert sitl.proc.returncode == 0
        assert plant.wait(10) == 0  # the FC said BYE
    finally:
        if plant.poll() is None:
            plant.kill()
            plant.wait()


def test_parm_file_loads_and_bad_one_is_refused(tmp_path, sitl_factory):
    good = tmp_path / "good.parm"
    good.write_text("# ArduPilot style\nRTL_ALT 2500\nWPNAV_SPEED,800\nSERIAL0_BAUD 115\n")
    port = free_udp_port()
    sitl_factory("--speedup", "5", "--params", str(good), "--gcs", f"udpout:127.0.0.1:{port}")
    m = client(port)
    m.wait_heartbeat(timeout=20)
    m.mav.param_request_read_send(m.target_system, m.target_component, b"RTL_ALT", -1)
    p = wait_for(m, lambda p: p.param_id == "RTL_ALT", "PARAM_VALUE", 10)
    assert p.param_value == 2500.0
    bad = tmp_path / "bad.parm"
    bad.write_text("RTL_ALT 1\n")  # below the 200 cm minimum
    r = subprocess.run([sys.executable, "-m", "fcsim.cli", "--params", str(bad), "--duration", "1"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "RTL_ALT" in r.stderr


def test_mistyped_option_is_a_clear_error():
    r = subprocess.run([sys.executable, "-m", "fcsim.cli", "--speedupp", "2"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "No such option" in r.stderr


def _fc_sim(*args, timeout=90):
    return subprocess.run([sys.executable, "-m", "fcsim.cli", "--no-param-store", "--duration",
                           "1", *args], capture_output=True, text=True, timeout=timeout)


def test_malformed_gcs_endpoint_is_a_usage_error():
    for bad, why in (("udpin:127.0.0.1:99999", "0..65535"), ("udpot:127.0.0.1:14550", "scheme"),
                     ("udpout:127.0.0.1", "HOST:PORT"), ("/dev/ttyUSB0,fast", "BAUD")):
        r = _fc_sim("--gcs", bad)
        assert r.returncode == 2 and "--gcs" in r.stderr and why in r.stderr, (bad, r.stderr)
        assert "Traceback" not in r.stderr


def test_endpoint_that_cannot_be_opened_is_a_clear_error_before_any_plant_starts(tmp_path):
    import socket
    bound = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    bound.bind(("127.0.0.1", 0))  # bound, never listening: a connect is refused
    closed = bound.getsockname()[1]
    for ep, why in ((str(tmp_path / "no-such-tty") + ",57600", "No such file"),
                    (f"tcp:127.0.0.1:{closed}", "refused")):
        r = _fc_sim("--gcs", ep)
        assert r.returncode == 1, r.stderr
        assert f"cannot open MAVLink endpoint '{ep}'" in r.stderr and why in r.stderr, r.stderr
        assert "Traceback" not in r.stderr
        assert "plant" not in r.stderr  # refused before a plant process was started
    bound.close()


def test_on_the_air_while_it_boots_and_nothing_sent_meanwhile_is_lost():
    """The first HEARTBEAT comes while fc-sim still loads (MAV_STATE_BOOT, as ArduPilot
    while it initialises); a PARAM_REQUEST_LIST sent at once on it is answered in full
    (no re-request) once the bridge runs, and the vehicle then reports STANDBY."""
    port = free_udp_port()
    conn = client(port)
    proc = subprocess.Popen([sys.executable, "-m", "fcsim.cli", "--no-param-store", "--speedup",
                             "0", "--gcs", f"udpout:127.0.0.1:{port}"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=60)
        assert hb is not None and hb.system_status == MAV.MAV_STATE_BOOT
        conn.mav.param_request_list_send(1, 1)
        got, count = set(), None
        deadline = time.time() + 60
        while (count is None or len(got) < count) and time.time() < deadline:
            msg = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0)
            if msg is not None:
                count = msg.param_count
                got.add(msg.param_index)
        assert count is not None and count > 100 and got == set(range(count))
        wait_for(conn, lambda m: m.system_status == MAV.MAV_STATE_STANDBY, "HEARTBEAT", 30)
    finally:
        conn.close()
        proc.terminate()
        err = proc.communicate(timeout=30)[1]
        m = re.search(r"\(pid (\d+)\)", err)
        if m and not _wait_gone(int(m.group(1)), 10):
            os.kill(int(m.group(1)), signal.SIGKILL)


def _children(pid):
    out = []
    for task in os.listdir(f"/proc/{pid}/task"):
        try:
            with open(f"/proc/{pid}/task/{task}/children") as fh:
                out += [int(x) for x in fh.read().split()]
        except OSError:
            pass
    return out


def test_terminated_while_it_starts_it_stops_its_plant_first():
    """SIGTERM on the first (boot) HEARTBEAT, while fc-sim still loads and its plant too:
    fc-sim stops the plant by its PID before it exits (it used to die at once, leaving the
    plant loading on as an orphan), and leaves no shared-memory file behind."""
    port = free_udp_port()
    conn = client(port)
    proc = subprocess.Popen([sys.executable, "-m", "fcsim.cli", "--no-param-store", "--speedup",
                             "0", "--gcs", f"udpout:127.0.0.1:{port}"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    plants = []
    try:
        hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=60)
        assert hb is not None and hb.system_status == MAV.MAV_STATE_BOOT
        deadline = time.time() + 10
        while not plants and time.time() < deadline:
            plants = _children(proc.pid)
        assert plants, "no plant process started"
        proc.send_signal(signal.SIGTERM)
        err = proc.communicate(timeout=30)[1]
        assert proc.returncode in (0, 143), (proc.returncode, err)   # not killed by it
        assert "Traceback" not in err
        assert not [p for p in plants if _alive(p)]      # reaped before fc-sim exited
        assert not [f for f in os.listdir("/dev/shm") if f.startswith(f"qdst-link-{proc.pid}-")]
    finally:
        conn.close()
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        for p in plants:
            if _alive(p):
                os.kill(p, signal.SIGKILL)
