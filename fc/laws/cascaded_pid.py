"""The baseline practitioners fly: ArduCopter's cascaded PID attitude and vertical
controllers (AC_AttitudeControl_Multi, AC_PosControl's z axis), in place of the four
backstepping laws when ABS_ENABLE is 0. Written once (vehicle/jit.py), on the shaped
targets of the command filters (S_TGT), as the backstepping laws are; the position loop
above it (fc.laws.position) is the same for both.

Attitude (per axis, ArduCopter's angle P and rate PID):

    rate_target_euler = target rate (feed-forward) + ATC_ANG_*_P · angle error
    rate_target_body  = W(φ, θ) · rate_target_euler                       (eq. 3-5)
    u = AC_PID(rate_target_body, gyro)            normalised output, |u| ≲ 1
    τ = u · τ_full                                N·m

AC_PID (ArduPilot's ``AC_PID::update_all``): the target low-passed at FLTT, the error
(target − measurement) at FLTE, its derivative at FLTD (ArduPilot's
``calc_lowpass_alpha_dt``, 0 Hz: no filter); out = P·error + I + D·derivative; the
integrator grows by I·error·dt only while the mixer is not at the axis's limit or the
error would shrink it, within ±IMAX (ArduCopter's ``limit`` flags). ArduCopter's output
is normalised: a full roll output drives the '+' frame's two side motors half the
thrust range apart. ``τ_full`` is that torque for the controller's airframe and frame:
0.5·F_max·Σ|lever_i| (F_max one rotor's thrust at full speed; the lever is y_i for roll,
x_i for pitch, Kt = Kd/Kp for yaw), so ArduCopter's default gains mean here what they
mean on an ArduCopter of the same thrust and size.

Vertical (AC_PosControl::update_U_controller):

    climb target  = target climb rate (feed-forward) + PSC_POSZ_P · altitude error
    accel target  = target acceleration + PSC_VELZ_P · (climb target − climb rate)
    throttle      = AC_PID(accel target, measured accel) · 0.001 (cm/s² in) + hover throttle
    U1            = throttle · T_max / max(cos φ cos θ, 0.5)      (the angle boost)

Departures, each for a reason: the angle error is the Euler angles' (ArduCopter's
quaternion error agrees to first order), with no sqrt controller (ATC_ACCEL_*_MAX: the
command filters already limit the targets' acceleration); the measured vertical
acceleration is the climb rate's change over the tick (the laws get no accelerometer;
the acceleration PID's 20 Hz error filter, PSC_ACCZ_FLTE, smooths it); the hover
throttle is the learnt hover thrust (MOT_THST_HOVER: P_MASS·g/T_max, as
``FlightController._hover_mass`` sets it), which ArduCopter also adds; ArduCopter raises
PSC_ACCZ_IMAX to the hover throttle when it is below, which here is the user's choice
(the default 800 is above any hover throttle MOT_THST_HOVER allows, 0.6875).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from fc.laws.layout import (K_D, K_FLTD, K_FLTE, K_FLTT, K_I, K_IMAX, K_P, P_ACCZ,
                            P_ANG_PIT_P, P_ANG_RLL_P, P_ANG_YAW_P, P_G, P_MASS, P_MAX_THRUST,
                            P_POSZ_P, P_RAT_PIT, P_RAT_RLL, P_RAT_YAW, P_TAU_PITCH,
                            P_TAU_ROLL, P_TAU_YAW, P_VELZ_P, PID_DER, PID_ERR, PID_INT,
                            PID_STARTED, PID_TGT, S_PID_ACCZ, S_PID_PITCH, S_PID_ROLL,
                            S_PID_YAW, S_TGT, S_VUP_LAST)
from mixer.kernel import L_ROLL_PITCH, L_THRUST_HIGH, L_THRUST_LOW, L_YAW
from vehicle.frames import euler_rates_to_body_rates, wrap_pi
from vehicle.jit import jitable
from vehicle.jit_math import py_max

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True, slots=True)
class PidGains:
    """One AC_PID's terms (ArduPilot's names; filters in Hz, 0: none)."""
    p: float
    i: float
    d: float
    imax: float
    fltt_hz: float = 0.0
    flte_hz: float = 0.0
    fltd_hz: float = 0.0


@dataclass(frozen=True, slots=True)
class CascadeGains:
    """ArduCopter's defaults (AC_AttitudeControl_Multi.h, AC_AttitudeControl.h,
    AC_PosControl.cpp), in ArduPilot's units: the acceleration PID takes cm/s² and its
    output and PSC_ACCZ_IMAX are in thousandths of the throttle range."""
    roll: PidGains = PidGains(0.135, 0.135, 0.0036, 0.5, 20.0, 0.0, 20.0)
    pitch: PidGains = PidGains(0.135, 0.135, 0.0036, 0.5, 20.0, 0.0, 20.0)
    yaw: PidGains = PidGains(0.18, 0.018, 0.0, 0.5, 20.0, 2.5, 0.0)
    accel_z: PidGains = PidGains(0.5, 1.0, 0.0, 800.0, 0.0, 20.0, 0.0)
    angle_roll_p: float = 4.5
    angle_pitch_p: float = 4.5
    angle_yaw_p: float = 4.5
    vel_z_p: float = 5.0
    pos_z_p: float = 1.0


def pack_cascade(p, g: CascadeGains) -> None:
    """Write the gains into the laws' parameter array (fc/laws/layout.py)."""
    for base, pid in ((P_RAT_RLL, g.roll), (P_RAT_PIT, g.pitch), (P_RAT_YAW, g.yaw),
                      (P_ACCZ, g.accel_z)):
        p[base + K_P], p[base + K_I], p[base + K_D], p[base + K_IMAX] = pid.p, pid.i, pid.d, pid.imax
        p[base + K_FLTT], p[base + K_FLTE], p[base + K_FLTD] = (pid.fltt_hz, pid.flte_hz,
                                                                pid.fltd_hz)
    p[P_ANG_RLL_P], p[P_ANG_PIT_P], p[P_ANG_YAW_P] = g.angle_roll_p, g.angle_pitch_p, g.angle_yaw_p
    p[P_VELZ_P], p[P_POSZ_P] = g.vel_z_p, g.pos_z_p


