"""The plant's fast paths against the reference objects and codecs, bit for bit.

``Plant.advance`` / ``observation`` / ``state_datagram``, the compiled ``plant_tick``,
``Lockstep.handle``'s SERVO fast path, ``InProcessPlantPort`` and the numba
``BatchPlant`` are checked against what the code did before them: ``Plant.step``
returning a freshly built ``VehicleState``, ``sitl.sensors.sense`` and
``vehicle.plant_link.encode_state``. Every comparison is exact (bytes or ``==`` on
floats), so a single differing bit fails.
"""
from __future__ import annotations

import functools
import importlib.util
import math
import random
import struct
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from fcsim.inprocess_port import InProcessPlantPort
from sitl import Plant, SensorNoise, sense
from sitl.batch import BatchPlant
from sitl.battery import Battery, BatteryParams, motor_power_w, pack_current_a
from sitl.sensors import NO_NOISE, add_noise, observation
from sitl.server import Lockstep
from vehicle.airframe import THESIS_AIRFRAME as A
from vehicle.geometry import X
from vehicle.plant_link import sensors_of
from vehicle.plant_link import (ServoFrame, StateFrame, decode, encode_servo, encode_state,
                                encode_state_values, exact_sample_from_values,
                                sample_from_values, state_from_values, state_values)
from vehicle.slot_new import new_sensor_sample, new_vehicle_state
from vehicle.types import SensorSample, VehicleState

HAVE_NUMBA = importlib.util.find_spec("numba") is not None
needs_numba = pytest.mark.skipif(not HAVE_NUMBA, reason="numba is not installed")
BACKENDS = ["python", pytest.param("numba", marks=needs_numba)]

DT = 0.002
H = A.hover_omega_rad_s
NAN, INF = math.nan, math.inf
NOISE = SensorNoise(0.01, 0.02, 0.002, 0.01, 0.05)


def manoeuvre(i: int) -> list[float]:
    """3 s at 500 Hz: ground, lift-off, wobbling climb, NaN/inf and over-range commands,
    descent and landing (as tests/sitl/test_sitl_jit.py, shorter)."""
    t = i * DT
    if t < 0.3:
        return [0.0, 0.0, 0.0, 0.0]
    if 1.0 <= t < 1.03:
        return [NAN, H * 1.1, INF, -INF]
    if 1.3 <= t < 1.35:
        return [1e6, H, 0.5 * H, -50.0]
    if 1.8 <= t < 2.8:
        return [H * 0.85] * 4
    return [H * (1.12 + 0.08 * math.sin(3.0 * t + 1.3 * k)) for k in range(4)]


def reference_datagram(plant: Plant, frame: int, noise=NO_NOISE, rng=None) -> bytes:
    """What Lockstep sent before the fast path: encode_state of the state and sense(),
    with the plant's raw sensor block (its models: tests/sitl/test_sitl_sensor_models.py)."""
    st = plant.state
    return encode_state(frame, st, sense(st, plant.airframe, noise, rng, plant.accel_ned_m_s2,
                                         plant.battery_reading, sensors_of(plant.observation())))


CONFIGS = [
    {},
    {"substeps": 3, "geometry": X},
    {"ideal_actuator": True},
    {"battery": None},
    {"initial": VehicleState(0.0, pos_ned_m=(0.0, 0.0, -3.0), euler_rad=(0.2, -0.1, 2.5),
                             rates_b_rad_s=(0.5, -0.3, 0.2), rotor_omega_rad_s=(H,) * 4)},
]
CONFIG_IDS = ["default", "x-sub3", "ideal", "no-battery", "airborne"]


