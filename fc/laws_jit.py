"""Numba-compiled control laws of one flight-controller tick (the ``"numba"`` FC backend).

A transcription into one compiled call per tick of the pure-Python pipeline

    fc.controller.position_control_step          (FlyPosition)
      fc.position.horizontal_accel, tilt_from_accel
      fc.controller.shape_references             (4 × fc.command_filter.command_filter_step)
      fc.controller.backstepping_step            (fc.altitude.altitude_law,
                                                  3 × fc.attitude.angle_law, fc.estimates.project)
    fc.flight_controller.FlightController._fly_attitude   (FlyAttitude: STABILIZE thrust
                                                  override, alt_m None)
    mixer.mix.Mixer.mix                          (``_mix_unsaturated`` and ``_mix_saturated``)

Every expression keeps the Python code's operand order and the kernels are compiled
with ``fastmath=False`` (no reassociation, no FMA contraction), so on one machine
the result is the Python path's bit for bit (``tests/fc/test_fc_laws_jit.py`` and the
goldens of ``tests/fc/test_fc_tick_golden.py`` check it). Python built-ins are
re-implemented with CPython's own semantics rather than numba's: ``max``/``min``
of two floats (``_py_max``/``_py_min``: first argument kept on ties and NaN),
``math.hypot``, which in CPython is not libm's ``hypot`` but its own nearly
correctly rounded ``vector_norm`` (``_py_hypot``, CPython 3.11's algorithm), and
``math.fmod`` (``_wrap_pi``). The Python path stays the reference.

The mixer is transcribed with its desaturation (``Mixer._mix_saturated``, the
lexicographic roll/pitch > thrust > yaw priority; docs/mixer.md). Only the rare
inputs it does not cover fall back: non-finite U1..U4, a component beyond 1e100
(the Python mixer pre-scales those), or an ideal mixer: the kernel then returns
``flag = 1`` and the caller runs the Python ``Mixer.mix`` on the kernel's U1..U4
for that tick.

Data layouts (float64 arrays, named indices below):

* state ``S`` (``N_STATE``): the memory of the laws between ticks, which the Python
  path keeps in ``FlightMemory``: estimates ``S_EPS1..S_MU`` (ε̂, ε̂2 1/s; ρ̂2, η̂2,
  μ̂2 1/s²), the four command filters (``S_ALT``, ``S_ROLL``, ``S_PITCH``, ``S_YAW``,
  each ``+0`` value, ``+1`` rate, ``+2`` accel), the velocity integrator
  ``S_VI_N``, ``S_VI_E`` (m/s²); and, written every tick for logging only, the
  shaped target ``S_TGT`` (alt, roll, pitch, yaw × value, rate, accel).
* params ``P`` (``N_PARAMS``, built by ``pack_params`` from ControllerGains,
  Airframe, Mixer and dt): the ``P_*`` indices below. Booleans are 0.0/1.0.
* limits: the previous tick's MixerLimits as an int bit mask (``limits_code``).

Returned tuple of both entry points (14 numbers): ``(flag, ω1..ω4, U1a, τxa, τya,
τza, U1, τx, τy, τz, limits)``: flag 0.0 = mixed here (ω rad/s, the achieved output
B·F, the limits hit as a ``limits_code``), 1.0 = the caller must mix
``(U1, τx, τy, τz)`` (the laws' output, N and N·m) in Python.

Importing this module imports numba (``ImportError`` without it); the first call of
each entry point compiles it, or loads it from numba's on-disk cache (``cache=True``).
"""
from __future__ import annotations

import math
from dataclasses import fields

import numpy as np
from numba import njit

from fc.altitude import MIN_TILT_COS
from fc.params import ControllerGains
from fc.position import HOLD_RADIUS_M, HOLD_SPEED_M_S
from vehicle.airframe import Airframe
from vehicle.types import NO_LIMITS, ControlOutput, MixerLimits, MotorCommand

# ----------------------------------------------------------------------------- layouts
# state S
S_EPS1, S_EPS2, S_RHO, S_ETA, S_MU = 0, 1, 2, 3, 4
S_ALT, S_ROLL, S_PITCH, S_YAW = 5, 8, 11, 14      # filter blocks: +0 value, +1 rate, +2 accel
S_VI_N, S_VI_E = 17, 18
N_MEMORY = 19                                      # S[:N_MEMORY] is FlightMemory
S_TGT = 19                                         # target: alt, roll, pitch, yaw × (v, r, a)
N_STATE = S_TGT + 12

