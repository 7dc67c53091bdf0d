"""Numba-compiled RK4 sub-steps of the rigid-body model (the ``"numba"`` plant backend).

A transcription of ``sitl.models.rigid_body.state_derivative``, ``normalize_quaternion``,
``sitl.integrator.rk4_step`` and ``sitl.plant.Plant``'s per-sub-step ground contact
into one compiled loop. Every expression keeps the Python path's operand order and
the kernel is compiled with ``fastmath=False`` (no reassociation, no FMA
contraction), so on the same machine it reproduces the Python path bit for bit
(``tests/sitl/test_sitl_jit.py`` checks it). The Python path stays the reference.

Parameters travel as one float64 array built once by ``pack_params`` (layout: the
``P_*`` indices below; the rotor table is ``P_ROT + 4·i + (0: kx, 1: ky, 2: kz, 3: kh)``).

Entry points (the only functions called from Python):

* ``plant_tick``: a whole ``Plant.step`` of the ``"numba"`` backend in place (command
  sanitising, sub-steps, ground, the battery of ``sitl.battery``, and the observation:
  the 35 values of a plant-link STATE datagram, written into the caller's buffer);
* ``batch_step``: ``BatchPlant(backend="numba").step``, a loop over the vehicles;
* ``plant_steps`` / ``rk4_steps``: the sub-step loop alone (the original kernel).

``fcsim.closed_loop_jit`` calls ``plant_tick`` from its own compiled loop on a numba
``Plant``'s ``_w``, ``_obs`` and ``_jit_params``: a change of ``plant_tick``'s signature
or of the W_*/O_*/P_* layouts must be made there too, and since numba's cache does not
follow that call into this file, its cached loop must then be recompiled (touch the file).

The sub-step loop ``_substeps`` and ``_sanitize`` are inlined into their callers
(``inline="always"``): every array passed to a compiled function costs a reference-count
round trip, about 10 % of a vehicle-step in ``batch_step``. Inlining ``_derivative``,
``_normalize`` and ``_ground_contact`` as well would save another ~10 % but doubles
the cold compile time (``docs/plant.md``, "Fast paths"); the cached load is the same.

Importing this module imports numba (``ImportError`` without it); the kernels are
compiled on first call, or loaded from numba's on-disk cache (``cache=True``). The
cache is invalidated per source file and does not follow calls into other files,
so every kernel and all its callees live in this file.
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
# plant_tick only: command limits, sub-steps, battery (sitl.battery), OCV table
P_LO, P_HI, P_IDEAL, P_SUBSTEPS = 34, 35, 36, 37
P_BAT, P_CELLS, P_CAP, P_SOC0, P_RES, P_EFF, P_AV, P_KD = 38, 39, 40, 41, 42, 43, 44, 45
P_OCV_S = 46                             # 12 state-of-charge points
P_OCV_V = 58                             # 12 cell voltages
N_OCV = 12
P_AKP = P_OCV_V + N_OCV                  # 4 per-rotor Kp factors (rotor_kp_scale)
P_BKD = P_AKP + 4                        # 4 per-rotor Kd factors (rotor_kd_scale, battery)
N_PARAMS = P_BKD + 4

# plant_tick's work array (one per Plant, float64)
W_X = 0                  # the 17 states
W_CMD = 17               # the 4 commands as applied (sanitised)
W_T = 21                 # plant clock, s
W_GROUND = 22            # on_ground (0.0 / 1.0)
W_USED, W_VOLT, W_AMP = 23, 24, 25   # battery: mAh used, V, A (the last reading)
W_ACC = 26               # true acceleration in NED (Plant.accel_ned_m_s2), 3
W_SCRATCH = 29           # k1, k2, k3, k4, trial state: 5 x 17
W_SIZE = W_SCRATCH + 5 * STATE_SIZE

# plant_tick's observation array: the 35 float64 of a STATE datagram (vehicle.plant_link):
# time, pos, vel, euler, rates, rotors (the true state), then the noise-free sensor
# sample: pos, vel, euler, gyro, accel (specific force, FRD), battery V, A, mAh
O_COUNT = 35

# plant_tick's status bits
ST_ON_GROUND = 1
ST_OVERFLOW = 2          # the battery's abs(w) ** 3 overflowed (Python: OverflowError)
ST_ZERO_DIV = 4          # the battery's current divided by zero (Python: ZeroDivisionError)


def pack_params(params: RigidBodyParams, ground: bool = True, ideal_actuator: bool = False,
                substeps: int = 1, battery=None) -> np.ndarray:
    """RigidBodyParams -> the kernel's float64 parameter array (built once per plant).

    ground: apply the plant's ground contact after every sub-step (``sitl.plant``).
    ideal_actuator, substeps, battery (a ``sitl.battery.BatteryParams`` or None): only
    ``plant_tick`` reads them (``Plant``'s options of the same names; the battery's Kd
    is the airframe's).
    """
    from sitl.battery import OCV_CELL_V, OCV_SOC
    (kp_m, g, kfx, kfy, kfz, r1, r2, r3, r4, ix, iy, iz, ixi, iyi, izi,
     kax, kay, kaz, inv_tau, a1, a2, a3, a4) = params._c
    a = params.airframe
    out = np.zeros(N_PARAMS, dtype=np.float64)
    out[:P_ROT] = (kp_m, g, kfx, kfy, kfz, ix, iy, iz, ixi, iyi, izi, kax, kay, kaz, inv_tau,
                   a.kp_n_s2_rad2, a.weight_n, 1.0 if ground else 0.0)
    for i, rc in enumerate((r1, r2, r3, r4)):
        out[P_ROT + 4 * i:P_ROT + 4 * i + 4] = rc
    out[P_LO], out[P_HI] = a.omega_min_rad_s, a.omega_max_rad_s
    out[P_IDEAL] = 1.0 if ideal_actuator else 0.0
    out[P_SUBSTEPS] = substeps
    if battery is not None:
        b = battery.validate()
        out[P_BAT:P_KD + 1] = (1.0, b.cells, b.capacity_mah, b.initial_soc, b.resistance_ohm,
                               b.motor_efficiency, b.avionics_a, float(a.kd_nm_s2_rad2))
    out[P_OCV_S:P_OCV_S + N_OCV] = OCV_SOC
    out[P_OCV_V:P_OCV_V + N_OCV] = OCV_CELL_V
    out[P_AKP:P_AKP + 4] = (a1, a2, a3, a4)
    out[P_BKD:P_BKD + 4] = a.rotor_kd_scale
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
    k = -kp_m * (p[P_AKP] * f1 + p[P_AKP + 1] * f2 + p[P_AKP + 2] * f3 + p[P_AKP + 3] * f4)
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
    thrust = p[P_KP] * (0.0 + p[P_AKP] * (w1 * abs(w1)) + p[P_AKP + 1] * (w2 * abs(w2))
                        + p[P_AKP + 2] * (w3 * abs(w3)) + p[P_AKP + 3] * (w4 * abs(w4)))
    lift = thrust * (1.0 - 2.0 * (x[7] * x[7] + x[8] * x[8]))
    if x[5] > 0.0 or lift <= p[P_WEIGHT]:
        _put_on_ground(x)
        return True
    x[2] = 0.0
    return False


@njit(cache=True, fastmath=False, inline="always")
def _substeps(xs, c, k1, k2, k3, k4, tmp, dt, substeps, p, ground):
    """The sub-step loop in place on xs (float64[17]) with the scratch rows k1..k4, tmp;
    returns on_ground after the last sub-step (meaningful only with ground)."""
    n = STATE_SIZE
    h = dt / substeps
    h2 = 0.5 * h
    h6 = h / 6.0
    lagged = p[P_INV_TAU] != 0.0
    on_ground = False
    for _ in range(substeps):
        if not lagged:  # no lag: the rotor speed is the command
            for j in range(4):
                xs[13 + j] = c[j]
        _derivative(xs, c, p, k1)
        for j in range(n):
            tmp[j] = xs[j] + h2 * k1[j]
        _derivative(tmp, c, p, k2)
        for j in range(n):
            tmp[j] = xs[j] + h2 * k2[j]
        _derivative(tmp, c, p, k3)
        for j in range(n):
            tmp[j] = xs[j] + h * k3[j]
        _derivative(tmp, c, p, k4)
        for j in range(n):
            xs[j] = xs[j] + h6 * (k1[j] + 2.0 * (k2[j] + k3[j]) + k4[j])
        _normalize(xs)
        if ground:
            on_ground = _ground_contact(xs, p)
    return on_ground


@njit(cache=True, fastmath=False)
def _advance(x, omega_cmd, dt, substeps, p, ground):
    """Shared loop: returns (x_new, on_ground). on_ground is meaningful only with ground."""
    n = STATE_SIZE
    xs = x.copy()
    on_ground = _substeps(xs, omega_cmd, np.empty(n), np.empty(n), np.empty(n), np.empty(n),
                          np.empty(n), dt, substeps, p, ground)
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


# ---------------------------------------------------------------- Plant.step, compiled
@njit(cache=True, fastmath=False)
def _atan2(y, x):
    """CPython's math.atan2: a NaN argument gives the canonical NaN, else libm's atan2."""
    if x != x or y != y:
        return math.nan
    return math.atan2(y, x)


@njit(cache=True, fastmath=False, inline="always")
def _sanitize(c, lo, hi, ideal):
    """Plant._sanitize of one command: non-finite -> lo; else min(max(c, lo), hi) unless ideal."""
    if not math.isfinite(c):
        return lo
    if ideal:
        return c
    m = lo if lo > c else c          # max(c, lo): the first unless lo > c
    return hi if hi < m else m       # min(m, hi): the first unless hi < m


@njit(cache=True, fastmath=False)
def _ocv_cell(soc, p):
    """sitl.battery.ocv_cell_v."""
    if not soc > 0.0:
        return p[P_OCV_V]
    if soc >= 1.0:
        return p[P_OCV_V + N_OCV - 1]
    i = 1
    while not p[P_OCV_S + i] > soc:  # bisect_right
        i += 1
    s0, s1 = p[P_OCV_S + i - 1], p[P_OCV_S + i]
    v0, v1 = p[P_OCV_V + i - 1], p[P_OCV_V + i]
    return v0 + (v1 - v0) * (soc - s0) / (s1 - s0)


@njit(cache=True, fastmath=False)
def _cube(w):
    """abs(w) ** 3 as CPython computes it (libm pow); -1.0 where CPython raises OverflowError."""
    a = abs(w)
    r = math.pow(a, 3.0)
    if math.isinf(r) and math.isfinite(a):
        return -1.0
    return r


@njit(cache=True, fastmath=False)
def _battery(w, p, dt):
    """sitl.battery.Battery.step at the rotor speeds w[13:17]; returns 0 or an error bit
    (nothing is committed then, as the Python path raises before it changes anything)."""
    a1 = _cube(w[13])
    a2 = _cube(w[14])
    a3 = _cube(w[15])
    a4 = _cube(w[16])
    if a1 < 0.0 or a2 < 0.0 or a3 < 0.0 or a4 < 0.0:
        return ST_OVERFLOW
    power = (p[P_BKD] * a1 + p[P_BKD + 1] * a2 + p[P_BKD + 2] * a3 + p[P_BKD + 3] * a4) \
        * p[P_KD] / p[P_EFF]
    r, av, cells, cap, soc0 = p[P_RES], p[P_AV], p[P_CELLS], p[P_CAP], p[P_SOC0]
    e = cells * _ocv_cell(soc0 - w[W_USED] / cap, p) - av * r
    disc = e * e - 4.0 * r * power
    if disc < 0.0:
        den = 2.0 * r
        num = e
    else:
        den = e + math.sqrt(disc)
        num = 2.0 * power
    if den == 0.0:
        return ST_ZERO_DIV
    current = num / den + av
    used = w[W_USED] + current * dt / 3.6
    w[W_USED] = used
    w[W_VOLT] = cells * _ocv_cell(soc0 - used / cap, p) - current * r
    w[W_AMP] = current
    return 0


@njit(cache=True, fastmath=False)
def _observe(w, obs, p):
    """The STATE datagram's 35 values (true state, noise-free sensor sample, battery) and
    Plant.accel_ned_m_s2 (into w[W_ACC:])."""
    x = w[W_X:W_X + STATE_SIZE]
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    # vehicle.frames.quat_to_euler
    roll = _atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
    s = 2.0 * (qw * qy - qz * qx)
    s = s if s < 1.0 else 1.0        # min(1.0, s)
    s = s if s > -1.0 else -1.0      # max(-1.0, s)
    pitch = math.asin(s)
    yaw = _atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    # Plant.accel_ned_m_s2
    if w[W_GROUND] != 0.0:
        a0 = a1 = a2 = 0.0
    else:
        k = w[W_SCRATCH:W_SCRATCH + STATE_SIZE]
        _derivative(x, w[W_CMD:W_CMD + 4], p, k)
        a0, a1, a2 = k[3], k[4], k[5]
    w[W_ACC] = a0
    w[W_ACC + 1] = a1
    w[W_ACC + 2] = a2
    # sitl.sensors.specific_force_b: R_nb^T (a - g e_z), R_nb = vehicle.frames.rotation_nb
    cf, sf = math.cos(roll), math.sin(roll)
    ct, st = math.cos(pitch), math.sin(pitch)
    cp, sp = math.cos(yaw), math.sin(yaw)
    s2 = a2 - p[P_G]
    f0 = (ct * cp) * a0 + (ct * sp) * a1 + (-st) * s2
    f1 = (sf * st * cp - cf * sp) * a0 + (sf * st * sp + cf * cp) * a1 + (sf * ct) * s2
    f2 = (cf * st * cp + sf * sp) * a0 + (cf * st * sp - sf * cp) * a1 + (cf * ct) * s2
    obs[0] = w[W_T]
    for j in range(3):
        obs[1 + j] = x[j]            # position
        obs[4 + j] = x[3 + j]        # velocity
        obs[10 + j] = x[10 + j]      # body rates
        obs[17 + j] = x[j]
        obs[20 + j] = x[3 + j]
        obs[26 + j] = x[10 + j]
    for j in range(4):
        obs[13 + j] = x[13 + j]      # rotors
    obs[7] = obs[23] = roll
    obs[8] = obs[24] = pitch
    obs[9] = obs[25] = yaw
    obs[29] = f0
    obs[30] = f1
    obs[31] = f2
    if p[P_BAT] != 0.0:
        obs[32] = w[W_VOLT]
        obs[33] = w[W_AMP]
        obs[34] = w[W_USED]
    else:
        obs[32] = obs[33] = obs[34] = math.nan


@njit(cache=True, fastmath=False)
def plant_tick(w, obs, p, dt, c1, c2, c3, c4):
    """One ``Plant.step`` of the rigid body in place: commands, sub-steps, ground, battery,
    observation. Returns the status bits (ST_*).

    w: the work array (W_* layout: state, command, clock, ground flag, battery, scratch);
    obs: float64[35], receives the observation (``_observe``); p: ``pack_params(...,
    ideal_actuator, substeps, battery)``; dt: s, >= 0 (checked by the caller), or < 0 to
    only recompute the observation (after a reset); c1..c4: raw commands, rad/s.
    On an error bit the state and clock have advanced and the battery has not (as
    the Python path, which raises in the battery update).
    """
    status = 0
    if dt >= 0.0:
        lo, hi, ideal = p[P_LO], p[P_HI], p[P_IDEAL] != 0.0
        w[W_CMD] = _sanitize(c1, lo, hi, ideal)
        w[W_CMD + 1] = _sanitize(c2, lo, hi, ideal)
        w[W_CMD + 2] = _sanitize(c3, lo, hi, ideal)
        w[W_CMD + 3] = _sanitize(c4, lo, hi, ideal)
        if dt > 0.0:
            _advance_inplace(w, dt, int(p[P_SUBSTEPS]), p)
            w[W_T] = w[W_T] + dt
        if p[P_BAT] != 0.0:
            status = _battery(w, p, dt)
    _observe(w, obs, p)
    if w[W_GROUND] != 0.0:
        status |= ST_ON_GROUND
    return status


@njit(cache=True, fastmath=False)
def _advance_inplace(w, dt, substeps, p):
    """_advance on w's state with w's scratch rows (no allocation); sets w[W_GROUND]."""
    n = STATE_SIZE
    b = W_SCRATCH
    g = _substeps(w[W_X:W_X + n], w[W_CMD:W_CMD + 4], w[b:b + n], w[b + n:b + 2 * n],
                  w[b + 2 * n:b + 3 * n], w[b + 3 * n:b + 4 * n], w[b + 4 * n:b + 5 * n],
                  dt, substeps, p, p[P_GROUND] != 0.0)
    if p[P_GROUND] != 0.0:
        w[W_GROUND] = 1.0 if g else 0.0


# ------------------------------------------------------------ BatchPlant.step, compiled
BATCH_WORK_ROWS = 6  # batch_step's scratch: k1, k2, k3, k4, trial state, command (4 entries)


@njit(cache=True, fastmath=False)
def batch_step(x, cmd, omega, on_ground, t, work, p, dt, substeps):
    """Step every vehicle in place by dt (s, >= 0) under its command; returns nothing.

    x: float64 (N, 17), the states (vehicle-major, C-contiguous); cmd: float64 (N, 4),
    receives the commands as applied; omega: float64 (N, 4), the raw commands, rad/s;
    on_ground: bool (N,); t: float64 (N,), the clocks; work: ``new_work()``; p:
    ``pack_params(...)`` (ground contact on); substeps: RK4 sub-steps per step.
    dt == 0 only records the commands.
    """
    n = x.shape[0]
    lo, hi = p[P_LO], p[P_HI]
    k1, k2, k3, k4, tmp, c = work[0], work[1], work[2], work[3], work[4], work[5]
    for i in range(n):
        for j in range(4):
            v = _sanitize(omega[i, j], lo, hi, False)
            cmd[i, j] = v
            c[j] = v
        if dt > 0.0:
            on_ground[i] = _substeps(x[i], c, k1, k2, k3, k4, tmp, dt, substeps, p, True)
            t[i] = t[i] + dt
