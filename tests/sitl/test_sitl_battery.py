"""The plant's LiPo battery (sitl.battery): OCV curve, sag, current, charge, determinism, wiring."""
from __future__ import annotations

import contextlib
import math
import socket

import pytest
from hypothesis import given
from hypothesis import strategies as st

from fcsim.inprocess_port import InProcessPlantPort
from sitl import Plant, SensorNoise, sense
from sitl.battery import (CELL_EMPTY_V, CELL_FULL_V, DEFAULT_BATTERY, OCV_CELL_V, OCV_SOC,
                          Battery, BatteryParams, load_battery, motor_power_w, ocv_cell_v,
                          pack_current_a)
from sitl.process import running
from sitl.server import battery_params
from vehicle.airframe import THESIS_AIRFRAME as A
from vehicle.plant_link import decode, encode_bye, encode_hello, encode_servo
from vehicle.types import VehicleState

DT = 0.002
HOVER = A.hover_omega_rad_s
KD = A.kd_nm_s2_rad2
R_PACK = 3 * 0.015

# Hover, by hand: shaft power 4·Kd·ω³ = 4 · 3.232e-7 · 199.85³ = 10.32 W; electrical
# 10.32 / 0.7 = 14.74 W; at 12.6 V less the sag, 14.74 / 12.57 = 1.17 A, plus 0.3 A avionics.
HOVER_SHAFT_W = 4 * KD * HOVER**3
HOVER_CURRENT_FULL_A = 1.476


def hover_battery(**kw) -> Battery:
    return Battery(BatteryParams(**kw), KD)


# ---------------------------------------------------------------- OCV curve
def test_ocv_curve_end_points_and_monotone():
    assert ocv_cell_v(1.0) == CELL_FULL_V == 4.2 and ocv_cell_v(0.0) == CELL_EMPTY_V == 3.3
    assert all(b > a for a, b in zip(OCV_CELL_V, OCV_CELL_V[1:]))
    assert all(b > a for a, b in zip(OCV_SOC, OCV_SOC[1:]))
    assert ocv_cell_v(-0.5) == ocv_cell_v(math.nan) == 3.3 and ocv_cell_v(1.5) == 4.2  # floors
    # knee near empty: the bottom 10 % drops far more than any 10 % above it
    drop_low = ocv_cell_v(0.1) - ocv_cell_v(0.0)
    assert all(drop_low > 3 * (ocv_cell_v(s + 0.1) - ocv_cell_v(s)) for s in (0.2, 0.4, 0.6))


@given(st.floats(-1.0, 2.0), st.floats(-1.0, 2.0))
def test_ocv_monotone_everywhere(a, b):
    lo, hi = min(a, b), max(a, b)
    assert CELL_EMPTY_V <= ocv_cell_v(lo) <= ocv_cell_v(hi) <= CELL_FULL_V


# --------------------------------------------------------------- at rest, sag
def test_full_pack_at_rest_reads_12_6_volts():
    b = hover_battery()
    r = b.reading
    assert r.current_a == pytest.approx(0.3)                       # avionics only
    assert r.voltage_v == pytest.approx(12.6 - 0.3 * R_PACK)       # 12.5865 V
    assert r.voltage_v == pytest.approx(12.6, abs=0.02) and r.used_mah == 0.0
    assert Battery(BatteryParams(cells=4), KD).reading.voltage_v == pytest.approx(16.8, abs=0.02)
    assert Battery(BatteryParams(avionics_a=0.0), KD).reading.voltage_v == pytest.approx(12.6, abs=1e-12)


def test_hover_current_plausible_for_this_airframe():
    b = hover_battery()
    assert HOVER_SHAFT_W == pytest.approx(10.32, abs=0.01)
    assert motor_power_w((HOVER,) * 4, KD, 0.7) == pytest.approx(14.74, abs=0.01)
    i = b.current_for((HOVER,) * 4)
    assert i == pytest.approx(HOVER_CURRENT_FULL_A, abs=0.002)
    assert 1.2 < i < 2.0
    # full throttle (400 rad/s): 8x the hover shaft power, ~10 A, still far from the
    # pack's maximum power point
    assert b.current_for((A.omega_max_rad_s,) * 4) == pytest.approx(10.03, abs=0.01)


