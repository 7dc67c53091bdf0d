"""The estimator's kernel, written once (``vehicle.jit``): an error-state extended Kalman
filter of the kind ArduPilot's EKF3 runs, on the raw sensors of ``vehicle.sensor_layout``.

Equations and tuning: docs/estimator.md. In short:

* nominal state: attitude quaternion q (body -> NED), velocity v and position p (NED,
  from the origin), gyro bias b_g, accelerometer bias b_a; propagated at every IMU
  sample (strapdown: q <- q ⊗ exp((ω - b_g)·dt), v <- v + (R(f - b_a) + g e_z)·dt,
  p <- p + v·dt + ½a·dt²);
* error state δx = (δθ, δv, δp, δb_g, δb_a), δθ in NED (R = (I + [δθ]×)·R̂); its covariance
  P is predicted at Q_PREDICT_DT (ArduPilot's 12 ms EKF rate; here 10 ms) with
  δθ' = -R̂ δb_g, δv' = -[R̂ f]× δθ - R̂ δb_a, δp' = δv, and the process noise of EK3's
  *_P_NSE parameters (ArduPilot's discrete form: (dt·σ)² for the angle and velocity
  increments, (dt²·σ)² for the biases);
* measurements, each as scalar updates with ArduPilot's innovation consistency test
  (ratio = ν² / (gate² · S), gate in standard deviations, EK3_*_I_GATE / 100; a reading
  whose ratio exceeds 1 is not fused): GPS horizontal position and 3D velocity, taken
  against the nominal state of GPS1_DELAY_MS earlier (a history ring; the correction is
  applied to the current state and to the history), barometric height, and the compass
  as a tilt-compensated heading (declination from ``vehicle.world``);
* without a barometer reading for BARO_TIMEOUT_S the GPS height is fused instead (EKF3
  falls back to it likewise);
* after Q_RETRY_S of rejected GPS position (velocity), ArduPilot's gpsRetryTime, the
  state is reset to the GPS; height after Q_HGT_RETRY_S; before the first GPS fix the
  horizontal position is held by a constant-position pseudo-measurement (EKF3's
  "constant position mode", 0.5 m), and again after AID_LOST_S without an accepted GPS
  position (then with EK3_NOAID_M_NSE, 10 m: dead reckoning, bounded).

The measurement updates are in ``fc.estimation.fusion``. Every function works on the flat
float64 work array ``e`` (layout ``fc.estimation.layout``,
E_*) and the packed parameters ``q`` (Q_*); both backends run this source.
"""
from __future__ import annotations

import math

from vehicle.frames import euler_to_quat, quat_to_euler
from vehicle.jit import jitable
from vehicle.sensor_layout import (GPS_FIX_3D, S_ACC, S_BARO_ALT, S_BARO_T, S_GPS_FIX,
                                   S_GPS_T, S_GYRO, S_MAG, S_MAG_T)

from fc.estimation.fusion import (M_SCR, fuse_baro, fuse_gps, fuse_mag, fuse_scalar,
                                  mag_heading, rot, set_quat)
from fc.estimation.layout import (E_ACC_DT, E_ACC_F, E_ALIGN_T, E_ALIGNED, E_BA, E_BARO_T,
                                  E_BG, E_COV, E_FAKE_E, E_FAKE_N, E_FAKE_T, E_GPS_FAIL_T,
                                  E_GPS_PASS_T, E_GPS_T, E_HAVE_POS, E_HGT_OK_T, E_HGT_REJ_T,
                                  E_HIST, E_HIST_HEAD,
                                  E_MAG_OK_T, E_MAG_T, E_OUT, E_P, E_POS_OK_T, E_POS_REJ_T,
                                  E_Q, E_SCR, E_SIZE, E_T, E_V, E_VEL_OK_T, E_VEL_REJ_T,
                                  HIST_N, HIST_STRIDE, NX, Q_ABIAS_NSE, Q_ACC_NSE, Q_DECL,
                                  Q_G, Q_GBIAS_NSE, Q_GYRO_NSE, Q_NOAID, Q_PREDICT_DT, X_ATT,
                                  X_BA, X_BG, X_POS, X_VEL)

