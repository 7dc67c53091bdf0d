"""Outer position loop (fc.laws.position): tilt geometry and the horizontal P/PI cascade."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings, strategies as st

from fc.params import PositionGains
from fc.laws.position import PositionMemory, horizontal_accel, tilt_from_accel
from vehicle.frames import rotation_nb
from vehicle.types import PositionSetpoint, SensorSample

G = 9.81
fin = lambda lo, hi: st.floats(lo, hi, allow_nan=False, allow_infinity=False)  # noqa: E731


def thrust_dir(roll, pitch, yaw):
    """Unit thrust direction in NED: thrust is along -z_b, so -(third column of R_nb)."""
    r = np.array(rotation_nb(roll, pitch, yaw))
    return -r[:, 2]


@settings(max_examples=300, deadline=None)
@given(an=fin(-30, 30), ae=fin(-30, 30), ad=fin(-30, 0.85 * G), yaw=fin(-math.pi, math.pi),
       max_tilt=fin(0.05, 1.45))
def test_tilt_points_thrust_along_wanted_specific_force(an, ae, ad, yaw, max_tilt):
    roll, pitch = tilt_from_accel(an, ae, ad, yaw, G, max_tilt)
    d = thrust_dir(roll, pitch, yaw)
    assert np.linalg.norm(d) == pytest.approx(1.0, abs=1e-12)
    tilt = math.acos(max(-1.0, min(1.0, -d[2])))           # angle of thrust from straight up
    assert tilt <= max_tilt + 1e-9
    w = np.array([an, ae, ad - G])                          # m·a = U1·d + m·g·e3
    wanted_tilt = math.atan2(math.hypot(an, ae), G - ad)
    if wanted_tilt <= max_tilt * (1 - 1e-9):
        u = w / np.linalg.norm(w)
        assert np.linalg.norm(np.cross(d, u)) <= 1e-9
        assert float(d @ u) > 0.0
    else:
        assert tilt == pytest.approx(max_tilt, abs=1e-9)
        h = np.hypot(an, ae)
        # horizontal part of the thrust points along the wanted horizontal acceleration
        np.testing.assert_allclose(d[:2] / np.hypot(*d[:2]), [an / h, ae / h], atol=1e-9)


def test_tilt_signs_follow_frd_conventions():
    # yaw 0: accelerate north -> nose down (negative pitch); east -> right side down
    roll, pitch = tilt_from_accel(1.0, 0.0, 0.0, 0.0, G, 1.0)
    assert pitch == pytest.approx(-math.atan(1.0 / G)) and roll == pytest.approx(0.0)
    roll, pitch = tilt_from_accel(0.0, 1.0, 0.0, 0.0, G, 1.0)
    assert roll == pytest.approx(math.atan2(1.0, G)) and pitch == pytest.approx(0.0)
    # yaw 90° (facing east): accelerate east -> nose down
    roll, pitch = tilt_from_accel(0.0, 1.0, 0.0, math.pi / 2, G, 1.0)
    assert pitch == pytest.approx(-math.atan(1.0 / G)) and roll == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("yaw", [0.0, 1.0, -2.5, math.pi])
def test_zero_accel_is_level(yaw):
    roll, pitch = tilt_from_accel(0.0, 0.0, 0.0, yaw, G, 0.5)
    assert abs(roll) <= 1e-15 and abs(pitch) <= 1e-15


def test_downward_accel_never_inverts():
    # wanting more than g downwards would need downward thrust: capped at 0.1·g of "up"
    roll, pitch = tilt_from_accel(0.5, 0.0, 2 * G, 0.0, G, 1.4)
    d = thrust_dir(roll, pitch, 0.0)
    assert d[2] < 0.0
    assert pitch == pytest.approx(math.atan2(-0.5, 0.1 * G))


def sample(pos=(0.0, 0.0, -5.0), vel=(0.0, 0.0, 0.0)):
    return SensorSample(0.0, pos, vel, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


GAINS = PositionGains(pos_p_1_s=1.5, vel_p_1_s=2.0, vel_i_1_s2=0.5, vel_i_max_m_s2=3.0,
                      max_speed_xy_m_s=5.0, max_accel_xy_m_s2=4.0)


def _sqrt_speed(dist, k, accel):
    """ArduPilot's sqrt_controller, written out again: linear k·d up to a/k², sqrt beyond."""
    a = 0.5 * accel  # the position loop brakes with half the acceleration limit
    if dist <= a / k**2:
        return k * dist
    return math.sqrt(2.0 * a * (dist - 0.5 * a / k**2))


def test_sqrt_controller_on_position_and_p_on_velocity():
    s = sample(pos=(1.0, 2.0, -5.0), vel=(0.2, -0.1, 0.0))
    sp = PositionSetpoint((1.5, 1.0, -5.0))
    an, ae, mem = horizontal_accel(s, sp, PositionMemory(), GAINS, 0.01)
    d = math.hypot(0.5, -1.0)
    speed = _sqrt_speed(d, GAINS.pos_p_1_s, GAINS.max_accel_xy_m_s2)
    vcn, vce = speed * 0.5 / d, speed * -1.0 / d
    en, ee = vcn - 0.2, vce + 0.1
    assert an == pytest.approx(2.0 * en) and ae == pytest.approx(2.0 * ee)
    # 1.1 m from the target: in transit, the integrator does not run
    assert (mem.vel_int_n_m_s2, mem.vel_int_e_m_s2) == (0.0, 0.0)


