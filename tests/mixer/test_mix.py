"""Mixer.mix: hover / roll / pitch / yaw patterns, round trip, desaturation priority,
limits reporting, non-finite input, ideal mode.

The desaturation priority is checked against an independent lexicographic LP solved
by scipy.optimize.linprog (HiGHS).
"""
import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from mixer import Mixer, effectiveness_matrix
from vehicle.airframe import THESIS_AIRFRAME as AF
from vehicle.geometry import PLUS, X
from vehicle.types import ControlOutput, MixerLimits

NAN, INF = float("nan"), float("inf")
AF_IDLE = replace(AF, omega_min_rad_s=60.0)       # an ESC idle speed above zero

MIXERS = {
    "plus": Mixer.from_airframe(AF, PLUS),
    "x": Mixer.from_airframe(AF, X),
    "plus_idle": Mixer.from_airframe(AF_IDLE, PLUS),
    "x_idle": Mixer.from_airframe(AF_IDLE, X),
}
PLUS_MIX = MIXERS["plus"]
W = AF.weight_n


def u_of(thrust, tx=0.0, ty=0.0, tz=0.0, t=1.25):
    return ControlOutput(time_s=t, thrust_n=thrust, torque_b_nm=(tx, ty, tz))


def vec(u):
    return np.array([u.thrust_n, *u.torque_b_nm])


def assert_close_u(achieved, demanded, rel):
    """Per-axis error relative to the demand plus what the forces could produce on that axis."""
    b = np.abs(effectiveness_matrix(PLUS, AF.arm_m, AF.kt_m))
    f_scale = max(abs(demanded.thrust_n), 1.0)
    scale = np.abs(vec(demanded)) + b.sum(axis=1) * f_scale
    np.testing.assert_array_less(np.abs(vec(achieved) - vec(demanded)), rel * scale + 1e-300)


# ---------------------------------------------------------------- patterns
def test_hover_four_equal_speeds():
    cmd = PLUS_MIX.mix(u_of(W))
    expected = math.sqrt(AF.mass_kg * AF.gravity_m_s2 / (4 * AF.kp_n_s2_rad2))
    assert expected == pytest.approx(199.85, abs=0.01)
    for w in cmd.omega_rad_s:
        assert w == pytest.approx(expected, rel=1e-14)
    assert cmd.limits == MixerLimits()
    assert cmd.time_s == 1.25 and cmd.achieved.time_s == 1.25
    assert_close_u(cmd.achieved, u_of(W), 1e-12)


@pytest.mark.parametrize("name", ["plus", "x"])
def test_hover_equal_on_both_frames(name):
    w = MIXERS[name].mix(u_of(W)).omega_rad_s
    assert max(w) - min(w) < 1e-12 * max(w)


def _delta(mixer, **torques):
    hover = mixer.mix(u_of(W)).omega_rad_s
    w = mixer.mix(u_of(W, **torques)).omega_rad_s
    return np.sign(np.round(np.array(w) - np.array(hover), 9))


def test_plus_roll_speeds_up_motor_3_slows_motor_1():
    # τx = d(F3 - F1): right side down means the left rotor (3) pushes harder
    assert list(_delta(PLUS_MIX, tx=0.05)) == [-1, 0, 1, 0]


def test_plus_pitch_speeds_up_front_motor_2():
    assert list(_delta(PLUS_MIX, ty=0.05)) == [0, 1, 0, -1]


def test_plus_yaw_speeds_up_ccw_motors_2_and_4():
    assert list(_delta(PLUS_MIX, tz=0.005)) == [-1, 1, -1, 1]


def test_x_patterns_match_arducopter_quad_x():
    x = MIXERS["x"]   # 1 FR CCW, 2 BL CCW, 3 FL CW, 4 BR CW
    assert list(_delta(x, tx=0.05)) == [-1, 1, 1, -1]      # roll right: left side up
    assert list(_delta(x, ty=0.05)) == [1, -1, 1, -1]      # nose up: front up
    assert list(_delta(x, tz=0.005)) == [1, 1, -1, -1]     # yaw CW: CCW rotors up


