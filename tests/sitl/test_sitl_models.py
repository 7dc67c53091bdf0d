"""Derivative-level checks of the two plant models (thesis and rigid body)."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from sitl.integrator import rk4_step
from sitl.models import rigid_body, thesis
from sitl.uncertainty import Uncertainty
from vehicle.airframe import THESIS_AIRFRAME as A
from vehicle.frames import euler_rates_to_body_rates, euler_to_quat, quat_to_euler, rotation_nb
from vehicle.geometry import PLUS, X
from vehicle.types import VehicleState

W_H = A.hover_omega_rad_s


def test_thesis_uncertainty_terms_enter_as_specified():
    unc = Uncertainty(eps_1_s=2.0, rho_1_s2=3.0, eta_1_s2=4.0, mu_1_s2=5.0)
    x = [1.0, 0.5, -2.0, 0.3, -3.0, 0.7, 0.1, 0.2, -0.2, 0.3, 0.3, -0.4]
    w = [W_H + 5, W_H - 3, W_H + 1, W_H]
    d0 = thesis.state_derivative(x, w, thesis.ThesisParams())
    d1 = thesis.state_derivative(x, w, thesis.ThesisParams(uncertainty=unc))
    diff = [b - a for a, b in zip(d0, d1)]
    expected = [0, 0, 0, 0, 2.0 * -3.0, 0, 0, 4.0 * 0.1, 0, 5.0 * -0.2, 0, 3.0 * 0.3]
    assert diff == pytest.approx(expected, abs=1e-12)


def test_thesis_nominal_equations_against_independent_formula():
    x = [0.0, 0.5, 0.0, 0.3, -3.0, 0.7, 0.1, 0.2, -0.2, 0.3, 0.3, -0.4]
    w = [W_H + 5, W_H - 3, W_H + 1, W_H + 2]
    dx = thesis.state_derivative(x, w, thesis.ThesisParams())
    F = [A.kp_n_s2_rad2 * wi**2 for wi in w]
    U1, d = sum(F), A.arm_m
    R = np.array(rotation_nb(x[6], x[8], x[10]))
    acc = -U1 / A.mass_kg * R[:, 2] + [0, 0, A.gravity_m_s2]
    assert [dx[1], dx[3], dx[5]] == pytest.approx(list(acc), abs=1e-12)
    # '+' frame, FRD: roll d(F3-F1), pitch d(F2-F4), yaw Kt(-F1+F2-F3+F4) (thesis 3-11, ERRATA)
    tx, ty, tz = d * (F[2] - F[0]), d * (F[1] - F[3]), A.kt_m * (-F[0] + F[1] - F[2] + F[3])
    assert dx[7] == pytest.approx((x[9] * x[11] * (A.iy_kg_m2 - A.iz_kg_m2) + tx) / A.ix_kg_m2, abs=1e-12)
    assert dx[9] == pytest.approx((x[7] * x[11] * (A.iz_kg_m2 - A.ix_kg_m2) + ty) / A.iy_kg_m2, abs=1e-12)
    assert dx[11] == pytest.approx((x[7] * x[9] * (A.ix_kg_m2 - A.iy_kg_m2) + tz) / A.iz_kg_m2, abs=1e-12)
    assert [dx[0], dx[2], dx[4], dx[6], dx[8], dx[10]] == [x[1], x[3], x[5], x[7], x[9], x[11]]


def test_thesis_full_terms_gyroscopic_sign_matches_errata():
    af = replace(A, kfax_nm_s2_rad2=0.0, kfay_nm_s2_rad2=0.0, kfaz_nm_s2_rad2=0.0,
                 kftx_n_s_m=0.0, kfty_n_s_m=0.0, kftz_n_s_m=0.0)
    w = [W_H + 10, W_H, W_H + 10, W_H]  # ϖ = ω1 - ω2 + ω3 - ω4 = 20
    varpi = w[0] - w[1] + w[2] - w[3]
    x = [0.0] * 12
    x[7], x[9] = 0.5, 0.3  # φ̇, θ̇
    d0 = thesis.state_derivative(x, w, thesis.ThesisParams(af))
    d1 = thesis.state_derivative(x, w, thesis.ThesisParams(af, full_terms=True))
    assert d1[7] - d0[7] == pytest.approx(-A.jr_kg_m2 * varpi * 0.3 / A.ix_kg_m2, rel=1e-12)
    assert d1[9] - d0[9] == pytest.approx(+A.jr_kg_m2 * varpi * 0.5 / A.iy_kg_m2, rel=1e-12)
    assert d1[11] == d0[11]


def test_thesis_full_terms_friction_and_drag_oppose_motion():
    x = [0.0, 2.0, 0.0, -3.0, -5.0, 1.0, 0.0, -0.7, 0.0, 0.4, 0.0, -0.9]
    w = [W_H] * 4
    d0 = thesis.state_derivative(x, w, thesis.ThesisParams())
    d1 = thesis.state_derivative(x, w, thesis.ThesisParams(full_terms=True))
    assert d1[1] - d0[1] == pytest.approx(-A.kftx_n_s_m * 2.0 / A.mass_kg)
    assert d1[3] - d0[3] == pytest.approx(+A.kfty_n_s_m * 3.0 / A.mass_kg)
    assert d1[5] - d0[5] == pytest.approx(-A.kftz_n_s_m * 1.0 / A.mass_kg)
    assert d1[7] - d0[7] == pytest.approx(+A.kfax_nm_s2_rad2 * 0.49 / A.ix_kg_m2)  # φ̇ < 0: pushes +
    assert d1[9] - d0[9] == pytest.approx(-A.kfay_nm_s2_rad2 * 0.16 / A.iy_kg_m2)
    assert d1[11] - d0[11] == pytest.approx(+A.kfaz_nm_s2_rad2 * 0.81 / A.iz_kg_m2)


def test_thesis_vehicle_state_round_trip_gives_euler_rates_back():
    x = [1.0, 0.5, -2.0, 0.3, -3.0, 0.7, 0.1, 0.2, -0.2, 0.3, 0.3, -0.4]
    s = thesis.to_vehicle_state(x, [1, 2, 3, 4], 1.5)
    assert s.rates_b_rad_s == euler_rates_to_body_rates((0.1, -0.2, 0.3), (0.2, 0.3, -0.4))
    assert thesis.from_vehicle_state(s) == pytest.approx(x, abs=1e-14)
    assert s.time_s == 1.5 and s.rotor_omega_rad_s == (1.0, 2.0, 3.0, 4.0)


def test_rigid_body_translation_matches_rotation_matrix():
    eul = (0.3, -0.2, 1.1)
    w = [W_H + 20, W_H, W_H - 10, W_H + 5]
    x = [0, 0, -5, 1.0, -2.0, 0.5, *euler_to_quat(*eul), 0.1, 0.2, 0.3, *w]
    dx = rigid_body.state_derivative(x, w, rigid_body.RigidBodyParams())
    T = A.kp_n_s2_rad2 * sum(wi**2 for wi in w)
    R = np.array(rotation_nb(*eul))
    kft = np.array([A.kftx_n_s_m, A.kfty_n_s_m, A.kftz_n_s_m])
    acc = (R @ [0, 0, -T] + [0, 0, A.weight_n] - kft * [1.0, -2.0, 0.5]) / A.mass_kg
    assert dx[3:6] == pytest.approx(list(acc), abs=1e-12)
    assert dx[13:17] == pytest.approx([0.0] * 4)  # command equals state: no lag transient


def test_rigid_body_euler_equation_against_numpy():
    eul = (0.3, -0.2, 1.1)
    w = np.array([W_H + 20, W_H, W_H - 10, W_H + 5])
    om = np.array([0.4, -0.6, 0.9])
    x = [0, 0, -5, 0, 0, 0, *euler_to_quat(*eul), *om, *w]
    for geom in (PLUS, X):
        dx = rigid_body.state_derivative(x, list(w), rigid_body.RigidBodyParams(geometry=geom))
        J = np.diag([A.ix_kg_m2, A.iy_kg_m2, A.iz_kg_m2])
        tau = np.zeros(3)
        hr = 0.0
        for rot, wi in zip(geom.rotors, w):
            px, py = rot.position_b_m(A.arm_m)
            F = A.kp_n_s2_rad2 * wi**2
            tau += np.cross([px, py, 0.0], [0.0, 0.0, -F]) + [0, 0, -rot.spin * A.kd_nm_s2_rad2 * wi**2]
            hr += rot.spin * A.jr_kg_m2 * wi
        kfa = np.array([A.kfax_nm_s2_rad2, A.kfay_nm_s2_rad2, A.kfaz_nm_s2_rad2])
        rhs = -np.cross(om, J @ om) - np.cross(om, [0, 0, hr]) + tau - kfa * om * np.abs(om)
        assert dx[10:13] == pytest.approx(list(np.linalg.solve(J, rhs)), abs=1e-12)


def test_rigid_body_gyroscopic_sign_matches_errata():
    w = [W_H + 10, W_H, W_H + 10, W_H]
    varpi = 20.0
    p, q = 0.5, 0.3
    x = [0, 0, -5, 0, 0, 0, 1, 0, 0, 0, p, q, 0.0, *w]
    d0 = rigid_body.state_derivative(x, w, rigid_body.RigidBodyParams(replace(A, jr_kg_m2=0.0)))
    d1 = rigid_body.state_derivative(x, w, rigid_body.RigidBodyParams())
    assert d1[10] - d0[10] == pytest.approx(-A.jr_kg_m2 * varpi * q / A.ix_kg_m2, rel=1e-9)
    assert d1[11] - d0[11] == pytest.approx(+A.jr_kg_m2 * varpi * p / A.iy_kg_m2, rel=1e-9)


def _angular_momentum_ned(x, af, hr=0.0):
    R = np.array(rotation_nb(*quat_to_euler(*x[6:10])))
    return R @ (np.array([af.ix_kg_m2 * x[10], af.iy_kg_m2 * x[11], af.iz_kg_m2 * x[12]]) + [0, 0, hr])


FRICTIONLESS = replace(A, kfax_nm_s2_rad2=0.0, kfay_nm_s2_rad2=0.0, kfaz_nm_s2_rad2=0.0,
                       kftx_n_s_m=0.0, kfty_n_s_m=0.0, kftz_n_s_m=0.0)


def test_rigid_body_torque_free_keeps_angular_momentum_in_ned():
    params = rigid_body.RigidBodyParams(FRICTIONLESS)
    x = [0, 0, -1000.0, 0, 0, 0, *euler_to_quat(0.2, -0.1, 0.5), 1.0, -0.7, 1.5, 0, 0, 0, 0]
    f = lambda t, y: rigid_body.state_derivative(y, [0.0] * 4, params)  # noqa: E731
    L0 = _angular_momentum_ned(x, FRICTIONLESS)
    dt = 0.002
    for i in range(2500):  # 5 s
        x = rk4_step(f, i * dt, x, dt, rigid_body.normalize_quaternion)
    L1 = _angular_momentum_ned(x, FRICTIONLESS)
    assert np.linalg.norm(L1 - L0) / np.linalg.norm(L0) <= 1e-9
    # the body really tumbled (the intermediate axis is nearly degenerate here, Ix ≈ Iy)
    assert abs(x[10] - 1.0) > 1e-3


def test_spinning_rotors_gyroscopic_term_conserves_total_angular_momentum():
    """Independent physical check of the gyroscopic sign: with Kd = 0 and rotors at
    constant, unequal speeds (ϖ ≠ 0, no thrust torque on the '+' frame), R·(J·Ω + h_r·e_z)
    is conserved."""
    af = replace(FRICTIONLESS, kd_nm_s2_rad2=0.0)
    params = rigid_body.RigidBodyParams(af)
    w = [150.0, 60.0, 150.0, 60.0]
    hr = af.jr_kg_m2 * (w[0] - w[1] + w[2] - w[3])
    x = [0, 0, -1000.0, 0, 0, 0, *euler_to_quat(0.1, 0.2, -0.3), 0.8, -0.5, 0.3, *w]
    f = lambda t, y: rigid_body.state_derivative(y, w, params)  # noqa: E731
    L0 = _angular_momentum_ned(x, af, hr)
    dt = 0.002
    for i in range(2500):
        x = rk4_step(f, i * dt, x, dt, rigid_body.normalize_quaternion)
    assert np.linalg.norm(_angular_momentum_ned(x, af, hr) - L0) / np.linalg.norm(L0) <= 1e-9
    assert x[13:17] == w


def test_rigid_body_vehicle_state_round_trip():
    s = VehicleState(time_s=2.0, pos_ned_m=(1.0, 2.0, -3.0), vel_ned_m_s=(0.1, 0.2, 0.3),
                     euler_rad=(0.1, -0.2, 2.5), rates_b_rad_s=(0.4, 0.5, 0.6),
                     rotor_omega_rad_s=(100.0, 110.0, 120.0, 130.0))
    s2 = rigid_body.to_vehicle_state(rigid_body.from_vehicle_state(s), 2.0)
    for a, b in ((s.pos_ned_m, s2.pos_ned_m), (s.euler_rad, s2.euler_rad),
                 (s.rates_b_rad_s, s2.rates_b_rad_s), (s.rotor_omega_rad_s, s2.rotor_omega_rad_s)):
        assert b == pytest.approx(a, abs=1e-12)


def test_signed_speed_reverses_thrust():
    x = [0.0] * 12
    up = thesis.state_derivative(x, [W_H] * 4, thesis.ThesisParams())
    down = thesis.state_derivative(x, [-W_H] * 4, thesis.ThesisParams())
    assert up[5] == pytest.approx(0.0, abs=1e-12)
    assert down[5] == pytest.approx(2.0 * A.gravity_m_s2)
    assert math.isfinite(down[7])
