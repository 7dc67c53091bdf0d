"""The entry points of one flying tick, written once (vehicle/jit.py): the position loop,
the command filters, the four adaptive backstepping laws and the mixer, on the arrays of
fc/laws/layout.py. ``FlightController`` calls ``fly_position`` / ``fly_attitude`` as
they are (``python`` backend) or compiled (``numba``): the same source either way.

Returned tuple of both entry points (14 numbers): ``(flag, ω1..ω4, U1a, τxa, τya,
τza, U1, τx, τy, τz, limits)``: flag 0.0 = mixed here (ω rad/s, the achieved output
B·F, the limits hit as a ``mixer.kernel`` limits code), 1.0 = the mixer is the ideal
actuator: the caller mixes ``(U1, τx, τy, τz)`` (the laws' output, N and N·m) with the
Python ``Mixer.mix``.
"""
from __future__ import annotations

import math

import numpy as np

from fc.laws.altitude import MIN_TILT_COS, altitude_kernel, pack_altitude
from fc.laws.attitude import angle_kernel, pack_angle
from fc.laws.cascaded_pid import cascade, full_output_torques, pack_cascade
from fc.laws.command_filter import filter_step
from fc.laws.layout import (N_MEMORY, N_PARAMS, N_STATE, P_ALT_ACC, P_ALT_WN, P_ATT_ACC,
                            P_ATT_WN, P_CLIMB, P_DESCENT, P_DT, P_G, P_IX, P_IY, P_IZ, P_MASS,
                            P_MAX_THRUST, P_MIN_TILT_COS, P_TAN_TILT, P_PITCH, P_ROLL, P_YAW,
                            P_YAW_ACC, P_YAW_WN, S_ALT, S_EPS1, S_EPS2, S_ETA, S_MU, S_PITCH,
                            S_RHO, S_ROLL, S_TGT, S_YAW, P_PID, P_TAU_ROLL, P_TAU_PITCH,
                            P_TAU_YAW, S_PID_ROLL, S_SIG_ALT, S_SIG_ROLL, S_SIG_PITCH,
                            S_SIG_YAW, S_DIST_ROLL, S_DIST_PITCH, S_DIST_YAW, P_EFF, P_EFF_LAM,
                            P_EFF_LAMZ, P_EFF_MAX, P_DIST_LAM, P_DIST_MAX)
from fc.laws.position import horizontal_accel_kernel, pack_position, tilt_from_accel_tan
from fc.params import ControllerGains
from mixer.kernel import L_ROLL_PITCH, L_THRUST_HIGH, L_THRUST_LOW, L_YAW, mix
from mixer.mix import LIMITS_BY_CODE
from vehicle.airframe import Airframe
from vehicle.geometry import PLUS, FrameGeometry
from vehicle.jit import jitable
from vehicle.frames import body_rates_to_euler_rates, wrap_pi
from vehicle.jit_math import py_max
from vehicle.slot_new import slot_setters
from vehicle.types import ControlOutput, MotorCommand


def pack_params(gains: ControllerGains, model: Airframe | None, max_thrust_n: float,
                dt_s: float, geometry: FrameGeometry = PLUS) -> np.ndarray:
    """ControllerGains + Airframe + the mixer's maximum thrust + dt (+ the frame, for the
    cascaded PID's output scale) -> the laws' float64 parameter array
    (fc/laws/layout.py). Built once, and again after every parameter change
    (``FlightController.params_changed``); values are copied, never recomputed."""
    p = np.zeros(N_PARAMS, dtype=np.float64)
    pack_altitude(p, gains.altitude)
    for base, ang in ((P_YAW, gains.yaw), (P_ROLL, gains.roll), (P_PITCH, gains.pitch)):
        pack_angle(p, base, ang)
    pack_position(p, gains.position)
    p[P_ATT_WN], p[P_ALT_WN], p[P_YAW_WN] = (gains.att_filter_wn_rad_s, gains.alt_filter_wn_rad_s,
                                             gains.yaw_filter_wn_rad_s)
    p[P_ALT_ACC], p[P_ATT_ACC], p[P_YAW_ACC] = (gains.alt_accel_limit_m_s2,
                                                gains.att_accel_limit_rad_s2,
                                                gains.yaw_accel_limit_rad_s2)
    pack_cascade(p, gains.cascade)
    e = gains.effectiveness
    p[P_EFF] = 1.0 if e.enabled else 0.0
    p[P_EFF_LAM], p[P_EFF_LAMZ], p[P_EFF_MAX] = e.lam, e.lam_z, e.ratio_max
    p[P_DIST_LAM], p[P_DIST_MAX] = e.dist_lam, e.dist_max_rad_s2
    p[P_PID] = 0.0 if gains.backstepping else 1.0
    if model is not None:      # (None: for the command filters alone)
        p[P_MASS], p[P_G] = model.mass_kg, model.gravity_m_s2
        p[P_IX], p[P_IY], p[P_IZ] = model.ix_kg_m2, model.iy_kg_m2, model.iz_kg_m2
        p[P_TAU_ROLL], p[P_TAU_PITCH], p[P_TAU_YAW] = full_output_torques(
            geometry, model.arm_m, model.kt_m, max_thrust_n)
    p[P_MAX_THRUST], p[P_DT] = max_thrust_n, dt_s
    p[P_MIN_TILT_COS] = MIN_TILT_COS
    return p


