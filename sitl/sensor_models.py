"""The simulated vehicle's sensors, written once (``vehicle.jit``): IMU, barometer, GPS
and compass as ArduPilot's SITL makes them, with its ``SIM_*`` parameters
(``vehicle.world``), read from the true state after every plant step.

Models (the ArduPilot source each follows; docs/plant.md "Sensors"):

* IMU at every step (``AP_InertialSensor_SITL``): gyro = true rate + drift
  (SIM_DRIFT_SPEED/TIME: a triangle wave, the same on every axis) + SIM_GYR1_BIAS + a
  0.04 °/s floor noise + noise of amplitude SIM_GYR1_RND × throttle while the throttle is
  above SIM_INS_THR_MIN (else the floor again); accelerometer = specific force +
  SIM_ACC1_BIAS + 0.01 m/s² floor noise + SIM_ACC1_RND with the motors on (else 0.01).
* Barometer at ``BARO_HZ`` (``AP_Baro_SITL``): altitude + accumulated SIM_BARO_DRIFT
  + SIM_BARO_RND noise + SIM_BARO_GLITCH; SIM_BARO_DISABLE 1: no new readings.
* GPS at SIM_GPS1_HZ (``SIM_GPS``): position and velocity of the centre of mass, the
  altitude with SIM_GPS1_NOISE × sin(t_ms × 0.0005), the velocity with SIM_GPS1_VERR
  noise; lagged by SIM_GPS1_LAG_MS by interpolating the stored samples; then the glitch
  (SIM_GPS1_GLTCH_X/Y in degrees of latitude/longitude at SIM_OPOS_LAT, Z in m).
  SIM_GPS1_ENABLE 0: no fix, no satellites, no new readings. Reported accuracies: hAcc
  and vAcc SIM_GPS1_ACC, sAcc the horizontal SIM_GPS1_VERR. SIM_GPS1_JAM 1: jamming,
  ``_jam`` (``SIM_GPS::simulate_jamming``).
* Compass at ``MAG_HZ`` (``AP_Compass_SITL``): the earth field of ``vehicle.world``
  rotated into the body + SIM_MAG_RND (mGauss) noise.

Every noise is ArduPilot's ``rand_float()``: uniform in [-1, 1) times the amplitude
(``sitl.rng.uniform``), from the sensors' own generator, seeded with the plant's seed.
"""
from __future__ import annotations

import math

from vehicle.jit import jitable
from vehicle.sensor_layout import (BARO_HZ, GPS_FIX_3D, GPS_FIX_NO_FIX, GPS_FIX_NONE, MAG_HZ,
                                   N_SENSORS, S_ACC, S_BARO_ALT, S_BARO_T, S_GPS_FIX,
                                   S_GPS_HACC, S_GPS_POS, S_GPS_SACC, S_GPS_SATS, S_GPS_T,
                                   S_GPS_VACC, S_GPS_VEL, S_GYRO, S_MAG, S_MAG_T)
from vehicle.world import (EARTH_RADIUS_M, MAG_DECLINATION_DEG, MAG_INCLINATION_DEG,
                           MAG_INTENSITY_GAUSS, WP_ACC_BIAS, WP_ACC_RND, WP_BARO_DISABLE,
                           WP_BARO_DRIFT, WP_BARO_GLITCH, WP_BARO_RND, WP_DRIFT_SPEED,
                           WP_DRIFT_TIME, WP_GPS_ACC, WP_GPS_ENABLE, WP_GPS_GLTCH,
                           WP_GPS_HZ, WP_GPS_JAM,
                           WP_GPS_LAG_MS, WP_GPS_NOISE, WP_GPS_NUMSATS, WP_GPS_VERR,
                           WP_GYR_BIAS, WP_GYR_RND, WP_INS_THR_MIN, WP_MAG_RND, WP_OPOS_LAT)
from sitl.rng import seed_state, uniform

# numba: kernel constants (vehicle.jit hashes this file into the kernels' cache key)

DEG = math.pi / 180.0
GYRO_FLOOR_RAD_S = 0.04 * DEG      # ArduPilot: "minimum gyro noise is less than 1 bit"
ACCEL_FLOOR_M_S2 = 0.01            # ArduPilot: "around 0.01 m/s/s"
_I, _D = MAG_INCLINATION_DEG * DEG, MAG_DECLINATION_DEG * DEG
MAG_N = MAG_INTENSITY_GAUSS * math.cos(_I) * math.cos(_D)   # earth field, NED, gauss
MAG_E = MAG_INTENSITY_GAUSS * math.cos(_I) * math.sin(_D)
MAG_D = MAG_INTENSITY_GAUSS * math.sin(_I)