# params P: altitude law (fc.altitude.AltitudeGains)
P_C1, P_C2, P_LAM1, P_THESIS, P_NORM, P_ALT_ADAPT, P_EPS_MAX = 0, 1, 2, 3, 4, 5, 6
# angle laws (fc.attitude.AngleGains): block + (0 c_a, 1 c_b, 2 lam, 3 adapt, 4 est_bound)
P_YAW, P_ROLL, P_PITCH = 7, 12, 17
# position loop (fc.params.PositionGains)
P_POS_P, P_VEL_P, P_VEL_I, P_VEL_IMAX, P_MAX_TILT = 22, 23, 24, 25, 26
P_MAX_SPEED, P_MAX_ACCEL, P_CLIMB, P_DESCENT = 27, 28, 29, 30
# command filters
P_ATT_WN, P_ALT_WN, P_YAW_WN, P_ALT_ACC, P_ATT_ACC, P_YAW_ACC = 31, 32, 33, 34, 35, 36
# the airframe the controller believes in, and the tick
P_MASS, P_G, P_IX, P_IY, P_IZ, P_MAX_THRUST, P_DT = 37, 38, 39, 40, 41, 42, 43
# mixer (mixer.mix.Mixer): ideal flag, A (row-major 4x4, F_i per u_j), B (row-major 4x4)
P_IDEAL, P_A, P_B = 44, 45, 61
P_F_MIN, P_F_MAX, P_KP, P_W_MIN, P_W_MAX = 77, 78, 79, 80, 81
P_L, P_H = 82, 86        # per rotor: F_min / c0_i and F_max / c0_i (Mixer._l, Mixer._h)
# module constants of the Python laws, carried here so that numba's cache (which watches
# only this file) cannot keep an old value: fc.altitude.MIN_TILT_COS,
# fc.position.HOLD_RADIUS_M, HOLD_SPEED_M_S
P_MIN_TILT_COS, P_HOLD_R, P_HOLD_V = 90, 91, 92
N_PARAMS = 93

# limits bit mask (vehicle.types.MixerLimits)
L_THRUST_HIGH, L_THRUST_LOW, L_ROLL_PITCH, L_YAW = 1, 2, 4, 8

_BIG = 1e100          # mixer.mix._BIG: beyond it the Python mixer pre-scales: fall back


def limits_code(limits) -> int:
    """MixerLimits -> the kernels' bit mask."""
    return ((L_THRUST_HIGH if limits.thrust_high else 0)
            | (L_THRUST_LOW if limits.thrust_low else 0)
            | (L_ROLL_PITCH if limits.roll_pitch else 0) | (L_YAW if limits.yaw else 0))


# the kernels' bit mask -> MixerLimits (0 is NO_LIMITS itself)
LIMITS_BY_CODE = tuple(
    NO_LIMITS if code == 0 else
    MixerLimits(thrust_high=bool(code & L_THRUST_HIGH), thrust_low=bool(code & L_THRUST_LOW),
                roll_pitch=bool(code & L_ROLL_PITCH), yaw=bool(code & L_YAW))
    for code in range(16))


def _slot_setters(cls, names: tuple[str, ...]):
    """The slot descriptors' setters of the frozen slotted dataclass ``cls``, or None if
    its fields are no longer exactly ``names`` (as slots) or it has a __post_init__."""
    if (tuple(f.name for f in fields(cls)) != names or getattr(cls, "__slots__", None) != names
            or hasattr(cls, "__post_init__")):
        return None
    return [getattr(cls, n).__set__ for n in names]


_mc = _slot_setters(MotorCommand, ("time_s", "omega_rad_s", "limits", "achieved"))
_co = _slot_setters(ControlOutput, ("time_s", "thrust_n", "torque_b_nm"))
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


