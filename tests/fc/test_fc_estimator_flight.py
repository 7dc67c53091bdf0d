"""The flight controller on its onboard estimator (the default, AHRS_EKF_TYPE 3), in closed
loop with the plant's sensors (fcsim.estimator_flights): accuracy against the truth,
pre-arm, and the reactions to GPS (loss, glitch, jamming) and barometer faults set by
SIM_* parameter while flying, as ArduPilot's tests set them."""
from __future__ import annotations

import math

import numpy as np
import pytest

from fc.commands import Arm, FlightMode, SetMode
from fcsim.estimator_flights import EST_POS, MISSION, MODE, arm_when_ready, fly, set_param


def test_prearm_waits_for_the_estimator_then_it_flies_on_it_within_centimetres():
    refused = []
    f = fly([(0.2, lambda fc: refused.append(fc.commander.handle(Arm()).reason))] + MISSION,
            38.0)
    assert refused == ["AHRS: EKF3 still initialising"]
    assert f.fc.on_estimate and f.fc.commander.armed
    dp, dv, de = f.errors(2.0)
    assert np.sqrt((dp ** 2).mean(0)).max() < 0.15          # m
    assert np.sqrt((dv ** 2).mean(0)).max() < 0.15          # m/s
    assert np.degrees(np.abs(de)).max() < 1.0               # deg
    n, e, d = f.rows[-1][1:4]
    assert math.dist((n, e, d), (0.0, 0.0, -5.0)) < 0.3     # the truth went where it was sent


def test_no_gps_no_arming_in_guided():
    refused = []
    fly([(0.2, lambda fc: fc.commander.handle(SetMode(FlightMode.GUIDED))),
         (3.0, lambda fc: refused.append(fc.commander.handle(Arm()).reason))], 3.1,
        SIM_GPS1_ENABLE=0)
    assert refused == ["GPS 1: Bad fix"]


def test_gps_lost_in_guided_is_an_ekf_failsafe_land_without_gps_and_a_safe_touchdown():
    f = fly([(1.5, arm_when_ready), (10.0, set_param("SIM_GPS1_ENABLE", 0))], 45.0)
    assert "EKF variance" in f.pilot.texts
    assert "EKF Failsafe: changed to LAND Mode" in f.pilot.texts
    failsafe_t = next(r[0] for r in f.rows if r[0] > 10.0 and r[MODE] == FlightMode.LAND)
    assert 15.0 < failsafe_t < 20.0        # the position aid times out (5 s), then 1 s of checks
    assert not f.fc.commander.armed        # landed and disarmed
    assert max(math.hypot(r[1], r[2]) for r in f.rows) < 3.0   # no fly-away
    assert abs(f.rows[-1][3]) < 0.05       # on the ground (truth)


def test_gps_glitch_of_20_m_is_rejected_by_the_gate_then_cleared():
    glitch = 20.0 / (math.pi / 180.0 * 6378137.0)            # degrees of latitude
    f = fly([(1.5, arm_when_ready), (10.0, set_param("SIM_GPS1_GLTCH_X", glitch)),
             (16.0, set_param("SIM_GPS1_GLTCH_X", 0.0))], 22.0)
    assert "GPS Glitch or Compass error" in f.pilot.texts and "Glitch cleared" in f.pilot.texts
    assert max(math.hypot(r[1], r[2]) for r in f.rows if r[0] > 10.0) < 1.0   # no fly-away
    assert f.fc.estimator.status().resets == 0
    assert "EKF Failsafe: changed to LAND Mode" not in f.pilot.texts


def test_gps_jamming_in_guided_is_an_ekf_failsafe_land_and_no_fly_away():
    """SIM_GPS1_JAM 1 for 20 s of a hover: the jammed positions (held, then 200 m steps)
    fail the gate, the filter dead-reckons, the variances grow into the EKF failsafe and
    it lands where it was; the jammed GPS never resets the estimate (it fails its checks)."""
    f = fly([(1.5, arm_when_ready), (10.0, set_param("SIM_GPS1_JAM", 1)),
             (30.0, set_param("SIM_GPS1_JAM", 0))], 40.0)
    assert "GPS Glitch or Compass error" in f.pilot.texts
    assert "EKF Failsafe: changed to LAND Mode" in f.pilot.texts
    land_t = next(r[0] for r in f.rows if r[0] > 10.0 and r[MODE] == FlightMode.LAND)
    assert 12.0 < land_t < 30.0
    assert max(math.hypot(r[1], r[2]) for r in f.rows) < 3.0   # truth: no fly-away
    assert f.fc.estimator.status().resets == 0
    assert not f.fc.commander.armed and abs(f.rows[-1][3]) < 0.05   # landed, disarmed


def test_a_steady_wind_is_trimmed_out_by_the_velocity_integrator():
    """5 m/s from the north while hovering: the proportional loops alone balance the drag
    0.4 m downwind; the velocity integrator (PSC_VELXY_I, which holds within 2 m of the
    target) takes that out, as ArduCopter's does."""
    f = fly([(1.5, arm_when_ready), (8.0, set_param("SIM_WIND_T", 1)),
             (8.0, set_param("SIM_WIND_SPD", 5.0))], 50.0, backend="numba")
    late = [r for r in f.rows if r[0] > 35.0]
    assert max(math.hypot(r[EST_POS], r[EST_POS + 1]) for r in late) < 0.1
    assert max(math.hypot(r[1], r[2]) for r in late) < 0.15          # the truth too


def test_baro_failure_is_announced_and_the_height_held_on_gps():
    f = fly([(1.5, arm_when_ready), (10.0, set_param("SIM_BARO_DISABLE", 1))], 25.0)
    assert "Baro 1: not healthy, height from GPS" in f.pilot.texts
    alt = [-r[3] for r in f.rows if r[0] > 12.0]
    assert min(alt) > 4.0 and max(alt) < 6.0                 # truth: still at about 5 m
    assert f.fc.commander.armed and f.fc.commander.mode == FlightMode.GUIDED


def test_a_flight_with_every_noise_source_is_the_same_bit_for_bit_repeated_and_compiled():
    noisy = dict(SIM_GYR1_RND=5.0, SIM_ACC1_RND=1.0, SIM_BARO_RND=0.5, SIM_GPS1_NOISE=0.5,
                 SIM_GPS1_VERR_X=0.2, SIM_GPS1_VERR_Y=0.2, SIM_GPS1_VERR_Z=0.2,
                 SIM_MAG_RND=20.0, SIM_WIND_SPD=3.0, SIM_WIND_TURB=1.0)
    a = fly([(1.5, arm_when_ready)], 8.0, seed=5, backend="python", **noisy).rows
    b = fly([(1.5, arm_when_ready)], 8.0, seed=5, backend="python", **noisy).rows
    c = fly([(1.5, arm_when_ready)], 8.0, seed=6, backend="python", **noisy).rows
    assert a == b and a != c
    assert -a[-1][3] > 4.0                                  # it flew
    pytest.importorskip("numba")
    assert fly([(1.5, arm_when_ready)], 8.0, seed=5, backend="numba", **noisy).rows == a
