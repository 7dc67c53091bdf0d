"""Helpers for tests that start fc-sim as a real process and talk MAVLink to it over 127.0.0.1."""
import os
from pathlib import Path
import re
import signal
import subprocess
import tempfile
import sys
import threading
import time

import pytest

os.environ["MAVLINK20"] = "1"  # pymavlink reads this at import: speak MAVLink 2 like the vehicle
from pymavlink import mavutil  # noqa: E402

from netports import free_udp_port, free_udp_ports  # noqa: E402,F401 (used by the tests here)


def _drain(stream, into: list) -> None:
    """Read a child's pipe to its end in a thread, so a chatty child never blocks on a
    full pipe; what it wrote is kept for the test's error messages."""
    for line in iter(stream.readline, ""):
        into.append(line)


class Sitl:
    """fc-sim started with its own plant; stopped by PID (terminate, then kill)."""

    def __init__(self, *args: str, env: dict | None = None, cwd=None):
        if "--bin-dir" not in args:     # the DataFlash logs of a test go to a temporary folder
            args = (*args, "--bin-dir", tempfile.mkdtemp(prefix="fcsim-logs-"))
        self.proc = subprocess.Popen([sys.executable, "-m", "fcsim.cli", *args],
                                     stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                                     env=env, cwd=cwd)
        self.banner, m = "", None
        for _ in range(50):  # warnings may come before the banner line
            line = self.proc.stderr.readline()
            if not line:
                break
            if line.startswith("fc-sim:"):
                self.banner = line
                m = re.search(r"\(pid (\d+)\)", line)
                break
        self.plant_pid = int(m.group(1)) if m else None
        self._err: list[str] = []
        self._drains = [threading.Thread(target=_drain, args=(f, into), daemon=True)
                        for f, into in ((self.proc.stderr, self._err), (self.proc.stdout, []))]
        for t in self._drains:
            t.start()

    def stderr_so_far(self) -> str:
        """What fc-sim wrote on stderr after its banner, up to now."""
        return "".join(self._err)

    def stop(self) -> str:
        """Stop fc-sim (SIGTERM, then SIGKILL) and its plant; fc-sim's stderr after the banner."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        for t in self._drains:
            t.join(10)
        for f in (self.proc.stderr, self.proc.stdout):
            f.close()
        err = "".join(self._err)
        if self.plant_pid is not None:
            try:
                os.kill(self.plant_pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        return err


@pytest.fixture
def sitl_factory():
    started = []

    def start(*args, env=None, cwd=None):
        s = Sitl(*args, env=env, cwd=cwd)
        started.append(s)
        return s
    yield start
    for s in started:
        s.stop()


def child_pids(pid: int) -> list[int]:
    """The children of process ``pid`` (every thread's, /proc)."""
    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        out += [int(c) for c in (task / "children").read_text().split()]
    return out


def cmdline(pid: int) -> str:
    """Process ``pid``'s command line ("" once it has ended)."""
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except (FileNotFoundError, ProcessLookupError):
        return ""


def client(port: int) -> "mavutil.mavfile":
    return mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)


def wait_ready_to_arm(conn, timeout_s=60.0):
    """Wait for the vehicle's pre-arm checks to pass (SYS_STATUS's PREARM_CHECK health bit),
    as ArduPilot's autotest ``wait_ready_to_arm`` does: the estimator needs about a second
    of simulated time after the start (docs/estimator.md)."""
    bit = mavutil.mavlink.MAV_SYS_STATUS_PREARM_CHECK
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        msg = conn.recv_match(type="SYS_STATUS", blocking=True, timeout=1.0)
        if msg is not None and msg.onboard_control_sensors_health & bit:
            return
    raise AssertionError(f"not ready to arm within {timeout_s} s")


def wait_for(conn, predicate, msg_type, timeout_s=30.0):
    """Receive msg_type until predicate(msg) is true; fail after timeout_s of wall time."""
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        msg = conn.recv_match(type=msg_type, blocking=True, timeout=1.0)
        if msg is not None and predicate(msg):
            return msg
    raise AssertionError(f"no {msg_type} satisfying the condition within {timeout_s} s")


def command_long(conn, cmd, *params, timeout_s=20.0, resend_s=1.5):
    """COMMAND_LONG ``cmd`` to vehicle 1, resent with ``confirmation`` counting up every
    ``resend_s`` until its COMMAND_ACK arrives, as the MAVLink command protocol has a
    ground station do (a datagram can be lost: at --speedup 0 the vehicle's telemetry can
    overrun this socket's buffer while the test waits); the ACK's result."""
    args = list(params) + [0] * (7 - len(params))
    deadline = time.time() + timeout_s
    confirmation = 0
    while time.time() < deadline:
        conn.mav.command_long_send(1, 1, cmd, confirmation, *args)
        resend = min(deadline, time.time() + resend_s)
        while time.time() < resend:
            msg = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
            if msg is not None and msg.command == cmd:
                return msg.result
        confirmation = min(confirmation + 1, 255)
    raise AssertionError(f"no COMMAND_ACK for command {cmd} within {timeout_s} s")


def upload_mission(conn, items, timeout_s=10.0):
    """Upload items (frame, command, p1, p2, p3, p4, x_degE7_or_m, y, z) with item 0 = home.

    Returns the MISSION_ACK type (MAV_MISSION_RESULT). Plain MAVLink mission protocol.
    """
    ml = mavutil.mavlink
    home = (ml.MAV_FRAME_GLOBAL, ml.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, 0, 0, 0, 0)
    all_items = [home, *items]
    conn.mav.mission_count_send(conn.target_system, conn.target_component, len(all_items),
                                ml.MAV_MISSION_TYPE_MISSION)
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        msg = conn.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"],
                              blocking=True, timeout=1.0)
        if msg is None:
            continue
        if msg.get_type() == "MISSION_ACK":
            return msg.type
        frame, cmd, p1, p2, p3, p4, x, y, z = all_items[msg.seq]
        conn.mav.mission_item_int_send(conn.target_system, conn.target_component, msg.seq, frame,
                                       cmd, 0, 1, p1, p2, p3, p4, int(x), int(y), z,
                                       ml.MAV_MISSION_TYPE_MISSION)
    raise AssertionError("mission upload: no MISSION_ACK")


def ne_to_latlon_e7(n_m, e_m, home):
    import pymap3d
    lat, lon, _ = pymap3d.ned2geodetic(n_m, e_m, 0.0, *home)
    return int(round(lat * 1e7)), int(round(lon * 1e7))
