"""Adaptive backstepping law for one Euler angle (thesis §4.3.2-4.3.3, corrected).

One function serves roll (eqs. 4-21 to 4-25), pitch (4-26 to 4-30) and yaw
(4-11 to 4-20), which share the structure

    ẋ_a = x_b,   ẋ_b = (coupling + τ)/I + ϑ·x_a         ϑ ∈ {η, μ, ρ} unknown, 1/s²

Step 1:  z_a = x_a - r,   v = -c_a·z_a          (4-13, 4-22, 4-27; no estimate needed:
                                                 the uncertainty is not in this row)
Step 2:  z_b = x_b - v - ṙ                      (4-14, 4-23, 4-28)
         τ = I·[-z_a - c_b·z_b - c_a·(x_b - ṙ) + r̈ - ϑ̂·x_a] - coupling
         dϑ̂/dt = x_a·z_b/λ                      (4-24, 4-29, 4-20's update law)

V = ½z_a² + ½z_b² + ½λϑ̃²  gives  V̇ = -c_a·z_a² - c_b·z_b².

Departures from the printed laws: the printed v3 = -c5·z6 and v4 = -c7·z8 are
-c5·z5 and -c7·z7; the -c_b·z_b term (-c4·z4, -c6·z6, -c8·z8) is missing in print;
the estimate term is printed with +ϑ̂·x_a and must be -ϑ̂·x_a to cancel +ϑ·x_a;
(∂v/∂x_a)·x_b = -c_a·x_b is completed with the reference term +c_a·ṙ; the torque
is in N·m (the thesis's U2..U4 are force differences: τx = d·U2, τz = Kt·U4).
"""
from __future__ import annotations

from dataclasses import dataclass

from fc.laws.estimates import project, project_ratio
from fc.laws.layout import N_PARAMS, P_DIST_LAM, P_DIST_MAX, P_EFF, P_EFF_LAM, P_EFF_MAX
from vehicle.jit import jitable
from vehicle.types import Reference


@dataclass(frozen=True, slots=True)
class AngleGains:
    # defaults: the gains the flying vehicle starts with (ABS_C3..C8; docs/control.md,
    # "Default gains": the loop stays stable with a motor up to 0.13 s slow)
    c_a: float = 10.0   # 1/s, first-step gain (c3, c5, c7)
    c_b: float = 30.0   # 1/s, second-step gain (c4, c6, c8)
    lam: float = 1.0    # λ2..λ4, inverse adaptation gain (thesis value)
    adapt: bool = True
    est_bound: float = 50.0  # |ϑ̂| bound, 1/s²


@jitable
def angle_kernel(angle_err, angle, rate, ref_rate, ref_accel, estimate, dist, sig, P, g,
               inertia, coupling, dt, freeze):
    """One tick of the law for one axis (thesis eqs. 4-20, 4-21, 4-26 corrected; update
    4-24, 4-29) with the gains block P[g:g+5] (fc/laws/layout.py): the one source of
    the law. Arguments as ``angle_law``'s; dist, sig: δ̂ and σ̂ − 1 of the
    effectiveness-adaptive extension (docs/control.md; 0 and unchanged unless P_EFF).
    Returns (torque N·m, new ϑ̂, new δ̂, new σ̂ − 1)."""
    c_a = P[g]
    c_b = P[g + 1]
    z_a = angle_err
    v = -c_a * z_a                                                  # virtual control
    z_b = rate - v - ref_rate
    accel = -z_a - c_b * z_b - c_a * (rate - ref_rate) + ref_accel - estimate * angle - dist
    sigma = 1.0 + sig
    torque = inertia * accel / sigma - coupling        # (4-20), (4-21), (4-26); / σ̂: exact at 1
    if P[g + 3] != 0.0 and not freeze:
        estimate = project(estimate, angle * z_b / P[g + 2], dt, P[g + 4])
    if P[P_EFF] != 0.0 and not freeze:
        # dδ̂/dt = z_b/λδ, dσ̂/dt = (α/σ̂)·z_b/λσ, each projected (docs/control.md)
        dist = project(dist, z_b / P[P_DIST_LAM], dt, P[P_DIST_MAX])
        sigma = project_ratio(sigma, accel / sigma * z_b / P[P_EFF_LAM], dt, P[P_EFF_MAX])
        sig = sigma - 1.0
    return torque, estimate, dist, sig


def angle_law(angle_err_rad: float, angle_rad: float, rate_rad_s: float, ref: Reference,
              estimate: float, gains: AngleGains, inertia_kg_m2: float,
              coupling_nm: float, dt_s: float, freeze: bool = False) -> tuple[float, float]:
    """One tick of the law for one axis (``angle_kernel`` on dataclasses).

    angle_err_rad: x_a - r (already wrapped for yaw), rad. angle_rad: x_a, rad (the
    uncertainty's regressor). rate_rad_s: Euler-angle rate x_b, rad/s. ref: r, ṙ, r̈.
    estimate: ϑ̂ (1/s²). coupling_nm: the gyroscopic cross term of the model, e.g.
    θ̇ψ̇(Iy-Iz) for roll, N·m. freeze: hold ϑ̂ (mixer saturated on this axis).
    Returns (torque in N·m, new ϑ̂).
    """
    P = [0.0] * N_PARAMS
    pack_angle(P, 0, gains)
    torque, estimate, _, _ = angle_kernel(angle_err_rad, angle_rad, rate_rad_s, ref.rate,
                                          ref.accel, estimate, 0.0, 0.0, P, 0, inertia_kg_m2,
                                          coupling_nm, dt_s, freeze)
    return torque, estimate


def pack_angle(P, base: int, g: AngleGains) -> None:
    """One axis's gains into P[base:base+5] (fc/laws/layout.py)."""
    P[base:base + 5] = (g.c_a, g.c_b, g.lam, 1.0 if g.adapt else 0.0, g.est_bound)
