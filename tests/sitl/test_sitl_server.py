"""sitl-plant: lockstep rules over real loopback UDP against a real server process."""
from __future__ import annotations

import contextlib
import random
import signal
import socket
import struct
import subprocess
import sys
import time

import pytest

from vehicle.plant_link import sensors_of

from sitl import Plant, SensorNoise, sense
from sitl.server import DEFAULT_NOISE, Lockstep, parse_bind
from sitl.process import running
from vehicle.airframe import THESIS_AIRFRAME as A
from vehicle.geometry import X
from vehicle.plant_link import (MAGIC, VERSION, StateFrame, decode, encode_bye, encode_hello, encode_servo,
                                encode_state)
from vehicle.types import VehicleState

DT = 0.002
HOVER = A.hover_omega_rad_s


plant_server = running  # sitl.process.running: start on an ephemeral port, stop by PID


@contextlib.contextmanager
def client(port: int, timeout_s: float = 1.0):
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.connect(("127.0.0.1", port))
    sock.settimeout(timeout_s)
    try:
        yield sock
    finally:
        sock.close()


def ask(sock: socket.socket, data: bytes) -> StateFrame:
    sock.send(data)
    return decode(sock.recv(1024))


def no_reply(sock: socket.socket, data: bytes, wait_s: float = 0.15) -> bool:
    sock.send(data)
    sock.settimeout(wait_s)
    try:
        sock.recv(1024)
        return False
    except socket.timeout:
        return True
    finally:
        sock.settimeout(1.0)


def stop_with_bye(proc: subprocess.Popen, sock: socket.socket) -> str:
    sock.send(encode_bye())
    assert proc.wait(timeout=3) == 0
    return proc.stdout.read()


def command(i: int) -> tuple[float, float, float, float]:
    """Hover-ish: hover speed plus a small, different wobble per rotor."""
    return tuple(HOVER * 1.02 + 5.0 * ((i * (k + 3)) % 7 - 3) for k in range(4))


# ---------------------------------------------------------------- lockstep
def test_500_frames_bit_identical_to_in_process_plant():
    ref = Plant()
    with plant_server() as (proc, port), client(port) as sock:
        hello = ask(sock, encode_hello())
        assert hello.frame == 0 and hello.state == ref.state
        for i in range(1, 501):
            cmd = command(i)
            got = ask(sock, encode_servo(i, DT, cmd))
            want = ref.step(cmd, DT)
            assert got.frame == i
            assert got.state == want, f"frame {i}"
            assert got.sample == sense(want, A, SensorNoise(), None, ref.accel_ned_m_s2,
                                       ref.battery_reading, sensors_of(ref.observation()))
            # the battery monitor travels bit for bit (sitl.battery, default 3S 2200 mAh)
            assert (got.sample.battery_v, got.sample.battery_a, got.sample.battery_used_mah) == (
                ref.battery_reading.voltage_v, ref.battery_reading.current_a,
                ref.battery_reading.used_mah)
        assert got.state.pos_ned_m[2] < -0.01 and not got.state.on_ground  # it did fly
        assert 11.0 < got.sample.battery_v < 12.6 and got.sample.battery_a > 1.0
        assert got.sample.battery_used_mah == pytest.approx(500 * DT * 1.5 / 3.6, rel=0.3)
        out = stop_with_bye(proc, sock)
    assert "stopped (bye)" in out and "stepped=500" in out and "last_frame=500" in out


def test_retransmission_stale_gap_and_counters():
    with plant_server() as (proc, port), client(port) as sock:
        for i in range(1, 6):
            s5 = ask(sock, encode_servo(i, DT, (HOVER * 1.1,) * 4))
        again = ask(sock, encode_servo(5, DT, (HOVER * 1.1,) * 4))
        assert again == s5                       # cached, not stepped: time unchanged
        assert again.state.time_s == pytest.approx(5 * DT)
        assert no_reply(sock, encode_servo(3, DT, (HOVER,) * 4))      # stale
        assert no_reply(sock, encode_servo(6, 0.0, (HOVER,) * 4))     # dt out of (0, 1]
        assert no_reply(sock, encode_servo(6, 1.5, (HOVER,) * 4))
        g = ask(sock, encode_servo(10, DT, (HOVER * 1.1,) * 4))      # 6..9 lost
        assert g.frame == 10 and g.state.time_s == pytest.approx(6 * DT)  # stepped once
        nxt = ask(sock, encode_servo(11, DT, (HOVER * 1.1,) * 4))
        assert nxt.frame == 11 and nxt.state.time_s == pytest.approx(7 * DT)
        h = ask(sock, encode_hello())            # attach: the current counter and state
        assert h.frame == 11 and h.state == nxt.state
        out = stop_with_bye(proc, sock)
    for field in ("stepped=7", "resent=1", "stale=1", "gaps=1", "frames_lost=4", "bad_dt=2",
                  "hellos=1", "malformed=0"):
        assert field in out, out


