"""Telemetry log: written by the bridge, read back with pymavlink's own tlog reader."""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time

from mavlink_bridge.dialect import mavlink as ml, mavutil  # sets MAVLINK20 first
from mavlink_bridge.tlog import TlogWriter
from test_bridge_signing import KEY, Harness
from test_bridge_sockets import free_udp_port, wait_ack


def read_tlog(path: str) -> list:
    log = mavutil.mavlink_connection(path)
    out = []
    while True:
        m = log.recv_match(blocking=False)
        if m is None:
            break
        if m.get_type() != "BAD_DATA":
            out.append(m)
    log.close()
    return out


def test_tlog_of_an_exchange(tmp_path):
    path = str(tmp_path / "flight.tlog")
    port = free_udp_port()
    client = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
    t0 = time.time()
    h = Harness([f"udpout:127.0.0.1:{port}"], tlog=TlogWriter(path))
    try:
        assert client.wait_heartbeat(timeout=5) is not None
        client.arducopter_arm()
        assert wait_ack(client, ml.MAV_CMD_COMPONENT_ARM_DISARM) is not None
    finally:
        h.close()
        client.close()
    msgs = read_tlog(path)
    types = {(m.get_type(), m.get_srcSystem()) for m in msgs}
    assert ("HEARTBEAT", 1) in types and ("ATTITUDE", 1) in types      # sent
    assert ("COMMAND_LONG", 255) in types                                # received
    assert ("COMMAND_ACK", 1) in types
    stamps = [m._timestamp for m in msgs]
    assert stamps == sorted(stamps) and t0 - 1 < stamps[0] <= stamps[-1] < time.time() + 1
    assert h.bridge.stats["tlog_records"] == len(msgs)


def test_tlog_of_a_signed_link_has_no_signatures(tmp_path):
    path = str(tmp_path / "signed.tlog")
    port = free_udp_port()
    client = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
    client.setup_signing(KEY, sign_outgoing=True)
    h = Harness([f"udpout:127.0.0.1:{port}"], signing_key=KEY, tlog=TlogWriter(path))
    try:
        assert client.wait_heartbeat(timeout=5).get_signed()
        client.arducopter_arm()
        assert wait_ack(client, ml.MAV_CMD_COMPONENT_ARM_DISARM).result == ml.MAV_RESULT_ACCEPTED
    finally:
        h.close()
        client.close()
    msgs = read_tlog(path)                  # CRCs recomputed: every record decodes
    assert any(m.get_type() == "COMMAND_LONG" for m in msgs)
    assert all(not m._header.incompat_flags & ml.MAVLINK_IFLAG_SIGNED for m in msgs)
    raw = open(path, "rb").read()
    assert len(raw) == sum(8 + len(m.get_msgbuf()) for m in msgs)


def _cli_extra_flags() -> list[str]:
    """Keep the test from touching the user's parameter store where the CLI has one."""
    out = subprocess.run([sys.executable, "-m", "fcsim.cli", "--help"], capture_output=True,
                         text=True, timeout=60).stdout
    return ["--no-param-store"] if "--no-param-store" in out else []


def test_tlog_survives_sigkill(tmp_path):
    path = str(tmp_path / "killed.tlog")
    port = free_udp_port()
    client = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
    proc = subprocess.Popen([sys.executable, "-m", "fcsim.cli", "--speedup", "1", "--gcs",
                             f"udpout:127.0.0.1:{port}", "--tlog", path, *_cli_extra_flags()],
                            stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    plant_pid = None
    try:
        line = proc.stderr.readline()
        m = re.search(r"\(pid (\d+)\)", line)
        plant_pid = int(m.group(1)) if m else None
        assert client.wait_heartbeat(timeout=20) is not None
        deadline = time.time() + 3.0
        last_hb = None
        while time.time() < deadline:
            hb = client.recv_match(type="HEARTBEAT", blocking=True, timeout=1.0)
            if hb is not None:
                last_hb = time.time()
        assert last_hb is not None
        killed_at = time.time()
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        if plant_pid is not None:
            try:
                os.kill(plant_pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        client.close()
    msgs = read_tlog(path)
    hbs = [m for m in msgs if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1]
    assert len(hbs) >= 2
    # flushed at least twice a second: nothing older than ~1 s before the kill is missing
    assert hbs[-1]._timestamp > killed_at - 2.0, (hbs[-1]._timestamp, killed_at)
    assert msgs[-1]._timestamp > killed_at - 1.0