def new_state() -> np.ndarray:
    return np.zeros(N_STATE, dtype=np.float64)


def setpoint_args(sp) -> tuple:
    """A PositionSetpoint as ``fly_position``'s setpoint arguments: (has_pos, spn, spe,
    spd, svn, sve, svd, san, sae, sad, has_yaw, syaw); a None field is a False flag."""
    pos = sp.pos_ned_m
    spn, spe, spd = (0.0, 0.0, 0.0) if pos is None else pos
    svn, sve, svd = sp.vel_ned_m_s
    san, sae, sad = sp.acc_ned_m_s2
    sy = sp.yaw_rad
    return (pos is not None, spn, spe, spd, svn, sve, svd, san, sae, sad, sy is not None,
            0.0 if sy is None else sy)


_mc = slot_setters(MotorCommand, ("time_s", "omega_rad_s", "limits", "achieved"))
_co = slot_setters(ControlOutput, ("time_s", "thrust_n", "torque_b_nm"))
if _mc is None or _co is None:
    def motor_command(r, time_s: float) -> MotorCommand:
        """The MotorCommand of a kernel result ``r`` mixed in the kernel (flag 0)."""
        return MotorCommand(time_s, (r[1], r[2], r[3], r[4]), LIMITS_BY_CODE[r[13]],
                            ControlOutput(time_s, r[5], (r[6], r[7], r[8])))
else:
    _new = object.__new__
    _m0, _m1, _m2, _m3 = _mc
    _c0, _c1, _c2 = _co

    def motor_command(r, time_s: float) -> MotorCommand:
        """The MotorCommand of a kernel result ``r`` mixed in the kernel (flag 0): the same
        object as ``MotorCommand(t, ω, limits, ControlOutput(t, U1a, τa))``, its slots
        filled directly (a frozen dataclass's __init__ costs about twice as much)."""
        u = _new(ControlOutput)
        _c0(u, time_s)
        _c1(u, r[5])
        _c2(u, (r[6], r[7], r[8]))
        o = _new(MotorCommand)
        _m0(o, time_s)
        _m1(o, (r[1], r[2], r[3], r[4]))
        _m2(o, LIMITS_BY_CODE[r[13]])
        _m3(o, u)
        return o



@jitable
def shape(S, P, raw_alt, raw_roll, raw_pitch, raw_yaw, dt, climb, descent):
    """The command filters (fc.laws.command_filter) on the raw references, the yaw wrap-aware,
    with (climb, descent) rate limits on the altitude: filters stepped in place; the target (value, rate, accel of each) is the filters' new state (S_TGT)."""
    rate_lim = climb if raw_alt >= S[S_ALT] else descent
    filter_step(S, S_ALT, raw_alt, P[P_ALT_WN], dt, rate_lim, P[P_ALT_ACC], 1.0)
    att_wn = P[P_ATT_WN]
    att_acc = P[P_ATT_ACC]
    filter_step(S, S_ROLL, raw_roll, att_wn, dt, math.inf, att_acc, 1.0)
    filter_step(S, S_PITCH, raw_pitch, att_wn, dt, math.inf, att_acc, 1.0)
    yaw_target = S[S_YAW] + wrap_pi(raw_yaw - S[S_YAW])
    filter_step(S, S_YAW, yaw_target, P[P_YAW_WN], dt, math.inf, P[P_YAW_ACC], 1.0)
    if abs(S[S_YAW]) > 4.0:  # keep the filter state near (-π, π] without a jump in the output
        S[S_YAW] = wrap_pi(S[S_YAW])
    for j in range(12):
        S[S_TGT + j] = S[S_ALT + j]