# the sensors' state in the plant's work array, from its W_SENS offset
SS_RNG = 0                          # the generator's state
SS_BARO_NEXT, SS_BARO_DRIFT = 1, 2  # next reading's time (s); drift accumulated (m)
SS_GPS_NEXT, SS_GPS_HEAD, SS_GPS_COUNT = 3, 4, 5   # next sample's time; the ring's newest, size
SS_MAG_NEXT = 6
SS_IMU = 7                          # 1.0 once the IMU has a reading from a step
SS_OUT = 8                          # the N_SENSORS outputs (vehicle.sensor_layout S_*)
SS_RING = SS_OUT + N_SENSORS        # GPS_RING samples of (t, pn, pe, pd, vn, ve, vd)
GPS_RING, RING_STRIDE = 8, 7        # 8 samples: 350 ms at 20 Hz > SIM_GPS1_LAG_MS's 250 ms
SS_JAM = SS_RING + GPS_RING * RING_STRIDE   # jamming (SIM_GPS::jamming): the last jammed
# sample's time, the jamming's start, the position held (N, E), then the last change of the
# satellites, vertical velocity, horizontal velocity, position and accuracies (s)
(JAM_LAST, JAM_START, JAM_N, JAM_E, JAM_SATS_T, JAM_VZ_T, JAM_VEL_T, JAM_POS_T,
 JAM_ACC_T) = range(9)
N_SENS_STATE = SS_JAM + 9
NEVER = -1.0e9                      # a "next time" that is always due
# how often each jammed quantity changes (SIM_GPS::simulate_jamming), Hz
JAM_VZ_HZ, JAM_VEL_HZ, JAM_POS_HZ, JAM_SATS_HZ, JAM_ACC_HZ = 0.5, 0.8, 1.1, 3.0, 3.0


def init_sensors(w, wo: int, seed: int) -> None:
    """No readings yet (times -1, no fix), every sample due at the next step, the
    generator seeded from ``seed`` (a stream of its own: not the wind's)."""
    for j in range(N_SENS_STATE):
        w[wo + j] = 0.0
    w[wo + SS_RNG] = seed_state(int(seed) ^ 0x5E115)
    w[wo + SS_BARO_NEXT] = w[wo + SS_GPS_NEXT] = w[wo + SS_MAG_NEXT] = NEVER
    w[wo + SS_JAM + JAM_LAST] = NEVER
    o = wo + SS_OUT
    w[o + S_BARO_T] = w[o + S_GPS_T] = w[o + S_MAG_T] = -1.0
    w[o + S_GPS_FIX] = GPS_FIX_NONE


@jitable
def gyro_drift(t_s, speed_deg_s_min, time_min):
    """ArduPilot's gyro drift (AP_InertialSensor_SITL::gyro_drift), rad/s: rises at
    SIM_DRIFT_SPEED per minute for SIM_DRIFT_TIME minutes, then falls back as long."""
    if speed_deg_s_min == 0.0 or time_min == 0.0:
        return 0.0
    period = time_min * 2.0
    m = t_s / 60.0
    minutes = m - period * math.floor(m / period)     # fmod for t_s >= 0
    if minutes < period / 2.0:
        return minutes * (speed_deg_s_min * DEG)
    return (period - minutes) * (speed_deg_s_min * DEG)


@jitable
def _due(w, k, t_s, period_s):
    """True if the reading whose next time is w[k] is due at t_s; schedules the next."""
    if t_s + 1e-9 < w[k]:
        return False
    nxt = w[k] + period_s
    w[k] = nxt if nxt > t_s + 1e-9 else t_s + period_s
    return True