FAKE_POS_DT_S = 0.2        # EKF3 fuses its constant position at 5 Hz (fuseFakePosition)
FAKE_POS_NSE_M = 0.5       # before any GPS; after losing it EK3_NOAID_M_NSE
NEVER_S = -1.0e9
AID_LOST_S = 1.0           # no GPS position accepted this long: not aiding
INIT_ATT_VAR = 0.1 ** 2    # rad², roll/pitch after the accelerometer's levelling
INIT_YAW_VAR = 0.3 ** 2
INIT_VEL_VAR = 1.0
INIT_POS_VAR = 10.0 ** 2
INIT_HGT_VAR = 1.0
INIT_GBIAS_VAR = (0.5 * math.pi / 180.0) ** 2      # EKF3: 0.5 deg/s
INIT_ABIAS_VAR = 0.2 ** 2


def new_work() -> list:
    """A fresh work array (a list; ``np.array`` of it for the compiled path): no reading
    seen yet, nothing initialised."""
    e = [0.0] * E_SIZE
    e[E_Q] = 1.0
    for k in (E_T, E_GPS_T, E_BARO_T, E_MAG_T, E_POS_OK_T, E_VEL_OK_T, E_HGT_OK_T,
              E_MAG_OK_T, E_POS_REJ_T, E_VEL_REJ_T, E_HGT_REJ_T, E_ALIGN_T):
        e[k] = -1.0
    # no failed GPS check yet: the first reading that passes makes the GPS good (EKF3
    # counts its start as a failure and waits 10 s of passes: docs/estimator.md)
    e[E_GPS_FAIL_T] = e[E_GPS_PASS_T] = NEVER_S
    return e


@jitable
def align(e, q, s, t):
    """Initialise: roll and pitch from the accelerometer (at rest it reads -g, body),
    yaw from the compass if it has a reading (else 0), height from the barometer, the
    covariance diagonal; the horizontal position waits for the GPS."""
    ax, ay, az = s[S_ACC], s[S_ACC + 1], s[S_ACC + 2]
    roll = math.atan2(-ay, -az)
    pitch = math.atan2(ax, math.sqrt(ay * ay + az * az))
    yaw = 0.0
    if s[S_MAG_T] >= 0.0:
        yaw = mag_heading(roll, pitch, s[S_MAG], s[S_MAG + 1], s[S_MAG + 2], q[Q_DECL])
    qw, qx, qy, qz = euler_to_quat(roll, pitch, yaw)
    set_quat(e, qw, qx, qy, qz)
    for j in range(3):
        e[E_V + j] = 0.0
        e[E_P + j] = 0.0
        e[E_BG + j] = 0.0
        e[E_BA + j] = 0.0
    if s[S_BARO_T] >= 0.0:
        e[E_P + 2] = -s[S_BARO_ALT]
        e[E_BARO_T] = s[S_BARO_T]
    for i in range(NX * NX):
        e[E_COV + i] = 0.0
    diag = (INIT_ATT_VAR, INIT_ATT_VAR, INIT_YAW_VAR, INIT_VEL_VAR, INIT_VEL_VAR, INIT_VEL_VAR,
            INIT_POS_VAR, INIT_POS_VAR, INIT_HGT_VAR, INIT_GBIAS_VAR, INIT_GBIAS_VAR,
            INIT_GBIAS_VAR, INIT_ABIAS_VAR, INIT_ABIAS_VAR, INIT_ABIAS_VAR)
    for i in range(NX):
        e[E_COV + i * NX + i] = diag[i]
    e[E_ALIGNED] = 1.0
    e[E_ALIGN_T] = t
    e[E_FAKE_T] = t
    e[E_MAG_T] = s[S_MAG_T]
    e[E_ACC_DT] = 0.0
    for j in range(3):
        e[E_ACC_F + j] = 0.0
    e[E_HIST_HEAD] = 0.0
    for k in range(HIST_N):
        e[E_HIST + k * HIST_STRIDE] = -1.0