@jitable
def backstepping(S, P, pd, vd, roll, pitch, yaw, gp, gq, gr, lim, dt):
    """The four adaptive backstepping laws (thesis eqs. 4-10, 4-20, 4-21, 4-26, corrected)
    on the target S_TGT and the estimates in S, with the effectiveness-adaptive
    extension's estimates when P_EFF is set (docs/control.md).

    Returns (U1, τx, τy, τz, ε̂, ε̂2, ρ̂2, η̂2, μ̂2) and the extension's (σ̂z, σ̂φ, σ̂θ, σ̂ψ
    less 1; δ̂φ, δ̂θ, δ̂ψ); S is not modified.
    """
    droll, dpitch, dyaw = body_rates_to_euler_rates((roll, pitch, yaw), (gp, gq, gr))  # 3-5
    ix = P[P_IX]
    iy = P[P_IY]
    iz = P[P_IZ]
    thrust_frozen = (lim & (L_THRUST_HIGH | L_THRUST_LOW)) != 0
    tilt_frozen = (lim & L_ROLL_PITCH) != 0 or thrust_frozen
    T = S_TGT
    thrust, eps1, eps2, sz = altitude_kernel(-pd, -vd, roll, pitch, S[T], S[T + 1], S[T + 2],
                                             S[S_EPS1], S[S_EPS2], S[S_SIG_ALT], P, dt,
                                             thrust_frozen)
    # roll: φ̈ = (θ̇ψ̇(Iy-Iz) + τx)/Ix + η·φ                                  (4-21)
    tau_x, eta, dx, sx = angle_kernel(roll - S[T + 3], roll, droll, S[T + 4], S[T + 5],
                                      S[S_ETA], S[S_DIST_ROLL], S[S_SIG_ROLL], P, P_ROLL, ix,
                                      dpitch * dyaw * (iy - iz), dt, tilt_frozen)
    # pitch: θ̈ = (φ̇ψ̇(Iz-Ix) + τy)/Iy + μ·θ                                 (4-26)
    tau_y, mu, dy, sy = angle_kernel(pitch - S[T + 6], pitch, dpitch, S[T + 7], S[T + 8],
                                     S[S_MU], S[S_DIST_PITCH], S[S_SIG_PITCH], P, P_PITCH, iy,
                                     droll * dyaw * (iz - ix), dt, tilt_frozen)
    # yaw: ψ̈ = (φ̇θ̇(Ix-Iy) + τz)/Iz + ρ·ψ                                   (4-20)
    tau_z, rho, dz, syaw = angle_kernel(wrap_pi(yaw - S[T + 9]), yaw, dyaw, S[T + 10],
                                        S[T + 11], S[S_RHO], S[S_DIST_YAW], S[S_SIG_YAW], P,
                                        P_YAW, iz, droll * dpitch * (ix - iy), dt,
                                        (lim & L_YAW) != 0 or tilt_frozen)
    return (thrust, tau_x, tau_y, tau_z, eps1, eps2, rho, eta, mu, sz, sx, sy, syaw, dx, dy,
            dz)


@jitable
def laws(S, P, pd, vd, roll, pitch, yaw, gp, gq, gr, lim, dt, has_thrust, thrust_frac):
    """The laws on the shaped target, estimates stored, the STABILIZE override: the
    adaptive backstepping laws, or the cascaded PID when P_PID is set (ABS_ENABLE 0).
    Returns (U1 N, τx, τy, τz N·m)."""
    if P[P_PID] != 0.0:
        thrust, tx, ty, tz = cascade(S, P, pd, vd, roll, pitch, yaw, gp, gq, gr, lim, dt)
    else:
        (thrust, tx, ty, tz, eps1, eps2, rho, eta, mu, sz, sx, sy, syaw, dx, dy,
         dz) = backstepping(S, P, pd, vd, roll, pitch, yaw, gp, gq, gr, lim, dt)
        if not has_thrust:  # altitude estimates are only kept when the law sets the thrust
            S[S_EPS1] = eps1
            S[S_EPS2] = eps2
            S[S_SIG_ALT] = sz
        S[S_RHO] = rho
        S[S_ETA] = eta
        S[S_MU] = mu
        S[S_SIG_ROLL] = sx
        S[S_SIG_PITCH] = sy
        S[S_SIG_YAW] = syaw
        S[S_DIST_ROLL] = dx
        S[S_DIST_PITCH] = dy
        S[S_DIST_YAW] = dz
    if has_thrust:  # STABILIZE: throttle (fraction of the maximum thrust), tilt-boosted
        tilt = py_max(math.cos(roll) * math.cos(pitch), 0.5)
        thrust = thrust_frac * P[P_MAX_THRUST] / tilt
    return thrust, tx, ty, tz


@jitable
def mixed(M, thrust, tx, ty, tz):
    """The laws' output through the mixer: the 14-tuple of the module docstring."""
    flag, w1, w2, w3, w4, at, ax, ay, az, code = mix(M, thrust, tx, ty, tz)
    return flag, w1, w2, w3, w4, at, ax, ay, az, thrust, tx, ty, tz, code


@jitable
def init_state(S, pd, roll, pitch, yaw):
    """The memory at engagement: zero estimates and integrators (the cascaded PID's
    too), filters on the state."""
    for j in range(N_MEMORY):
        S[j] = 0.0
    for j in range(S_PID_ROLL, len(S)):
        S[j] = 0.0
    S[S_ALT] = -pd
    S[S_ROLL] = roll
    S[S_PITCH] = pitch
    S[S_YAW] = yaw


