"""sitl-plant --shm: the lockstep server over the shared-memory channel, driven through
ShmPlantPort from this process (the plant a real child process)."""
from __future__ import annotations

import math
import os
import signal
import subprocess
import sys

import pytest

from vehicle.plant_link import sensors_of

from fc.runtime.plant_port import PlantLostError, PlantPort
from fc.runtime.shm_plant_port import ShmPlantPort
from sitl import Plant, SensorNoise, sense
from sitl.process import running_shm
from vehicle.airframe import THESIS_AIRFRAME as A
from vehicle.shm_file import _pid_alive, shm_supported
from vehicle.shm_link import ShmChannel
from truth import truth_params  # noqa: E402 - the logic flies on the truth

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
                                   ref.battery_reading, sensors_of(ref.observation()))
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


def test_split_exchange_is_exchange_in_two_halves():
    """send_servo + receive_state: the same (state, sample) as exchange, bit for bit; with
    want_state=False the same sample and no state."""
    ref = Plant()
    with running_shm() as (proc, channel):
        port = ShmPlantPort(channel, proc.pid)
        port.hello()
        for i in range(1, 301):
            cmd = command(i)
            assert not port.pending
            port.send_servo(i, DT, cmd)
            assert port.pending
            want = ref.step(cmd, DT)
            want_sample = sense(want, A, SensorNoise(), None, ref.accel_ned_m_s2,
                                ref.battery_reading, sensors_of(ref.observation()))
            state, sample = port.receive_state(want_state=i % 2 == 0)
            assert state == (want if i % 2 == 0 else None), f"frame {i}"
            assert sample == want_sample, f"frame {i}"
        state, _ = port.exchange(301, DT, command(301))   # the whole form still works after
        assert state == ref.step(command(301), DT)
        assert (port.exchanges, port.ignored) == (301, 0)
        with pytest.raises(RuntimeError, match="without a pending send_servo"):
            port.receive_state()
        port.send_servo(302, DT, (math.nan, HOVER, HOVER, HOVER))   # raises nothing here...
        with pytest.raises(ValueError, match="finite"):              # ...but where exchange would
            port.receive_state()
        port.bye()
        out = finish(proc)
    assert "stepped=301" in out


@pytest.mark.parametrize("watch_pid", [True, False])
def test_plant_killed_between_send_and_receive_is_plant_lost(watch_pid):
    with running_shm() as (proc, channel):
        port = ShmPlantPort(channel, proc.pid if watch_pid else None, lost_after_s=0.5)
        port.exchange(1, DT, (HOVER,) * 4)
        proc.send_signal(signal.SIGSTOP)      # the plant cannot answer the SERVO sent now
        port.send_servo(2, DT, (HOVER,) * 4)
        proc.kill()
        proc.wait()
        with pytest.raises(PlantLostError, match="SERVO 2: plant process .* exited" if watch_pid
                           else "SERVO 2 from the plant .* within 0.5 s"):
            port.receive_state()
        assert not port.pending
        if watch_pid:  # once lost, always lost: send_servo is silent, receive_state raises
            port.send_servo(3, DT, (HOVER,) * 4)
            with pytest.raises(PlantLostError, match="SERVO 3"):
                port.receive_state()
        port.bye()