def test_pure_torques_keep_thrust_and_other_axes():
    for tx, ty, tz in [(0.1, 0, 0), (0, -0.1, 0), (0, 0, 0.01)]:
        cmd = PLUS_MIX.mix(u_of(W, tx, ty, tz))
        assert not cmd.limits.any
        assert_close_u(cmd.achieved, u_of(W, tx, ty, tz), 1e-12)


# ---------------------------------------------------------------- exact chain
@settings(max_examples=200, deadline=None)
@given(thrust=st.floats(0.5, 18.0), tx=st.floats(-0.5, 0.5), ty=st.floats(-0.5, 0.5),
       tz=st.floats(-0.03, 0.03), name=st.sampled_from(["plus", "x"]))
def test_round_trip_exact_when_unsaturated(thrust, tx, ty, tz, name):
    mixer = MIXERS[name]
    u = u_of(thrust, tx, ty, tz)
    forces = mixer.control_to_forces(u)
    if not all(mixer.f_min_n <= f <= mixer.f_max_n for f in forces):
        return
    omega = mixer.forces_to_speeds(forces)
    back = mixer.forces_to_control(mixer.speeds_to_forces(omega), u.time_s)
    assert_close_u(back, u, 1e-12)
    cmd = mixer.mix(u)
    assert cmd.limits == MixerLimits()
    np.testing.assert_allclose(cmd.omega_rad_s, omega, rtol=1e-14)
    assert_close_u(cmd.achieved, u, 1e-12)


def test_speeds_forces_inverse_pair():
    omega = (120.0, 210.5, 399.0, 0.0)
    f = PLUS_MIX.speeds_to_forces(omega)
    assert f[1] == pytest.approx(AF.kp_n_s2_rad2 * 210.5**2, rel=1e-15)   # F = Kp·ω²
    np.testing.assert_allclose(PLUS_MIX.forces_to_speeds(f), omega, rtol=1e-15)


# ---------------------------------------------------------------- desaturation
def test_yaw_is_given_up_first():
    # hover with some roll; a yaw demand far beyond the drag-torque authority
    u = u_of(W, tx=0.1, tz=0.2)
    cmd = PLUS_MIX.mix(u)
    assert cmd.limits == MixerLimits(yaw=True)
    assert cmd.achieved.thrust_n == pytest.approx(W, rel=1e-12)
    assert cmd.achieved.torque_b_nm[0] == pytest.approx(0.1, rel=1e-12)
    assert cmd.achieved.torque_b_nm[1] == pytest.approx(0.0, abs=1e-12)
    assert 0.0 < cmd.achieved.torque_b_nm[2] < 0.2
    # the yaw kept is the most that fits: some rotor sits on a limit
    assert min(cmd.omega_rad_s) == pytest.approx(AF.omega_min_rad_s, abs=1e-5) or \
        max(cmd.omega_rad_s) == pytest.approx(AF.omega_max_rad_s, rel=1e-12)


def test_roll_pitch_kept_by_lowering_thrust_at_full_throttle():
    u = u_of(AF.max_thrust_n, tx=0.2, ty=-0.1)
    cmd = PLUS_MIX.mix(u)
    assert cmd.limits == MixerLimits(thrust_high=True)
    assert cmd.achieved.torque_b_nm[0] == pytest.approx(0.2, rel=1e-12)
    assert cmd.achieved.torque_b_nm[1] == pytest.approx(-0.1, rel=1e-12)
    assert cmd.achieved.thrust_n < AF.max_thrust_n


def test_roll_pitch_kept_by_raising_thrust_near_idle():
    cmd = MIXERS["plus_idle"].mix(u_of(0.0, tx=0.1))
    assert cmd.limits == MixerLimits(thrust_low=True)
    assert cmd.achieved.torque_b_nm[0] == pytest.approx(0.1, rel=1e-12)


def test_roll_pitch_scaled_with_direction_kept_when_too_wide():
    cmd = PLUS_MIX.mix(u_of(W, tx=3.0, ty=1.5))
    assert cmd.limits.roll_pitch
    tx, ty, _ = cmd.achieved.torque_b_nm
    assert ty / tx == pytest.approx(0.5, rel=1e-9)
    assert 0 < tx < 3.0