def test_garbage_does_not_kill_the_server():
    rng = random.Random(1)
    header = struct.pack("<IHHQ", MAGIC, VERSION, 1, 1)
    garbage = [bytes(rng.getrandbits(8) for _ in range(rng.randrange(0, 400))) for _ in range(200)]
    garbage += [header + bytes(rng.getrandbits(8) for _ in range(44)) for _ in range(50)]  # SERVO-sized
    garbage += [b"", header, struct.pack("<IHHQ5dI", MAGIC, VERSION, 1, 1, float("nan"), 1, 1, 1, 1, 0),
                struct.pack("<IHHQ5dI", MAGIC, 1, 1, 1, DT, 1, 1, 1, 1, 0),  # a version-1 SERVO
                encode_state(1, VehicleState(0.0), sense(VehicleState(0.0), A, SensorNoise(),
                                                          None, (0.0, 0.0, 0.0)))]
    with plant_server() as (proc, port), client(port) as sock:
        for g in garbage:
            sock.send(g)
        sock.settimeout(0.5)
        with contextlib.suppress(socket.timeout):  # random SERVO-sized data may step it once:
            while True:                            # drain until 0.5 s without a datagram
                sock.recv(1024)
        sock.settimeout(1.0)
        assert proc.poll() is None
        h = ask(sock, encode_hello())
        r = ask(sock, encode_servo(h.frame + 1, DT, (HOVER,) * 4))
        assert r.frame == h.frame + 1
        out = stop_with_bye(proc, sock)
    assert "malformed=" in out and "malformed=0" not in out


def test_noise_is_seeded_and_reproducible():
    def run(seed: str) -> list:
        with plant_server("--noise", "--noise-seed", seed) as (proc, port), client(port) as sock:
            states = [ask(sock, encode_servo(i, DT, (HOVER,) * 4)) for i in range(1, 21)]
            stop_with_bye(proc, sock)
        return states

    a, b, c = run("4"), run("4"), run("5")
    assert [s.sample for s in a] == [s.sample for s in b]
    assert [s.sample for s in a] != [s.sample for s in c]
    assert [s.state for s in a] == [s.state for s in c]  # noise never touches the truth
    assert a[0].sample.pos_ned_m != a[0].state.pos_ned_m


def test_initial_alt_thesis_model_and_x_frame():
    with plant_server("--model", "thesis", "--frame", "x", "--substeps", "2",
                      "--initial-alt", "5") as (proc, port), client(port) as sock:
        h = ask(sock, encode_hello())
        assert h.state.pos_ned_m == (0.0, 0.0, -5.0) and not h.state.on_ground
        assert h.state.rotor_omega_rad_s == (HOVER,) * 4
        r = ask(sock, encode_servo(1, DT, (HOVER,) * 4))
        ref = Plant("thesis", substeps=2, geometry=X,
                    initial=VehicleState(0.0, pos_ned_m=(0.0, 0.0, -5.0),
                                         rotor_omega_rad_s=(HOVER,) * 4))
        assert r.state == ref.step((HOVER,) * 4, DT)
        stop_with_bye(proc, sock)


# ----------------------------------------------------------------- exiting
def test_bye_exits_zero():
    with plant_server() as (proc, port), client(port) as sock:
        ask(sock, encode_servo(1, DT, (0.0,) * 4))
        out = stop_with_bye(proc, sock)
    assert out.startswith("sitl-plant stopped (bye)")


