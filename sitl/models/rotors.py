"""Per-rotor coefficients from the geometry table, shared by both plant models.

For rotor i at (x_i, y_i) in FRD with spin s_i (+1 CW from above) and the signed
square f_i = ω_i·|ω_i| (so an ideal reversible actuator with ω < 0 pushes the
other way; for ω >= 0 it is ω²):

    F_i     = Kp·a_i·f_i             thrust along -z_b, N
    τ_x    += -y_i·F_i                r_i × (0, 0, -F_i), x component, N·m
    τ_y    += +x_i·F_i                r_i × (0, 0, -F_i), y component, N·m
    τ_z    += -s_i·Kd·b_i·f_i         drag reaction on the body, N·m

where a_i, b_i are the airframe's per-rotor factors ``rotor_kp_scale`` and
``rotor_kd_scale`` (1 on a nominal airframe; multiplying by 1.0 is exact, so a
nominal airframe gives the same numbers bit for bit as without them). A centre of mass
off the frame's centre (``cg_x_m``, ``cg_y_m``) moves every (x_i, y_i) by minus the offset
(subtracting 0.0 is exact too).
    h_r    += s_i·Jr·ω_i              rotor angular momentum along +z_b, kg·m²/s

On the thesis '+' frame this gives roll d(F3 - F1), pitch d(F2 - F4), yaw
Kt(-F1 + F2 - F3 + F4) with Kt = Kd/Kp (thesis eq. 3-11 in FRD, ERRATA) and
h_r = Jr·ϖ, ϖ = ω1 - ω2 + ω3 - ω4 (thesis eq. 3-13).
"""
from __future__ import annotations

from vehicle.airframe import Airframe
from vehicle.geometry import FrameGeometry

RotorCoefficients = tuple[tuple[float, float, float, float], ...]


def rotor_coefficients(airframe: Airframe, geometry: FrameGeometry) -> RotorCoefficients:
    """((kx_i, ky_i, kz_i, kh_i) for i = 1..4): τ_x, τ_y, τ_z per f_i and h_r per ω_i.

    kx_i = -y_i·Kp·a_i (N·m per (rad/s)²), ky_i = x_i·Kp·a_i, kz_i = -s_i·Kd·b_i,
    kh_i = s_i·Jr (kg·m²).
    """
    kp, kd, jr = airframe.kp_n_s2_rad2, airframe.kd_nm_s2_rad2, airframe.jr_kg_m2
    out = []
    for rotor, a, b in zip(geometry.rotors, airframe.rotor_kp_scale, airframe.rotor_kd_scale):
        x, y = rotor.position_b_m(airframe.arm_m)
        x, y = x - airframe.cg_x_m, y - airframe.cg_y_m     # about the centre of mass
        out.append((-y * kp * a, x * kp * a, -rotor.spin * kd * b, rotor.spin * jr))
    return tuple(out)
