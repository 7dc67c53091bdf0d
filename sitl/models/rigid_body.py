"""Full Newton-Euler rigid-body model (thesis eqs. 3-1..3-4), NED/FRD, quaternion attitude.

State (17 floats)::

    x = [n, e, d,  v_n, v_e, v_d,  q_w, q_x, q_y, q_z,  p, q, r,  ω1, ω2, ω3, ω4]
         m (NED)   m/s (NED)       q_nb (unit, Hamilton) rad/s FRD  rad/s (rotors)

Equations as coded (F_i = Kp·a_i·ω_i|ω_i| with a_i the per-rotor factor
``rotor_kp_scale``, 1 on a nominal airframe; torques and h_r from the rotor table,
``sitl.models.rotors``)::

    ζ̇ = v                                                        (3-1)
    m·v̇ = R_nb·(0, 0, -ΣF_i) + (0, 0, m·g) - Kft ⊙ v              (3-2, 3-8, 3-9, 3-10)
    q̇ = ½·q ⊗ (0, Ω)                                              (3-3 with a quaternion)
    J·Ω̇ = -Ω × (J·Ω) - Ω × (0, 0, h_r) + τ_thrust + τ_drag - Kfa ⊙ Ω|Ω|   (3-4, 3-11..3-13)
    ω̇_i = (ω_cmd,i - ω_i)/τ_motor                                 (first-order motor lag)

Ω = (p, q, r) body rates, J = diag(Ix, Iy, Iz), h_r = Jr·Σ s_i ω_i the rotors'
angular momentum along +z_b. Departures from the printed thesis: the friction is
Kfa·Ω|Ω| (it opposes the motion; the thesis prints Ω²), the gyroscopic torque is
-Ω × h_r (sign fixed, ERRATA eq. 3-13), the yaw torque is Kd·Σ(-s_i)·ω_i² (= Kt·U4,
ERRATA eq. 3-11), and the world frame is NED.

Without motor lag (``motor_lag=False`` or ``airframe.motor_tau_s == 0``) the rotor
speed *is* the command: the derivative uses ``omega_cmd`` for the forces and returns
ω̇ = 0; the caller (``sitl.plant.Plant``) copies the command into the rotor states
so the reported speeds are the ones that acted.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

from vehicle.airframe import THESIS_AIRFRAME, Airframe
from vehicle.frames import euler_to_quat, quat_to_euler
from vehicle.geometry import PLUS, FrameGeometry
from vehicle.plant_link import new_vehicle_state
from vehicle.types import VehicleState

from sitl.models.rotors import rotor_coefficients

STATE_SIZE = 17
ROTOR_SLICE = slice(13, 17)


@dataclass(frozen=True, slots=True)
class RigidBodyParams:
    """Parameters of the rigid-body model.

    airframe: Table 3-1 in SI plus motor limits and time constant (``vehicle.airframe``).
    geometry: rotor table (``vehicle.geometry``).
    motor_lag: apply the first-order lag ``airframe.motor_tau_s``; False (or τ = 0):
        the rotor speed is the command.
    """

    airframe: Airframe = THESIS_AIRFRAME
    geometry: FrameGeometry = PLUS
    motor_lag: bool = True
    _c: tuple = field(init=False, repr=False, compare=False)

    @property
    def has_lag(self) -> bool:
        return self.motor_lag and self.airframe.motor_tau_s > 0.0

    def __post_init__(self) -> None:
        a = self.airframe
        rc = rotor_coefficients(a, self.geometry)
        m = a.mass_kg
        object.__setattr__(self, "_c", (
            a.kp_n_s2_rad2 / m, a.gravity_m_s2,
            a.kftx_n_s_m / m, a.kfty_n_s_m / m, a.kftz_n_s_m / m,
            rc[0], rc[1], rc[2], rc[3],
            a.ix_kg_m2, a.iy_kg_m2, a.iz_kg_m2,
            1.0 / a.ix_kg_m2, 1.0 / a.iy_kg_m2, 1.0 / a.iz_kg_m2,
            a.kfax_nm_s2_rad2, a.kfay_nm_s2_rad2, a.kfaz_nm_s2_rad2,
            1.0 / a.motor_tau_s if self.has_lag else 0.0,
            *a.rotor_kp_scale,
        ))


def state_derivative(x: Sequence[float], omega_cmd: Sequence[float],
                     params: RigidBodyParams) -> list[float]:
    """ẋ of the rigid-body model (module docstring); omega_cmd: rotor speed commands, rad/s.

    Plain floats, no numpy: it is called four times per RK4 step.
    """
    (kp_m, g, kfx, kfy, kfz, r1, r2, r3, r4, ix, iy, iz, ixi, iyi, izi,
     kax, kay, kaz, inv_tau, a1, a2, a3, a4) = params._c
    (_, _, _, vn, ve, vd, qw, qx, qy, qz, p, q, r, w1, w2, w3, w4) = x
    c1, c2, c3, c4 = omega_cmd
    if inv_tau:
        dw1, dw2, dw3, dw4 = (c1 - w1) * inv_tau, (c2 - w2) * inv_tau, (c3 - w3) * inv_tau, (c4 - w4) * inv_tau
    else:
        w1, w2, w3, w4 = c1, c2, c3, c4
        dw1 = dw2 = dw3 = dw4 = 0.0
    f1, f2, f3, f4 = w1 * abs(w1), w2 * abs(w2), w3 * abs(w3), w4 * abs(w4)
    k = -kp_m * (a1 * f1 + a2 * f2 + a3 * f3 + a4 * f4)  # -ΣF/m (a_i = 1.0: exact)
    # v̇ = R_nb·(0,0,-ΣF)/m + g·e_z - Kft⊙v/m; R_nb·e_z from the quaternion
    an = k * 2.0 * (qx * qz + qw * qy) - kfx * vn
    ae = k * 2.0 * (qy * qz - qw * qx) - kfy * ve
    ad = k * (1.0 - 2.0 * (qx * qx + qy * qy)) + g - kfz * vd
    # body torques from the rotor table
    tx = r1[0] * f1 + r2[0] * f2 + r3[0] * f3 + r4[0] * f4
    ty = r1[1] * f1 + r2[1] * f2 + r3[1] * f3 + r4[1] * f4
    tz = r1[2] * f1 + r2[2] * f2 + r3[2] * f3 + r4[2] * f4
    hr = r1[3] * w1 + r2[3] * w2 + r3[3] * w3 + r4[3] * w4
    # L = J·Ω + (0, 0, h_r);  J·Ω̇ = τ - Ω × L - Kfa⊙Ω|Ω|
    lx, ly, lz = ix * p, iy * q, iz * r + hr
    dp = (tx - (q * lz - r * ly) - kax * p * abs(p)) * ixi
    dq = (ty - (r * lx - p * lz) - kay * q * abs(q)) * iyi
    dr = (tz - (p * ly - q * lx) - kaz * r * abs(r)) * izi
    # q̇ = ½ q ⊗ (0, Ω)
    dqw = 0.5 * (-qx * p - qy * q - qz * r)
    dqx = 0.5 * (qw * p + qy * r - qz * q)
    dqy = 0.5 * (qw * q + qz * p - qx * r)
    dqz = 0.5 * (qw * r + qx * q - qy * p)
    return [vn, ve, vd, an, ae, ad, dqw, dqx, dqy, dqz, dp, dq, dr, dw1, dw2, dw3, dw4]


def normalize_quaternion(x: list[float]) -> list[float]:
    """Renormalise q_nb (x[6:10]) in place after an integration step; returns x."""
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    if n > 0.0 and math.isfinite(n):
        x[6], x[7], x[8], x[9] = qw / n, qx / n, qy / n, qz / n
    else:  # cannot happen with finite inputs; never let a bad quaternion through
        x[6], x[7], x[8], x[9] = 1.0, 0.0, 0.0, 0.0
    return x


def vertical_thrust_n(x: Sequence[float], params: RigidBodyParams) -> float:
    """Upward (−d) component of the total rotor thrust for state x, N (uses the rotor states)."""
    kp = params.airframe.kp_n_s2_rad2
    thrust = kp * sum(a * (w * abs(w)) for a, w in zip(params.airframe.rotor_kp_scale,
                                                        x[ROTOR_SLICE]))
    qx, qy = x[7], x[8]
    return thrust * (1.0 - 2.0 * (qx * qx + qy * qy))


def to_vehicle_state(x: Sequence[float], t: float, on_ground: bool = False) -> VehicleState:
    """Rigid-body state -> VehicleState at time t (s)."""
    return new_vehicle_state(float(t), (x[0], x[1], x[2]), (x[3], x[4], x[5]),
                             quat_to_euler(x[6], x[7], x[8], x[9]), (x[10], x[11], x[12]),
                             (x[13], x[14], x[15], x[16]), bool(on_ground))


def from_vehicle_state(state: VehicleState) -> list[float]:
    """VehicleState -> rigid-body state x (q_nb from the ZYX Euler angles)."""
    q = euler_to_quat(*state.euler_rad)
    return [float(v) for v in (*state.pos_ned_m, *state.vel_ned_m_s, *q,
                               *state.rates_b_rad_s, *state.rotor_omega_rad_s)]