# ------------------------------------------------------------------ scalar plant
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("kw", CONFIGS, ids=CONFIG_IDS)
def test_advance_observation_and_datagram_match_the_reference(backend, kw):
    ref = Plant(backend="python", **kw)
    fast = Plant(backend=backend, **kw)
    assert fast.state_datagram(0) == reference_datagram(ref, 0)
    seen_ground = seen_air = False
    for i in range(1500):
        cmd = manoeuvre(i)
        s_ref = ref.step(cmd, DT)
        fast.advance(cmd, DT)
        st = fast.state
        assert st == s_ref and st is fast.state            # built once, then cached
        assert fast.time_s == ref.time_s and fast.on_ground == ref.on_ground
        assert fast.command_rad_s == ref.command_rad_s
        assert fast.accel_ned_m_s2 == ref.accel_ned_m_s2
        assert fast.battery_reading == ref.battery_reading
        want = observation(s_ref, A, ref.accel_ned_m_s2, ref.battery_reading)
        got = fast.observation()
        assert struct.pack("<35d", *got[:35]) == struct.pack("<35d", *want[:35])
        assert got[35:] == ref.observation()[35:] and all(map(math.isfinite, got[35:]))
        if i % 7 == 0:
            assert fast.state_datagram(i + 1) == reference_datagram(ref, i + 1)
        seen_ground |= st.on_ground
        seen_air |= not st.on_ground
    assert seen_air and (seen_ground or "initial" in kw or kw.get("ideal_actuator"))
    if kw.get("battery", 1) is not None:
        assert fast.battery.used_mah == ref.battery.used_mah > 0.0
        assert fast.battery.soc == ref.battery.soc


@pytest.mark.parametrize("backend", BACKENDS)
def test_dt_zero_and_errors_leave_the_plant_as_the_reference(backend):
    ref, fast = Plant(backend="python"), Plant(backend=backend)
    for p in (ref, fast):
        p.advance([H * 1.3] * 4, DT)
        p.advance([H * 0.2, H, 500.0, NAN], 0.0)          # dt = 0: commands and battery only
    assert fast.state == ref.state and fast.command_rad_s == ref.command_rad_s
    assert fast.battery_reading == ref.battery_reading
    for bad in ([1.0, 2.0, 3.0], [1.0] * 5):
        with pytest.raises(ValueError, match="need 4"):
            fast.advance(bad, DT)
    with pytest.raises(ValueError, match="dt_s"):
        fast.advance([H] * 4, -1.0)
    with pytest.raises(ValueError, match="dt_s"):
        fast.advance([H] * 4, NAN)
    assert fast.state == ref.state


@pytest.mark.parametrize("backend", BACKENDS)
def test_battery_overflow_raises_like_python_and_keeps_the_charge(backend):
    """Ideal actuator, 1e120 rad/s: abs(w) ** 3 overflows in the battery update. The Python
    path raises OverflowError after the state and clock moved, the charge unchanged."""
    ref = Plant(backend="python", ideal_actuator=True,
                initial=VehicleState(0.0, pos_ned_m=(0.0, 0.0, -50.0)))
    fast = Plant(backend=backend, ideal_actuator=True,
                 initial=VehicleState(0.0, pos_ned_m=(0.0, 0.0, -50.0)))
    before = fast.battery_reading
    for p in (ref, fast):
        with pytest.raises(OverflowError):
            p.advance([1e120] * 4, DT)
    assert fast.battery_reading == before == ref.battery_reading
    assert fast.time_s == ref.time_s == DT
    assert fast.state_datagram(3) == reference_datagram(ref, 3)


def test_thesis_model_observation_matches_sense():
    p = Plant("thesis", initial=VehicleState(0.0, pos_ned_m=(0.0, 0.0, -2.0),
                                             euler_rad=(0.1, 0.2, 3.0)))
    for i in range(200):
        p.advance([H * (1.0 + 0.01 * math.sin(i + k)) for k in range(4)], DT)
        assert p.state_datagram(i) == reference_datagram(p, i)