def test_voltage_sags_with_current_and_recovers_at_rest():
    b = hover_battery()
    rest = b.update((0.0,) * 4, DT).voltage_v
    hover = b.update((HOVER,) * 4, DT)
    full = b.update((A.omega_max_rad_s,) * 4, DT)
    assert rest > hover.voltage_v > full.voltage_v
    assert b.ocv_v - full.voltage_v == pytest.approx(full.current_a * R_PACK)   # V = OCV - I·R
    back = b.update((0.0,) * 4, DT)
    assert back.voltage_v == pytest.approx(rest, abs=1e-4)   # only the charge used is lost
    assert back.voltage_v < rest


def test_current_solves_the_sag_exactly():
    for p_w, e, r in ((14.7, 12.6, 0.045), (118.0, 10.0, 0.045), (50.0, 12.0, 0.0)):
        i = pack_current_a(p_w, e, r, 0.3)
        v = e - i * r
        assert (i - 0.3) * v == pytest.approx(p_w, rel=1e-12)
    # beyond the maximum power point E²/4R: the current of that point
    assert pack_current_a(1e6, 12.0, 0.045, 0.0) == pytest.approx(12.0 / 0.09)


# ------------------------------------------------------------------- charge
def test_hover_60_s_uses_i_times_60_over_3_6_mah():
    p = Plant(initial=VehicleState(0.0, pos_ned_m=(0.0, 0.0, -10.0),
                                   rotor_omega_rad_s=(HOVER,) * 4))
    for _ in range(int(60.0 / DT)):
        p.step((HOVER,) * 4, DT)
    r = p.battery_reading
    assert not p.on_ground
    assert r.current_a == pytest.approx(HOVER_CURRENT_FULL_A, abs=0.01)
    assert r.used_mah == pytest.approx(r.current_a * 60.0 / 3.6, rel=1e-3)   # ≈ 24.6 mAh
    assert r.used_mah == pytest.approx(24.6, abs=0.1)
    assert p.battery.soc == pytest.approx(1.0 - r.used_mah / 2200.0)


def test_empty_pack_floors_and_keeps_counting():
    b = hover_battery(capacity_mah=10.0)
    for _ in range(60):
        r = b.update((HOVER,) * 4, 1.0)
    assert b.soc < 0.0 and r.used_mah > 10.0                   # the counter is honest
    assert b.ocv_v == pytest.approx(3 * CELL_EMPTY_V)          # OCV floors at 3.3 V/cell
    assert r.voltage_v == pytest.approx(9.9 - r.current_a * R_PACK)
    # the plant keeps flying: the battery never limits the rotors
    p = Plant(battery=BatteryParams(capacity_mah=1.0),
              initial=VehicleState(0.0, pos_ned_m=(0.0, 0.0, -10.0), rotor_omega_rad_s=(HOVER,) * 4))
    ref = Plant(battery=None,
                initial=VehicleState(0.0, pos_ned_m=(0.0, 0.0, -10.0), rotor_omega_rad_s=(HOVER,) * 4))
    for _ in range(3000):
        assert p.step((HOVER * 1.01,) * 4, DT) == ref.step((HOVER * 1.01,) * 4, DT)
    assert p.battery.soc < 0.0 and ref.battery_reading is None


def test_initial_soc_and_reset():
    b = hover_battery(initial_soc=0.5)
    assert b.ocv_v == pytest.approx(3 * 3.84) and b.reading.used_mah == 0.0
    p = Plant()
    for _ in range(100):
        p.step((HOVER * 1.2,) * 4, DT)
    assert p.battery_reading.used_mah > 0.0
    p.reset(VehicleState(0.0))
    assert p.battery_reading == Plant().battery_reading