def test_thrust_clamped_and_flagged():
    hi = PLUS_MIX.mix(u_of(1e3))
    assert hi.limits == MixerLimits(thrust_high=True)
    assert all(w == pytest.approx(AF.omega_max_rad_s) for w in hi.omega_rad_s)
    lo = MIXERS["plus_idle"].mix(u_of(-5.0))
    assert lo.limits == MixerLimits(thrust_low=True)
    assert all(w == pytest.approx(60.0) for w in lo.omega_rad_s)


def _lp_reference(mixer, u):
    """Independent lexicographic optimum: max k, then c nearest U1, then max m.

    Variables (k, c, m); rotor force F_i = c·a_i0 + k·(a_i1 τx + a_i2 τy) + m·a_i3 τz.
    """
    a = np.linalg.inv(effectiveness_matrix(mixer.geometry, mixer.arm_m, mixer.kt_m))
    t, (tx, ty, tz) = u.thrust_n, u.torque_b_nm
    cols = np.column_stack([a[:, 1] * tx + a[:, 2] * ty, a[:, 0], a[:, 3] * tz])  # k, c, m
    a_ub = np.vstack([cols, -cols])
    b_ub = np.concatenate([np.full(4, mixer.f_max_n), np.full(4, -mixer.f_min_n)])
    bounds = [(0, 1), (None, None), (0, 1)]
    tol = 1e-7
    r = linprog([-1, 0, 0], A_ub=a_ub, b_ub=b_ub, bounds=bounds, method="highs")
    k = min(1.0, r.x[0])
    bk = [(k - tol, k), (None, None), (0, 1)]
    c_min = linprog([0, 1, 0], A_ub=a_ub, b_ub=b_ub, bounds=bk, method="highs").x[1]
    c_max = linprog([0, -1, 0], A_ub=a_ub, b_ub=b_ub, bounds=bk, method="highs").x[1]
    c = min(c_max, max(c_min, t))
    bc = [(k - tol, k), (c - tol * max(1, abs(c)), c + tol * max(1, abs(c))), (0, 1)]
    m = linprog([0, 0, -1], A_ub=a_ub, b_ub=b_ub, bounds=bc, method="highs").x[2]
    return k, c, m


@settings(max_examples=60, deadline=None)
@given(thrust=st.floats(-5.0, 25.0), tx=st.floats(-2.0, 2.0), ty=st.floats(-2.0, 2.0),
       tz=st.floats(-0.3, 0.3), name=st.sampled_from(sorted(MIXERS)))
def test_priority_matches_lexicographic_lp(thrust, tx, ty, tz, name):
    mixer = MIXERS[name]
    u = u_of(thrust, tx, ty, tz)
    k, c, m = _lp_reference(mixer, u)
    got = mixer.mix(u).achieved
    assert got.thrust_n == pytest.approx(c, abs=1e-5)
    assert got.torque_b_nm[0] == pytest.approx(k * tx, abs=1e-5)
    assert got.torque_b_nm[1] == pytest.approx(k * ty, abs=1e-5)
    assert got.torque_b_nm[2] == pytest.approx(m * tz, abs=1e-6)


@settings(max_examples=300, deadline=None)
@given(thrust=st.floats(-1e6, 1e6), tx=st.floats(-1e4, 1e4), ty=st.floats(-1e4, 1e4),
       tz=st.floats(-1e4, 1e4), name=st.sampled_from(sorted(MIXERS)))
