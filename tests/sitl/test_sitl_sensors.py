"""Sensor model: exact without noise, reproducible with a seeded generator."""
from __future__ import annotations

import random

import numpy as np
import pytest

from sitl import Plant, SensorNoise, sense
from vehicle.airframe import THESIS_AIRFRAME as A
from vehicle.types import VehicleState

S = VehicleState(time_s=1.0, pos_ned_m=(1.0, 2.0, -3.0), vel_ned_m_s=(0.1, 0.2, 0.3),
                 euler_rad=(0.1, -0.2, 0.3), rates_b_rad_s=(0.01, 0.02, 0.03),
                 rotor_omega_rad_s=(200.0, 201.0, 202.0, 203.0))


def test_zero_noise_is_exact():
    s = sense(S, A, SensorNoise(), None, (0.0, 0.0, 0.0))
    assert (s.pos_ned_m, s.vel_ned_m_s, s.euler_rad, s.gyro_b_rad_s) == (
        S.pos_ned_m, S.vel_ned_m_s, S.euler_rad, S.rates_b_rad_s)
    assert s.rotor_omega_rad_s == S.rotor_omega_rad_s and s.time_s == 1.0


def test_accelerometer_reads_minus_g_at_rest():
    p = Plant()
    s = sense(p.state, A, SensorNoise(), None, p.accel_ned_m_s2)
    assert s.accel_b_m_s2 == pytest.approx((0.0, 0.0, -A.gravity_m_s2), abs=1e-12)
    # hovering: thrust balances gravity, same reading; free fall reads zero
    ph = Plant("thesis", initial=VehicleState(time_s=0.0, rotor_omega_rad_s=(A.hover_omega_rad_s,) * 4))
    assert sense(ph.state, A, SensorNoise(), None, ph.accel_ned_m_s2).accel_b_m_s2 == pytest.approx(
        (0.0, 0.0, -A.gravity_m_s2), abs=1e-9)
    pf = Plant("thesis")
    assert sense(pf.state, A, SensorNoise(), None, pf.accel_ned_m_s2).accel_b_m_s2 == pytest.approx(
        (0.0, 0.0, 0.0), abs=1e-12)


@pytest.mark.parametrize("make_rng", [lambda: random.Random(7), lambda: np.random.default_rng(7)])
def test_noise_reproducible_with_seed(make_rng):
    noise = SensorNoise(pos_m=0.1, vel_m_s=0.1, attitude_rad=0.01, gyro_rad_s=0.01, accel_m_s2=0.1)
    a = sense(S, A, noise, make_rng(), (0.0, 0.0, 0.0))
    b = sense(S, A, noise, make_rng(), (0.0, 0.0, 0.0))
    assert a == b
    assert a.pos_ned_m != S.pos_ned_m and a.gyro_b_rad_s != S.rates_b_rad_s