def test_deterministic_bit_for_bit():
    def run() -> list:
        p = Plant()
        return [p.step((HOVER * (1.0 + 0.1 * math.sin(i / 50.0)),) * 4, DT) and p.battery_reading
                for i in range(1000)]
    assert run() == run()


def test_params_validate_and_load(tmp_path):
    for bad in (dict(cells=0), dict(cells=2.5), dict(capacity_mah=0.0), dict(r_cell_ohm=-1.0),
                dict(motor_efficiency=0.0), dict(motor_efficiency=1.5), dict(initial_soc=1.2),
                dict(avionics_a=math.nan)):
        with pytest.raises(ValueError):
            BatteryParams(**bad).validate()
    f = tmp_path / "af.toml"
    f.write_text("[airframe]\nmass_kg = 0.5\n\n[battery]\ncells = 4\ncapacity_mah = 1500\n")
    assert load_battery(f) == BatteryParams(cells=4, capacity_mah=1500.0)
    assert load_battery(None) == DEFAULT_BATTERY
    f2 = tmp_path / "plain.toml"
    f2.write_text("[airframe]\nmass_kg = 0.5\n")
    assert load_battery(f2) == DEFAULT_BATTERY
    f3 = tmp_path / "typo.toml"
    f3.write_text("[battery]\ncapacity = 1500\n")
    with pytest.raises(ValueError, match="unknown battery keys"):
        load_battery(f3)
    # the server's precedence: defaults < [battery] table < --battery-* options
    assert battery_params(str(f), None, 3000.0, 0.8, False) == BatteryParams(
        cells=4, capacity_mah=3000.0, initial_soc=0.8)
    assert battery_params(None, None, None, None, True) is None


# ------------------------------------------------------------------- wiring
def test_sense_fills_the_battery_fields_or_nan():
    p = Plant()
    p.step((HOVER,) * 4, DT)
    s = sense(p.state, A, SensorNoise(), None, p.accel_ned_m_s2, p.battery_reading)
    r = p.battery_reading
    assert (s.battery_v, s.battery_a, s.battery_used_mah) == (r.voltage_v, r.current_a, r.used_mah)
    old = sense(p.state, A, SensorNoise(), None, p.accel_ned_m_s2)   # existing callers: no monitor
    assert math.isnan(old.battery_v) and math.isnan(old.battery_a) and math.isnan(old.battery_used_mah)


def test_inprocess_port_passes_the_readings_through():
    port = InProcessPlantPort(Plant())
    _, _, s0 = port.hello()
    assert s0.battery_v == pytest.approx(12.5865)
    _, s1 = port.exchange(1, DT, (HOVER,) * 4)
    assert s1.battery_used_mah > 0.0 and s1.battery_a > 0.3


@contextlib.contextmanager
def _client(port: int):
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.connect(("127.0.0.1", port))
    sock.settimeout(1.0)
    try:
        yield sock
    finally:
        sock.close()


def _ask(sock, data):
    sock.send(data)
    return decode(sock.recv(1024))


def test_server_battery_options():
    with running("--battery-cells", "4", "--battery-capacity-mah", "1000",
                 "--battery-soc", "0.5") as (proc, port), _client(port) as sock:
        h = _ask(sock, encode_hello())
        assert h.sample.battery_v == pytest.approx(4 * 3.84 - 0.3 * 4 * 0.015)
        r = _ask(sock, encode_servo(1, DT, (HOVER,) * 4))
        ref = Plant(battery=BatteryParams(cells=4, capacity_mah=1000.0, initial_soc=0.5))
        ref.step((HOVER,) * 4, DT)
        assert r.sample.battery_v == ref.battery_reading.voltage_v
        assert r.sample.battery_used_mah == ref.battery_reading.used_mah
        sock.send(encode_bye())
        assert proc.wait(timeout=3) == 0
    with running("--no-battery") as (proc, port), _client(port) as sock:
        r = _ask(sock, encode_servo(1, DT, (HOVER,) * 4))
        assert math.isnan(r.sample.battery_v) and math.isnan(r.sample.battery_used_mah)
        sock.send(encode_bye())
        assert proc.wait(timeout=3) == 0
