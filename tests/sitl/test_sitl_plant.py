"""Plant behaviour: hover, free fall and ground contact, NaN and limit handling."""
from __future__ import annotations

import math
from dataclasses import replace

import pytest

from sitl import Plant, Uncertainty
from vehicle.airframe import THESIS_AIRFRAME as A
from vehicle.types import VehicleState

DT = 0.002
W_H = A.hover_omega_rad_s
NOTRAG = replace(A, kftx_n_s_m=0.0, kfty_n_s_m=0.0, kftz_n_s_m=0.0)


def airborne(d=-10.0, omega=W_H):
    return VehicleState(time_s=0.0, pos_ned_m=(0.0, 0.0, d), rotor_omega_rad_s=(omega,) * 4)


def finite(s: VehicleState) -> bool:
    vals = (*s.pos_ned_m, *s.vel_ned_m_s, *s.euler_rad, *s.rates_b_rad_s, *s.rotor_omega_rad_s)
    return all(math.isfinite(v) for v in vals)


@pytest.mark.parametrize("model", ["rigid_body", "thesis"])
def test_hover_stays_put(model):
    p = Plant(model, initial=airborne())
    for _ in range(2500):  # 5 s
        s = p.step([W_H] * 4, DT)
    assert s.time_s == pytest.approx(5.0)
    assert max(abs(a - b) for a, b in zip(s.pos_ned_m, (0.0, 0.0, -10.0))) < 1e-6
    assert max(abs(a) for a in s.euler_rad) < 1e-9
    assert not s.on_ground


def test_motors_off_free_fall_then_rests_on_ground():
    p = Plant("rigid_body", airframe=NOTRAG, initial=airborne(-10.0, 0.0))
    for _ in range(500):
        s = p.step([0.0] * 4, DT)
    g = A.gravity_m_s2
    assert s.pos_ned_m[2] == pytest.approx(-10.0 + 0.5 * g, abs=1e-9)
    assert s.vel_ned_m_s[2] == pytest.approx(g, abs=1e-9)
    assert not s.on_ground
    for _ in range(1000):
        s = p.step([0.0] * 4, DT)
        assert s.pos_ned_m[2] <= 0.0
    assert s.on_ground and s.pos_ned_m[2] == 0.0 and s.vel_ned_m_s == (0.0, 0.0, 0.0)


def test_default_start_rests_on_ground_and_never_falls_through():
    p = Plant()
    assert p.state.on_ground
    for _ in range(500):
        s = p.step([0.5 * W_H] * 4, DT)
        assert s.pos_ned_m[2] == 0.0 and s.on_ground


def test_ground_low_thrust_stays_high_thrust_lifts_off():
    p = Plant("rigid_body", initial=VehicleState(time_s=0.0, euler_rad=(0.0, 0.0, 1.0)))
    for _ in range(1000):
        s = p.step([0.95 * W_H] * 4, DT)
    assert s.on_ground and s.pos_ned_m == (0.0, 0.0, 0.0)
    assert s.euler_rad[2] == pytest.approx(1.0)
    for _ in range(1000):
        s = p.step([1.1 * W_H] * 4, DT)
    assert not s.on_ground and s.pos_ned_m[2] < -0.5 and s.vel_ned_m_s[2] < 0.0
    for _ in range(3000):  # motors off again: falls back and lands, levelled, yaw kept
        s = p.step([0.0] * 4, DT)
    assert s.on_ground and s.pos_ned_m[2] == 0.0 and s.euler_rad[2] == pytest.approx(1.0)


def test_landing_tilted_is_levelled_keeping_yaw():
    tilted = VehicleState(time_s=0.0, pos_ned_m=(0, 0, -0.05), euler_rad=(0.2, -0.1, 0.7))
    p = Plant("rigid_body", initial=tilted)
    for _ in range(200):
        s = p.step([0.0] * 4, DT)
    assert s.on_ground
    assert s.euler_rad[:2] == pytest.approx((0.0, 0.0), abs=1e-12)
    assert s.euler_rad[2] == pytest.approx(0.7, abs=1e-9)