@jitable
def _gps(w, wo, p, po, t_s, x, xo):
    """A GPS sample now: stored in the ring, the output lagged and glitched."""
    u = wo + SS_RNG
    head = (int(w[wo + SS_GPS_HEAD]) + 1) % GPS_RING
    r = wo + SS_RING + head * RING_STRIDE
    w[r] = t_s
    w[r + 1] = x[xo]
    w[r + 2] = x[xo + 1]
    w[r + 3] = x[xo + 2] - p[po + WP_GPS_NOISE] * math.sin(t_s * 1000.0 * 0.0005)
    for j in range(3):
        w[r + 4 + j] = x[xo + 3 + j] + p[po + WP_GPS_VERR + j] * uniform(w, u)
    w[wo + SS_GPS_HEAD] = float(head)
    count = min(int(w[wo + SS_GPS_COUNT]) + 1, GPS_RING)
    w[wo + SS_GPS_COUNT] = float(count)
    # interpolate at t - lag between the two stored samples around it (SIM_GPS's
    # interpolate_data); older than every sample kept: the oldest
    target = t_s - p[po + WP_GPS_LAG_MS] * 0.001
    o = wo + SS_OUT
    src, older, a = r, r, 0.0          # no lag: the sample just taken
    if target < t_s - 1e-9:
        newer = r
        src = -1
        for k in range(1, count):
            older = wo + SS_RING + ((head - k) % GPS_RING) * RING_STRIDE
            if w[older] <= target:
                span = w[newer] - w[older]
                a = (target - w[older]) / span if span > 0.0 else 1.0
                src = newer
                break
            newer = older
        if src < 0:                    # older than every sample kept: the oldest
            src, older, a = newer, newer, 0.0
    for j in range(1, RING_STRIDE):
        w[o + S_GPS_POS + j - 1] = w[older + j] + a * (w[src + j] - w[older + j])
    w[o + S_GPS_POS] += p[po + WP_GPS_GLTCH] * DEG * EARTH_RADIUS_M
    w[o + S_GPS_POS + 1] += (p[po + WP_GPS_GLTCH + 1] * DEG * EARTH_RADIUS_M
                             * math.cos(p[po + WP_OPOS_LAT] * DEG))
    w[o + S_GPS_POS + 2] -= p[po + WP_GPS_GLTCH + 2]
    w[o + S_GPS_T] = t_s
    w[o + S_GPS_SATS] = p[po + WP_GPS_NUMSATS]
    w[o + S_GPS_FIX] = GPS_FIX_3D
    w[o + S_GPS_HACC] = w[o + S_GPS_VACC] = p[po + WP_GPS_ACC]
    w[o + S_GPS_SACC] = math.hypot(p[po + WP_GPS_VERR], p[po + WP_GPS_VERR + 1])
    if p[po + WP_GPS_JAM] == 1.0:
        _jam(w, wo, p, po, t_s)


@jitable
def _random16(w, u):
    """A draw uniform in 0..65535 (ArduPilot's get_random16)."""
    return int((uniform(w, u) + 1.0) * 32768.0) & 0xFFFF


@jitable
def _changes(w, k, t_s, hz, u):
    """True if a jammed quantity whose last change was at w[k] changes now (ArduPilot:
    elapsed > 2·|rand_float()|/hz); records the change."""
    if t_s - w[k] > 2.0 * abs(uniform(w, u)) / hz:
        w[k] = t_s
        return True
    return False


@jitable
def _jam(w, wo, p, po, t_s):
    """ArduPilot's SIM_GPS::simulate_jamming on the reading just output: 1-6 s without a
    fix from the jamming's start, then the position held and moved by up to 200 m at a
    time, and single readings with 2-16 satellites and a lock or not, a velocity of up to
    400 m/s, accuracies up to 300 m and 50 m/s. A u-blox without a lock reports fix 0
    and 3 satellites (SIM_GPS_UBLOX), which AP_GPS reports as NO_FIX."""
    o, u, j = wo + SS_OUT, wo + SS_RNG, wo + SS_JAM
    if t_s - w[j + JAM_LAST] > 1.0:
        w[j + JAM_START] = t_s
        w[j + JAM_N] = w[o + S_GPS_POS]
        w[j + JAM_E] = w[o + S_GPS_POS + 1]
    w[j + JAM_LAST] = t_s
    lock = True
    if t_s - w[j + JAM_START] < (1000 + _random16(w, u) % 5000) * 0.001:
        lock = False
    else:
        if _changes(w, j + JAM_SATS_T, t_s, JAM_SATS_HZ, u):
            sats = 2 + _random16(w, u) % 15
            w[o + S_GPS_SATS] = float(sats)
            lock = sats >= 4 and _random16(w, u) % 2 != 0
        if _changes(w, j + JAM_VZ_T, t_s, JAM_VZ_HZ, u):
            w[o + S_GPS_VEL + 2] = uniform(w, u) * 400.0
        if _changes(w, j + JAM_VEL_T, t_s, JAM_VEL_HZ, u):
            w[o + S_GPS_VEL] = uniform(w, u) * 400.0
            w[o + S_GPS_VEL + 1] = uniform(w, u) * 400.0
        if _changes(w, j + JAM_POS_T, t_s, JAM_POS_HZ, u):
            w[j + JAM_N] += uniform(w, u) * 200.0
            w[j + JAM_E] += uniform(w, u) * 200.0 * math.cos(p[po + WP_OPOS_LAT] * DEG)
        if _changes(w, j + JAM_ACC_T, t_s, JAM_ACC_HZ, u):
            w[o + S_GPS_VACC] = abs(uniform(w, u)) * 300.0
            w[o + S_GPS_HACC] = abs(uniform(w, u)) * 300.0
            w[o + S_GPS_SACC] = abs(uniform(w, u)) * 50.0
    if not lock:
        w[o + S_GPS_SATS] = 3.0
        w[o + S_GPS_FIX] = GPS_FIX_NO_FIX
    w[o + S_GPS_POS] = w[j + JAM_N]
    w[o + S_GPS_POS + 1] = w[j + JAM_E]


