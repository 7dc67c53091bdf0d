"""Altitude law (fc.laws.altitude): Lyapunov derivative from first principles, tilt, freeze, projection.

Model (z up):  ḣ = v + ε·h,   v̇ = cosφ·cosθ·U1/m - g.
Error coordinates (written out again here, not imported):
    z1 = h - h_r,  v1 = -c1·z1 - ε̂·h,  z2 = v - v1 - ḣ_r
    ż1 = ḣ - ḣ_r
    v̇1 = ∂v1/∂h·ḣ + ∂v1/∂ε̂·dε̂/dt + ∂v1/∂h_r·ḣ_r = -(c1+ε̂)·ḣ - h·dε̂/dt + c1·ḣ_r
    ż2 = v̇ - v̇1 - ḧ_r
"""
from __future__ import annotations

import math
import sys

import pytest
from hypothesis import given, settings, strategies as st

from fc.laws.altitude import AltitudeGains, altitude_law
from vehicle.types import Reference

M = 0.486
G = 9.81
EPS_MACH = sys.float_info.epsilon

fin = lambda lo, hi: st.floats(lo, hi, allow_nan=False, allow_infinity=False)  # noqa: E731


def lyapunov_residual(h, v, phi, theta, ref, e1_old, e2_old, e1_new, e2_new, u1, eps_true,
                      c1, c2, lam, dt, two_estimates):
    """(V̇, expected V̇, tolerance) computed independently of fc.laws.altitude."""
    hr, hr_d, hr_dd = ref.value, ref.rate, ref.accel
    z1 = h - hr
    v1 = -c1 * z1 - e1_old * h
    z2 = v - v1 - hr_d
    de1 = (e1_new - e1_old) / dt
    de2 = (e2_new - e2_old) / dt
    h_dot = v + eps_true * h
    v_dot = math.cos(phi) * math.cos(theta) * u1 / M - G
    v1_dot = -(c1 + e1_old) * h_dot - h * de1 + c1 * hr_d
    z1_dot = h_dot - hr_d
    z2_dot = v_dot - v1_dot - hr_dd
    terms = [z1 * z1_dot, z2 * z2_dot, -lam * (eps_true - e1_old) * de1]
    if two_estimates:
        terms.append(-lam * (eps_true - e2_old) * de2)
    vdot = sum(terms)
    expected = -c1 * z1 ** 2 - c2 * z2 ** 2
    # scale of the cancelling terms, plus the rounding bound of (new - old)/dt
    scale = (sum(abs(t) for t in terms) + abs(expected)
             + abs(z2) * (abs(c1 + e1_old) * abs(h_dot) + abs(c1 * hr_d) + abs(hr_dd)
                          + abs(v_dot) + G)
             # absorption in the differences z1_dot = h_dot - hr_d and z2 = v - v1 - hr_d:
             # their absolute rounding (~ulp of the operands) times what multiplies them
             + abs(z1) * (abs(v) + abs(eps_true * h) + abs(hr_d))
             + (abs(v) + abs(v1) + abs(hr_d)) * (abs(z2_dot) + c2 * abs(z2) + abs(z1_dot)))
    drate = 4 * EPS_MACH * (max(abs(e1_old), abs(e1_new)) + max(abs(e2_old), abs(e2_new))) / dt
    tol = 1e-9 * scale + 4 * drate * (lam * (abs(eps_true) + abs(e1_old) + abs(e2_old))
                                      + abs(z2 * h)) + 1e-300
    return vdot, expected, tol


state = dict(
    h=fin(-20, 20), v=fin(-10, 10), phi=fin(-1.0, 1.0), theta=fin(-1.0, 1.0),
    hr=fin(-20, 20), hr_d=fin(-5, 5), hr_dd=fin(-10, 10),
    e1=fin(-10, 10), e2=fin(-10, 10), eps_true=fin(-10, 10),
    c1=fin(0.5, 50), c2=fin(0.5, 100), lam=fin(0.1, 10), dt=st.sampled_from([1e-3, 2e-3, 1e-2]),
)


@settings(max_examples=300, deadline=None)
@given(**state)
def test_thesis_variant_lyapunov_derivative(h, v, phi, theta, hr, hr_d, hr_dd, e1, e2, eps_true,
                                            c1, c2, lam, dt):
    gains = AltitudeGains(c1=c1, c2=c2, lam=lam, variant="thesis", est_bound=1e12)
    ref = Reference(hr, hr_d, hr_dd)
    u1, n1, n2 = altitude_law(h, v, phi, theta, ref, e1, e2, gains, M, G, dt)
    assert abs(n1) < 1e12 and abs(n2) < 1e12  # projection inactive
    vdot, expected, tol = lyapunov_residual(h, v, phi, theta, ref, e1, e2, n1, n2, u1,
                                            eps_true, c1, c2, lam, dt, two_estimates=True)
    assert abs(vdot - expected) <= tol, (vdot, expected, tol)


@settings(max_examples=300, deadline=None)
@given(**state)
def test_tuning_variant_lyapunov_derivative_without_normalisation(
        h, v, phi, theta, hr, hr_d, hr_dd, e1, e2, eps_true, c1, c2, lam, dt):
    gains = AltitudeGains(c1=c1, c2=c2, lam=lam, variant="tuning", norm_1_m2=0.0,
                          est_bound=1e12)
    ref = Reference(hr, hr_d, hr_dd)
    # the tuning variant ignores eps2: it uses ε̂2 ≡ ε̂
    u1, n1, n2 = altitude_law(h, v, phi, theta, ref, e1, e2, gains, M, G, dt)
    assert n2 == n1
    vdot, expected, tol = lyapunov_residual(h, v, phi, theta, ref, e1, e1, n1, n1, u1,
                                            eps_true, c1, c2, lam, dt, two_estimates=False)
    assert abs(vdot - expected) <= tol, (vdot, expected, tol)