@jitable
def fly_position(S, P, M, pn, pe, pd, vn, ve, vd, roll, pitch, yaw, gp, gq, gr,
                 has_pos, spn, spe, spd, svn, sve, svd, san, sae, sad, has_yaw, syaw,
                 max_speed, descent, lim):
    """One flying tick for a position setpoint: ``position_laws`` and the mixer. Returns
    the 14-tuple of the module docstring."""
    thrust, tx, ty, tz = position_laws(S, P, pn, pe, pd, vn, ve, vd, roll, pitch, yaw, gp, gq,
                                       gr, has_pos, spn, spe, spd, svn, sve, svd, san, sae, sad,
                                       has_yaw, syaw, max_speed, descent, lim)
    return mixed(M, thrust, tx, ty, tz)


@jitable
def position_laws(S, P, pn, pe, pd, vn, ve, vd, roll, pitch, yaw, gp, gq, gr,
                  has_pos, spn, spe, spd, svn, sve, svd, san, sae, sad, has_yaw, syaw,
                  max_speed, descent, lim):
    """The laws of one tick for a position setpoint: position loop, command filters, the
    four backstepping laws (S updated in place).

    Sample: NED position/velocity, Euler angles, FRD gyro (SI). Setpoint: has_pos with
    (spn, spe, spd) m, velocity and acceleration feed-forward, has_yaw with syaw rad
    (a ``None`` field is has_* = False; its values are ignored). max_speed, descent:
    the gains' horizontal speed and descent limits (m/s, the FlyPosition overrides).
    lim: limits_code of the previous tick's MixerLimits. Returns (U1 N, τx, τy, τz N·m).
    """
    dt = P[P_DT]
    # setpoint_is_finite (defence in depth): otherwise brake and hold (BRAKE_AND_HOLD)
    ok = (math.isfinite(svn) and math.isfinite(sve) and math.isfinite(svd)
          and math.isfinite(san) and math.isfinite(sae) and math.isfinite(sad))
    if ok and has_pos:
        ok = math.isfinite(spn) and math.isfinite(spe) and math.isfinite(spd)
    if ok and has_yaw:
        ok = math.isfinite(syaw)
    if not ok:
        has_pos = False
        has_yaw = False
        svn = 0.0
        sve = 0.0
        svd = 0.0
        san = 0.0
        sae = 0.0
        sad = 0.0
    an, ae = horizontal_accel_kernel(S, P, pn, pe, vn, ve, has_pos, spn, spe, svn, sve, san,
                                     sae, max_speed, dt, lim != 0)
    yaw_sp = syaw if has_yaw else yaw
    if has_pos:
        alt_sp = -spd
    else:  # velocity-only: a target whose filter rate command (ωn/2)·(target - value) is -v_d
        alt_sp = S[S_ALT] - svd * 2.0 / P[P_ALT_WN]
    roll_r, pitch_r = tilt_from_accel_tan(an, ae, -S[S_ALT + 2], S[S_YAW], P[P_G], P[P_TAN_TILT])
    shape(S, P, alt_sp, roll_r, pitch_r, yaw_sp, dt, P[P_CLIMB], descent)
    return laws(S, P, pd, vd, roll, pitch, yaw, gp, gq, gr, lim, dt, False, 0.0)


@jitable
def fly_attitude(S, P, M, pn, pe, pd, vn, ve, vd, roll, pitch, yaw, gp, gq, gr,
                 d_roll, d_pitch, d_yaw, has_alt, alt_m, has_thrust, thrust_frac, lim):
    """One flying tick for an attitude demand (the angle modes): command filters, the laws,
    the STABILIZE throttle, the mixer (S updated in place).

    d_roll, d_pitch, d_yaw: the demanded angles, rad; has_alt/alt_m: the altitude
    to hold (up, m), or None; has_thrust/thrust_frac: the STABILIZE throttle (0.5 =
    hover), or None. Returns the 14-tuple of the module docstring.
    """
    dt = P[P_DT]
    if has_alt:
        alt = alt_m
    else:  # thrust given directly: keep the altitude filter on the vehicle
        alt = -pd
        S[S_ALT] = alt
        S[S_ALT + 1] = -vd
        S[S_ALT + 2] = 0.0
    shape(S, P, alt, d_roll, d_pitch, d_yaw, dt, P[P_CLIMB], P[P_DESCENT])
    thrust, tx, ty, tz = laws(S, P, pd, vd, roll, pitch, yaw, gp, gq, gr, lim, dt, has_thrust,
                              thrust_frac)
    return mixed(M, thrust, tx, ty, tz)