def test_battery_step_is_update_bit_for_bit():
    rng = random.Random(5)
    params = BatteryParams(cells=4, capacity_mah=20.0, r_cell_ohm=0.02, initial_soc=0.3)
    a, b = Battery(params, A.kd_nm_s2_rad2), Battery(params, A.kd_nm_s2_rad2)
    for _ in range(3000):
        w = [rng.uniform(-450.0, 450.0) for _ in range(4)]
        # the reference arithmetic, as Battery.update did it before Battery.step existed
        current = pack_current_a(motor_power_w(w, a.kd, a.params.motor_efficiency), a.ocv_v,
                                 a.params.resistance_ohm, a.params.avionics_a)
        a.used_mah += current * 0.05 / 3.6
        voltage = a.ocv_v - current * a.params.resistance_ohm
        r = b.update(w, 0.05)
        assert (r.voltage_v, r.current_a, r.used_mah) == (voltage, current, a.used_mah)
        assert r is b.reading
    assert b.soc < 0.0  # went past empty: the flat part of the OCV curve is covered too


# ---------------------------------------------------------------------- Lockstep
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("noise", [NO_NOISE, NOISE], ids=["exact", "noisy"])
def test_lockstep_replies_are_the_reference_bytes(backend, noise):
    ref = Plant(backend="python")
    rng_ref = random.Random(11)
    ls = Lockstep(Plant(backend=backend), noise, random.Random(11))
    assert ls.cached_state == reference_datagram(ref, 0, noise, rng_ref)
    for i in range(1, 1200):
        cmd = [w if math.isfinite(w) else 0.0 for w in manoeuvre(i)]
        reply, bye = ls.handle(encode_servo(i, DT, cmd))
        ref.step(cmd, DT)
        assert not bye and reply == reference_datagram(ref, i, noise, rng_ref), f"frame {i}"
    assert ls.counters.stepped == 1199 and ls.last_frame == 1199


@pytest.mark.parametrize("backend", BACKENDS)
def test_lockstep_fast_path_keeps_the_link_rules(backend):
    ls = Lockstep(Plant(backend=backend))
    c = ls.counters
    r1, _ = ls.handle(encode_servo(1, DT, (H,) * 4))
    assert ls.handle(encode_servo(1, DT, (H,) * 4)) == (r1, False) and c.resent == 1
    assert ls.handle(encode_servo(0, DT, (H,) * 4)) == (None, False) and c.stale == 1
    assert ls.handle(encode_servo(2, 2.0, (H,) * 4)) == (None, False) and c.bad_dt == 1
    good = bytearray(encode_servo(2, DT, (H,) * 4))
    bad = bytearray(good)
    struct.pack_into("<d", bad, 24, NAN)                     # non-finite command
    assert ls.handle(bytes(bad)) == (None, False) and c.malformed == 1
    bad = bytearray(good)
    bad[0] ^= 0xFF                                           # bad magic
    assert ls.handle(bytes(bad)) == (None, False) and c.malformed == 2
    bad = bytearray(good)
    struct.pack_into("<H", bad, 4, 1)                        # version 1
    assert ls.handle(bytes(bad)) == (None, False) and c.malformed == 3
    bad = bytearray(good)
    struct.pack_into("<H", bad, 6, 2)                        # a STATE type with SERVO size
    assert ls.handle(bytes(bad)) == (None, False) and c.malformed == 4
    r5, _ = ls.handle(encode_servo(5, DT, (H,) * 4))
    assert r5 is not None and c.gaps == 1 and c.frames_lost == 3 and c.stepped == 2
    msg = decode(r5)
    assert msg.frame == 5 and msg.state == ls.plant.state
    assert type(decode(bytes(good))) is ServoFrame