def test_tuning_variant_update_law_value():
    # dε̂/dt = (z1·h + (c1+ε̂)·h·z2) / (λ·(1+ν·h²)), worked by hand
    h, v, hr, hr_d = 2.0, 0.5, 1.0, 0.25
    c1, c2, lam, nu, e1, dt = 3.0, 7.0, 2.0, 0.5, 0.4, 0.01
    z1 = 1.0
    v1 = -3.0 - 0.8          # -c1 z1 - e1 h
    z2 = 0.5 - v1 - 0.25     # 4.05
    rate = (z1 * h + (c1 + e1) * h * z2) / (lam * (1 + nu * h * h))
    gains = AltitudeGains(c1=c1, c2=c2, lam=lam, variant="tuning", norm_1_m2=nu)
    _, n1, n2 = altitude_law(h, v, 0.0, 0.0, Reference(hr, hr_d), e1, 0.0, gains, M, G, dt)
    assert n1 == pytest.approx(e1 + rate * dt, rel=1e-12)
    assert n2 == n1


@settings(max_examples=100, deadline=None)
@given(h=fin(-10, 10), v=fin(-5, 5), phi=fin(-1.0, 1.0), theta=fin(-1.0, 1.0),
       hr=fin(-10, 10), e1=fin(-5, 5), e2=fin(-5, 5),
       variant=st.sampled_from(["thesis", "tuning"]))
def test_tilt_compensation_divides_by_cos_product(h, v, phi, theta, hr, e1, e2, variant):
    gains = AltitudeGains(variant=variant)
    ref = Reference(hr, 0.3, -0.2)
    u_level, *_ = altitude_law(h, v, 0.0, 0.0, ref, e1, e2, gains, M, G, 0.002)
    u_tilt, *_ = altitude_law(h, v, phi, theta, ref, e1, e2, gains, M, G, 0.002)
    assert u_tilt * math.cos(phi) * math.cos(theta) == pytest.approx(u_level, rel=1e-12, abs=1e-12)


def test_tilt_compensation_is_capped_beyond_the_minimum_cosine():
    gains = AltitudeGains()
    ref = Reference(0.0)
    u_level, *_ = altitude_law(0.0, 0.0, 0.0, 0.0, ref, 0.0, 0.0, gains, M, G, 0.002)
    assert u_level == pytest.approx(M * G, rel=1e-15)
    u, *_ = altitude_law(0.0, 0.0, 1.45, 0.0, ref, 0.0, 0.0, gains, M, G, 0.002)  # cos = 0.12
    assert u == pytest.approx(M * G / 0.2, rel=1e-12)
    assert math.isfinite(u)


@pytest.mark.parametrize("variant", ["thesis", "tuning"])
@pytest.mark.parametrize("how", ["freeze", "adapt_off"])
def test_estimates_held(variant, how):
    h, v, hr, e1, e2, c1, c2, lam = 3.0, -1.0, 1.0, 0.7, -0.4, 20.0, 60.0, 1.0
    gains = AltitudeGains(c1=c1, c2=c2, lam=lam, variant=variant, adapt=(how != "adapt_off"))
    u1, n1, n2 = altitude_law(h, v, 0.2, -0.1, Reference(hr, 0.5, 0.1), e1, e2, gains, M, G,
                              0.002, freeze=(how == "freeze"))
    e2_used = e2 if variant == "thesis" else e1
    assert n1 == e1
    assert n2 == e2_used
    # held estimate: dε̂/dt = 0, so v̇1 has no h·dε̂/dt term
    z1 = h - hr
    z2 = v - (-c1 * z1 - e1 * h) - 0.5
    accel = -z1 - c2 * z2 - (c1 + e1) * (v + e2_used * h) + c1 * 0.5 + 0.1
    assert u1 == pytest.approx(M * (accel + G) / (math.cos(0.2) * math.cos(-0.1)), rel=1e-12)


@settings(max_examples=200, deadline=None)
@given(h=fin(-50, 50), v=fin(-20, 20), hr=fin(-50, 50), e1=fin(-3, 3), e2=fin(-3, 3),
       bound=fin(0.0, 3.0), lam=fin(1e-3, 1.0), variant=st.sampled_from(["thesis", "tuning"]))
def test_projection_keeps_estimates_bounded(h, v, hr, e1, e2, bound, lam, variant):
    e1 = max(-bound, min(bound, e1))
    e2 = max(-bound, min(bound, e2))
    gains = AltitudeGains(lam=lam, variant=variant, est_bound=bound, norm_1_m2=0.0)
    for _ in range(5):
        _, e1, e2 = altitude_law(h, v, 0.0, 0.0, Reference(hr), e1, e2, gains, M, G, 0.01)
        assert abs(e1) <= bound and abs(e2) <= bound


def test_projection_clamps_exactly_on_the_bound():
    # large positive update: dε̂/dt = z1·h/λ = 10·10/1e-3 → clamps at +bound
    gains = AltitudeGains(variant="thesis", lam=1e-3, est_bound=2.0)
    _, n1, _ = altitude_law(10.0, 0.0, 0.0, 0.0, Reference(0.0), 0.0, 0.0, gains, M, G, 0.01)
    assert n1 == 2.0
    _, n1, _ = altitude_law(-10.0, 0.0, 0.0, 0.0, Reference(0.0), 0.0, 0.0, gains, M, G, 0.01)
    assert n1 == 2.0  # z1·h = (-10)(-10) > 0 as well
    _, n1, _ = altitude_law(10.0, 0.0, 0.0, 0.0, Reference(20.0), 0.0, 0.0, gains, M, G, 0.01)
    assert n1 == -2.0