@pytest.mark.parametrize("model", ["rigid_body", "thesis"])
@pytest.mark.parametrize("ideal", [False, True])
def test_nan_commands_never_reach_the_state(model, ideal):
    p = Plant(model, ideal_actuator=ideal, initial=airborne())
    for i in range(200):
        cmd = [float("nan"), float("inf"), -float("inf"), W_H] if i % 2 else [W_H, float("nan"), W_H, W_H]
        s = p.step(cmd, DT)
        assert finite(s)
    assert all(math.isfinite(w) for w in p.command_rad_s)
    assert p.command_rad_s[0] == A.omega_min_rad_s


def test_commands_clipped_to_motor_range_unless_ideal():
    p = Plant("thesis", initial=airborne())
    p.step([1000.0, -50.0, 300.0, 0.0], DT)
    assert p.command_rad_s == (A.omega_max_rad_s, A.omega_min_rad_s, 300.0, 0.0)
    pi = Plant("thesis", ideal_actuator=True, initial=airborne())
    pi.step([1000.0, -50.0, 300.0, 0.0], DT)
    assert pi.command_rad_s == (1000.0, -50.0, 300.0, 0.0)


def test_motor_lag_first_order():
    p = Plant("rigid_body", initial=airborne(-100.0, 0.0), substeps=4)
    t = 0.0
    while t < A.motor_tau_s - 1e-12:
        s = p.step([300.0] * 4, DT)
        t += DT
    assert s.rotor_omega_rad_s[0] == pytest.approx(300.0 * (1 - math.exp(-1.0)), rel=1e-6)


@pytest.mark.parametrize("airframe,ideal", [(replace(A, motor_tau_s=0.0), False), (A, True)])
def test_no_lag_rotor_speed_is_the_command(airframe, ideal):
    p = Plant("rigid_body", airframe=airframe, ideal_actuator=ideal, initial=airborne(-100.0, 0.0))
    s = p.step([210.0, 190.0, 205.0, 195.0], DT)
    assert s.rotor_omega_rad_s == (210.0, 190.0, 205.0, 195.0)


def test_substeps_converge_and_time_advances():
    a = Plant("rigid_body", initial=airborne(), substeps=1)
    b = Plant("rigid_body", initial=airborne(), substeps=8)
    cmd = [W_H + 2, W_H - 1, W_H - 2, W_H + 1]
    for _ in range(250):
        sa, sb = a.step(cmd, 0.004), b.step(cmd, 0.004)
    assert sa.time_s == pytest.approx(1.0) and sb.time_s == pytest.approx(1.0)
    assert sa.pos_ned_m == pytest.approx(sb.pos_ned_m, abs=1e-6)
    assert sa.euler_rad == pytest.approx(sb.euler_rad, abs=1e-6)


def test_thesis_plant_has_no_ground_and_uses_uncertainty():
    p = Plant("thesis", uncertainty=Uncertainty(eps_1_s=1.0))
    for _ in range(100):
        s = p.step([0.0] * 4, DT)
    assert s.pos_ned_m[2] > 0.0 and not s.on_ground  # falls through d = 0: no ground


def test_rigid_body_rejects_thesis_uncertainty_and_bad_arguments():
    with pytest.raises(ValueError):
        Plant("rigid_body", uncertainty=Uncertainty(eps_1_s=1.0))
    with pytest.raises(ValueError):
        Plant("nope")
    with pytest.raises(ValueError):
        Plant(substeps=0)
    with pytest.raises(ValueError):
        Plant().step([0.0] * 4, float("nan"))


def test_reset_and_accel():
    p = Plant("rigid_body", airframe=NOTRAG, initial=airborne(-5.0, 0.0))
    assert p.accel_ned_m_s2 == pytest.approx((0.0, 0.0, A.gravity_m_s2))
    p.step([0.0] * 4, DT)
    p.reset(VehicleState(time_s=3.0))
    assert p.time_s == 3.0 and p.on_ground and p.accel_ned_m_s2 == (0.0, 0.0, 0.0)


from hypothesis import given, settings, strategies as st  # noqa: E402

_any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(_any_float, _any_float, _any_float, _any_float), min_size=1, max_size=20))
def test_any_command_sequence_keeps_state_finite_and_above_ground(cmds):
    p = Plant("rigid_body")
    for cmd in cmds:
        s = p.step(cmd, 0.01)
        assert finite(s) and s.pos_ned_m[2] <= 0.0
        assert all(A.omega_min_rad_s <= w <= A.omega_max_rad_s for w in s.rotor_omega_rad_s)
