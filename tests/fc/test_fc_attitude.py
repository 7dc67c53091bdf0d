"""Angle law (fc.laws.attitude): Lyapunov derivative from first principles, freeze, projection.

Model:  ẋ_a = x_b,  ẋ_b = (coupling + τ)/I + ϑ·x_a
    z_a = x_a - r,  v = -c_a·z_a,  z_b = x_b - v - ṙ
    ż_a = x_b - ṙ,  ż_b = ẋ_b - v̇ - r̈ = ẋ_b + c_a·(x_b - ṙ) - r̈
    V = ½z_a² + ½z_b² + ½λ(ϑ - ϑ̂)²  ⇒  V̇ = -c_a·z_a² - c_b·z_b²
"""
from __future__ import annotations

import sys

import pytest
from hypothesis import given, settings, strategies as st

from fc.laws.attitude import AngleGains, angle_law
from vehicle.types import Reference

EPS_MACH = sys.float_info.epsilon
fin = lambda lo, hi: st.floats(lo, hi, allow_nan=False, allow_infinity=False)  # noqa: E731


@settings(max_examples=400, deadline=None)
@given(xa=fin(-3, 3), xb=fin(-20, 20), r=fin(-3, 3), r_d=fin(-10, 10), r_dd=fin(-100, 100),
       est=fin(-40, 40), theta_true=fin(-40, 40), c_a=fin(0.5, 50), c_b=fin(0.5, 100),
       lam=fin(0.1, 10), inertia=fin(1e-3, 1e-1), coupling=fin(-1, 1),
       dt=st.sampled_from([1e-3, 2e-3, 1e-2]))
def test_angle_law_lyapunov_derivative(xa, xb, r, r_d, r_dd, est, theta_true, c_a, c_b, lam,
                                       inertia, coupling, dt):
    gains = AngleGains(c_a=c_a, c_b=c_b, lam=lam, est_bound=1e12)
    tau, new = angle_law(xa - r, xa, xb, Reference(r, r_d, r_dd), est, gains, inertia,
                         coupling, dt)
    assert abs(new) < 1e12
    d_est = (new - est) / dt
    z_a = xa - r
    z_b = xb + c_a * z_a - r_d
    xb_dot = (coupling + tau) / inertia + theta_true * xa
    za_dot = xb - r_d
    zb_dot = xb_dot + c_a * (xb - r_d) - r_dd
    terms = [z_a * za_dot, z_b * zb_dot, -lam * (theta_true - est) * d_est]
    vdot = sum(terms)
    expected = -c_a * z_a ** 2 - c_b * z_b ** 2
    scale = (sum(abs(t) for t in terms) + abs(expected)
             + abs(z_b) * (abs(coupling / inertia) + abs(tau / inertia) + abs(theta_true * xa)
                           + abs(c_a * xb) + abs(c_a * r_d) + abs(r_dd))
             # absorption in the differences z_a = xa - r, za_dot = xb - r_d and
             # z_b = xb + c_a z_a - r_d: their absolute rounding (~ulp of the operands)
             # times what multiplies them
             + (abs(xa) + abs(r)) * (abs(za_dot) + c_a * abs(z_a) + c_a * abs(z_b))
             + (abs(xb) + abs(r_d)) * (abs(z_a) + abs(zb_dot) + c_b * abs(z_b))
             + (abs(xb) + abs(c_a * z_a) + abs(r_d)) * (abs(zb_dot) + c_b * abs(z_b)))
    drate = 4 * EPS_MACH * max(abs(est), abs(new)) / dt
    tol = 1e-9 * scale + 4 * drate * lam * (abs(theta_true) + abs(est)) + 1e-300
    assert abs(vdot - expected) <= tol, (vdot, expected, tol)


def test_angle_law_hand_value():
    # x_a = 0.3, r = 0.1, ṙ = 0.2, r̈ = 1, x_b = -0.5, ϑ̂ = 2, c_a = 4, c_b = 10, I = 0.01
    z_a = 0.2
    z_b = -0.5 + 4 * 0.2 - 0.2            # 0.1
    accel = -z_a - 10 * z_b - 4 * (-0.5 - 0.2) + 1.0 - 2.0 * 0.3
    coupling = 0.003
    gains = AngleGains(c_a=4.0, c_b=10.0, lam=0.5)
    tau, new = angle_law(0.2, 0.3, -0.5, Reference(0.1, 0.2, 1.0), 2.0, gains, 0.01,
                         coupling, 0.01)
    assert tau == pytest.approx(0.01 * accel - coupling, rel=1e-12)
    assert new == pytest.approx(2.0 + 0.3 * z_b / 0.5 * 0.01, rel=1e-12)


def test_angle_error_argument_is_the_error_coordinate():
    # yaw: the wrapped error is passed separately from the regressor angle
    gains = AngleGains()
    t1, _ = angle_law(0.1, 3.1, 0.0, Reference(3.0), 0.0, gains, 0.01, 0.0, 0.002)
    t2, _ = angle_law(0.1, 3.1, 0.0, Reference(-3.1 + 0.1), 0.0, gains, 0.01, 0.0, 0.002)
    assert t1 == t2


@pytest.mark.parametrize("how", ["freeze", "adapt_off"])
def test_estimate_held(how):
    gains = AngleGains(adapt=(how != "adapt_off"))
    tau, new = angle_law(0.2, 0.5, 1.0, Reference(0.3, 0.1, 0.0), 1.5, gains, 0.01, 0.0, 0.002,
                         freeze=(how == "freeze"))
    assert new == 1.5
    z_b = 1.0 + gains.c_a * 0.2 - 0.1
    accel = -0.2 - gains.c_b * z_b - gains.c_a * (1.0 - 0.1) - 1.5 * 0.5
    assert tau == pytest.approx(0.01 * accel, rel=1e-12)


@settings(max_examples=200, deadline=None)
@given(xa=fin(-3, 3), xb=fin(-20, 20), r=fin(-3, 3), est=fin(-5, 5), bound=fin(0, 5),
       lam=fin(1e-4, 1))
def test_projection_keeps_estimate_bounded(xa, xb, r, est, bound, lam):
    est = max(-bound, min(bound, est))
    gains = AngleGains(lam=lam, est_bound=bound)
    for _ in range(5):
        _, est = angle_law(xa - r, xa, xb, Reference(r), est, gains, 0.01, 0.0, 0.01)
        assert abs(est) <= bound


def test_projection_stops_on_the_bound():
    gains = AngleGains(lam=1e-4, est_bound=3.0)
    # x_a·z_b > 0, huge rate
    _, est = angle_law(1.0, 1.0, 5.0, Reference(0.0), 0.0, gains, 0.01, 0.0, 0.01)
    assert est == 3.0
    _, est = angle_law(1.0, -1.0, 5.0, Reference(-2.0), 0.0, gains, 0.01, 0.0, 0.01)
    assert est == -3.0