def test_idle_timeout_exits_zero():
    with plant_server("--idle-timeout", "1") as (proc, port), client(port) as sock:
        ask(sock, encode_hello())
        t0 = time.monotonic()
        assert proc.wait(timeout=5) == 0
        assert 0.8 < time.monotonic() - t0 < 3.0
        assert "stopped (idle timeout)" in proc.stdout.read()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_exits_zero_with_counters(sig):
    with plant_server() as (proc, port), client(port) as sock:
        ask(sock, encode_hello())
        proc.send_signal(sig)
        assert proc.wait(timeout=3) == 0
        out = proc.stdout.read()
    assert f"stopped ({sig.name})" in out and "hellos=1" in out


def test_refuses_non_loopback_bind():
    assert parse_bind("127.0.0.1:0") == ("127.0.0.1", 0)
    assert parse_bind("localhost:9810") == ("127.0.0.1", 9810)
    for bad in ("0.0.0.0:9810", "10.0.0.1:1", "127.0.0.1", "127.0.0.1:70000", "::1:5"):
        with pytest.raises(ValueError):
            parse_bind(bad)
    proc = subprocess.run([sys.executable, "-m", "sitl.server", "--bind", "0.0.0.0:0"],
                          capture_output=True, text=True, timeout=10)
    assert proc.returncode == 2 and "loopback" in proc.stderr


# ------------------------------------------------------- rules, in-process
def test_lockstep_rules_without_socket():
    ls = Lockstep(Plant(), DEFAULT_NOISE, random.Random(0))
    reply, bye = ls.handle(encode_servo(1, DT, (HOVER,) * 4))
    assert not bye and decode(reply).frame == 1 and ls.last_frame == 1
    assert ls.handle(encode_servo(1, DT, (HOVER,) * 4)) == (reply, False)
    assert ls.handle(encode_servo(0, DT, (HOVER,) * 4)) == (None, False)
    assert ls.handle(b"junk") == (None, False)
    assert ls.handle(encode_bye()) == (None, True)
    c = ls.counters
    assert (c.stepped, c.resent, c.stale, c.malformed) == (1, 1, 1, 1)


def test_world_over_real_udp_sets_the_wind_from_the_next_step(tmp_path):
    """A WORLD datagram (SIM_WIND_* values) is applied and answered with the current STATE;
    then a hovering plant with rotor drag is blown downwind, as the same plant in-process
    with the same world is, bit for bit; a WORLD with NaN is dropped."""
    from dataclasses import replace
    from vehicle.plant_link import encode_world
    from vehicle.world import WORLD_DEFAULTS, WORLD_PARAMS
    drag = tmp_path / "drag.toml"
    drag.write_text("[airframe]\nrotor_drag_kg_rad = 9.118e-5\nrotor_height_m = 0.02\n")
    values = list(WORLD_DEFAULTS)
    for name, v in (("SIM_WIND_SPD", 6.0), ("SIM_WIND_DIR", 0.0), ("SIM_WIND_TC", 0.1),
                    ("SIM_WIND_T", 1)):
        values[WORLD_PARAMS.index(name)] = v
    with plant_server("--initial-alt", "10", "--airframe", str(drag)) as (_proc, port), \
            client(port) as sock:
        sock.send(encode_world(values))
        reply = decode(sock.recv(512))
        assert isinstance(reply, StateFrame) and reply.frame == 0
        bad = struct.pack(f"<IHHQ{len(values)}d", MAGIC, VERSION, 6, 0, *([float("nan")] * len(values)))
        sock.send(bad)
        with pytest.raises(socket.timeout):
            sock.recv(512)                                   # dropped, counted malformed
        ref = Plant(airframe=replace(A, rotor_drag_kg_rad=9.118e-5, rotor_height_m=0.02),
                    initial=VehicleState(time_s=0.0, pos_ned_m=(0.0, 0.0, -10.0),
                                         rotor_omega_rad_s=(HOVER,) * 4))
        ref.set_world(values)
        for k in range(1, 3001):                             # 6 s: the wind from 5 s on
            sock.send(encode_servo(k, DT, (HOVER,) * 4))
            got = decode(sock.recv(512))
            ref.advance((HOVER,) * 4, DT)
        assert got.state == ref.state
        assert got.state.vel_ned_m_s[0] < -0.3             # from the north: blown south
