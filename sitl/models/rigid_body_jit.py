"""Numba-compiled RK4 sub-steps of the rigid-body model (the ``"numba"`` plant backend).

A transcription of ``sitl.models.rigid_body.state_derivative``, ``normalize_quaternion``,
``sitl.integrator.rk4_step`` and ``sitl.plant.Plant``'s per-sub-step ground contact
into one compiled loop. Every expression keeps the Python path's operand order and
the kernel is compiled with ``fastmath=False`` (no reassociation, no FMA
contraction), so on the same machine it reproduces the Python path bit for bit
(``tests/sitl/test_sitl_jit.py`` checks it). The Python path stays the reference.

Parameters travel as one float64 array built once by ``pack_params`` (layout: the
``P_*`` indices below; the rotor table is ``P_ROT + 4·i + (0: kx, 1: ky, 2: kz, 3: kh)``).

Importing this module imports numba (``ImportError`` without it) and compiles the
kernels, or loads them from numba's on-disk cache (``cache=True``).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from sitl.models.rigid_body import STATE_SIZE, RigidBodyParams

# params array layout
P_KP_M, P_G, P_KFX, P_KFY, P_KFZ = 0, 1, 2, 3, 4
P_IX, P_IY, P_IZ, P_IXI, P_IYI, P_IZI = 5, 6, 7, 8, 9, 10
P_KAX, P_KAY, P_KAZ, P_INV_TAU = 11, 12, 13, 14
P_KP, P_WEIGHT, P_GROUND = 15, 16, 17   # ground contact: Kp (N per (rad/s)²), weight (N), on/off
P_ROT = 18                               # 4 rotors x (kx, ky, kz, kh)
N_PARAMS = P_ROT + 16


def pack_params(params: RigidBodyParams, ground: bool = True) -> np.ndarray:
    """RigidBodyParams -> the kernel's float64 parameter array (built once per plant).

    ground: apply the plant's ground contact after every sub-step (``sitl.plant``).
    """
    (kp_m, g, kfx, kfy, kfz, r1, r2, r3, r4, ix, iy, iz, ixi, iyi, izi,
     kax, kay, kaz, inv_tau) = params._c
    a = params.airframe
    out = np.zeros(N_PARAMS, dtype=np.float64)
    out[:P_ROT] = (kp_m, g, kfx, kfy, kfz, ix, iy, iz, ixi, iyi, izi, kax, kay, kaz, inv_tau,
                   a.kp_n_s2_rad2, a.weight_n, 1.0 if ground else 0.0)
    for i, rc in enumerate((r1, r2, r3, r4)):
        out[P_ROT + 4 * i:P_ROT + 4 * i + 4] = rc
    return out


@njit(cache=True, fastmath=False)
def _derivative(x, c, p, out):
    """rigid_body.state_derivative into ``out`` (same expressions, same order)."""
    kp_m = p[P_KP_M]
    vn, ve, vd = x[3], x[4], x[5]
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    pr, qr, rr = x[10], x[11], x[12]
    inv_tau = p[P_INV_TAU]
    if inv_tau != 0.0:
        w1, w2, w3, w4 = x[13], x[14], x[15], x[16]
        dw1 = (c[0] - w1) * inv_tau
        dw2 = (c[1] - w2) * inv_tau
        dw3 = (c[2] - w3) * inv_tau
        dw4 = (c[3] - w4) * inv_tau
    else:
        w1, w2, w3, w4 = c[0], c[1], c[2], c[3]
        dw1 = dw2 = dw3 = dw4 = 0.0
    f1, f2, f3, f4 = w1 * abs(w1), w2 * abs(w2), w3 * abs(w3), w4 * abs(w4)
    k = -kp_m * (f1 + f2 + f3 + f4)
    an = k * 2.0 * (qx * qz + qw * qy) - p[P_KFX] * vn
    ae = k * 2.0 * (qy * qz - qw * qx) - p[P_KFY] * ve
    ad = k * (1.0 - 2.0 * (qx * qx + qy * qy)) + p[P_G] - p[P_KFZ] * vd
    R = P_ROT
    tx = p[R + 0] * f1 + p[R + 4] * f2 + p[R + 8] * f3 + p[R + 12] * f4
    ty = p[R + 1] * f1 + p[R + 5] * f2 + p[R + 9] * f3 + p[R + 13] * f4
    tz = p[R + 2] * f1 + p[R + 6] * f2 + p[R + 10] * f3 + p[R + 14] * f4
    hr = p[R + 3] * w1 + p[R + 7] * w2 + p[R + 11] * w3 + p[R + 15] * w4
    lx, ly, lz = p[P_IX] * pr, p[P_IY] * qr, p[P_IZ] * rr + hr
    dp = (tx - (qr * lz - rr * ly) - p[P_KAX] * pr * abs(pr)) * p[P_IXI]
    dq = (ty - (rr * lx - pr * lz) - p[P_KAY] * qr * abs(qr)) * p[P_IYI]
    dr = (tz - (pr * ly - qr * lx) - p[P_KAZ] * rr * abs(rr)) * p[P_IZI]
    out[0] = vn
    out[1] = ve
    out[2] = vd
    out[3] = an
    out[4] = ae
    out[5] = ad
    out[6] = 0.5 * (-qx * pr - qy * qr - qz * rr)
    out[7] = 0.5 * (qw * pr + qy * rr - qz * qr)
    out[8] = 0.5 * (qw * qr + qz * pr - qx * rr)
    out[9] = 0.5 * (qw * rr + qx * qr - qy * pr)
    out[10] = dp
    out[11] = dq
    out[12] = dr
    out[13] = dw1
    out[14] = dw2
    out[15] = dw3
    out[16] = dw4


@njit(cache=True, fastmath=False)
def _normalize(x):
    """rigid_body.normalize_quaternion, in place."""
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    if n > 0.0 and math.isfinite(n):
        x[6], x[7], x[8], x[9] = qw / n, qx / n, qy / n, qz / n
    else:
        x[6], x[7], x[8], x[9] = 1.0, 0.0, 0.0, 0.0


@njit(cache=True, fastmath=False)
def _put_on_ground(x):
    """Plant._put_on_ground: d = 0, v = 0, rates = 0, roll/pitch levelled, yaw kept."""
    w, qx, qy, qz = x[6], x[7], x[8], x[9]
    yaw = math.atan2(2.0 * (w * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    # vehicle.frames.euler_to_quat(0.0, 0.0, yaw), written out with the same operations
    roll = 0.0
    pitch = 0.0
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    x[2] = 0.0
    x[3] = 0.0
    x[4] = 0.0
    x[5] = 0.0
    x[6] = cr * cp * cy + sr * sp * sy
    x[7] = sr * cp * cy - cr * sp * sy
    x[8] = cr * sp * cy + sr * cp * sy
    x[9] = cr * cp * sy - sr * sp * cy
    x[10] = 0.0
    x[11] = 0.0
    x[12] = 0.0


@njit(cache=True, fastmath=False)
def _ground_contact(x, p):
    """Plant._ground_contact, in place; returns the new on_ground flag."""
    if x[2] < 0.0:
        return False
    w1, w2, w3, w4 = x[13], x[14], x[15], x[16]
    # sum(...) in Python starts from the integer 0: 0 + f1 == f1 (up to the sign of a zero)
    thrust = p[P_KP] * (0.0 + w1 * abs(w1) + w2 * abs(w2) + w3 * abs(w3) + w4 * abs(w4))
    lift = thrust * (1.0 - 2.0 * (x[7] * x[7] + x[8] * x[8]))
    if x[5] > 0.0 or lift <= p[P_WEIGHT]:
        _put_on_ground(x)
        return True
    x[2] = 0.0
    return False


@njit(cache=True, fastmath=False)
def _advance(x, omega_cmd, dt, substeps, p, ground):
    """Shared loop: returns (x_new, on_ground). on_ground is meaningful only with ground."""
    n = STATE_SIZE
    xs = x.copy()
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    tmp = np.empty(n)
    h = dt / substeps
    h2 = 0.5 * h
    h6 = h / 6.0
    lagged = p[P_INV_TAU] != 0.0
    on_ground = False
    for _ in range(substeps):
        if not lagged:  # no lag: the rotor speed is the command
            for j in range(4):
                xs[13 + j] = omega_cmd[j]
        _derivative(xs, omega_cmd, p, k1)
        for j in range(n):
            tmp[j] = xs[j] + h2 * k1[j]
        _derivative(tmp, omega_cmd, p, k2)
        for j in range(n):
            tmp[j] = xs[j] + h2 * k2[j]
        _derivative(tmp, omega_cmd, p, k3)
        for j in range(n):
            tmp[j] = xs[j] + h * k3[j]
        _derivative(tmp, omega_cmd, p, k4)
        for j in range(n):
            xs[j] = xs[j] + h6 * (k1[j] + 2.0 * (k2[j] + k3[j]) + k4[j])
        _normalize(xs)
        if ground:
            on_ground = _ground_contact(xs, p)
    return xs, on_ground


@njit(cache=True, fastmath=False)
def rk4_steps(x, omega_cmd, dt, substeps, params):
    """``substeps`` RK4 steps of dt/substeps each under the held command; returns x_new.

    x: float64[17] (not modified); omega_cmd: float64[4], rad/s (already sanitised);
    params: ``pack_params(...)``. Quaternion renormalised after every sub-step; without
    motor lag the rotor states are set to the command before each. No ground contact
    (``plant_steps`` adds it).
    """
    return _advance(x, omega_cmd, dt, substeps, params, False)[0]


@njit(cache=True, fastmath=False)
def plant_steps(x, omega_cmd, dt, substeps, params):
    """``rk4_steps`` plus ``Plant``'s ground contact after every sub-step (if the params
    enable it); returns (x_new, on_ground after the last sub-step)."""
    return _advance(x, omega_cmd, dt, substeps, params, params[P_GROUND] != 0.0)