@pytest.mark.parametrize("backend", BACKENDS)
def test_lockstep_plant_error_on_the_fast_path(backend):
    """A step the plant refuses (battery overflow) is dropped and counted; the frame
    counter stays, so the FC's retransmission steps again (as before the fast path)."""
    plant = Plant(backend=backend, ideal_actuator=True,
                  initial=VehicleState(0.0, pos_ned_m=(0.0, 0.0, -50.0)))
    ls = Lockstep(plant)
    assert ls.handle(encode_servo(1, DT, (1e120,) * 4)) == (None, False)
    assert ls.counters.plant_errors == 1 and ls.last_frame == 0 and ls.counters.stepped == 0
    reply, _ = ls.handle(encode_servo(1, DT, (H,) * 4))
    assert reply is not None and ls.last_frame == 1 and plant.time_s == 2 * DT


@pytest.mark.parametrize("backend", BACKENDS)
def test_advance_values_is_advance(backend):
    a, b = Plant(backend=backend), Plant(backend=backend)
    for i in range(300):
        w = [float(v) for v in manoeuvre(i)]
        a.advance(w, DT)
        b.advance_values(*w, DT)
        assert a.state_datagram(i) == b.state_datagram(i)
    for bad in (-DT, NAN, INF):
        with pytest.raises(ValueError, match="dt_s"):
            b.advance_values(H, H, H, H, bad)
    assert a.state == b.state


# --------------------------------------------------------------- in-process port
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("noise", [SensorNoise(), NOISE], ids=["exact", "noisy"])
def test_inprocess_port_matches_step_and_sense(backend, noise):
    ref = Plant(backend="python")
    rng = random.Random(3)
    port = InProcessPlantPort(Plant(backend=backend), noise, seed=3)
    frame, st, smp = port.hello()
    assert frame == 0 and st == ref.state
    assert smp == sense(ref.state, A, noise, rng, ref.accel_ned_m_s2, ref.battery_reading,
                        sensors_of(ref.observation()))
    for i in range(1, 800):
        cmd = manoeuvre(i)
        st, smp = port.exchange(i, DT, cmd)
        s_ref = ref.step(cmd, DT)
        want = sense(s_ref, A, noise, rng, ref.accel_ned_m_s2, ref.battery_reading,
                     sensors_of(ref.observation()))
        assert st == s_ref and smp == want, f"frame {i}"
        assert type(st) is VehicleState and type(smp) is SensorSample
    if noise == SensorNoise():  # cached: a retransmission hands out the same objects
        again = port.exchange(799, DT, manoeuvre(799))
        assert again[0] is st and again[1] is smp
        port.plant.reset(VehicleState(0.0, pos_ned_m=(0.0, 0.0, -1.0)))  # rebuilt after a reset
        assert port.hello()[1].pos_ned_m == (0.0, 0.0, -1.0)


# ------------------------------------------------------------------- plant link
def test_fast_constructors_and_values_round_trip():
    st = VehicleState(1.5, (1.0, 2.0, -3.0), (0.1, -0.2, 0.3), (0.01, -0.02, 3.1),
                      (0.4, 0.5, -0.6), (190.0, 191.0, 192.0, 193.0), True)
    sm = SensorSample(1.5, (1.1, 2.1, -3.1), (0.2, -0.1, 0.4), (0.02, -0.01, 3.0),
                      (0.41, 0.51, -0.61), (0.1, 0.2, -9.8), st.rotor_omega_rad_s, True,
                      12.1, 1.4, 35.0)
    assert new_vehicle_state(*(getattr(st, f) for f in st.__slots__)) == st
    assert new_sensor_sample(*(getattr(sm, f) for f in sm.__slots__)) == sm
    assert hash(new_vehicle_state(*(getattr(st, f) for f in st.__slots__))) == hash(st)
    v = state_values(st, sm)
    assert state_from_values(v, True) == st and sample_from_values(v, True) == sm
    exact = SensorSample(st.time_s, st.pos_ned_m, st.vel_ned_m_s, st.euler_rad, st.rates_b_rad_s,
                         sm.accel_b_m_s2, st.rotor_omega_rad_s, True, 12.1, 1.4, 35.0)
    ve = state_values(st, exact)
    assert exact_sample_from_values(ve, st) == exact == sample_from_values(ve, True)
    assert encode_state_values(9, v, True) == encode_state(9, st, sm)
    no_bat = replace(sm, battery_v=math.nan, battery_a=math.nan, battery_used_mah=math.nan)
    back = sample_from_values(state_values(st, no_bat), True)
    assert back == SensorSample(*(getattr(no_bat, f) for f in no_bat.__slots__[:8]))
    got = decode(encode_state(9, st, sm))
    assert got.state == st and got.sample == sm
    assert type(got) is StateFrame and got == StateFrame(9, st, sm)
    assert hash(got.state) == hash(st)


