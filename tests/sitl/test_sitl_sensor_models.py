"""The simulated sensors (sitl.sensor_models) against their truth, as ArduPilot's SITL
makes them: rates, noise amplitudes, GPS lag and glitch, faults by SIM_* parameter."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sitl import Plant
from sitl.sensor_models import (GYRO_FLOOR_RAD_S, MAG_D, MAG_E, MAG_N, N_SENS_STATE, SS_OUT,
                                gyro_drift, init_sensors, sensor_step)
from vehicle.sensor_layout import (S_ACC, S_BARO_ALT, S_BARO_T, S_GPS_FIX, S_GPS_HACC,
                                   S_GPS_POS, S_GPS_SACC, S_GPS_SATS, S_GPS_T, S_GPS_VACC,
                                   S_GPS_VEL, S_GYRO, S_MAG, S_MAG_T)
from vehicle.plant_link import sensors_of
from vehicle.types import VehicleState
from vehicle.world import WORLD_DEFAULTS, WORLD_PARAMS

DT = 0.002


def world(**kw) -> list[float]:
    values = dict(zip(WORLD_PARAMS, WORLD_DEFAULTS))
    for k, v in kw.items():
        assert k in values, k
        values[k] = v
    return [float(values[n]) for n in WORLD_PARAMS]


def truth(t, pos=(0.0, 0.0, -10.0), vel=(0.0, 0.0, 0.0), euler=(0.0, 0.0, 0.0),
          rates=(0.0, 0.0, 0.0)):
    q = Rotation.from_euler("ZYX", euler[::-1]).as_quat()      # x, y, z, w
    return [*pos, *vel, q[3], q[0], q[1], q[2], *rates, 0.0, 0.0, 0.0, 0.0]


def fly(p, t_end, motion=lambda t: truth(t), f=(0.0, 0.0, -9.80665), throttle=0.5, seed=1):
    """sensor_step every DT from DT to t_end; the outputs after each step (rows)."""
    w = [0.0] * N_SENS_STATE
    init_sensors(w, 0, seed)
    out = []
    for k in range(1, int(round(t_end / DT)) + 1):
        t = k * DT
        sensor_step(w, 0, p, 0, t, motion(t), 0, *f, throttle)
        out.append(w[SS_OUT:])
    return np.array(out)


def test_defaults_are_arduPilot_sitls_and_read_the_truth_within_their_noise():
    rates = (0.1, -0.2, 0.3)
    out = fly(world(), 4.0, lambda t: truth(t, rates=rates))
    t = np.arange(1, len(out) + 1) * DT
    drift = np.array([gyro_drift(x, 0.05, 5.0) for x in t])
    gyro_err = out[:, S_GYRO:S_GYRO + 3] - np.array(rates) - drift[:, None]
    assert np.abs(gyro_err).max() <= 2 * GYRO_FLOOR_RAD_S           # floor noise twice
    assert np.abs(gyro_err).max() > 0.5 * GYRO_FLOOR_RAD_S          # and there is some
    acc_err = out[:, S_ACC:S_ACC + 3] - (0.0, 0.0, -9.80665)
    assert 0.005 < np.abs(acc_err).max() <= 0.02                    # 0.01 floor, twice
    # barometer at 50 Hz, noise of SIM_BARO_RND 0.2 m (uniform)
    baro_t = np.unique(out[:, S_BARO_T])
    assert np.allclose(np.diff(baro_t), 0.02)
    baro = out[:, S_BARO_ALT]
    assert np.abs(baro - 10.0).max() <= 0.2 and np.std(baro) == pytest.approx(0.2 / 3 ** 0.5,
                                                                               rel=0.3)
    # GPS at 5 Hz, 10 satellites, a 3D fix; compass at 100 Hz reading the earth field
    assert np.allclose(np.diff(np.unique(out[:, S_GPS_T])), 0.2)
    assert set(out[:, S_GPS_SATS]) == {10.0} and set(out[:, S_GPS_FIX]) == {3.0}
    np.testing.assert_allclose(out[-1, S_GPS_POS:S_GPS_POS + 3], (0.0, 0.0, -10.0), atol=1e-12)
    assert np.allclose(np.diff(np.unique(out[:, S_MAG_T])), 0.01)
    np.testing.assert_allclose(out[-1, S_MAG:S_MAG + 3], (MAG_N, MAG_E, MAG_D), atol=1e-12)
    assert math.hypot(MAG_N, MAG_E, MAG_D) == pytest.approx(0.580)


def test_gyro_drift_is_arduPilots_triangle():
    assert gyro_drift(0.0, 0.05, 5.0) == 0.0
    assert gyro_drift(60.0, 0.05, 5.0) == pytest.approx(math.radians(0.05))
    assert gyro_drift(300.0, 0.05, 5.0) == pytest.approx(math.radians(0.25))   # the peak
    assert gyro_drift(540.0, 0.05, 5.0) == pytest.approx(math.radians(0.05))   # falling
    assert gyro_drift(100.0, 0.0, 5.0) == 0.0


def test_biases_and_motor_noise_by_parameter():
    p = world(SIM_GYR1_BIAS_X=0.01, SIM_GYR1_BIAS_Z=-0.02, SIM_ACC1_BIAS_Y=0.3,
              SIM_DRIFT_SPEED=0.0, SIM_GYR1_RND=10.0, SIM_ACC1_RND=2.0)
    quiet = fly(p, 2.0, throttle=0.05)                     # below SIM_INS_THR_MIN: the floor
    np.testing.assert_allclose(quiet[:, S_GYRO:S_GYRO + 3].mean(0), (0.01, 0.0, -0.02), atol=2e-4)
    np.testing.assert_allclose(quiet[:, S_ACC:S_ACC + 3].mean(0), (0.0, 0.3, -9.80665), atol=2e-3)
    loud = fly(p, 2.0, throttle=0.5)                       # motors on: SIM_*_RND
    g = loud[:, S_GYRO] - 0.01
    assert np.abs(g).max() == pytest.approx(math.radians(10.0) * 0.5, rel=0.05)
    assert np.abs(loud[:, S_ACC + 1] - 0.3).max() == pytest.approx(2.0, rel=0.05)


def test_gps_is_lagged_by_sim_gps1_lag_ms_and_glitched_in_degrees():
    v = 5.0
    motion = lambda t: truth(t, pos=(v * t, 0.0, -10.0), vel=(v, 0.0, 0.0))   # noqa: E731
    for lag_ms in (0, 100, 250):
        out = fly(world(SIM_GPS1_LAG_MS=lag_ms), 3.0, motion)
        t_out = out[-1, S_GPS_T]
        assert 2.8 < t_out <= 3.0
        assert out[-1, S_GPS_POS] == pytest.approx(v * (t_out - lag_ms / 1000.0), abs=1e-9)
        assert out[-1, S_GPS_VEL] == pytest.approx(v)
    glitched = fly(world(SIM_GPS1_GLTCH_X=0.00018, SIM_GPS1_GLTCH_Y=-0.0001,
                         SIM_GPS1_GLTCH_Z=3.0), 1.0)
    north = 0.00018 * math.pi / 180 * 6378137.0
    east = -0.0001 * math.pi / 180 * 6378137.0 * math.cos(math.radians(-35.363261))
    np.testing.assert_allclose(glitched[-1, S_GPS_POS:S_GPS_POS + 3], (north, east, -13.0),
                               rtol=1e-12)
    assert 19.9 < north < 20.1


def test_gps_off_and_baro_off_stop_their_readings():
    out = fly(world(SIM_GPS1_ENABLE=0, SIM_BARO_DISABLE=1), 1.0)
    assert set(out[:, S_GPS_T]) == {-1.0} and set(out[:, S_GPS_FIX]) == {0.0}
    assert set(out[:, S_GPS_SATS]) == {0.0} and set(out[:, S_BARO_T]) == {-1.0}
    baro = fly(world(SIM_BARO_GLITCH=-7.5, SIM_BARO_RND=0.0, SIM_BARO_DRIFT=0.5), 2.0)
    assert baro[-1, S_BARO_ALT] == pytest.approx(10.0 - 7.5 + 0.5 * 2.0, abs=1e-9)


def test_gps_reports_sim_gps1_acc_and_the_velocity_error_as_its_accuracies():
    out = fly(world(SIM_GPS1_ACC=0.7, SIM_GPS1_VERR_X=0.3, SIM_GPS1_VERR_Y=0.4), 1.0)
    assert out[-1, S_GPS_HACC] == out[-1, S_GPS_VACC] == 0.7
    assert out[-1, S_GPS_SACC] == pytest.approx(0.5)
    off = fly(world(SIM_GPS1_ENABLE=0), 0.5)
    assert off[-1, S_GPS_HACC] == off[-1, S_GPS_SACC] == 0.0


def gps_readings(out):
    """The rows at which a new GPS reading was output."""
    t = out[:, S_GPS_T]
    return out[np.r_[True, t[1:] != t[:-1]] & (t >= 0.0)]


def test_gps_jamming_is_arduPilots_simulate_jamming():
    """SIM_GPS1_JAM 1 (ArduPilot's SIM_GPS::simulate_jamming, whose autotest
    Rover.JammingSimulation asks GPS_RAW_INT for the same): no fix (3 satellites, as a
    u-blox without a lock reports) for 1-6 s, then a position held and moved in steps of
    up to 200 m, and single readings with few satellites, no lock, a velocity up to 400
    m/s and accuracies up to 300 m and 50 m/s; the true readings again when it stops."""
    p = world(SIM_GPS1_JAM=1, SIM_GPS1_HZ=10, SIM_GPS1_LAG_MS=0)
    g = gps_readings(fly(p, 40.0, seed=3))
    assert len(g) == pytest.approx(400, abs=2)
    t = g[:, S_GPS_T]
    lost = t[g[:, S_GPS_FIX] == 1.0]
    first_fix = t[g[:, S_GPS_FIX] == 3.0][0]
    assert 1.0 <= first_fix <= 6.2 and set(g[t < first_fix, S_GPS_SATS]) == {3.0}
    assert len(lost[lost > first_fix]) > 5                # the lock flickers afterwards
    later = g[t > first_fix]
    assert set(later[:, S_GPS_SATS]) - {10.0} and later[:, S_GPS_SATS].min() >= 2.0
    assert np.abs(later[:, S_GPS_VEL:S_GPS_VEL + 3]).max() > 100.0
    assert np.abs(later[:, S_GPS_VEL:S_GPS_VEL + 3]).max() <= 400.0
    assert later[:, S_GPS_HACC].max() > 50.0 and later[:, S_GPS_HACC].max() <= 300.0
    assert later[:, S_GPS_VACC].max() > 50.0 and 1.0 < later[:, S_GPS_SACC].max() <= 50.0
    assert (np.median(later[:, S_GPS_VEL:S_GPS_VEL + 3], axis=0) == 0.0).all()  # mostly true
    steps = np.hypot(*np.diff(later[:, S_GPS_POS:S_GPS_POS + 2], axis=0).T)
    assert 0.0 < steps.max() <= 200.0 * math.sqrt(2) and (steps == 0.0).mean() > 0.5
    assert np.hypot(*later[-1, S_GPS_POS:S_GPS_POS + 2]) > 20.0   # it wandered away
    assert (gps_readings(fly(p, 40.0, seed=3)) == g).all()         # seeded
    # switched off, the next reading is the truth again
    w = [0.0] * N_SENS_STATE
    init_sensors(w, 0, 3)
    for k in range(1, 5001):
        sensor_step(w, 0, p if k <= 4000 else world(SIM_GPS1_HZ=10, SIM_GPS1_LAG_MS=0),
                    0, k * DT, truth(k * DT), 0, 0.0, 0.0, -9.80665, 0.5)
    o = w[SS_OUT:]
    assert o[S_GPS_FIX] == 3.0 and o[S_GPS_SATS] == 10.0 and o[S_GPS_HACC] == 0.3
    assert o[S_GPS_POS:S_GPS_POS + 3] == [0.0, 0.0, -10.0]


def test_compass_reads_the_field_rotated_into_the_body():
    euler = (0.1, -0.2, 1.3)
    out = fly(world(), 0.1, lambda t: truth(t, euler=euler))
    r_nb = Rotation.from_euler("ZYX", euler[::-1]).as_matrix()
    np.testing.assert_allclose(out[-1, S_MAG:S_MAG + 3], r_nb.T @ (MAG_N, MAG_E, MAG_D),
                               atol=1e-12)


def test_a_plant_carries_the_readings_seeded_and_both_backends_agree():
    def run(backend, seed):
        p = Plant(backend=backend, seed=seed, initial=VehicleState(
            0.0, pos_ned_m=(0.0, 0.0, -5.0), rotor_omega_rad_s=(400.0,) * 4))
        rows = []
        for _ in range(400):
            p.advance([400.0] * 4, DT)
            rows.append(sensors_of(p.observation()))
        return rows, p
    a, p = run("python", 3)
    assert a == run("python", 3)[0] and a != run("python", 4)[0]
    s = np.array(a)
    obs = p.observation()
    np.testing.assert_allclose(s[-1, S_ACC:S_ACC + 3], obs[29:32], atol=0.02)   # ≈ the ideal
    assert abs(s[-1, S_BARO_ALT] + obs[3]) <= 0.2 + 0.02 * abs(obs[6])   # ≤ 20 ms old
    pytest.importorskip("numba")
    assert run("numba", 3)[0] == a


def test_a_plant_without_sensors_keeps_its_first_readings():
    """sensors=False (the in-process closed loop on the ideal sample): no reading is taken,
    so none is ever new (times stay -1) and the sample's ideal part is unchanged."""
    on, off = Plant(seed=2), Plant(seed=2, sensors=False)
    for _ in range(100):
        on.advance([300.0] * 4, DT)
        off.advance([300.0] * 4, DT)
    s = sensors_of(off.observation())
    assert s[S_BARO_T] == s[S_GPS_T] == s[S_MAG_T] == -1.0
    assert off.observation()[:35] == on.observation()[:35]