@jitable
def strapdown(e, q, dt, g0, g1, g2, a0, a1, a2):
    """Propagate the nominal state over dt with one IMU sample (rad/s, m/s², FRD)."""
    wx, wy, wz = g0 - e[E_BG], g1 - e[E_BG + 1], g2 - e[E_BG + 2]
    fx, fy, fz = a0 - e[E_BA], a1 - e[E_BA + 1], a2 - e[E_BA + 2]
    r = rot(e)
    an = r[0] * fx + r[1] * fy + r[2] * fz
    ae = r[3] * fx + r[4] * fy + r[5] * fz
    ad = r[6] * fx + r[7] * fy + r[8] * fz + q[Q_G]
    for j in range(3):
        e[E_P + j] += e[E_V + j] * dt
    e[E_P] += 0.5 * an * dt * dt
    e[E_P + 1] += 0.5 * ae * dt * dt
    e[E_P + 2] += 0.5 * ad * dt * dt
    e[E_V] += an * dt
    e[E_V + 1] += ae * dt
    e[E_V + 2] += ad * dt
    hx, hy, hz = 0.5 * wx * dt, 0.5 * wy * dt, 0.5 * wz * dt   # q ⊗ (1, ω·dt/2)
    w, x, y, z = e[E_Q], e[E_Q + 1], e[E_Q + 2], e[E_Q + 3]
    set_quat(e, w - x * hx - y * hy - z * hz, x + w * hx + y * hz - z * hy,
              y + w * hy + z * hx - x * hz, z + w * hz + x * hy - y * hx)
    e[E_ACC_DT] += dt
    e[E_ACC_F] += fx * dt
    e[E_ACC_F + 1] += fy * dt
    e[E_ACC_F + 2] += fz * dt


@jitable
def predict_covariance(e, q):
    """P <- F·P·Fᵀ + Q over the accumulated interval T, F = I + A·T (A sparse: written
    into the scratch, M = A·P computed over its non-zeros), then the history sample."""
    T = e[E_ACC_DT]
    fx, fy, fz = e[E_ACC_F] / T, e[E_ACC_F + 1] / T, e[E_ACC_F + 2] / T
    r = rot(e)
    fn = r[0] * fx + r[1] * fy + r[2] * fz
    fe = r[3] * fx + r[4] * fy + r[5] * fz
    fd = r[6] * fx + r[7] * fy + r[8] * fz
    A = E_SCR
    for i in range(NX * NX):
        e[A + i] = 0.0
    for i in range(3):
        for j in range(3):
            e[A + (X_ATT + i) * NX + X_BG + j] = -r[3 * i + j]
            e[A + (X_VEL + i) * NX + X_BA + j] = -r[3 * i + j]
        e[A + (X_POS + i) * NX + X_VEL + i] = 1.0
    # -[f_n]×
    e[A + (X_VEL + 0) * NX + X_ATT + 1] = fd
    e[A + (X_VEL + 0) * NX + X_ATT + 2] = -fe
    e[A + (X_VEL + 1) * NX + X_ATT + 0] = -fd
    e[A + (X_VEL + 1) * NX + X_ATT + 2] = fn
    e[A + (X_VEL + 2) * NX + X_ATT + 0] = fe
    e[A + (X_VEL + 2) * NX + X_ATT + 1] = -fn
    M, P = M_SCR, E_COV
    for i in range(NX * NX):
        e[M + i] = 0.0
    for i in range(NX):
        for k in range(NX):
            a = e[A + i * NX + k]
            if a != 0.0:
                for j in range(NX):
                    e[M + i * NX + j] += a * e[P + k * NX + j]
    # P + T·(M + Mᵀ) + T²·A·Mᵀ
    for i in range(NX):
        for j in range(NX):
            e[P + i * NX + j] += T * (e[M + i * NX + j] + e[M + j * NX + i])
    T2 = T * T
    for i in range(NX):
        for k in range(NX):
            a = e[A + i * NX + k]
            if a != 0.0:
                for j in range(NX):
                    e[P + i * NX + j] += T2 * a * e[M + j * NX + k]
    qa = (T * q[Q_GYRO_NSE]) ** 2
    qv = (T * q[Q_ACC_NSE]) ** 2
    # EKF3 puts (T²·σ)² on its delta-angle and delta-velocity bias states (rad, m/s per
    # step); on the rate biases here (rad/s, m/s²: those states / T) that is (T·σ)²
    qg = (T * q[Q_GBIAS_NSE]) ** 2
    qb = (T * q[Q_ABIAS_NSE]) ** 2
    for j in range(3):
        e[P + (X_ATT + j) * (NX + 1)] += qa
        e[P + (X_VEL + j) * (NX + 1)] += qv
        e[P + (X_BG + j) * (NX + 1)] += qg
        e[P + (X_BA + j) * (NX + 1)] += qb
    for i in range(NX):                 # keep P symmetric
        for j in range(i + 1, NX):
            m = 0.5 * (e[P + i * NX + j] + e[P + j * NX + i])
            e[P + i * NX + j] = m
            e[P + j * NX + i] = m
    e[E_ACC_DT] = 0.0
    for j in range(3):
        e[E_ACC_F + j] = 0.0
    head = (int(e[E_HIST_HEAD]) + 1) % HIST_N
    h = E_HIST + head * HIST_STRIDE
    e[h] = e[E_T]
    for j in range(3):
        e[h + 1 + j] = e[E_P + j]
        e[h + 4 + j] = e[E_V + j]
    e[E_HIST_HEAD] = float(head)


