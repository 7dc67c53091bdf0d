"""fc-sim's DataFlash logs end to end: a flight with fc-sim's defaults leaves a .BIN in its
log folder that mavlogdump.py reads; a ground station downloads it over MAVLink
(LOG_REQUEST_LIST / LOG_ENTRY / LOG_REQUEST_DATA / LOG_DATA / LOG_ERASE, pymavlink on a
real UDP socket) byte for byte; and a SIGKILL leaves a log DFReader reads to the end,
missing at most the last second. Every process is started here and stopped by its PID."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from pymavlink import DFReader, mavutil

from conftest import client, free_udp_port, wait_for
from dataflash.store import list_logs

ML = mavutil.mavlink
FLIGHT = [{"t": 0.5, "cmd": "mode", "mode": "GUIDED"}, {"t": 2.0, "cmd": "arm"},
          {"t": 2.5, "cmd": "takeoff", "alt": 3.0}, {"t": 30.0, "cmd": "land"}]


def _download(conn, log_id: int, size: int, timeout_s: float = 60.0) -> bytes:
    """LOG_REQUEST_DATA for the whole log, then the gaps again, as MAVProxy does."""
    got: dict[int, bytes] = {}
    deadline = time.time() + timeout_s
    ofs, count = 0, 0xFFFFFFFF
    while time.time() < deadline:
        conn.mav.log_request_data_send(conn.target_system, conn.target_component, log_id, ofs,
                                       count)
        while True:
            m = conn.recv_match(type="LOG_DATA", blocking=True, timeout=1.0)
            if m is None:
                break
            assert m.id == log_id
            got[m.ofs] = bytes(m.data[:m.count])
            if m.count < 90:
                break
        data, pos = b"", 0
        while pos in got and got[pos]:
            data += got[pos]
            pos += len(got[pos])
        if pos >= size:
            return data
        ofs, count = pos, 0xFFFFFFFF
    raise AssertionError(f"download of log {log_id} incomplete")


def _list(conn, tries: int = 5):
    """LOG_REQUEST_LIST until a LOG_ENTRY comes (a GCS asks again: over a busy loopback the
    client's socket may be full of telemetry when the answer arrives)."""
    for _ in range(tries):
        while conn.recv_match(blocking=False) is not None:      # drain the backlog
            pass
        conn.mav.log_request_list_send(conn.target_system, conn.target_component, 0, 0xFFFF)
        entry = conn.recv_match(type="LOG_ENTRY", blocking=True, timeout=3.0)
        if entry is not None:
            return entry
    return None


def test_a_flight_leaves_a_log_a_ground_station_downloads_byte_for_byte(sitl_factory,
                                                                        tmp_path):
    port = free_udp_port()
    logs = tmp_path / "logs"
    scen = tmp_path / "flight.json"
    scen.write_text(json.dumps(FLIGHT))
    sitl_factory("--gcs", f"udpout:127.0.0.1:{port}", "--speedup", "10", "--no-param-store",
                 "--scenario", str(scen), "--bin-dir", str(logs))
    conn = client(port)
    conn.wait_heartbeat(timeout=30)
    # while armed nothing is sent (ArduPilot's "might be flying")
    wait_for(conn, lambda m: m.base_mode & ML.MAV_MODE_FLAG_SAFETY_ARMED, "HEARTBEAT", 60)
    conn.mav.log_request_list_send(conn.target_system, conn.target_component, 0, 0xFFFF)
    assert conn.recv_match(type="LOG_ENTRY", blocking=True, timeout=2.0) is None
    # landed and disarmed: the log is closed, listed and served
    wait_for(conn, lambda m: not m.base_mode & ML.MAV_MODE_FLAG_SAFETY_ARMED, "HEARTBEAT", 120)
    time.sleep(0.5)
    on_disk = list_logs(logs)
    assert [i.number for i in on_disk] == [1]
    entry = _list(conn)
    assert entry is not None and (entry.id, entry.num_logs, entry.last_log_num) == (1, 1, 1)
    assert entry.size == on_disk[0].size > 10_000
    assert abs(entry.time_utc - time.time()) < 600
    data = _download(conn, 1, entry.size)
    assert data == on_disk[0].path.read_bytes()
    # a log id that does not exist: no data; LOG_ERASE: the folder is empty
    conn.mav.log_request_data_send(conn.target_system, conn.target_component, 7, 0, 90)
    assert conn.recv_match(type="LOG_DATA", blocking=True, timeout=1.0) is None
    conn.mav.log_erase_send(conn.target_system, conn.target_component)
    for _ in range(50):
        if not list_logs(logs):
            break
        time.sleep(0.1)
    assert list_logs(logs) == []
    entry = _list(conn)
    assert (entry.id, entry.num_logs) == (0, 0)
    # mavlogdump.py read the log before it went
    path = tmp_path / "copy.bin"
    path.write_bytes(data)
    out = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavlogdump", "--types",
                          "ATT,CTUN,PSC", str(path)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.count("CTUN {") > 20, out.stderr


def test_a_sigkill_loses_at_most_the_last_second(sitl_factory, tmp_path):
    port = free_udp_port()
    logs = tmp_path / "logs"
    sitl = sitl_factory("--gcs", f"udpout:127.0.0.1:{port}", "--speedup", "1",
                        "--no-param-store", "--param", "LOG_DISARMED=1", "--bin-dir", str(logs))
    conn = client(port)
    conn.wait_heartbeat(timeout=30)
    last_ms = 0
    deadline = time.time() + 4.0
    while time.time() < deadline:
        m = conn.recv_match(type="ATTITUDE", blocking=True, timeout=1.0)
        if m is not None:
            last_ms = max(last_ms, m.time_boot_ms)
    os.kill(sitl.proc.pid, signal.SIGKILL)
    sitl.proc.wait(10)
    assert last_ms > 2000
    (info,) = list_logs(logs)
    r = DFReader.DFReader_binary(str(info.path))
    last_us, n = 0, 0
    while True:
        m = r.recv_msg()
        if m is None:
            break
        n += 1
        last_us = max(last_us, getattr(m, "TimeUS", 0))
    assert n > 100
    assert last_us / 1000.0 > last_ms - 1000.0, (last_us, last_ms)