@jitable
def sensor_step(w, wo, p, po, t_s, x, xo, f0, f1, f2, throttle):
    """Every sensor after a plant step ending at t_s: the IMU always, the others when due.

    w[wo:wo + N_SENS_STATE]: the sensors' state (SS_*), outputs at SS_OUT; p[po:]: the
    world's SIM_* block (vehicle.world WP_*); x[xo:xo + 17]: the true rigid-body state
    (position, velocity NED, quaternion body->NED, rates FRD); f0..f2: the true specific
    force, FRD, m/s²; throttle: the mean motor demand in [0, 1].
    """
    o = wo + SS_OUT
    u = wo + SS_RNG
    drift = gyro_drift(t_s, p[po + WP_DRIFT_SPEED], p[po + WP_DRIFT_TIME])
    on = throttle > p[po + WP_INS_THR_MIN]
    gn = p[po + WP_GYR_RND] * DEG * throttle if on else GYRO_FLOOR_RAD_S
    for j in range(3):
        g = x[xo + 10 + j] + drift + p[po + WP_GYR_BIAS + j]
        g += GYRO_FLOOR_RAD_S * uniform(w, u)
        w[o + S_GYRO + j] = g + gn * uniform(w, u)
    an = p[po + WP_ACC_RND] if on else ACCEL_FLOOR_M_S2
    f = (f0, f1, f2)
    for j in range(3):
        a = f[j] + p[po + WP_ACC_BIAS + j] + ACCEL_FLOOR_M_S2 * uniform(w, u)
        w[o + S_ACC + j] = a + an * uniform(w, u)
    w[wo + SS_IMU] = 1.0
    if _due(w, wo + SS_BARO_NEXT, t_s, 1.0 / BARO_HZ) and p[po + WP_BARO_DISABLE] == 0.0:
        w[wo + SS_BARO_DRIFT] += p[po + WP_BARO_DRIFT] / BARO_HZ
        w[o + S_BARO_ALT] = (-x[xo + 2] + w[wo + SS_BARO_DRIFT]
                             + p[po + WP_BARO_RND] * uniform(w, u) + p[po + WP_BARO_GLITCH])
        w[o + S_BARO_T] = t_s
    if _due(w, wo + SS_GPS_NEXT, t_s, 1.0 / p[po + WP_GPS_HZ]):
        if p[po + WP_GPS_ENABLE] != 0.0:
            _gps(w, wo, p, po, t_s, x, xo)
        else:
            w[o + S_GPS_SATS] = 0.0
            w[o + S_GPS_FIX] = GPS_FIX_NONE
            w[o + S_GPS_HACC] = w[o + S_GPS_VACC] = w[o + S_GPS_SACC] = 0.0
            w[wo + SS_GPS_COUNT] = 0.0        # the lag restarts with the fix
    if _due(w, wo + SS_MAG_NEXT, t_s, 1.0 / MAG_HZ):
        qw, qx, qy, qz = x[xo + 6], x[xo + 7], x[xo + 8], x[xo + 9]
        n, e, d = MAG_N, MAG_E, MAG_D        # R_nbᵀ·m_ned
        b0 = ((1.0 - 2.0 * (qy * qy + qz * qz)) * n + 2.0 * (qx * qy + qw * qz) * e
              + 2.0 * (qx * qz - qw * qy) * d)
        b1 = (2.0 * (qx * qy - qw * qz) * n + (1.0 - 2.0 * (qx * qx + qz * qz)) * e
              + 2.0 * (qy * qz + qw * qx) * d)
        b2 = (2.0 * (qx * qz + qw * qy) * n + 2.0 * (qy * qz - qw * qx) * e
              + (1.0 - 2.0 * (qx * qx + qy * qy)) * d)
        k = p[po + WP_MAG_RND] * 0.001
        w[o + S_MAG] = b0 + k * uniform(w, u)
        w[o + S_MAG + 1] = b1 + k * uniform(w, u)
        w[o + S_MAG + 2] = b2 + k * uniform(w, u)
        w[o + S_MAG_T] = t_s