def pack_params(gains: ControllerGains, model: Airframe, mixer, dt_s: float) -> np.ndarray:
    """ControllerGains + Airframe + Mixer + dt -> the kernels' float64 parameter array.

    Built once, and again after every parameter change (``FlightController.params_changed``).
    Values are copied, never recomputed, so the kernel sees the Python path's floats.
    """
    p = np.zeros(N_PARAMS, dtype=np.float64)
    a = gains.altitude
    p[P_C1], p[P_C2], p[P_LAM1] = a.c1, a.c2, a.lam
    p[P_THESIS] = 1.0 if a.variant == "thesis" else 0.0
    p[P_NORM], p[P_ALT_ADAPT], p[P_EPS_MAX] = a.norm_1_m2, 1.0 if a.adapt else 0.0, a.est_bound
    for base, ang in ((P_YAW, gains.yaw), (P_ROLL, gains.roll), (P_PITCH, gains.pitch)):
        p[base:base + 5] = (ang.c_a, ang.c_b, ang.lam, 1.0 if ang.adapt else 0.0, ang.est_bound)
    g = gains.position
    p[P_POS_P], p[P_VEL_P], p[P_VEL_I], p[P_VEL_IMAX] = (g.pos_p_1_s, g.vel_p_1_s, g.vel_i_1_s2,
                                                         g.vel_i_max_m_s2)
    p[P_MAX_TILT], p[P_MAX_SPEED], p[P_MAX_ACCEL] = (g.max_tilt_rad, g.max_speed_xy_m_s,
                                                     g.max_accel_xy_m_s2)
    p[P_CLIMB], p[P_DESCENT] = g.climb_max_m_s, g.descent_max_m_s
    p[P_ATT_WN], p[P_ALT_WN], p[P_YAW_WN] = (gains.att_filter_wn_rad_s, gains.alt_filter_wn_rad_s,
                                             gains.yaw_filter_wn_rad_s)
    p[P_ALT_ACC], p[P_ATT_ACC], p[P_YAW_ACC] = (gains.alt_accel_limit_m_s2,
                                                gains.att_accel_limit_rad_s2,
                                                gains.yaw_accel_limit_rad_s2)
    p[P_MASS], p[P_G] = model.mass_kg, model.gravity_m_s2
    p[P_IX], p[P_IY], p[P_IZ] = model.ix_kg_m2, model.iy_kg_m2, model.iz_kg_m2
    p[P_MAX_THRUST], p[P_DT] = mixer.max_thrust_n, dt_s
    p[P_IDEAL] = 1.0 if mixer.ideal else 0.0
    for i in range(4):
        for j in range(4):
            p[P_A + 4 * i + j] = mixer._a[i][j]
            p[P_B + 4 * i + j] = mixer._b[i][j]
    p[P_F_MIN], p[P_F_MAX], p[P_KP] = mixer.f_min_n, mixer.f_max_n, mixer.kp_n_s2_rad2
    p[P_W_MIN], p[P_W_MAX] = mixer.omega_min_rad_s, mixer.omega_max_rad_s
    p[P_MIN_TILT_COS], p[P_HOLD_R], p[P_HOLD_V] = MIN_TILT_COS, HOLD_RADIUS_M, HOLD_SPEED_M_S
    if not mixer.ideal:
        p[P_L:P_L + 4] = mixer._l
        p[P_H:P_H + 4] = mixer._h
    return p


def new_state() -> np.ndarray:
    return np.zeros(N_STATE, dtype=np.float64)


# ----------------------------------------------------------------------------- CPython built-ins
@njit(cache=True, fastmath=False)
def _py_max(a, b):
    """Python's max(a, b) for floats: b only if b > a."""
    return b if b > a else a


@njit(cache=True, fastmath=False)
def _py_min(a, b):
    """Python's min(a, b) for floats: b only if b < a."""
    return b if b < a else a


_T27 = 134217729.0     # Veltkamp split constant, 2**27 + 1


@njit(cache=True, fastmath=False)
def _csum_add(csum, frac, x):
    """One compensated addition of vector_norm: returns (csum + x, frac + its rounding error)."""
    oldcsum = csum
    csum += x
    return csum, frac + ((oldcsum - csum) + x)


@njit(cache=True, fastmath=False)
def _vector_norm2(x, y, mx):
    """CPython 3.11's ``vector_norm`` (Modules/mathmodule.c) for two finite values
    0 <= x, y <= mx = max(x, y): lossless power-of-two scaling, Veltkamp-Dekker split
    squares, compensated sums, one differential correction of the square root; for a
    subnormal mx, a plain division by mx instead."""
    if mx == 0.0:
        return mx
    csum = 1.0
    frac1 = 0.0
    frac2 = 0.0
    frac3 = 0.0
    _, max_e = math.frexp(mx)
    if max_e >= -1023:
        scale = math.ldexp(1.0, -max_e)
        for i in range(2):
            v = (x if i == 0 else y) * scale
            t = v * _T27
            hi = t - (t - v)
            lo = v - hi
            csum, frac1 = _csum_add(csum, frac1, hi * hi)
            csum, frac2 = _csum_add(csum, frac2, 2.0 * hi * lo)
            frac3 += lo * lo
        h = math.sqrt(csum - 1.0 + (frac1 + frac2 + frac3))
        t = h * _T27
        hi = t - (t - h)
        lo = h - hi
        csum, frac1 = _csum_add(csum, frac1, -hi * hi)
        csum, frac2 = _csum_add(csum, frac2, -2.0 * hi * lo)
        csum, frac3 = _csum_add(csum, frac3, -lo * lo)
        v = csum - 1.0 + (frac1 + frac2 + frac3)
        return (h + v / (2.0 * h)) / scale
    # ldexp(1.0, -max_e) would overflow: divide by max instead
    for i in range(2):
        v = (x if i == 0 else y) / mx
        csum, frac1 = _csum_add(csum, frac1, v * v)
    return mx * math.sqrt(csum - 1.0 + frac1)


@njit(cache=True, fastmath=False)
def _py_hypot(x, y):
    """CPython's math.hypot(x, y) (not libm's hypot), bit for bit."""
    ax = abs(x)
    ay = abs(y)
    if math.isnan(ax) or math.isnan(ay):
        if math.isinf(ax) or math.isinf(ay):
            return math.inf
        return math.nan
    mx = 0.0
    if ax > mx:
        mx = ax
    if ay > mx:
        mx = ay
    if math.isinf(mx):
        return mx
    return _vector_norm2(ax, ay, mx)