def test_integrator_runs_while_holding():
    s = sample(pos=(1.0, 2.0, -5.0), vel=(0.05, -0.02, 0.0))
    sp = PositionSetpoint((1.1, 2.0, -5.0))
    _, _, mem = horizontal_accel(s, sp, PositionMemory(), GAINS, 0.01)
    speed = _sqrt_speed(0.1, GAINS.pos_p_1_s, GAINS.max_accel_xy_m_s2)
    en, ee = speed - 0.05, 0.0 + 0.02
    assert mem.vel_int_n_m_s2 == pytest.approx(GAINS.vel_i_1_s2 * en * 0.01)
    assert mem.vel_int_e_m_s2 == pytest.approx(GAINS.vel_i_1_s2 * ee * 0.01)


def test_integrator_and_feedforward_enter_the_accel():
    s = sample()
    sp = PositionSetpoint((0.0, 0.0, -5.0), vel_ned_m_s=(0.5, 0.0, 0.0),
                          acc_ned_m_s2=(0.1, -0.2, 0.0))
    mem = PositionMemory(0.3, -0.4)
    an, ae, new = horizontal_accel(s, sp, mem, GAINS, 0.01)
    assert an == pytest.approx(0.1 + 2.0 * 0.5 + 0.3)
    assert ae == pytest.approx(-0.2 + 0.0 - 0.4)
    assert new.vel_int_n_m_s2 == pytest.approx(0.3 + 0.5 * 0.5 * 0.01)


def test_velocity_only_setpoint():
    s = sample(pos=(100.0, -50.0, -5.0), vel=(1.0, 0.0, 0.0))
    sp = PositionSetpoint(None, vel_ned_m_s=(2.0, 1.0, 0.0))
    an, ae, _ = horizontal_accel(s, sp, PositionMemory(), GAINS, 0.01)
    assert an == pytest.approx(2.0 * 1.0) and ae == pytest.approx(2.0 * 1.0)


def test_velocity_command_is_clamped_to_max_speed():
    gains = PositionGains(pos_p_1_s=1.0, vel_p_1_s=1.0, vel_i_1_s2=0.0, max_speed_xy_m_s=5.0,
                          max_accel_xy_m_s2=100.0)
    s = sample()
    sp = PositionSetpoint((30.0, 40.0, -5.0))                 # |v_cmd| would be 50
    an, ae, mem = horizontal_accel(s, sp, PositionMemory(), gains, 0.01)
    assert (an, ae) == pytest.approx((3.0, 4.0))              # 5 m/s along (0.6, 0.8)
    assert (mem.vel_int_n_m_s2, mem.vel_int_e_m_s2) == (0.0, 0.0)


def test_accel_clamp_and_integrator_frozen_while_limited():
    s = sample()
    sp = PositionSetpoint((3.0, -4.0, -5.0))
    mem = PositionMemory(0.2, 0.1)
    an, ae, new = horizontal_accel(s, sp, mem, GAINS, 0.01)
    # 5 m away: sqrt-controller speed, clamped to 5 m/s; accel clamped to norm 4
    speed = min(_sqrt_speed(5.0, GAINS.pos_p_1_s, GAINS.max_accel_xy_m_s2), 5.0)
    v_cmd = np.array([3.0, -4.0]) / 5.0 * speed
    raw = 2.0 * v_cmd + np.array([0.2, 0.1])
    expected = raw / np.linalg.norm(raw) * 4.0
    assert (an, ae) == pytest.approx(tuple(expected))
    assert math.hypot(an, ae) == pytest.approx(4.0)
    assert new == mem                                          # conditional integration


def test_freeze_holds_integrator():
    s = sample(vel=(0.1, 0.0, 0.0))
    sp = PositionSetpoint((0.5, 0.0, -5.0))
    mem = PositionMemory(0.2, -0.1)
    _, _, new = horizontal_accel(s, sp, mem, GAINS, 0.01, freeze=True)
    assert new == mem


def test_integrator_is_clamped():
    gains = PositionGains(vel_i_1_s2=10.0, vel_i_max_m_s2=1.0, max_accel_xy_m_s2=50.0)
    s = sample()
    sp = PositionSetpoint((0.15, 0.0, -5.0))  # holding: within the hold radius, at rest
    mem = PositionMemory(0.99, 0.0)
    _, _, new = horizontal_accel(s, sp, mem, gains, 0.1)
    assert math.hypot(new.vel_int_n_m_s2, new.vel_int_e_m_s2) == pytest.approx(1.0)


@settings(max_examples=200, deadline=None)
@given(p=st.tuples(fin(-100, 100), fin(-100, 100)), v=st.tuples(fin(-20, 20), fin(-20, 20)),
       sp=st.tuples(fin(-100, 100), fin(-100, 100)), i=st.tuples(fin(-3, 3), fin(-3, 3)))
def test_accel_never_exceeds_limit(p, v, sp, i):
    assume(math.hypot(*i) <= 3.0)
    an, ae, new = horizontal_accel(sample((p[0], p[1], -5.0), (v[0], v[1], 0.0)),
                                   PositionSetpoint((sp[0], sp[1], -5.0)),
                                   PositionMemory(*i), GAINS, 0.01)
    assert math.hypot(an, ae) <= GAINS.max_accel_xy_m_s2 * (1 + 1e-12)
    assert math.hypot(new.vel_int_n_m_s2, new.vel_int_e_m_s2) <= 3.0 * (1 + 1e-12)
