"""Full Newton-Euler rigid-body model (thesis eqs. 3-1..3-4), NED/FRD, quaternion attitude.

State (17 floats)::

    x = [n, e, d,  v_n, v_e, v_d,  q_w, q_x, q_y, q_z,  p, q, r,  ω1, ω2, ω3, ω4]
         m (NED)   m/s (NED)       q_nb (unit, Hamilton) rad/s FRD  rad/s (rotors)

Equations as coded (F_i = Kp·a_i·ω_i|ω_i| with a_i the per-rotor factor
``rotor_kp_scale``, 1 on a nominal airframe; torques and h_r from the rotor table,
``sitl.models.rotors``)::

    ζ̇ = v                                                        (3-1)
    m·v̇ = R_nb·(0, 0, -ΣF_i) + (0, 0, m·g) - Kft ⊙ v_a + R_nb·F_rd   (3-2, 3-8..3-10)
    q̇ = ½·q ⊗ (0, Ω)                                              (3-3 with a quaternion)
    J·Ω̇ = -Ω × (J·Ω) - Ω × (0, 0, h_r) + τ_thrust + τ_drag - Kfa ⊙ Ω|Ω| + τ_rd
                                                                  (3-4, 3-11..3-13)
    ω̇_i = (ω_cmd,i - ω_i)/τ_motor                                 (first-order motor lag)

with v_a = v - v_wind the air-relative velocity (NED; the wind ``sitl.wind`` holds over a
step, at ``P_WIND``), and the rotor drag F_rd = -k_rd·Σ|ω_i|·(u_a, v_a, 0) in FRD
((u_a, v_a, w_a) = R_nbᵀ·v_a: the rotors' momentum drag, linear in the air-relative
speed across the rotor discs and in the rotor speed; Martin & Salaün 2010, the model
behind ArduPilot's EK3_DRAG_MCOEF and PX4's EKF2_MCOEF), acting at the rotor plane
h = ``rotor_height_m`` above the centre of mass: τ_rd = (0, 0, -h) × F_rd. Still air
and k_rd = 0 (Table 3-1 has no rotor drag) give the thesis's equations exactly. While a
SIM_SHOVE or SIM_TWIST runs (``P_PUSH``), its body-frame acceleration, rotated to NED
with the attitude at the start of the step, is added to v̇ and its rotational
acceleration to Ω̇, as ArduPilot's ``add_shove_forces``/``add_twist_forces``.

Ω = (p, q, r) body rates, J = diag(Ix, Iy, Iz), h_r = Jr·Σ s_i ω_i the rotors'
angular momentum along +z_b. Departures from the printed thesis: the friction is
Kfa·Ω|Ω| (it opposes the motion; the thesis prints Ω²), the gyroscopic torque is
-Ω × h_r (sign fixed, ERRATA eq. 3-13), the yaw torque is Kd·Σ(-s_i)·ω_i² (= Kt·U4,
ERRATA eq. 3-11), and the world frame is NED.

Without motor lag (``motor_lag=False`` or ``airframe.motor_tau_s == 0``) the rotor
speed *is* the command: the derivative uses ``omega_cmd`` for the forces and returns
ω̇ = 0; the caller (the plant's sub-step loop, ``sitl.plant_kernel.substeps``) copies
the command into the rotor states so the reported speeds are the ones that acted.

One source (``vehicle.jit``): ``derivative`` and ``normalize`` are the model, written
once as ``@jitable`` kernels on flat float buffers with offsets (a Python list or a
float64 array: the Python backend runs them as they stand, the numba backend compiles
them into ``sitl.plant_kernel.plant_tick`` and ``sitl.batch.batch_step``). Their
parameters are the model block of the plant's packed parameter array (the ``P_*``
indices below, ``RigidBodyParams.packed``). ``state_derivative`` and
``normalize_quaternion`` are the same kernels behind a sequence interface (tests,
``sitl.integrator.rk4_step``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

from vehicle.airframe import THESIS_AIRFRAME, Airframe
from vehicle.frames import euler_to_quat, quat_to_euler
from vehicle.geometry import PLUS, FrameGeometry
from vehicle.jit import jitable
from vehicle.slot_new import new_vehicle_state
from vehicle.types import VehicleState

from sitl.models.rotors import rotor_coefficients

STATE_SIZE = 17
ROTOR_SLICE = slice(13, 17)

# the model block of the packed parameters (sitl.plant_kernel.pack_params puts it first)
P_KP_M, P_G, P_KFX, P_KFY, P_KFZ = 0, 1, 2, 3, 4   # Kp/m, g, Kft/m (x, y, z)
P_IX, P_IY, P_IZ, P_IXI, P_IYI, P_IZI = 5, 6, 7, 8, 9, 10   # J and 1/J
P_KAX, P_KAY, P_KAZ, P_INV_TAU = 11, 12, 13, 14    # Kfa; 1/τ_motor (0: no lag)
P_AKP = 15                                         # 4 per-rotor Kp factors a_i
P_ROT = 19                                         # 4 rotors x (kx, ky, kz, kh)
P_KRD_M, P_KRD_H = 35, 36      # rotor drag: k_rd/m, k_rd·h (module docstring)
P_WIND = 37                    # the air's velocity held over the step, NED m/s (3; written
                               # by sitl.plant_kernel.plant_step, 0 in still air)
P_PUSH = 40                    # MINUS a running SIM_SHOVE's acceleration (NED m/s²) and
                               # SIM_TWIST's (rad/s², FRD), held over the step (3 + 3;
                               # written by sitl.plant_kernel.push_step; 0 otherwise)
N_MODEL = P_PUSH + 6


@dataclass(frozen=True, slots=True)
class RigidBodyParams:
    """Parameters of the rigid-body model.

    airframe: Table 3-1 in SI plus motor limits and time constant (``vehicle.airframe``).
    geometry: rotor table (``vehicle.geometry``).
    motor_lag: apply the first-order lag ``airframe.motor_tau_s``; False (or τ = 0):
        the rotor speed is the command.
    ``packed``: the model block of the kernels' parameters (``P_*`` layout), built once.
    """

    airframe: Airframe = THESIS_AIRFRAME
    geometry: FrameGeometry = PLUS
    motor_lag: bool = True
    packed: tuple = field(init=False, repr=False, compare=False)

    @property
    def has_lag(self) -> bool:
        return self.motor_lag and self.airframe.motor_tau_s > 0.0

    def __post_init__(self) -> None:
        a = self.airframe
        m = a.mass_kg
        p = [0.0] * N_MODEL
        p[P_KP_M:P_INV_TAU + 1] = (
            a.kp_n_s2_rad2 / m, a.gravity_m_s2,
            a.kftx_n_s_m / m, a.kfty_n_s_m / m, a.kftz_n_s_m / m,
            a.ix_kg_m2, a.iy_kg_m2, a.iz_kg_m2,
            1.0 / a.ix_kg_m2, 1.0 / a.iy_kg_m2, 1.0 / a.iz_kg_m2,
            a.kfax_nm_s2_rad2, a.kfay_nm_s2_rad2, a.kfaz_nm_s2_rad2,
            1.0 / a.motor_tau_s if self.has_lag else 0.0)
        p[P_AKP:P_AKP + 4] = a.rotor_kp_scale
        p[P_KRD_M] = a.rotor_drag_kg_rad / m
        p[P_KRD_H] = a.rotor_drag_kg_rad * a.rotor_height_m
        for i, rc in enumerate(rotor_coefficients(a, self.geometry)):
            p[P_ROT + 4 * i:P_ROT + 4 * i + 4] = rc
        object.__setattr__(self, "packed", tuple(float(v) for v in p))


@jitable
def derivative(x, xo, c, co, p, out, oo):
    """ẋ of the rigid-body model (module docstring) into out[oo:oo + 17].

    x[xo:xo + 17]: the state; c[co:co + 4]: the rotor speed commands, rad/s; p: the
    packed parameters (``P_*``). Plain indexing on floats: called four times per RK4
    sub-step, in Python on lists.
    """
    kp_m = p[P_KP_M]
    vn, ve, vd = x[xo + 3], x[xo + 4], x[xo + 5]
    qw, qx, qy, qz = x[xo + 6], x[xo + 7], x[xo + 8], x[xo + 9]
    pr, qr, rr = x[xo + 10], x[xo + 11], x[xo + 12]
    inv_tau = p[P_INV_TAU]
    if inv_tau != 0.0:
        w1, w2, w3, w4 = x[xo + 13], x[xo + 14], x[xo + 15], x[xo + 16]
        dw1 = (c[co] - w1) * inv_tau
        dw2 = (c[co + 1] - w2) * inv_tau
        dw3 = (c[co + 2] - w3) * inv_tau
        dw4 = (c[co + 3] - w4) * inv_tau
    else:   # no lag: the rotor speed is the command
        w1, w2, w3, w4 = c[co], c[co + 1], c[co + 2], c[co + 3]
        dw1 = dw2 = dw3 = dw4 = 0.0
    f1, f2, f3, f4 = w1 * abs(w1), w2 * abs(w2), w3 * abs(w3), w4 * abs(w4)
    # -ΣF/m (a_i = 1.0: exact)
    k = -kp_m * (p[P_AKP] * f1 + p[P_AKP + 1] * f2 + p[P_AKP + 2] * f3 + p[P_AKP + 3] * f4)
    # the air-relative velocity (v - 0.0 is v: still air gives the thesis's bits)
    rn, re, rd = vn - p[P_WIND], ve - p[P_WIND + 1], vd - p[P_WIND + 2]
    # v̇ = R_nb·(0,0,-ΣF)/m + g·e_z - Kft⊙v_a/m; R_nb·e_z from the quaternion (3-2, 3-8..3-10)
    an = k * 2.0 * (qx * qz + qw * qy) - p[P_KFX] * rn
    ae = k * 2.0 * (qy * qz - qw * qx) - p[P_KFY] * re
    ad = k * (1.0 - 2.0 * (qx * qx + qy * qy)) + p[P_G] - p[P_KFZ] * rd
    # body torques from the rotor table (3-11, 3-12)
    R = P_ROT
    tx = p[R + 0] * f1 + p[R + 4] * f2 + p[R + 8] * f3 + p[R + 12] * f4
    ty = p[R + 1] * f1 + p[R + 5] * f2 + p[R + 9] * f3 + p[R + 13] * f4
    krd = p[P_KRD_M]
    if krd != 0.0:   # rotor drag (module docstring): FRD air velocity, force, its torque
        r00, r11 = 1.0 - 2.0 * (qy * qy + qz * qz), 1.0 - 2.0 * (qx * qx + qz * qz)
        r01, r10 = 2.0 * (qx * qy - qw * qz), 2.0 * (qx * qy + qw * qz)
        r20, r21 = 2.0 * (qx * qz - qw * qy), 2.0 * (qy * qz + qw * qx)
        ua = r00 * rn + r10 * re + r20 * rd
        va = r01 * rn + r11 * re + r21 * rd
        sw = abs(w1) + abs(w2) + abs(w3) + abs(w4)
        fx, fy = -krd * sw * ua, -krd * sw * va        # F_rd / m, FRD
        an += r00 * fx + r01 * fy
        ae += r10 * fx + r11 * fy
        ad += r20 * fx + r21 * fy
        kh = p[P_KRD_H] * sw              # τ_rd = (0, 0, -h) × F_rd = (h·F_y, -h·F_x, 0)
        tx -= kh * va
        ty += kh * ua
    tz = p[R + 2] * f1 + p[R + 6] * f2 + p[R + 10] * f3 + p[R + 14] * f4
    hr = p[R + 3] * w1 + p[R + 7] * w2 + p[R + 11] * w3 + p[R + 15] * w4
    # L = J·Ω + (0, 0, h_r);  J·Ω̇ = τ - Ω × L - Kfa⊙Ω|Ω|  (3-4, 3-13)
    lx, ly, lz = p[P_IX] * pr, p[P_IY] * qr, p[P_IZ] * rr + hr
    dp = (tx - (qr * lz - rr * ly) - p[P_KAX] * pr * abs(pr)) * p[P_IXI]
    dq = (ty - (rr * lx - pr * lz) - p[P_KAY] * qr * abs(qr)) * p[P_IYI]
    dr = (tz - (pr * ly - qr * lx) - p[P_KAZ] * rr * abs(rr)) * p[P_IZI]
    out[oo] = vn                                      # ζ̇ = v (3-1)
    out[oo + 1] = ve
    out[oo + 2] = vd
    out[oo + 6] = 0.5 * (-qx * pr - qy * qr - qz * rr)    # q̇ = ½ q ⊗ (0, Ω) (3-3)
    out[oo + 7] = 0.5 * (qw * pr + qy * rr - qz * qr)
    out[oo + 8] = 0.5 * (qw * qr + qz * pr - qx * rr)
    out[oo + 9] = 0.5 * (qw * rr + qx * qr - qy * pr)
    # a SIM_SHOVE / SIM_TWIST, stored negated: x - 0.0 is x to the bit (x + 0.0 is not, for
    # x = -0.0), and no branch here (a branch in this hot function measured 30 % slower)
    out[oo + 3] = an - p[P_PUSH]
    out[oo + 4] = ae - p[P_PUSH + 1]
    out[oo + 5] = ad - p[P_PUSH + 2]
    out[oo + 10] = dp - p[P_PUSH + 3]
    out[oo + 11] = dq - p[P_PUSH + 4]
    out[oo + 12] = dr - p[P_PUSH + 5]
    out[oo + 13] = dw1
    out[oo + 14] = dw2
    out[oo + 15] = dw3
    out[oo + 16] = dw4


@jitable
def normalize(x, xo):
    """Renormalise q_nb (x[xo + 6:xo + 10]) in place after an integration step."""
    qw, qx, qy, qz = x[xo + 6], x[xo + 7], x[xo + 8], x[xo + 9]
    n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    if n > 0.0 and math.isfinite(n):
        x[xo + 6], x[xo + 7], x[xo + 8], x[xo + 9] = qw / n, qx / n, qy / n, qz / n
    else:  # cannot happen with finite inputs; never let a bad quaternion through
        x[xo + 6], x[xo + 7], x[xo + 8], x[xo + 9] = 1.0, 0.0, 0.0, 0.0


def state_derivative(x: Sequence[float], omega_cmd: Sequence[float],
                     params: RigidBodyParams) -> list[float]:
    """ẋ of the rigid-body model (``derivative``) as a list; omega_cmd: rad/s."""
    out = [0.0] * STATE_SIZE
    derivative(x, 0, omega_cmd, 0, params.packed, out, 0)
    return out


def normalize_quaternion(x: list[float]) -> list[float]:
    """``normalize`` of a whole state list, in place; returns x (an ``rk4_step`` post hook)."""
    normalize(x, 0)
    return x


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
