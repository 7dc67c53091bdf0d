"""UdpPlantPort against a real sitl-plant process on loopback; and against silence."""
from __future__ import annotations

import signal
import socket
import subprocess
import sys
import threading
import time

import pytest

from fc.runtime.plant_port import PlantLostError, PlantPort, UdpPlantPort
from sitl.process import running
from vehicle.airframe import THESIS_AIRFRAME as A
from vehicle.plant_link import decode, encode_state
from vehicle.types import SensorSample, VehicleState

DT = 0.002
HOVER = A.hover_omega_rad_s


plant_server = running  # sitl.process.running: start on an ephemeral port, stop by PID


def test_hello_exchange_sequence_and_bye():
    # a reply timeout far above any scheduling delay: the counts below are exact
    with plant_server() as (proc, port), \
            UdpPlantPort(("127.0.0.1", port), reply_timeout_s=2.0, lost_after_s=10.0) as fc:
        assert isinstance(fc, PlantPort)
        frame, state, sample = fc.hello()
        assert frame == 0 and state.on_ground and state.time_s == 0.0
        assert isinstance(sample, SensorSample)
        for i in range(1, 301):
            state, sample = fc.exchange(i, DT, (HOVER * 1.1,) * 4)
        assert state.time_s == pytest.approx(300 * DT) and state.pos_ned_m[2] < 0.0
        assert sample.pos_ned_m == state.pos_ned_m  # noise off: exact
        assert (fc.exchanges, fc.retransmissions, fc.ignored) == (300, 0, 0)
        frame, again, _ = fc.hello()                # attach again: counter continues
        assert frame == 300 and again == state
        fc.exchange(301, DT, (HOVER,) * 4)
        fc.bye()
        assert proc.wait(timeout=3) == 0


def test_second_client_attaches_to_running_plant():
    with plant_server() as (proc, port):
        with UdpPlantPort(("127.0.0.1", port)) as a:
            for i in range(1, 11):
                last, _ = a.exchange(i, DT, (HOVER,) * 4)
        with UdpPlantPort(("127.0.0.1", port)) as b:
            frame, state, _ = b.hello()
            assert frame == 10 and state == last
            nxt, _ = b.exchange(frame + 1, DT, (HOVER,) * 4)
            assert nxt.time_s == pytest.approx(11 * DT)


def test_plant_killed_raises_plant_lost_without_hanging():
    with plant_server() as (proc, port):
        fc = UdpPlantPort(("127.0.0.1", port), reply_timeout_s=0.05, lost_after_s=0.5)
        try:
            fc.exchange(1, DT, (HOVER,) * 4)
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=3)
            t0 = time.monotonic()
            with pytest.raises(PlantLostError, match="SERVO 2"):
                fc.exchange(2, DT, (HOVER,) * 4)
            elapsed = time.monotonic() - t0
            assert 0.45 < elapsed < 5.0         # lost_after_s, plus what a loaded machine adds
            assert 1 <= fc.retransmissions <= 11  # every 50 ms while it waited
        finally:
            fc.close()


def test_retransmits_and_ignores_late_duplicates():
    """A fake plant on loopback: drops the first two requests, then answers with a stale
    STATE and garbage before the right one."""
    fake = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    fake.bind(("127.0.0.1", 0))
    fake.settimeout(2.0)
    st = VehicleState(0.1)
    sm = SensorSample(0.1, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3)
    try:
        with UdpPlantPort(fake.getsockname(), reply_timeout_s=0.02, lost_after_s=1.0) as fc:
            def plant():
                for _ in range(3):
                    data, addr = fake.recvfrom(512)
                assert decode(data).frame == 7
                fake.sendto(encode_state(6, st, sm), addr)   # late duplicate
                fake.sendto(b"garbage", addr)
                fake.sendto(encode_state(7, st, sm), addr)

            t = threading.Thread(target=plant)
            t.start()
            state, sample = fc.exchange(7, DT, (HOVER,) * 4)
            t.join(timeout=2)
            assert state == st and sample == sm
            assert fc.retransmissions >= 2 and fc.ignored == 2
    finally:
        fake.close()


def test_hello_to_nobody_raises_plant_lost():
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()  # a loopback port nobody listens on
    with UdpPlantPort(("127.0.0.1", port), reply_timeout_s=0.02, lost_after_s=0.2) as fc:
        t0 = time.monotonic()
        with pytest.raises(PlantLostError):
            fc.hello()
        assert time.monotonic() - t0 < 5.0  # lost_after_s 0.2 s, not a hang


def test_port_rejects_non_loopback_and_non_finite():
    with pytest.raises(ValueError):
        UdpPlantPort(("10.0.0.1", 9810))
    with pytest.raises(ValueError):
        UdpPlantPort(("127.0.0.1", 9810), reply_timeout_s=2.0, lost_after_s=1.0)
    with UdpPlantPort(("127.0.0.1", 9)) as fc:
        with pytest.raises(ValueError):
            fc.exchange(1, float("nan"), (HOVER,) * 4)