def test_add_noise_draws_as_sense_for_both_generators():
    p = Plant(initial=VehicleState(0.0, pos_ned_m=(0.0, 0.0, -2.0), euler_rad=(0.0, 0.0, 3.14)))
    p.advance([H] * 4, DT)
    for make in (random.Random, np.random.default_rng):
        a, b = make(8), make(8)
        for _ in range(50):
            want = sense(p.state, A, NOISE, a, p.accel_ned_m_s2, p.battery_reading,
                         sensors_of(p.observation()))
            got = sample_from_values(add_noise(p.observation(), NOISE, b), p.on_ground)
            assert got == want


# -------------------------------------------------------------------- BatchPlant
def _batch_states(n: int) -> list[VehicleState]:
    rng = np.random.default_rng(42)
    out = [VehicleState(0.0, euler_rad=(0.0, 0.0, 0.7))]   # on the ground, lifts off later
    for _ in range(n - 1):
        out.append(VehicleState(
            0.0, pos_ned_m=(*rng.uniform(-5.0, 5.0, 2), rng.uniform(-8.0, -0.2)),
            vel_ned_m_s=tuple(rng.uniform(-2.0, 2.0, 3)),
            euler_rad=(*rng.uniform(-0.5, 0.5, 2), rng.uniform(-3.0, 3.0)),
            rates_b_rad_s=tuple(rng.uniform(-1.0, 1.0, 3)),
            rotor_omega_rad_s=tuple(rng.uniform(150.0, 250.0, 4))))
    return out


@needs_numba
@pytest.mark.parametrize("airframe,geometry,substeps", [
    (A, X, 1), (A, X, 2), (replace(A, motor_tau_s=0.0), X, 1)], ids=["x", "x-sub2", "no-lag"])
def test_numba_batch_is_the_scalar_plant_bit_for_bit(airframe, geometry, substeps):
    states = _batch_states(6)
    n = len(states)
    jit = BatchPlant.from_states(states, airframe, geometry, substeps, backend="numba")
    ref = BatchPlant.from_states(states, airframe, geometry, substeps)
    plants = [Plant(airframe=airframe, geometry=geometry, substeps=substeps, initial=s,
                    battery=None) for s in states]
    assert jit.backend == "numba" and ref.backend == "python"
    phase = np.arange(4 * n, dtype=float).reshape(n, 4)
    landings = 0
    for k in range(1000):
        t = k * DT
        cmd = H * (1.0 + 0.15 * np.sin(2.0 * t + phase))
        cmd[0] = 0.9 * H if t < 0.6 else 1.2 * H
        cmd[1] = 0.5 * H                                     # falls and lands
        cmd[2, k % 4] = NAN
        cmd[3, 0] = 1000.0 if k % 3 else -5.0
        was = jit.on_ground.copy()
        x = jit.step(cmd, DT)
        r = ref.step(cmd, DT)
        for i, p in enumerate(plants):
            p.advance(cmd[i].tolist(), DT)
            assert np.array_equal(np.array(p._x), x[i]) and p.on_ground == jit.on_ground[i]
        landings += int(np.sum(jit.on_ground & ~was))
        assert np.array_equal(x, r)                          # compiled = interpreted
        assert np.array_equal(jit.on_ground, ref.on_ground)
        assert np.array_equal(jit.command_rad_s, ref.command_rad_s)
    assert landings >= 1 and not jit.on_ground[0]            # vehicle 0 lifted off
    assert np.array_equal(jit.time_s, ref.time_s)
    assert jit.to_state(2) == plants[2].state