def test_flight_loop_plant_killed_while_links_are_served_is_plant_link_lost():
    """FlightLoop at speedup 0 over ShmPlantPort sends SERVO k+1 before serving the links of
    tick k; a plant killed right then (from a link's poll) is the same 'Plant link lost'
    failsafe as a plant killed during an exchange, and the loop keeps serving the links."""
    import threading

    from fc.commands import Arm, FlightMode, SetMode, Takeoff
    from fc.runtime.flight_controller import FlightController
    from fc.runtime.loop import FlightLoop
    from fcsim.scenario import ScenarioLink, TimedCommand

    with running_shm() as (proc, channel):
        port = ShmPlantPort(channel, proc.pid, lost_after_s=5.0)
        fc = FlightController(truth_params(), A)
        scen = ScenarioLink([TimedCommand(0.1, SetMode(FlightMode.GUIDED)),
                             TimedCommand(0.2, Arm()), TimedCommand(0.3, Takeoff(3.0))],
                            fc.commander.handle)
        texts, polls = [], []

        class Killer:
            uses_status = False

            def poll(self, now_s, _status):
                polls.append((now_s, port.pending))
                if len(polls) == 400:
                    proc.kill()
                    proc.wait()
                if len(polls) == 450:   # 50 polls of serving the links after the loss
                    loop.stop()
                return 0

            def send_telemetry(self, now_s, _status):
                pass

            def send_statustext(self, st):
                texts.append(st.text)

        loop = FlightLoop(fc, port, [scen, Killer()], speedup=0)
        guard = threading.Timer(60.0, loop.stop)   # a hang guard only: the Killer stops it
        guard.start()
        loop.run(None)
        guard.cancel()
    assert all(pending for _, pending in polls[:400])   # links served with a SERVO out
    assert texts[-1:] == ["Plant link lost"]   # then LAND (no "Mode" text: ArduCopter sends none)
    assert not loop.plant_ok and fc.commander.mode == FlightMode.LAND
    # killed after sending SERVO 401: lost at its STATE, or (if the plant had answered it
    # already) at the STATE of 402, sent to a dead plant
    ticks = round(fc.last_sample.time_s / DT)
    assert ticks in (400, 401) and port.exchanges == ticks
    assert len(polls) > ticks + 10          # still serving the links after the loss


# An FC stand-in in its own process: create the channel, start the plant on it with its
# stdout in a file, do one exchange, print the plant's pid, then wait to be killed.
FC_STANDIN = r"""
import subprocess, sys, time
from fc.runtime.shm_plant_port import ShmPlantPort
from vehicle.airframe import THESIS_AIRFRAME as A
from vehicle.shm_link import ShmChannel
ch = ShmChannel.create()
with open(sys.argv[1], "w") as out:
    plant = subprocess.Popen([sys.executable, "-m", "sitl.server", "--shm", ch.path,
                              "--idle-timeout", "60"], stdout=out, stderr=subprocess.STDOUT)
while "listening" not in open(sys.argv[1]).read():
    time.sleep(0.01)
ch.unlink()
ShmPlantPort(ch, plant.pid).exchange(1, 0.002, (A.hover_omega_rad_s,) * 4)
print(plant.pid, flush=True)
time.sleep(120)
"""


def test_plant_stops_at_once_when_its_fc_is_killed(tmp_path):
    """The shm plant watches the channel's creator by pid: an FC killed by SIGKILL (no BYE)
    stops the plant within a second, not on its 60 s idle timeout."""
    import time
    log = tmp_path / "plant.out"
    fc = subprocess.Popen([sys.executable, "-c", FC_STANDIN, str(log)], stdout=subprocess.PIPE,
                          text=True)
    plant_pid = None
    try:
        plant_pid = int(fc.stdout.readline())
        fc.kill()
        fc.wait(timeout=30)
        killed_at = time.monotonic()
        while time.monotonic() - killed_at < 30:
            if not _pid_alive(plant_pid):  # gone (or a zombie nobody has reaped yet)
                break
            time.sleep(0.01)
        gone_after_s = time.monotonic() - killed_at
    finally:
        if fc.poll() is None:
            fc.kill()
            fc.wait()
        fc.stdout.close()
        if plant_pid is not None and _pid_alive(plant_pid):  # the test failed: no orphan
            os.kill(plant_pid, signal.SIGKILL)
    text = log.read_text()
    assert f"stopped (FC process {fc.pid} exited)" in text and "stepped=1" in text, text
    assert gone_after_s < 10.0  # the idle timeout would be 60 s
