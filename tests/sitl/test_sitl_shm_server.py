"""sitl-plant --shm: the lockstep server over the shared-memory channel, driven through
ShmPlantPort from this process (the plant a real child process)."""
from __future__ import annotations

import math
import os
import signal
import subprocess
import sys

import pytest

from fc.plant_port import PlantLostError, PlantPort
from fc.shm_plant_port import ShmPlantPort
from sitl import Plant, SensorNoise, sense
from sitl.process import running_shm
from vehicle.airframe import THESIS_AIRFRAME as A
from vehicle.shm_link import ShmChannel, shm_supported

pytestmark = pytest.mark.skipif(not shm_supported(), reason="shm link needs x86-64 and /dev/shm")

DT = 0.002
HOVER = A.hover_omega_rad_s


def command(i: int) -> tuple[float, float, float, float]:
    return (HOVER * 1.08, HOVER * 1.02, HOVER * 1.1, HOVER * (1.0 + 0.05 * math.sin(i / 40)))


def finish(proc: subprocess.Popen) -> str:
    out, _err = proc.communicate(timeout=30)
    return out


def test_500_frames_bit_identical_to_in_process_plant_then_bye():
    ref = Plant()
    with running_shm() as (proc, channel):
        port = ShmPlantPort(channel, proc.pid)
        assert isinstance(port, PlantPort)
        frame, state, _ = port.hello()
        assert frame == 0 and state == ref.state
        for i in range(1, 501):
            cmd = command(i)
            state, sample = port.exchange(i, DT, cmd)
            want = ref.step(cmd, DT)
            assert state == want, f"frame {i}"
            assert sample == sense(want, A, SensorNoise(), None, ref.accel_ned_m_s2,
                                   ref.battery_reading)
        assert state.pos_ned_m[2] < -0.01
        again, _ = port.exchange(500, DT, command(500))  # a resend: cached, no step
        assert again == state
        frame, hello_state, _ = port.hello()
        assert frame == 500 and hello_state == state
        assert (port.exchanges, port.retransmissions, port.ignored) == (501, 0, 0)
        port.bye()
        assert proc.wait(timeout=30) == 0
        out = finish(proc)
    assert "stopped (bye)" in out and "stepped=500" in out and "resent=1" in out
    assert "hellos=2" in out and "shm_spin_hits=" in out


def test_dropped_request_is_plant_lost_then_the_link_goes_on():
    """A request the plant drops (dt_s out of range) is never answered: PlantLostError after
    lost_after_s, as over UDP; the plant still serves the next frame."""
    with running_shm() as (proc, channel):
        port = ShmPlantPort(channel, proc.pid, lost_after_s=0.3)
        port.exchange(1, DT, (HOVER,) * 4)
        with pytest.raises(PlantLostError, match="within 0.3 s"):
            port.exchange(2, 2.0, (HOVER,) * 4)
        state, _ = port.exchange(2, DT, (HOVER,) * 4)
        assert state.time_s == pytest.approx(2 * DT)
        port.bye()
        out = finish(proc)
    assert "bad_dt=1" in out and "stepped=2" in out


@pytest.mark.parametrize("watch_pid", [True, False])
def test_plant_killed_raises_plant_lost_without_hanging(watch_pid):
    with running_shm() as (proc, channel):
        port = ShmPlantPort(channel, proc.pid if watch_pid else None, lost_after_s=0.5)
        port.exchange(1, DT, (HOVER,) * 4)
        proc.kill()
        proc.wait()
        with pytest.raises(PlantLostError, match="exited" if watch_pid else "within 0.5 s"):
            port.exchange(2, DT, (HOVER,) * 4)
        if watch_pid:  # once lost, always lost (the loop does not reattach)
            with pytest.raises(PlantLostError):
                port.exchange(2, DT, (HOVER,) * 4)
        port.bye()  # harmless on a dead plant


def test_fc_silent_plant_stops_on_idle_timeout():
    with running_shm("--idle-timeout", "0.3") as (proc, channel):
        port = ShmPlantPort(channel, proc.pid)
        port.exchange(1, DT, (HOVER,) * 4)
        assert proc.wait(timeout=30) == 0  # no BYE: the idle timeout ends it
        out = finish(proc)
    assert "stopped (idle timeout)" in out and "stepped=1" in out


def test_sigterm_stops_with_report_and_exit_0():
    with running_shm() as (proc, channel):
        ShmPlantPort(channel, proc.pid).exchange(1, DT, (HOVER,) * 4)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 0
        out = finish(proc)
    assert "stopped (SIGTERM)" in out


def _plant(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sitl.server", *args], capture_output=True,
                          text=True, timeout=60)


def test_bad_shm_options(tmp_path):
    assert _plant("--shm", str(tmp_path / "missing"), "--bind", "127.0.0.1:0").returncode == 2
    r = _plant("--shm", str(tmp_path / "missing"))
    assert r.returncode == 1 and "cannot attach" in r.stderr
    ch = ShmChannel.create()
    try:
        r = _plant("--shm", ch.path, "--shm-spin-us", "-1")
        assert r.returncode == 2
    finally:
        ch.close()
    assert not os.path.exists(ch.path)