def full_output_torques(geometry, arm_m: float, kt_m: float, max_thrust_n: float
                        ) -> tuple[float, float, float]:
    """τ_full of roll, pitch and yaw (N·m): 0.5·F_max·Σ|lever_i| (module docstring)."""
    f = 0.5 * max_thrust_n / len(geometry.rotors)
    pos = [r.position_b_m(arm_m) for r in geometry.rotors]
    return (f * sum(abs(y) for _, y in pos), f * sum(abs(x) for x, _ in pos),
            f * kt_m * len(pos))


@jitable
def lowpass_alpha(dt, hz):
    """ArduPilot's calc_lowpass_alpha_dt: dt / (dt + 1/(2π·hz)); 1 (no filter) at 0 Hz."""
    if hz <= 0.0:
        return 1.0
    return dt / (dt + 1.0 / (TWO_PI * hz))


@jitable
def ac_pid(S, s, P, k, target, measurement, dt, limit):
    """One AC_PID::update_all on the state block S[s:s+PID_SLOTS] with the gains block
    P[k:k+K_SLOTS]; returns P + I + D (ArduPilot's output, no feed-forward term)."""
    if S[s + PID_STARTED] == 0.0:          # the filters start on the first inputs
        S[s + PID_TGT] = target
        S[s + PID_ERR] = target - measurement
        S[s + PID_DER] = 0.0
        S[s + PID_STARTED] = 1.0
    else:
        last = S[s + PID_ERR]
        S[s + PID_TGT] += lowpass_alpha(dt, P[k + K_FLTT]) * (target - S[s + PID_TGT])
        S[s + PID_ERR] += lowpass_alpha(dt, P[k + K_FLTE]) * (
            S[s + PID_TGT] - measurement - S[s + PID_ERR])
        if dt > 0.0:
            d = (S[s + PID_ERR] - last) / dt
            S[s + PID_DER] += lowpass_alpha(dt, P[k + K_FLTD]) * (d - S[s + PID_DER])
    err = S[s + PID_ERR]
    integ = S[s + PID_INT]
    ki = P[k + K_I]
    if ki != 0.0 and dt > 0.0:
        if not limit or (integ > 0.0 and err < 0.0) or (integ < 0.0 and err > 0.0):
            imax = P[k + K_IMAX]
            integ = min(max(integ + err * ki * dt, -imax), imax)
    else:
        integ = 0.0
    S[s + PID_INT] = integ
    return P[k + K_P] * err + integ + P[k + K_D] * S[s + PID_DER]


@jitable
def cascade(S, P, pd, vd, roll, pitch, yaw, gp, gq, gr, lim, dt):
    """The cascaded PID on the shaped target S_TGT (module docstring); its memory in S.
    Returns (U1 N, τx, τy, τz N·m)."""
    T = S_TGT
    thrust_limited = (lim & (L_THRUST_HIGH | L_THRUST_LOW)) != 0
    rp_limited = (lim & L_ROLL_PITCH) != 0
    # attitude: angle P with the target rate fed forward, in body axes
    er = S[T + 4] + P[P_ANG_RLL_P] * (S[T + 3] - roll)
    ep = S[T + 7] + P[P_ANG_PIT_P] * (S[T + 6] - pitch)
    ey = S[T + 10] + P[P_ANG_YAW_P] * wrap_pi(S[T + 9] - yaw)
    tp, tq, tr = euler_rates_to_body_rates((roll, pitch, yaw), (er, ep, ey))
    ux = ac_pid(S, S_PID_ROLL, P, P_RAT_RLL, tp, gp, dt, rp_limited)
    uy = ac_pid(S, S_PID_PITCH, P, P_RAT_PIT, tq, gq, dt, rp_limited)
    uz = ac_pid(S, S_PID_YAW, P, P_RAT_YAW, tr, gr, dt, (lim & L_YAW) != 0)
    # vertical: position P, velocity P, acceleration PID on the hover throttle
    climb = -vd
    climb_target = S[T + 1] + P[P_POSZ_P] * (S[T] - (-pd))
    accel_target = S[T + 2] + P[P_VELZ_P] * (climb_target - climb)
    accel = (climb - S[S_VUP_LAST]) / dt if S[S_PID_ACCZ + PID_STARTED] != 0.0 and dt > 0.0 \
        else 0.0
    S[S_VUP_LAST] = climb
    hover = P[P_MASS] * P[P_G] / P[P_MAX_THRUST]
    throttle = ac_pid(S, S_PID_ACCZ, P, P_ACCZ, accel_target * 100.0, accel * 100.0, dt,
                      thrust_limited) * 0.001 + hover
    tilt = py_max(math.cos(roll) * math.cos(pitch), 0.5)
    thrust = py_max(throttle, 0.0) * P[P_MAX_THRUST] / tilt
    return thrust, ux * P[P_TAU_ROLL], uy * P[P_TAU_PITCH], uz * P[P_TAU_YAW]
