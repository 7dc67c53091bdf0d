"""Adaptive backstepping altitude law (thesis §4.3.1, eqs. 4-1 to 4-10, corrected).

Model (z up, as in the thesis; ``alt_m = -z_ned_m`` is the only frame change):

    ḣ = v + ε·h                     (4-1)   ε unknown, 1/s
    v̇ = cosφ·cosθ·U1/m - g          (3-18)

Step 1:  z1 = h - h_r,  v1 = -c1·z1 - ε̂·h                           (4-2, 4-6)
Step 2:  z2 = v - v1 - ḣ_r                                           (4-3)
         U1 = m/(cosφ cosθ)·[g - z1 - c2·z2 - (c1+ε̂)(v + ε̂2·h)
                              - h·dε̂/dt + c1·ḣ_r + ḧ_r]              (4-10, corrected)

Two update-law variants (``AltitudeGains.variant``):

``"thesis"`` (the thesis's overparametrised design, two estimates):
         dε̂/dt  = z1·h/λ                                             (4-6)
         dε̂2/dt = (c1+ε̂)·h·z2/λ = -(1/λ)(∂v1/∂h)·h·z2              (after 4-10)
         V3 = ½z1² + ½λε̃² + ½z2² + ½λε̃2²  ⇒  V̇3 = -c1·z1² - c2·z2².

``"tuning"`` (default; one estimate, Krstić's tuning function): ε̂2 ≡ ε̂ and
         dε̂/dt = (z1·h + (c1+ε̂)·h·z2) / (λ·(1 + ν·h²))
         With a constant gain (ν = 0), V = ½z1² + ½z2² + ½λε̃² gives
         V̇ = -c1·z1² - c2·z2² exactly. The normalisation 1/(1+ν·h²) keeps the
         discrete-time adaptation loop stable when the regressor h is large (a 5 m
         step with λ small diverges at 500 Hz without it); it is a departure from
         the thesis's proof (see docs/control.md).

Departures from the printed (4-10): ``-c2`` is ``-c2·z2``; the reference terms
``c1·ḣ_r`` (from ∂v1/∂h_r) are added; ∂v1/∂x5 = -(c1+ε̂) is written out, which
fixes the sign of the ε̂2 term; the printed update law names dε̃2/dt where dε̂2/dt
is meant.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from fc.laws.estimates import project, project_ratio
from fc.laws.layout import (N_PARAMS, P_ALT_ADAPT, P_C1, P_C2, P_EFF, P_EFF_LAMZ, P_EFF_MAX,
                            P_EPS_MAX, P_G, P_LAM1, P_MASS, P_MIN_TILT_COS, P_NORM, P_THESIS)
from vehicle.jit import jitable
from vehicle.types import Reference

MIN_TILT_COS = 0.2  # cosφ·cosθ below this (tilt > ~78°) is not divided by


@dataclass(frozen=True, slots=True)
class AltitudeGains:
    # defaults: the gains the flying vehicle starts with (ABS_C1, ABS_C2, ABS_LAM1;
    # docs/control.md, "Default gains"); the thesis reproduction sets its own
    c1: float = 10.0          # 1/s, first-step gain
    c2: float = 30.0          # 1/s, second-step gain
    lam: float = 10.0         # λ1, inverse adaptation gain (the thesis's is 1)
    variant: str = "tuning"   # "tuning" (one estimate) or "thesis" (ε̂ and ε̂2)
    norm_1_m2: float = 1.0    # ν, regressor normalisation of the tuning variant, 1/m²
    adapt: bool = True
    est_bound: float = 20.0   # |ε̂|, |ε̂2| bound, 1/s


@jitable
def altitude_kernel(h, v, roll, pitch, ref_value, ref_rate, ref_accel, eps1, eps2, sig, P, dt,
                  freeze):
    """One tick of the altitude law (thesis eqs. 4-2, 4-3, 4-6, 4-10 corrected), both update
    variants, with the gains, mass and g of ``P`` (fc/laws/layout.py): the one source
    of the law. Arguments as ``altitude_law``'s; sig: σ̂ − 1 of the effectiveness-adaptive
    extension (docs/control.md; 0 and unchanged unless P_EFF). Returns (U1 N, new ε̂,
    new ε̂2, new σ̂ − 1)."""
    c1 = P[P_C1]
    c2 = P[P_C2]
    lam = P[P_LAM1]
    adapting = P[P_ALT_ADAPT] != 0.0 and not freeze
    z1 = h - ref_value                                    # (4-2)
    v1 = -c1 * z1 - eps1 * h                              # virtual control (4-6)
    z2 = v - v1 - ref_rate                                # (4-3)
    if P[P_THESIS] != 0.0:
        deps1 = z1 * h / lam                              # dε̂/dt = z1·x5/λ
        deps2 = (c1 + eps1) * h * z2 / lam                # dε̂2/dt = -(1/λ)(∂v1/∂x5)·x5·z2
    else:
        eps2 = eps1
        deps1 = (z1 * h + (c1 + eps1) * h * z2) / (lam * (1.0 + P[P_NORM] * h * h))
        deps2 = deps1
    if not adapting:
        deps1 = 0.0                                       # held estimates: no rate in v̇1
        deps2 = 0.0
    accel = (-z1 - c2 * z2 - (c1 + eps1) * (v + eps2 * h)
             - h * deps1 + c1 * ref_rate + ref_accel)     # (4-10) corrected
    tilt_cos = math.cos(roll) * math.cos(pitch)
    if tilt_cos < P[P_MIN_TILT_COS]:
        tilt_cos = P[P_MIN_TILT_COS]
    a = accel + P[P_G]
    sigma = 1.0 + sig
    thrust = P[P_MASS] * a / tilt_cos / sigma         # / σ̂: exact while σ̂ is 1
    if adapting:
        eps1 = project(eps1, deps1, dt, P[P_EPS_MAX])
        eps2 = project(eps2, deps2, dt, P[P_EPS_MAX])
    if P[P_EFF] != 0.0 and not freeze:                # dσ̂/dt = (a/σ̂)·z2/λz, projected
        sigma = project_ratio(sigma, a / sigma * z2 / P[P_EFF_LAMZ], dt, P[P_EFF_MAX])
        sig = sigma - 1.0
    return thrust, eps1, eps2, sig


def altitude_law(alt_m: float, climb_m_s: float, roll_rad: float, pitch_rad: float,
                 ref: Reference, eps1: float, eps2: float, gains: AltitudeGains,
                 mass_kg: float, gravity_m_s2: float, dt_s: float,
                 freeze: bool = False) -> tuple[float, float, float]:
    """One tick of the altitude law (``altitude_kernel`` on dataclasses).

    alt_m, climb_m_s: altitude and climb rate (up positive), m, m/s.
    roll_rad, pitch_rad: attitude, rad (for the cosφ·cosθ tilt compensation).
    ref: altitude reference (m, m/s, m/s²). eps1, eps2: ε̂, ε̂2 (1/s); the tuning
    variant keeps eps2 equal to eps1.
    freeze: hold the estimates (mixer saturated in thrust).
    Returns (U1 thrust in N, new ε̂, new ε̂2).
    """
    P = [0.0] * N_PARAMS
    pack_altitude(P, gains)
    P[P_MASS], P[P_G], P[P_MIN_TILT_COS] = mass_kg, gravity_m_s2, MIN_TILT_COS
    thrust, eps1, eps2, _ = altitude_kernel(alt_m, climb_m_s, roll_rad, pitch_rad, ref.value,
                                            ref.rate, ref.accel, eps1, eps2, 0.0, P, dt_s,
                                            freeze)
    return thrust, eps1, eps2


def pack_altitude(P, a: AltitudeGains) -> None:
    """The altitude gains into the parameter array P (fc/laws/layout.py)."""
    P[P_C1], P[P_C2], P[P_LAM1] = a.c1, a.c2, a.lam
    P[P_THESIS] = 1.0 if a.variant == "thesis" else 0.0
    P[P_NORM], P[P_ALT_ADAPT], P[P_EPS_MAX] = a.norm_1_m2, 1.0 if a.adapt else 0.0, a.est_bound
