"""Rotations and Euler-rate conversions for the NED/FRD convention of ``vehicle.types``.

Pure functions on plain floats (tuples), so they are cheap in the loop, and the one source
of these equations: they are ``@jitable`` (vehicle/jit.py), so the compiled kernels of the
plant and the laws call the same functions. Quaternions are (w, x, y, z), Hamilton,
``q_nb`` rotates body vectors into NED.
"""
from __future__ import annotations

import math

import numpy as np

from vehicle.jit import jitable
from vehicle.jit_math import py_atan2, py_max, py_min
from vehicle.types import Vec3


@jitable
def euler_to_quat(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """ZYX Euler angles (rad) -> q_nb (w, x, y, z)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)


@jitable
def quat_to_euler(w: float, x: float, y: float, z: float) -> Vec3:
    """q_nb (w, x, y, z) -> ZYX Euler angles (roll, pitch, yaw), rad."""
    roll = py_atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    pitch = math.asin(py_max(-1.0, py_min(1.0, s)))
    yaw = py_atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return (roll, pitch, yaw)


@jitable
def rotation_nb(roll: float, pitch: float, yaw: float) -> tuple[Vec3, Vec3, Vec3]:
    """R_nb (rows) from ZYX Euler angles: thesis eq. 3-6 with the ERRATA third row."""
    cf, sf = math.cos(roll), math.sin(roll)
    ct, st = math.cos(pitch), math.sin(pitch)
    cp, sp = math.cos(yaw), math.sin(yaw)
    return ((ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp),
            (ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp),
            (-st, sf * ct, cf * ct))


@jitable
def euler_rates_to_body_rates(euler: Vec3, euler_rates: Vec3) -> Vec3:
    """(φ̇, θ̇, ψ̇) -> body rates (p, q, r). Thesis eq. 3-5 (the matrix W)."""
    phi, theta, _ = euler
    dphi, dtheta, dpsi = euler_rates
    sf, cf = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    return (dphi - st * dpsi,
            cf * dtheta + sf * ct * dpsi,
            -sf * dtheta + cf * ct * dpsi)


@jitable
def body_rates_to_euler_rates(euler: Vec3, rates_b: Vec3) -> Vec3:
    """Body rates (p, q, r) -> (φ̇, θ̇, ψ̇), the inverse of eq. 3-5 (singular at |θ| = π/2)."""
    phi, theta, _ = euler
    p, q, r = rates_b
    sf, cf = math.sin(phi), math.cos(phi)
    ct = math.cos(theta)
    if abs(ct) < 1e-6:
        ct = math.copysign(1e-6, ct)
    tt = math.sin(theta) / ct
    return (p + (q * sf + r * cf) * tt,
            q * cf - r * sf,
            (q * sf + r * cf) / ct)


@jitable
def wrap_pi(angle: float) -> float:
    """Wrap an angle to (-π, π]. (fmod is exact, so numpy's gives math.fmod's bits; numba
    has no math.fmod. An infinite angle raises ValueError, as math.fmod does.)"""
    x = angle + math.pi
    if math.isinf(x):
        raise ValueError("math domain error")
    a = float(np.fmod(x, 2.0 * math.pi))
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi
