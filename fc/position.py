"""Outer position loop: position/velocity/acceleration setpoints -> roll and pitch references.

The thesis controls z, φ, θ, ψ only (ch. 4). To fly to a position the x-y motion
is closed around the attitude loops, using the under-actuated coupling of the
translational equations (3-15, 3-17) through U1 and ψ:

    v_cmd  = v_ff + sqrt_controller(p_sp - p, Kp_pos, a/2) (|v_cmd| ≤ max speed)
    a_cmd  = a_ff + Kp_vel·(v_cmd - v) + Ki_vel·∫(v_cmd - v) dt   (|a_cmd| ≤ max accel)

NED with thrust along -z_b: m·a = -U1·R_nb·e3 + m·g·e3. Rotated into the heading
frame (by -ψ) the thrust direction is (cosφ sinθ, -sinφ, cosφ cosθ), so for a
wanted horizontal acceleration (a_fwd, a_right) and vertical a_d:

    θ_r = atan2(-a_fwd, g - a_d),   φ_r = atan2(a_right, sqrt(a_fwd² + (g - a_d)²))

Both are limited by the tilt limit (ANGLE_MAX) by scaling the horizontal
acceleration so that its tilt stays inside the limit.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from fc.command_filter import sqrt_controller
from fc.params import PositionGains
from vehicle.types import PositionSetpoint, SensorSample


HOLD_RADIUS_M = 0.2  # the velocity integrator runs only this close to a position target,
HOLD_SPEED_M_S = 0.2  # and this slow (it trims steady disturbances, it must not wind up in transit)


@dataclass(frozen=True, slots=True)
class PositionMemory:
    vel_int_n_m_s2: float = 0.0
    vel_int_e_m_s2: float = 0.0


def _clamp_norm(x: float, y: float, limit: float) -> tuple[float, float, bool]:
    n = math.hypot(x, y)
    if n > limit > 0.0:
        s = limit / n
        return x * s, y * s, True
    return x, y, False


def horizontal_accel(sample: SensorSample, sp: PositionSetpoint, mem: PositionMemory,
                     gains: PositionGains, dt_s: float, freeze: bool = False
                     ) -> tuple[float, float, PositionMemory]:
    """Wanted NED horizontal acceleration (m/s²) for a position/velocity setpoint."""
    pn, pe, _ = sample.pos_ned_m
    vn, ve, _ = sample.vel_ned_m_s
    vff_n, vff_e, _ = sp.vel_ned_m_s
    dist = 0.0
    if sp.pos_ned_m is not None:
        en_p, ee_p = sp.pos_ned_m[0] - pn, sp.pos_ned_m[1] - pe
        dist = math.hypot(en_p, ee_p)
        # ArduPilot's sqrt controller: k·e near the target, sqrt(2·a·e) far away, so the
        # velocity command can be stopped within the acceleration limit (no wind-up)
        speed = sqrt_controller(dist, gains.pos_p_1_s, 0.5 * gains.max_accel_xy_m_s2)
        scale = speed / dist if dist > 1e-9 else gains.pos_p_1_s
        vcn = vff_n + scale * en_p
        vce = vff_e + scale * ee_p
    else:
        vcn, vce = vff_n, vff_e
    holding = sp.pos_ned_m is None or (dist < HOLD_RADIUS_M and math.hypot(vn, ve) < HOLD_SPEED_M_S)
    vcn, vce, _ = _clamp_norm(vcn, vce, gains.max_speed_xy_m_s)
    en, ee = vcn - vn, vce - ve
    in_, ie = mem.vel_int_n_m_s2, mem.vel_int_e_m_s2
    an = sp.acc_ned_m_s2[0] + gains.vel_p_1_s * en + in_
    ae = sp.acc_ned_m_s2[1] + gains.vel_p_1_s * ee + ie
    an, ae, limited = _clamp_norm(an, ae, gains.max_accel_xy_m_s2)
    if gains.vel_i_max_m_s2 <= 0.0:  # IMAX = 0 switches the integrator off (ArduCopter)
        in_ = ie = 0.0
    elif holding and not (freeze or limited):  # conditional integration: no wind-up in transit
        in_, ie, _ = _clamp_norm(in_ + gains.vel_i_1_s2 * en * dt_s,
                                 ie + gains.vel_i_1_s2 * ee * dt_s, gains.vel_i_max_m_s2)
    return an, ae, PositionMemory(in_, ie)


def tilt_from_accel(acc_n_m_s2: float, acc_e_m_s2: float, acc_d_m_s2: float, yaw_rad: float,
                    gravity_m_s2: float, max_tilt_rad: float) -> tuple[float, float]:
    """Roll and pitch references (rad) that point the thrust for a wanted NED acceleration."""
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    a_fwd = cy * acc_n_m_s2 + sy * acc_e_m_s2
    a_right = -sy * acc_n_m_s2 + cy * acc_e_m_s2
    up = max(gravity_m_s2 - acc_d_m_s2, 0.1 * gravity_m_s2)  # never ask for thrust downwards
    a_fwd, a_right, _ = _clamp_norm(a_fwd, a_right, up * math.tan(max_tilt_rad))
    pitch = math.atan2(-a_fwd, up)
    roll = math.atan2(a_right, math.hypot(a_fwd, up))
    return roll, pitch
