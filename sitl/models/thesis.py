"""The thesis's state-space model (eqs. 3-14..3-25, ERRATA corrections), in NED/FRD.

State (12 floats, the thesis's x1..x12 with z replaced by the NED down axis)::

    x = [n, v_n, e, v_e, d, v_d, φ, φ̇, θ, θ̇, ψ, ψ̇]
         m  m/s  m  m/s  m  m/s  rad rad/s rad rad/s rad rad/s

Input: the four rotor speeds ω_i, rad/s (no motor lag: the thesis's Simulink model
has none). They are turned into U1 (N, along -z_b) and body torques (N·m) through
the rotor table (``sitl.models.rotors``), never through a hand-typed matrix.

Equations as coded (R_nb from ``vehicle.frames``, third column c = R_nb·e_z)::

    ṅ = v_n,  ė = v_e,  ḋ = v_d + ε·d                           (3-14, 3-16, 3-18, 4-1)
    (v̇_n, v̇_e, v̇_d) = -(U1/m)·c + (0, 0, g)                     (3-15, 3-17, 3-19)
    φ̈ = (θ̇·ψ̇·(Iy - Iz) + τ_x)/Ix + η·φ                          (3-21)
    θ̈ = (φ̇·ψ̇·(Iz - Ix) + τ_y)/Iy + μ·θ                          (3-23)
    ψ̈ = (φ̇·θ̇·(Ix - Iy) + τ_z)/Iz + ρ·ψ                          (3-25, 4-12)

Euler rates are taken as body rates (the thesis's small-angle assumption). With
``full_terms`` the terms the state-space form drops come back (the full model
printed before 3-14, corrected):

    v̇ += -Kft ⊙ v / m                                            (3-9)
    φ̈ += (-Kfax·φ̇|φ̇| - Jr·ϖ·θ̇)/Ix                                (3-12, 3-13, ERRATA sign)
    θ̈ += (-Kfay·θ̇|θ̇| + Jr·ϖ·φ̇)/Iy
    ψ̈ += -Kfaz·ψ̇|ψ̇|/Iz

where ϖ = Σ s_i·ω_i (= ω1 - ω2 + ω3 - ω4 on the '+' frame). The thesis prints the
friction as Kfa·rate², which would push in one direction whatever the sign of the
rate; rate·|rate| always opposes the motion. No ground: the thesis model has none.
See ``docs/plant.md`` for every departure from the printed text.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

from vehicle.airframe import THESIS_AIRFRAME, Airframe
from vehicle.frames import body_rates_to_euler_rates, euler_rates_to_body_rates, wrap_pi
from vehicle.geometry import PLUS, FrameGeometry
from vehicle.types import VehicleState

from sitl.models.rotors import rotor_coefficients
from sitl.uncertainty import Uncertainty

STATE_SIZE = 12


@dataclass(frozen=True, slots=True)
class ThesisParams:
    """Parameters of the thesis model.

    airframe: Table 3-1 in SI (``vehicle.airframe``).
    geometry: rotor table (``vehicle.geometry``); the thesis uses ``PLUS``.
    uncertainty: chapter-4 uncertainty coefficients.
    full_terms: add translational drag, aerodynamic friction and gyroscopic terms.
    """

    airframe: Airframe = THESIS_AIRFRAME
    geometry: FrameGeometry = PLUS
    uncertainty: Uncertainty = Uncertainty()
    full_terms: bool = False
    _c: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        a, u = self.airframe, self.uncertainty
        rc = rotor_coefficients(a, self.geometry)
        object.__setattr__(self, "_c", (
            a.kp_n_s2_rad2 / a.mass_kg, a.gravity_m_s2,
            rc[0], rc[1], rc[2], rc[3],
            a.iy_kg_m2 - a.iz_kg_m2, a.iz_kg_m2 - a.ix_kg_m2, a.ix_kg_m2 - a.iy_kg_m2,
            1.0 / a.ix_kg_m2, 1.0 / a.iy_kg_m2, 1.0 / a.iz_kg_m2,
            u.eps_1_s, u.eta_1_s2, u.mu_1_s2, u.rho_1_s2,
            self.full_terms,
            a.kftx_n_s_m / a.mass_kg, a.kfty_n_s_m / a.mass_kg, a.kftz_n_s_m / a.mass_kg,
            a.kfax_nm_s2_rad2, a.kfay_nm_s2_rad2, a.kfaz_nm_s2_rad2,
            *a.rotor_kp_scale,
        ))


def state_derivative(x: Sequence[float], omega: Sequence[float], params: ThesisParams) -> list[float]:
    """ẋ of the thesis model (module docstring) for rotor speeds ``omega`` (rad/s, motors 1..4).

    Plain floats, no numpy: it is called four times per RK4 step.
    """
    (kp_m, g, r1, r2, r3, r4, a_x, a_y, a_z, ixi, iyi, izi,
     eps, eta, mu, rho, full, kfx, kfy, kfz, kax, kay, kaz, a1, a2, a3, a4) = params._c
    _, vn, _, ve, d, vd, phi, dphi, th, dth, psi, dpsi = x
    w1, w2, w3, w4 = omega
    f1, f2, f3, f4 = w1 * abs(w1), w2 * abs(w2), w3 * abs(w3), w4 * abs(w4)
    # torques from the rotor table: τ = Σ k_i·ω_i|ω_i|
    tx = r1[0] * f1 + r2[0] * f2 + r3[0] * f3 + r4[0] * f4
    ty = r1[1] * f1 + r2[1] * f2 + r3[1] * f3 + r4[1] * f4
    tz = r1[2] * f1 + r2[2] * f2 + r3[2] * f3 + r4[2] * f4
    k = -kp_m * (a1 * f1 + a2 * f2 + a3 * f3 + a4 * f4)  # -U1/m (a_i: rotor_kp_scale)
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(th), math.sin(th)
    cp, sp = math.cos(psi), math.sin(psi)
    # v̇ = -(U1/m)·R_nb·e_z + g·e_z   (3-15, 3-17, 3-19 in NED, ERRATA row 3 of R)
    an = k * (cf * st * cp + sf * sp)
    ae = k * (cf * st * sp - sf * cp)
    ad = k * (cf * ct) + g
    # Euler's equations with Euler rates as body rates (3-21, 3-23, 3-25) + uncertainty
    ddphi = (dth * dpsi * a_x + tx) * ixi + eta * phi
    ddth = (dphi * dpsi * a_y + ty) * iyi + mu * th
    ddpsi = (dphi * dth * a_z + tz) * izi + rho * psi
    if full:
        an -= kfx * vn
        ae -= kfy * ve
        ad -= kfz * vd
        hr = r1[3] * w1 + r2[3] * w2 + r3[3] * w3 + r4[3] * w4  # Jr·ϖ
        ddphi += (-kax * dphi * abs(dphi) - hr * dth) * ixi  # -Kfax φ̇|φ̇| - Jr ϖ θ̇
        ddth += (-kay * dth * abs(dth) + hr * dphi) * iyi  # -Kfay θ̇|θ̇| + Jr ϖ φ̇
        ddpsi -= kaz * dpsi * abs(dpsi) * izi
    return [vn, an, ve, ae, vd + eps * d, ad, dphi, ddphi, dth, ddth, dpsi, ddpsi]


def to_vehicle_state(x: Sequence[float], omega: Sequence[float], t: float) -> VehicleState:
    """Thesis state -> VehicleState at time t (s); omega: the rotor speeds applied, rad/s.

    Body rates are reported as W(φ, θ)·(φ̇, θ̇, ψ̇) (thesis eq. 3-5), so a consumer that
    inverts W gets the model's Euler rates back exactly. Yaw is wrapped to (-π, π].
    """
    euler = (x[6], x[8], x[10])
    rates = euler_rates_to_body_rates(euler, (x[7], x[9], x[11]))
    return VehicleState(
        time_s=float(t),
        pos_ned_m=(x[0], x[2], x[4]),
        vel_ned_m_s=(x[1], x[3], x[5]),
        euler_rad=(x[6], x[8], wrap_pi(x[10])),
        rates_b_rad_s=rates,
        rotor_omega_rad_s=tuple(float(w) for w in omega),
        on_ground=False,
    )


def from_vehicle_state(state: VehicleState) -> list[float]:
    """VehicleState -> thesis state x (Euler rates from body rates through W⁻¹)."""
    n, e, d = state.pos_ned_m
    vn, ve, vd = state.vel_ned_m_s
    phi, th, psi = state.euler_rad
    dphi, dth, dpsi = body_rates_to_euler_rates(state.euler_rad, state.rates_b_rad_s)
    return [float(v) for v in (n, vn, e, ve, d, vd, phi, dphi, th, dth, psi, dpsi)]
