"""The extension beyond the thesis (ABS_EFF 1, docs/control.md): adaptive backstepping
that also estimates the control effectiveness (σ̂ of the thrust and of each angle axis)
and a constant disturbance per angle axis (δ̂), with projection.

Angle axis:  ẋ_a = x_b,  ẋ_b = (σ/I)·(coupling + τ) + ϑ·x_a + δ
    V = ½z_a² + ½z_b² + ½λ(ϑ − ϑ̂)² + ½λδ(δ − δ̂)² + ½λσ(σ − σ̂)²  ⇒  V̇ = −c_a·z_a² − c_b·z_b²
Altitude:    ḣ = v + ε·h,  v̇ = σz·cosφcosθ·U1/m − g  (tuning variant, ν = 0)
    V = ½z1² + ½z2² + ½λ1(ε − ε̂)² + ½λz(σz − σ̂z)²  ⇒  V̇ = −c1·z1² − c2·z2²
checked pointwise from first principles (hypothesis), then in closed loop."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings, strategies as st

from fc.laws.altitude import altitude_kernel
from fc.laws.attitude import angle_kernel
from fc.laws.layout import (N_PARAMS, P_ALT_ADAPT, P_C1, P_C2, P_DIST_LAM, P_DIST_MAX, P_EFF,
                            P_EFF_LAM, P_EFF_LAMZ, P_EFF_MAX, P_EPS_MAX, P_G, P_LAM1, P_MASS,
                            P_MIN_TILT_COS, P_NORM, P_ROLL)
from fc.params import ParamStore, controller_gains

fin = lambda lo, hi: st.floats(lo, hi, allow_nan=False, allow_infinity=False)  # noqa: E731


def _params(**kw) -> list[float]:
    P = [0.0] * N_PARAMS
    P[P_EFF], P[P_EFF_MAX], P[P_DIST_MAX], P[P_EPS_MAX] = 1.0, 1e12, 1e12, 1e12
    for k, v in kw.items():
        P[k] = v
    return P


@settings(max_examples=400, deadline=None)
@given(xa=fin(-2, 2), xb=fin(-10, 10), r=fin(-2, 2), r_d=fin(-5, 5), r_dd=fin(-50, 50),
       est=fin(-20, 20), theta=fin(-20, 20), dist=fin(-20, 20), dist_true=fin(-20, 20),
       sig=fin(-0.5, 1.0), sigma_true=fin(0.5, 2.0), c_a=fin(0.5, 30), c_b=fin(0.5, 60),
       lam=fin(0.1, 10), lam_d=fin(0.01, 10), lam_s=fin(0.1, 100), inertia=fin(1e-3, 1e-1),
       coupling=fin(-0.5, 0.5))
def test_the_angle_extension_makes_v_dot_negative_semidefinite(
        xa, xb, r, r_d, r_dd, est, theta, dist, dist_true, sig, sigma_true, c_a, c_b, lam,
        lam_d, lam_s, inertia, coupling):
    dt = 1e-6                      # the Euler step stays inside σ̂'s box (no projection)
    P = _params()
    P[P_ROLL:P_ROLL + 5] = [c_a, c_b, lam, 1.0, 1e12]
    P[P_DIST_LAM], P[P_EFF_LAM] = lam_d, lam_s
    tau, est1, dist1, sig1 = angle_kernel(xa - r, xa, xb, r_d, r_dd, est, dist, sig, P, P_ROLL,
                                          inertia, coupling, dt, False)
    sigma = 1.0 + sig
    assume(1.0 + sig1 > 1e-9)
    z_a, z_b = xa - r, xb + c_a * (xa - r) - r_d
    xb_dot = sigma_true / inertia * (coupling + tau) + theta * xa + dist_true
    zb_dot = xb_dot + c_a * (xb - r_d) - r_dd
    terms = [z_a * (xb - r_d), z_b * zb_dot, -lam * (theta - est) * (est1 - est) / dt,
             -lam_d * (dist_true - dist) * (dist1 - dist) / dt,
             -lam_s * (sigma_true - sigma) * (sig1 - sig) / dt]
    expected = -c_a * z_a ** 2 - c_b * z_b ** 2
    scale = sum(abs(t) for t in terms) + abs(expected) + abs(z_b) * (
        abs(xb_dot) + abs(c_a * xb) + abs(c_a * r_d) + abs(r_dd)) + 1.0
    assert abs(sum(terms) - expected) <= 1e-6 * scale, (sum(terms), expected)


@settings(max_examples=300, deadline=None)
@given(h=fin(0.1, 20), v=fin(-5, 5), r=fin(0.1, 20), r_d=fin(-3, 3), r_dd=fin(-5, 5),
       eps=fin(-2, 2), eps_true=fin(-2, 2), sig=fin(-0.4, 0.8), sigma_true=fin(0.6, 1.8),
       roll=fin(-0.5, 0.5), pitch=fin(-0.5, 0.5), c1=fin(1, 20), c2=fin(1, 40),
       lam=fin(0.5, 20), lam_z=fin(0.1, 20), mass=fin(0.2, 3.0))
def test_the_thrust_extension_makes_v_dot_negative_semidefinite(
        h, v, r, r_d, r_dd, eps, eps_true, sig, sigma_true, roll, pitch, c1, c2, lam, lam_z,
        mass):
    dt, g = 1e-4, 9.81
    P = _params()
    P[P_C1], P[P_C2], P[P_LAM1], P[P_NORM], P[P_ALT_ADAPT] = c1, c2, lam, 0.0, 1.0
    P[P_MASS], P[P_G], P[P_MIN_TILT_COS], P[P_EFF_LAMZ] = mass, g, 0.2, lam_z
    thrust, e1, _, sig1 = altitude_kernel(h, v, roll, pitch, r, r_d, r_dd, eps, eps, sig, P, dt,
                                          False)
    sigma = 1.0 + sig
    assume(1.0 + sig1 > 1e-9)
    cos = math.cos(roll) * math.cos(pitch)
    z1 = h - r
    z2 = v + c1 * z1 + eps * h - r_d
    h_dot = v + eps_true * h
    v_dot = sigma_true * cos * thrust / mass - g
    deps = (e1 - eps) / dt
    # v1 = -c1·z1 - ε̂·h: v̇1 = -c1·(ḣ - ṙ) - ε̂·ḣ - h·dε̂/dt
    v1_dot = -c1 * (h_dot - r_d) - eps * h_dot - h * deps
    z2_dot = v_dot - v1_dot - r_dd
    terms = [z1 * (h_dot - r_d), z2 * z2_dot, -lam * (eps_true - eps) * deps,
             -lam_z * (sigma_true - sigma) * (sig1 - sig) / dt]
    expected = -c1 * z1 ** 2 - c2 * z2 ** 2
    scale = sum(abs(t) for t in terms) + abs(expected) + abs(z2) * (
        abs(v_dot) + abs(v1_dot) + abs(r_dd)) + 1.0
    # the Euler step of ε̂ inside the law (its rate at the old ε̂): an O(dt) difference
    assert abs(sum(terms) - expected) <= 1e-3 * scale, (sum(terms), expected)


def test_off_it_is_the_thesis_law_bit_for_bit_and_on_it_stays_in_its_box():
    P = _params()
    P[P_ROLL:P_ROLL + 5] = [10.0, 30.0, 1.0, 1.0, 50.0]
    P[P_EFF] = 0.0
    out = angle_kernel(0.1, 0.2, -0.3, 0.1, 1.0, 0.5, 0.0, 0.0, P, P_ROLL, 0.004, 0.001, 0.002,
                       False)
    za, zb = 0.1, -0.3 + 10.0 * 0.1 - 0.1
    accel = -za - 30.0 * zb - 10.0 * (-0.3 - 0.1) + 1.0 - 0.5 * 0.2
    assert out[0] == 0.004 * accel - 0.001 and out[2:] == (0.0, 0.0)
    P[P_EFF], P[P_EFF_MAX], P[P_DIST_MAX], P[P_EFF_LAM], P[P_DIST_LAM] = 1.0, 2.0, 3.0, 1e-6, 1e-6
    _, _, d, s = angle_kernel(0.1, 0.2, -0.3, 0.1, 1.0, 0.5, 0.0, 0.0, P, P_ROLL, 0.004, 0.0,
                              0.002, False)
    assert d == 3.0 and s == -0.5                  # δ̂ = 3, σ̂ = 1/2: on their bounds
    _, _, d, s = angle_kernel(0.1, 0.2, -0.3, 0.1, 1.0, 0.5, 0.0, 0.0, P, P_ROLL, 0.004, 0.0,
                              0.002, True)
    assert (d, s) == (0.0, 0.0)                    # saturated: held


def test_the_extension_removes_a_constant_torque_the_thesis_laws_leave():
    """A centre of mass 2 cm forward is a constant pitch torque: the thesis's estimates
    multiply the state and leave it to the position loop; δ̂ takes it out."""
    pytest.importorskip("numba")
    from fcsim.campaign.flight import fly
    from fcsim.campaign.sampling import draw
    from fcsim.campaign.spec import parse_campaign
    from fcsim.campaign.flight import CONTROLLERS, SCENARIOS
    c = parse_campaign({"name": "t", "samples": 1, "scenarios": ["square"],
                        "controllers": ["adaptive"], "vary": {}}, SCENARIOS, CONTROLLERS)
    s = dict(draw(c, 0), cg_x=0.02)
    thesis, ext = fly(s, "square", "adaptive", "numba"), fly(s, "square", "extension", "numba")
    assert ext["err_max_m"] < 0.3 * thesis["err_max_m"]
    assert ext["tilt_max_deg"] < thesis["tilt_max_deg"] - 3.0
    nominal = fly(draw(c, 0), "square", "extension", "numba")
    assert nominal["ok"] == 1.0 and nominal["err_max_m"] < 0.15
    assert controller_gains(ParamStore(overrides={"ABS_EFF": 1})).effectiveness.enabled
    assert not controller_gains(ParamStore()).effectiveness.enabled
    assert np.isfinite(ext["settle_s"])