@jitable
def ekf_tick(e, q, s, t):
    """One tick of the estimator on the readings s (vehicle.sensor_layout, float64[N_SENSORS])
    at sample time t: align once, then strapdown with the IMU, the covariance at its
    rate, and every new reading fused. A repeated or out-of-order time only refreshes
    nothing; a gap over 0.1 s restarts the clock without integrating across it. Writes
    the outputs (Euler angles, bias-corrected gyro and accelerometer, position, velocity)
    at E_OUT, and returns them (a tuple of 15: the edge's one read). s: an array or a
    tuple of the readings."""
    if e[E_ALIGNED] == 0.0:             # align on the first compass reading (or after 1 s)
        if e[E_ALIGN_T] < 0.0:
            e[E_ALIGN_T] = t
        if s[S_MAG_T] >= 0.0 or t - e[E_ALIGN_T] >= 1.0:
            align(e, q, s, t)
        e[E_T] = t
    else:
        dt = t - e[E_T]
        if dt > 0.0:
            e[E_T] = t
            if dt <= 0.1:
                strapdown(e, q, dt, s[S_GYRO], s[S_GYRO + 1], s[S_GYRO + 2], s[S_ACC],
                          s[S_ACC + 1], s[S_ACC + 2])
                if e[E_ACC_DT] >= q[Q_PREDICT_DT] - 1.0e-9:
                    predict_covariance(e, q)
            if s[S_BARO_T] > e[E_BARO_T]:
                e[E_BARO_T] = s[S_BARO_T]
                fuse_baro(e, q, s, t)
            if s[S_MAG_T] > e[E_MAG_T]:
                e[E_MAG_T] = s[S_MAG_T]
                fuse_mag(e, q, s, t)
            if s[S_GPS_T] > e[E_GPS_T]:
                e[E_GPS_T] = s[S_GPS_T]
                if s[S_GPS_FIX] >= GPS_FIX_3D:
                    fuse_gps(e, q, s, t)
            aiding = e[E_HAVE_POS] != 0.0 and t - e[E_POS_OK_T] <= AID_LOST_S
            if aiding:
                e[E_FAKE_N], e[E_FAKE_E] = e[E_P], e[E_P + 1]   # where to hold if it stops
            elif t >= e[E_FAKE_T]:           # constant position mode (EKF3's AID_NONE)
                e[E_FAKE_T] = t + FAKE_POS_DT_S
                nse = FAKE_POS_NSE_M if e[E_HAVE_POS] == 0.0 else q[Q_NOAID]
                fuse_scalar(e, X_POS, 1.0, e[E_FAKE_N] - e[E_P], nse * nse)
                fuse_scalar(e, X_POS + 1, 1.0, e[E_FAKE_E] - e[E_P + 1], nse * nse)
    roll, pitch, yaw = quat_to_euler(e[E_Q], e[E_Q + 1], e[E_Q + 2], e[E_Q + 3])
    e[E_OUT] = roll
    e[E_OUT + 1] = pitch
    e[E_OUT + 2] = yaw
    for j in range(3):
        e[E_OUT + 3 + j] = s[S_GYRO + j] - e[E_BG + j]
        e[E_OUT + 6 + j] = s[S_ACC + j] - e[E_BA + j]
        e[E_OUT + 9 + j] = e[E_P + j]
        e[E_OUT + 12 + j] = e[E_V + j]
    o = E_OUT
    return (e[o], e[o + 1], e[o + 2], e[o + 3], e[o + 4], e[o + 5], e[o + 6], e[o + 7],
            e[o + 8], e[o + 9], e[o + 10], e[o + 11], e[o + 12], e[o + 13], e[o + 14])