@needs_numba
def test_numba_batch_api_and_non_contiguous_input():
    b = BatchPlant(3, backend="numba")
    assert b.on_ground.all() and b.state.shape == (3, 17) and b.state.flags.c_contiguous
    with pytest.raises(ValueError):
        b.state[0, 0] = 1.0
    wide = np.full((3, 8), 1.3 * H)[:, ::2]                 # a strided (3, 4) view
    b.step(wide, DT)
    a = BatchPlant(3)
    a.step(np.full((3, 4), 1.3 * H), DT)
    assert np.array_equal(b.state, a.state)
    before = b.state.copy()
    b.step(np.full((3, 4), 0.5 * H), 0.0)                    # dt = 0: only the commands
    assert np.array_equal(b.state, before) and np.all(b.command_rad_s == 0.5 * H)
    with pytest.raises(ValueError):
        BatchPlant(2, backend="fortran")
    assert BatchPlant(2, backend="auto").backend == "numba"


def test_batch_without_numba(monkeypatch):
    import sys
    monkeypatch.setitem(sys.modules, "numba", None)           # import numba -> ImportError
    assert BatchPlant(2, backend="auto").backend == "python"
    with pytest.raises(ImportError, match="needs numba"):
        BatchPlant(2, backend="numba")
    with pytest.raises(ValueError):
        BatchPlant(2, backend="numpy")                        # gone: one formulation only


# ----------------------------------------------------------- goldens, numba plant
@needs_numba
def test_fc_golden_flight_with_the_numba_plant(monkeypatch):
    """tests/fc/test_fc_tick_golden.py's full-FC flight (noisy sensors through
    InProcessPlantPort) with the numba plant: the same digest."""
    path = Path(__file__).resolve().parents[1] / "fc" / "test_fc_tick_golden.py"
    spec = importlib.util.spec_from_file_location("_golden_for_plant", path)
    golden = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(golden)
    monkeypatch.setattr(golden, "Plant", functools.partial(Plant, backend="numba"))
    assert golden.digest_fc_attitude_modes() == golden.GOLDEN["fc_attitude_modes"]


@pytest.mark.skipif(importlib.util.find_spec("numba") is None, reason="numba is not installed")
def test_deferred_compile_plant_switches_between_steps_bit_identically(monkeypatch, jit_path):
    """The plant server's start: step on the python path while a thread loads the compiled
    kernel, then switch between two steps (forced here after step 300). Every STATE
    datagram equals the python plant's, before and after the switch."""
    import threading
    gate = threading.Event()
    real = Plant._load_compiled
    monkeypatch.setattr(Plant, "_load_compiled",
                        lambda self, packed: (gate.wait(120.0), real(self, packed)))
    ref = Plant("rigid_body", backend="python")
    got = Plant("rigid_body", backend="numba", defer_compile=True)
    assert got.backend == "numba" and not got.compiled_ready()
    w = ref.airframe.hover_omega_rad_s
    for k in range(800):
        if k == 300:
            assert not got.compiled_ready()
            gate.set()
            got._loader.join(120.0)
        cmd = (w * 1.3, w * 1.29, w * 1.3, w * 1.28) if k < 500 else (w, w * 0.99, w, w)
        ref.advance(cmd, 0.002)
        got.advance(cmd, 0.002)
        assert got.state_datagram(k) == ref.state_datagram(k), k
        assert got.compiled_ready() == (k >= 300), k
    assert -ref.state.pos_ned_m[2] > 0.1