@njit(cache=True, fastmath=False)
def _wrap_pi(angle):
    """vehicle.frames.wrap_pi: wrap to (-π, π] (math.fmod is exact: np.fmod gives its bits;
    an infinite angle raises ValueError, as math.fmod does)."""
    x = angle + math.pi
    if math.isinf(x):
        raise ValueError("math domain error")
    a = np.fmod(x, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


# ----------------------------------------------------------------------------- command filter
@njit(cache=True, fastmath=False)
def _sqrt_controller(error, k, accel_limit):
    """fc.command_filter.sqrt_controller (ArduPilot's): k·e, or sqrt-shaped beyond a/k²."""
    if not math.isfinite(accel_limit) or accel_limit <= 0.0 or k <= 0.0:
        return k * error
    linear = accel_limit / (k * k)
    if abs(error) <= linear:
        return k * error
    return math.copysign(math.sqrt(2.0 * accel_limit * (abs(error) - 0.5 * linear)), error)


@njit(cache=True, fastmath=False)
def _filter_step(S, i, target, omega_n, dt, rate_limit, accel_limit):
    """fc.command_filter.command_filter_step (ζ = 1) on the block S[i:i+3], in place."""
    zeta = 1.0
    value = S[i]
    rate = S[i + 1]
    rate_cmd = _sqrt_controller(target - value, omega_n / (2.0 * zeta), 0.5 * accel_limit)
    if rate_cmd > rate_limit:
        rate_cmd = rate_limit
    elif rate_cmd < -rate_limit:
        rate_cmd = -rate_limit
    accel = 2.0 * zeta * omega_n * (rate_cmd - rate)
    if accel > accel_limit:
        accel = accel_limit
    elif accel < -accel_limit:
        accel = -accel_limit
    rate = rate + accel * dt
    value = value + rate * dt
    S[i] = value
    S[i + 1] = rate
    S[i + 2] = accel


@njit(cache=True, fastmath=False)
def _shape(S, P, raw_alt, raw_roll, raw_pitch, raw_yaw, dt, climb, descent):
    """fc.controller.shape_references with (climb, descent) rate limits: filters stepped in
    place; the target (value, rate, accel of each) is the filters' new state (S_TGT)."""
    rate_lim = climb if raw_alt >= S[S_ALT] else descent
    _filter_step(S, S_ALT, raw_alt, P[P_ALT_WN], dt, rate_lim, P[P_ALT_ACC])
    att_wn = P[P_ATT_WN]
    att_acc = P[P_ATT_ACC]
    _filter_step(S, S_ROLL, raw_roll, att_wn, dt, math.inf, att_acc)
    _filter_step(S, S_PITCH, raw_pitch, att_wn, dt, math.inf, att_acc)
    yaw_target = S[S_YAW] + _wrap_pi(raw_yaw - S[S_YAW])
    _filter_step(S, S_YAW, yaw_target, P[P_YAW_WN], dt, math.inf, P[P_YAW_ACC])
    if abs(S[S_YAW]) > 4.0:  # keep the filter state near (-π, π] without a jump in the output
        S[S_YAW] = _wrap_pi(S[S_YAW])
    for j in range(12):
        S[S_TGT + j] = S[S_ALT + j]


# ----------------------------------------------------------------------------- the four laws
@njit(cache=True, fastmath=False)
def _project(estimate, rate, dt, bound):
    """fc.estimates.project: Euler step clamped to [-bound, bound]."""
    nxt = estimate + rate * dt
    return bound if nxt > bound else (-bound if nxt < -bound else nxt)


@njit(cache=True, fastmath=False)
def _angle_law(angle_err, angle, rate, ref_rate, ref_accel, estimate, P, g, inertia,
               coupling, dt, freeze):
    """fc.attitude.angle_law (thesis eqs. 4-20, 4-21, 4-26 corrected; update 4-24, 4-29)
    with the gains block P[g:g+5]. Returns (torque N·m, new ϑ̂)."""
    c_a = P[g]
    c_b = P[g + 1]
    z_a = angle_err
    v = -c_a * z_a                                                  # virtual control
    z_b = rate - v - ref_rate
    accel = -z_a - c_b * z_b - c_a * (rate - ref_rate) + ref_accel - estimate * angle
    torque = inertia * accel - coupling                             # (4-20), (4-21), (4-26)
    if P[g + 3] != 0.0 and not freeze:
        estimate = _project(estimate, angle * z_b / P[g + 2], dt, P[g + 4])
    return torque, estimate


@njit(cache=True, fastmath=False)
def _altitude_law(h, v, roll, pitch, ref_value, ref_rate, ref_accel, eps1, eps2, P, dt,
                  freeze):
    """fc.altitude.altitude_law (thesis eqs. 4-2, 4-3, 4-6, 4-10 corrected), both update
    variants. Returns (U1 N, new ε̂, new ε̂2)."""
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
    thrust = P[P_MASS] * (accel + P[P_G]) / tilt_cos
    if adapting:
        eps1 = _project(eps1, deps1, dt, P[P_EPS_MAX])
        eps2 = _project(eps2, deps2, dt, P[P_EPS_MAX])
    return thrust, eps1, eps2


@njit(cache=True, fastmath=False)
def _backstepping(S, P, pd, vd, roll, pitch, yaw, gp, gq, gr, lim, dt):
    """fc.controller.backstepping_step on the target S_TGT and the estimates in S.

    Returns (U1, τx, τy, τz, ε̂, ε̂2, ρ̂2, η̂2, μ̂2); S is not modified.
    """
    # vehicle.frames.body_rates_to_euler_rates (inverse of thesis eq. 3-5)
    sf = math.sin(roll)
    cf = math.cos(roll)
    ct = math.cos(pitch)
    if abs(ct) < 1e-6:
        ct = math.copysign(1e-6, ct)
    tt = math.sin(pitch) / ct
    droll = gp + (gq * sf + gr * cf) * tt
    dpitch = gq * cf - gr * sf
    dyaw = (gq * sf + gr * cf) / ct
    ix = P[P_IX]
    iy = P[P_IY]
    iz = P[P_IZ]
    thrust_frozen = (lim & (L_THRUST_HIGH | L_THRUST_LOW)) != 0
    tilt_frozen = (lim & L_ROLL_PITCH) != 0 or thrust_frozen
    T = S_TGT
    thrust, eps1, eps2 = _altitude_law(-pd, -vd, roll, pitch, S[T], S[T + 1], S[T + 2],
                                       S[S_EPS1], S[S_EPS2], P, dt, thrust_frozen)
    # roll: φ̈ = (θ̇ψ̇(Iy-Iz) + τx)/Ix + η·φ                                  (4-21)
    tau_x, eta = _angle_law(roll - S[T + 3], roll, droll, S[T + 4], S[T + 5], S[S_ETA],
                            P, P_ROLL, ix, dpitch * dyaw * (iy - iz), dt, tilt_frozen)
    # pitch: θ̈ = (φ̇ψ̇(Iz-Ix) + τy)/Iy + μ·θ                                 (4-26)
    tau_y, mu = _angle_law(pitch - S[T + 6], pitch, dpitch, S[T + 7], S[T + 8], S[S_MU],
                           P, P_PITCH, iy, droll * dyaw * (iz - ix), dt, tilt_frozen)
    # yaw: ψ̈ = (φ̇θ̇(Ix-Iy) + τz)/Iz + ρ·ψ                                   (4-20)
    tau_z, rho = _angle_law(_wrap_pi(yaw - S[T + 9]), yaw, dyaw, S[T + 10], S[T + 11], S[S_RHO],
                            P, P_YAW, iz, droll * dpitch * (ix - iy), dt,
                            (lim & L_YAW) != 0 or tilt_frozen)
    return thrust, tau_x, tau_y, tau_z, eps1, eps2, rho, eta, mu


# ----------------------------------------------------------------------------- position loop
@njit(cache=True, fastmath=False)
def _clamp_norm(x, y, limit):
    """fc.position._clamp_norm."""
    n = _py_hypot(x, y)
    if n > limit and limit > 0.0:
        s = limit / n
        return x * s, y * s, True
    return x, y, False


@njit(cache=True, fastmath=False)
def _horizontal_accel(S, P, pn, pe, vn, ve, has_pos, spn, spe, svn, sve, san, sae,
                      max_speed, dt, freeze):
    """fc.position.horizontal_accel: NED (a_n, a_e), m/s²; the integrator updated in S."""
    dist = 0.0
    if has_pos:
        en_p = spn - pn
        ee_p = spe - pe
        dist = _py_hypot(en_p, ee_p)
        # ArduPilot's sqrt controller: k·e near the target, sqrt(2·a·e) far away
        speed = _sqrt_controller(dist, P[P_POS_P], 0.5 * P[P_MAX_ACCEL])
        scale = speed / dist if dist > 1e-9 else P[P_POS_P]
        vcn = svn + scale * en_p
        vce = sve + scale * ee_p
    else:
        vcn = svn
        vce = sve
    holding = (not has_pos) or (dist < P[P_HOLD_R] and _py_hypot(vn, ve) < P[P_HOLD_V])
    vcn, vce, _ = _clamp_norm(vcn, vce, max_speed)
    en = vcn - vn
    ee = vce - ve
    in_ = S[S_VI_N]
    ie = S[S_VI_E]
    vel_p = P[P_VEL_P]
    an = san + vel_p * en + in_
    ae = sae + vel_p * ee + ie
    an, ae, limited = _clamp_norm(an, ae, P[P_MAX_ACCEL])
    if P[P_VEL_IMAX] <= 0.0:  # IMAX = 0 switches the integrator off (ArduCopter)
        in_ = 0.0
        ie = 0.0
    elif holding and not (freeze or limited):  # conditional integration
        vel_i = P[P_VEL_I]
        in_, ie, _ = _clamp_norm(in_ + vel_i * en * dt, ie + vel_i * ee * dt, P[P_VEL_IMAX])
    S[S_VI_N] = in_
    S[S_VI_E] = ie
    return an, ae


@njit(cache=True, fastmath=False)
def _tilt_from_accel(acc_n, acc_e, acc_d, yaw, g, max_tilt):
    """fc.position.tilt_from_accel: (roll, pitch) references, rad."""
    cy = math.cos(yaw)
    sy = math.sin(yaw)
    a_fwd = cy * acc_n + sy * acc_e
    a_right = -sy * acc_n + cy * acc_e
    up = _py_max(g - acc_d, 0.1 * g)  # never ask for thrust downwards
    a_fwd, a_right, _ = _clamp_norm(a_fwd, a_right, up * math.tan(max_tilt))
    pitch = math.atan2(-a_fwd, up)
    roll = math.atan2(a_right, _py_hypot(a_fwd, up))
    return roll, pitch


# ----------------------------------------------------------------------------- mixer
@njit(cache=True, fastmath=False)
def _achieved(P, w1, w2, w3, w4):
    """Mixer.speeds_to_forces + forces_to_control: B·(Kp·ω·|ω|) (thesis eq. 3-11)."""
    kp = P[P_KP]
    g1 = kp * w1 * abs(w1)
    g2 = kp * w2 * abs(w2)
    g3 = kp * w3 * abs(w3)
    g4 = kp * w4 * abs(w4)
    B = P_B
    return (P[B + 0] * g1 + P[B + 1] * g2 + P[B + 2] * g3 + P[B + 3] * g4,
            P[B + 4] * g1 + P[B + 5] * g2 + P[B + 6] * g3 + P[B + 7] * g4,
            P[B + 8] * g1 + P[B + 9] * g2 + P[B + 10] * g3 + P[B + 11] * g4,
            P[B + 12] * g1 + P[B + 13] * g2 + P[B + 14] * g3 + P[B + 15] * g4)


@njit(cache=True, fastmath=False)
def _c_interval(P, k, s, q, lows_c, lows_k, ups_c, ups_k):
    """Mixer._c_interval: collective thrusts c (N) for which some yaw scale m in [0, 1]
    is feasible, by Fourier-Motzkin elimination of m. Returns (c_min, c_max); empty if
    c_min > c_max. lows_*/ups_*: scratch arrays of 5 (const, coef) bounds on m."""
    n_low = 1
    n_up = 1
    lows_c[0] = 0.0                                     # m >= const + coef·c
    lows_k[0] = 0.0
    ups_c[0] = 1.0                                      # m <= const + coef·c
    ups_k[0] = 0.0
    c_min = -math.inf
    c_max = math.inf
    for i in range(4):
        a_i = P[P_L + i] - k * s[i]
        b_i = P[P_H + i] - k * s[i]
        qi = q[i]
        if qi > 0.0:
            lows_c[n_low] = a_i / qi
            lows_k[n_low] = -1.0 / qi
            ups_c[n_up] = b_i / qi
            ups_k[n_up] = -1.0 / qi
            n_low += 1
            n_up += 1
        elif qi < 0.0:
            lows_c[n_low] = b_i / qi
            lows_k[n_low] = -1.0 / qi
            ups_c[n_up] = a_i / qi
            ups_k[n_up] = -1.0 / qi
            n_low += 1
            n_up += 1
        else:
            c_min = _py_max(c_min, a_i)
            c_max = _py_min(c_max, b_i)
    for a in range(n_low):
        for b in range(n_up):
            coef = lows_k[a] - ups_k[b]                  # coef·c <= rhs
            rhs = ups_c[b] - lows_c[a]
            if coef > 0.0:
                c_max = _py_min(c_max, rhs / coef)
            elif coef < 0.0:
                c_min = _py_max(c_min, rhs / coef)
            elif rhs < 0.0:
                return math.inf, -math.inf
    return c_min, c_max


@njit(cache=True, fastmath=False)
def _mix_saturated(P, t, tx, ty, tz):
    """Mixer._mix_saturated (forced = NO_LIMITS): lexicographic desaturation, max
    roll/pitch scale k, then collective c nearest the demand, then max yaw scale m.
    Returns (ω1..ω4, limits_code)."""
    lo = P[P_F_MIN]
    hi = P[P_F_MAX]
    A = P_A
    s = np.empty(4)
    q = np.empty(4)
    for i in range(4):     # per-rotor parts divided by the rotor's thrust share c0_i = A[i][0]
        s[i] = (P[A + 4 * i + 1] * tx + P[A + 4 * i + 2] * ty) / P[A + 4 * i]
        q[i] = P[A + 4 * i + 3] * tz / P[A + 4 * i]
    q_max = abs(q[0])
    for i in range(1, 4):
        q_max = _py_max(q_max, abs(q[i]))
    if q_max <= 1e-12 * P[P_H]:
        for i in range(4):
            q[i] = 0.0     # negligible yaw (e.g. subnormal): realised by rounding
    lows_c = np.empty(5)
    lows_k = np.empty(5)
    ups_c = np.empty(5)
    ups_k = np.empty(5)
    # 1. roll/pitch scale k: 1 if some (c, m) fits, else the largest k that fits with m = 0
    k = 1.0
    c_lo, c_hi = _c_interval(P, 1.0, s, q, lows_c, lows_k, ups_c, ups_k)
    if c_lo > c_hi:
        for i in range(4):
            for j in range(4):
                ds = s[j] - s[i]
                if ds > 0.0:
                    k = _py_min(k, (P[P_H + j] - P[P_L + i]) / ds)
        k = _py_max(0.0, k * (1.0 - 1e-12))
        c_lo, c_hi = _c_interval(P, k, s, q, lows_c, lows_k, ups_c, ups_k)
        if not c_lo <= c_hi:
            c_lo = P[P_L] - k * s[0]
            c_hi = P[P_H] - k * s[0]
            for i in range(1, 4):
                c_lo = _py_max(c_lo, P[P_L + i] - k * s[i])
                c_hi = _py_min(c_hi, P[P_H + i] - k * s[i])
            if not c_lo <= c_hi:
                c_lo = c_hi = 0.5 * (c_lo + c_hi)
    # 2. collective: as demanded if some yaw scale allows it, else the nearest
    c = _py_min(c_hi, _py_max(c_lo, t))
    # 3. yaw scale m: the largest in [0, 1] with L_i <= c + k·s_i + m·q_i <= H_i
    m = 1.0
    m_low = 0.0
    for i in range(4):
        base = c + k * s[i]
        qi = q[i]
        if qi > 0.0:
            m = _py_min(m, (P[P_H + i] - base) / qi)
            m_low = _py_max(m_low, (P[P_L + i] - base) / qi)
        elif qi < 0.0:
            m = _py_min(m, (P[P_L + i] - base) / qi)
            m_low = _py_max(m_low, (P[P_H + i] - base) / qi)
    m = _py_min(1.0, _py_max(_py_max(m_low, m), 0.0))
    # 4. final clip (round-off only) and speeds ω = sqrt(F/Kp)
    kp = P[P_KP]
    w_lo = P[P_W_MIN]
    w_hi = P[P_W_MAX]
    w = np.empty(4)
    finite = True
    for i in range(4):
        fi = P[A + 4 * i] * (c + k * s[i] + m * q[i])
        w[i] = _py_min(w_hi, _py_max(w_lo, math.sqrt(_py_min(hi, _py_max(lo, fi)) / kp)))
        finite = finite and math.isfinite(w[i])
    if not finite:         # belt and braces
        return w_lo, w_lo, w_lo, w_lo, L_THRUST_HIGH | L_THRUST_LOW | L_ROLL_PITCH | L_YAW
    if c == t and k == 1.0 and m == 1.0:
        code = 0
    else:
        code = ((L_THRUST_HIGH if c < t else 0) | (L_THRUST_LOW if c > t else 0)
                | (L_ROLL_PITCH if k < 1.0 else 0) | (L_YAW if m < 1.0 else 0))
    return w[0], w[1], w[2], w[3], code


@njit(cache=True, fastmath=False)
def _mix(P, t, tx, ty, tz):
    """mixer.mix.Mixer.mix for finite input up to 1e100 on a saturating actuator.

    Returns (flag, ω1..ω4, achieved U1, τx, τy, τz, limits_code); flag 1.0: not
    handled here (non-finite, beyond 1e100 or ideal): the caller mixes in Python.
    """
    if (not (math.isfinite(t) and math.isfinite(tx) and math.isfinite(ty)
             and math.isfinite(tz)) or P[P_IDEAL] != 0.0
            or abs(t) > _BIG or abs(tx) > _BIG or abs(ty) > _BIG or abs(tz) > _BIG):
        return 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0
    A = P_A
    f1 = P[A + 0] * t + P[A + 1] * tx + P[A + 2] * ty + P[A + 3] * tz     # F = A·u
    f2 = P[A + 4] * t + P[A + 5] * tx + P[A + 6] * ty + P[A + 7] * tz
    f3 = P[A + 8] * t + P[A + 9] * tx + P[A + 10] * ty + P[A + 11] * tz
    f4 = P[A + 12] * t + P[A + 13] * tx + P[A + 14] * ty + P[A + 15] * tz
    lo = P[P_F_MIN]
    hi = P[P_F_MAX]
    if (lo <= f1 and f1 <= hi and lo <= f2 and f2 <= hi and lo <= f3 and f3 <= hi
            and lo <= f4 and f4 <= hi):
        # Mixer._mix_unsaturated: ω = sqrt(F/Kp), the clip is round-off only
        kp = P[P_KP]
        w_lo = P[P_W_MIN]
        w_hi = P[P_W_MAX]
        w1 = _py_min(w_hi, _py_max(w_lo, math.sqrt(f1 / kp)))
        w2 = _py_min(w_hi, _py_max(w_lo, math.sqrt(f2 / kp)))
        w3 = _py_min(w_hi, _py_max(w_lo, math.sqrt(f3 / kp)))
        w4 = _py_min(w_hi, _py_max(w_lo, math.sqrt(f4 / kp)))
        code = 0
    else:
        w1, w2, w3, w4, code = _mix_saturated(P, t, tx, ty, tz)
    at, ax, ay, az = _achieved(P, w1, w2, w3, w4)
    return 0.0, w1, w2, w3, w4, at, ax, ay, az, code


@njit(cache=True, fastmath=False)
def _finish(S, P, pd, vd, roll, pitch, yaw, gp, gq, gr, lim, dt, has_thrust, thrust_frac):
    """Laws on the shaped target, estimates stored, STABILIZE override, mixer."""
    thrust, tx, ty, tz, eps1, eps2, rho, eta, mu = _backstepping(S, P, pd, vd, roll, pitch, yaw,
                                                                 gp, gq, gr, lim, dt)
    if has_thrust:  # STABILIZE: throttle (fraction of the maximum thrust), tilt-boosted
        tilt = _py_max(math.cos(roll) * math.cos(pitch), 0.5)
        thrust = thrust_frac * P[P_MAX_THRUST] / tilt
    else:                   # altitude estimates are only kept when the law sets the thrust
        S[S_EPS1] = eps1
        S[S_EPS2] = eps2
    S[S_RHO] = rho
    S[S_ETA] = eta
    S[S_MU] = mu
    flag, w1, w2, w3, w4, at, ax, ay, az, code = _mix(P, thrust, tx, ty, tz)
    return flag, w1, w2, w3, w4, at, ax, ay, az, thrust, tx, ty, tz, code


# ----------------------------------------------------------------------------- entry points
@njit(cache=True, fastmath=False)
def init_state(S, pd, roll, pitch, yaw):
    """fc.controller.initial_memory: zero estimates and integrator, filters on the state."""
    for j in range(N_MEMORY):
        S[j] = 0.0
    S[S_ALT] = -pd
    S[S_ROLL] = roll
    S[S_PITCH] = pitch
    S[S_YAW] = yaw


@njit(cache=True, fastmath=False)
def fly_position(S, P, pn, pe, pd, vn, ve, vd, roll, pitch, yaw, gp, gq, gr,
                 has_pos, spn, spe, spd, svn, sve, svd, san, sae, sad, has_yaw, syaw,
                 max_speed, descent, lim):
    """fc.controller.position_control_step + Mixer.mix for one tick (S updated in place).

    Sample: NED position/velocity, Euler angles, FRD gyro (SI). Setpoint: has_pos with
    (spn, spe, spd) m, velocity and acceleration feed-forward, has_yaw with syaw rad
    (a ``None`` field is has_* = False; its values are ignored). max_speed, descent:
    the gains' horizontal speed and descent limits (m/s, the FlyPosition overrides).
    lim: limits_code of the previous tick's MixerLimits. Returns the 14-tuple of the
    module docstring.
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
    an, ae = _horizontal_accel(S, P, pn, pe, vn, ve, has_pos, spn, spe, svn, sve, san, sae,
                               max_speed, dt, lim != 0)
    yaw_sp = syaw if has_yaw else yaw
    if has_pos:
        alt_sp = -spd
    else:  # velocity-only: a target whose filter rate command (ωn/2)·(target - value) is -v_d
        alt_sp = S[S_ALT] - svd * 2.0 / P[P_ALT_WN]
    roll_r, pitch_r = _tilt_from_accel(an, ae, -S[S_ALT + 2], S[S_YAW], P[P_G], P[P_MAX_TILT])
    _shape(S, P, alt_sp, roll_r, pitch_r, yaw_sp, dt, P[P_CLIMB], descent)
    return _finish(S, P, pd, vd, roll, pitch, yaw, gp, gq, gr, lim, dt, False, 0.0)


@njit(cache=True, fastmath=False)
def fly_attitude(S, P, pn, pe, pd, vn, ve, vd, roll, pitch, yaw, gp, gq, gr,
                 d_roll, d_pitch, d_yaw, has_alt, alt_m, has_thrust, thrust_frac, lim):
    """FlightController._fly_attitude + Mixer.mix for one tick (S updated in place).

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
    _shape(S, P, alt, d_roll, d_pitch, d_yaw, dt, P[P_CLIMB], P[P_DESCENT])
    return _finish(S, P, pd, vd, roll, pitch, yaw, gp, gq, gr, lim, dt, has_thrust, thrust_frac)