def test_any_finite_input_gives_speeds_inside_limits(thrust, tx, ty, tz, name):
    mixer = MIXERS[name]
    u = u_of(thrust, tx, ty, tz)
    cmd = mixer.mix(u)
    for w in cmd.omega_rad_s:
        assert math.isfinite(w)
        assert mixer.omega_min_rad_s <= w <= mixer.omega_max_rad_s
    # achieved is what the speeds produce, and no flag means the demand was met
    np.testing.assert_allclose(
        vec(cmd.achieved), vec(mixer.forces_to_control(mixer.speeds_to_forces(cmd.omega_rad_s), 0.0)))
    if not cmd.limits.any:
        assert_close_u(cmd.achieved, u, 1e-12)
    if cmd.limits.yaw is False and cmd.limits.roll_pitch is False:
        np.testing.assert_allclose(cmd.achieved.torque_b_nm, u.torque_b_nm, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("v", [1e300, -1e300, 1.7e308])
def test_absurd_finite_input_still_inside_limits(v):
    cmd = PLUS_MIX.mix(u_of(v, v, -v, v))
    assert all(AF.omega_min_rad_s <= w <= AF.omega_max_rad_s for w in cmd.omega_rad_s)
    assert cmd.limits.any


# ---------------------------------------------------------------- non-finite input
@pytest.mark.parametrize("name", sorted(MIXERS))
@pytest.mark.parametrize("u", [
    u_of(NAN), u_of(W, NAN, 0, 0), u_of(W, 0, INF, 0), u_of(INF, 0, 0, -INF), u_of(NAN, NAN, NAN, NAN),
])
def test_non_finite_input_is_safe_and_flagged(name, u):
    mixer = MIXERS[name]
    cmd = mixer.mix(u)
    assert all(math.isfinite(w) and mixer.omega_min_rad_s <= w <= mixer.omega_max_rad_s
               for w in cmd.omega_rad_s)
    assert cmd.limits == MixerLimits(True, True, True, True)
    assert all(math.isfinite(v) for v in vec(cmd.achieved))
    assert cmd.achieved.torque_b_nm == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    if math.isfinite(u.thrust_n):
        assert cmd.achieved.thrust_n == pytest.approx(u.thrust_n, rel=1e-12)   # kept
    else:
        assert cmd.omega_rad_s == pytest.approx((mixer.omega_min_rad_s,) * 4, rel=1e-12)  # idle


# ---------------------------------------------------------------- ideal actuator
IDEAL = Mixer.from_airframe(AF, PLUS, ideal=True)


def test_ideal_mode_unbounded_signed_and_unflagged():
    u = u_of(100.0, 5.0, -3.0, 1.0)               # far beyond any real motor
    cmd = IDEAL.mix(u)
    assert cmd.limits == MixerLimits()
    assert max(cmd.omega_rad_s) > AF.omega_max_rad_s
    assert min(cmd.omega_rad_s) < 0.0              # reversed rotor: F = Kp·ω·|ω| < 0
    assert_close_u(cmd.achieved, u, 1e-12)


@settings(max_examples=200, deadline=None)
@given(thrust=st.floats(-1e6, 1e6), tx=st.floats(-1e4, 1e4), ty=st.floats(-1e4, 1e4),
       tz=st.floats(-1e4, 1e4))
def test_ideal_round_trip_exact(thrust, tx, ty, tz):
    u = u_of(thrust, tx, ty, tz)
    cmd = IDEAL.mix(u)
    assert cmd.limits == MixerLimits()
    f = np.array(IDEAL.control_to_forces(u))
    np.testing.assert_allclose(IDEAL.speeds_to_forces(cmd.omega_rad_s), f,
                               rtol=1e-12, atol=1e-12 * np.abs(f).max() + 1e-300)
    back = np.linalg.solve(np.linalg.inv(effectiveness_matrix(PLUS, AF.arm_m, AF.kt_m)), f)
    np.testing.assert_allclose(vec(cmd.achieved), back, rtol=1e-9,
                               atol=1e-12 * np.abs(f).max() + 1e-300)


def test_ideal_mode_non_finite_is_safe():
    cmd = IDEAL.mix(u_of(NAN, 1.0, 0.0, 0.0))
    assert all(math.isfinite(w) for w in cmd.omega_rad_s)
    assert cmd.limits.any


def test_construction_validates():
    with pytest.raises(ValueError):
        Mixer.from_airframe(replace(AF, omega_min_rad_s=500.0))
    m = Mixer.from_airframe(AF, X, ideal=True)
    assert m.geometry is X and m.ideal
