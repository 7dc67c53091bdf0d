"""The estimator's measurement updates, written once (``vehicle.jit``): the scalar update
with its injection into the nominal state, and the GPS, barometer (or GPS height) and
compass fusions with ArduPilot's innovation consistency test. The equations:
docs/estimator.md, "Measurements"; the filter's tick: ``fc.estimation.ekf``."""
from __future__ import annotations

import math

from vehicle.frames import quat_to_euler, wrap_pi
from vehicle.jit import jitable
from vehicle.sensor_layout import (S_BARO_ALT, S_GPS_HACC, S_GPS_POS, S_GPS_SACC, S_GPS_SATS,
                                   S_GPS_T, S_GPS_VACC, S_GPS_VEL, S_MAG)

from fc.estimation.layout import (E_BA, E_BARO_T, E_BG, E_COV, E_GPS_FAIL_T, E_GPS_GOOD,
                                  E_GPS_N, E_GPS_PASS_T, E_HAVE_POS, E_HGT_OK_T, E_HGT_REJ_T,
                                  E_HIST, E_HIST_HEAD, E_MAG_OK_T, E_P, E_POS_OK_T,
                                  E_POS_REJ_T, E_Q, E_R_HGT, E_R_MAG, E_R_POS, E_R_VEL,
                                  E_RESETS, E_SCR, E_V, E_VEL_OK_T, E_VEL_REJ_T, HIST_N,
                                  HIST_STRIDE, NX, Q_ALT, Q_CHECK_SCALE, Q_DECL, Q_GPS_CHECK,
                                  Q_GPS_DELAY, Q_HGT_GATE, Q_HGT_RETRY_S, Q_MAG_GATE,
                                  Q_POS_GATE, Q_POSNE, Q_RETRY_S, Q_VEL_GATE, Q_VELD, Q_VELNE,
                                  Q_YAW, X_ATT, X_BA, X_BG, X_POS, X_VEL)

BARO_TIMEOUT_S = 1.0       # no barometer reading this long: the GPS height instead
GPS_HGT_NSE_SCALE = 1.5    # the GPS height's noise: this x EK3_POSNE_M_NSE
GPS_GOOD_AFTER_S = 10.0    # EKF3: 10 s without a failed GPS check to be good,
GPS_BAD_AFTER_S = 5.0      # 5 s without a passed one to be bad
MAX_SACC_M_S, MAX_HACC_M = 50.0, 100.0   # EKF3's limits on the reported accuracies
M_SCR = E_SCR + NX * NX    # M = A·P; A at E_SCR; P·Hᵀ at M_SCR + NX·NX
PH_SCR = M_SCR + NX * NX


@jitable
def rot(e):
    """R_nb of the nominal quaternion: its nine entries, row-major."""
    w, x, y, z = e[E_Q], e[E_Q + 1], e[E_Q + 2], e[E_Q + 3]
    return (1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y),
            2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x),
            2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y))


@jitable
def set_quat(e, w, x, y, z):
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if w < 0.0:
        n = -n
    e[E_Q] = w / n
    e[E_Q + 1] = x / n
    e[E_Q + 2] = y / n
    e[E_Q + 3] = z / n


@jitable
def mag_heading(roll, pitch, mx, my, mz, decl):
    """The compass's heading (rad, true) for a body field (any unit) at this tilt."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    hx = mx * cp + my * sr * sp + mz * cr * sp
    hy = my * cr - mz * sr
    return wrap_pi(math.atan2(-hy, hx) + decl)


@jitable
def innovation_variance(e, idx, coef, n, r_var):
    """S = H·P·Hᵀ + R for H with n non-zeros coef[k] at state index idx[k]; P·Hᵀ into the
    scratch at PH_SCR."""
    P = E_COV
    for i in range(NX):
        acc = 0.0
        for k in range(n):
            acc += e[P + i * NX + idx[k]] * coef[k]
        e[PH_SCR + i] = acc
    s = r_var
    for k in range(n):
        s += coef[k] * e[PH_SCR + idx[k]]
    return s


@jitable
def correct(e, s_var, innov, shift_history):
    """The update with the P·Hᵀ in the scratch and S: K = P·Hᵀ/S, P <- P - K·(P·Hᵀ)ᵀ, the
    correction K·ν injected into the nominal state (and, shift_history, into the history
    the delayed GPS is compared with, so no correction is counted twice)."""
    P = E_COV
    for i in range(NX):
        ki = e[PH_SCR + i] / s_var
        for j in range(NX):
            e[P + i * NX + j] -= ki * e[PH_SCR + j]
    k = 1.0 / s_var * innov
    dth0, dth1, dth2 = e[PH_SCR] * k, e[PH_SCR + 1] * k, e[PH_SCR + 2] * k
    w, x, y, z = e[E_Q], e[E_Q + 1], e[E_Q + 2], e[E_Q + 3]   # (1, δθ/2) ⊗ q
    h0, h1, h2 = 0.5 * dth0, 0.5 * dth1, 0.5 * dth2
    set_quat(e, w - h0 * x - h1 * y - h2 * z, x + h0 * w + h1 * z - h2 * y,
              y + h1 * w + h2 * x - h0 * z, z + h2 * w + h0 * y - h1 * x)
    for j in range(3):
        dv = e[PH_SCR + X_VEL + j] * k
        dp = e[PH_SCR + X_POS + j] * k
        e[E_V + j] += dv
        e[E_P + j] += dp
        e[E_BG + j] += e[PH_SCR + X_BG + j] * k
        e[E_BA + j] += e[PH_SCR + X_BA + j] * k
        if shift_history:
            for m in range(HIST_N):
                h = E_HIST + m * HIST_STRIDE
                e[h + 1 + j] += dp
                e[h + 4 + j] += dv


@jitable
def fuse_scalar(e, index, coef, innov, r_var):
    """One scalar measurement on a single state (H = coef at index), no gate."""
    s = innovation_variance(e, (index, 0, 0), (coef, 0.0, 0.0), 1, r_var)
    correct(e, s, innov, True)


@jitable
def history_at(e, t):
    """Index in e of the history sample nearest to time t (the newest if none is older)."""
    head = int(e[E_HIST_HEAD])
    best = E_HIST + head * HIST_STRIDE
    best_d = 1.0e9
    for m in range(HIST_N):
        h = E_HIST + ((head - m) % HIST_N) * HIST_STRIDE
        if e[h] < 0.0:
            break
        d = abs(e[h] - t)
        if d < best_d:
            best_d = d
            best = h
        if e[h] < t:
            break
    return best


@jitable
def reset_block(e, x0, n, var):
    """Forget the covariance of states x0..x0+n-1: their rows and columns zeroed, var on
    the diagonal (a reset to a sensor)."""
    P = E_COV
    for i in range(x0, x0 + n):
        for j in range(NX):
            e[P + i * NX + j] = 0.0
            e[P + j * NX + i] = 0.0
        e[P + i * NX + i] = var


@jitable
def rejected_for(e, k, t):
    """A reading rejected by its gate at t: how long (s) its kind has been rejected, from
    the first rejection (kept in e[k]; -1 when the last was accepted)."""
    if e[k] < 0.0:
        e[k] = t
    return t - e[k]


@jitable
def accepted(e, k_ok, k_rej, t):
    """A reading of the kind whose acceptance time is e[k_ok] (rejection start e[k_rej])
    passed its gate at t."""
    e[k_ok] = t
    e[k_rej] = -1.0


@jitable
def gps_quality(e, q, s, t):
    """EKF3's GPS quality checks (calcGpsGoodToAlign) on a 3D-fix reading: EK3_GPS_CHECK's
    satellites (>= 6), speed accuracy (<= 1 m/s), position accuracy (<= 5 m horizontal,
    7.5 m vertical) and compass consistency (test ratio <= 1), thresholds scaled by
    EK3_CHECK_SCALE and by 1.3 while the GPS is good; good after GPS_GOOD_AFTER_S without a
    failed reading, bad after GPS_BAD_AFTER_S without a passed one (HDOP: the simulated
    receiver's is always 1.21)."""
    good = e[E_GPS_GOOD] != 0.0
    scale = q[Q_CHECK_SCALE] * (1.3 if good else 1.0)
    mask = int(q[Q_GPS_CHECK])
    fail = ((mask & 1) != 0 and s[S_GPS_SATS] < 6.0) or (
        (mask & 4) != 0 and s[S_GPS_SACC] > 1.0 * scale) or (
        (mask & 8) != 0 and (s[S_GPS_HACC] > 5.0 * scale or s[S_GPS_VACC] > 7.5 * scale)) or (
        (mask & 16) != 0 and e[E_R_MAG] > 1.0)
    if fail:
        e[E_GPS_FAIL_T] = t
    else:
        e[E_GPS_PASS_T] = t
    if not good and t - e[E_GPS_FAIL_T] > GPS_GOOD_AFTER_S:
        e[E_GPS_GOOD] = 1.0
    elif good and t - e[E_GPS_PASS_T] > GPS_BAD_AFTER_S:
        e[E_GPS_GOOD] = 0.0


@jitable
def reported_variance(nominal_var, acc, lo, hi, scaler):
    """EKF3's measurement variance when the receiver reports an accuracy acc (> 0): acc
    held within [lo, hi], squared; else the nominal; times the satellites' noise scale²."""
    if acc > 0.0:
        return (min(max(acc, lo), hi) * scaler) ** 2
    return nominal_var * scaler * scaler


@jitable
def reset_to_gps_pos(e, s, h, var):
    """The horizontal position reset to the GPS reading (its offset from the history sample
    h carried over to now), its covariance to var; the history forgotten (it held the old
    position)."""
    for j in range(2):
        e[E_P + j] = s[S_GPS_POS + j] + (e[E_P + j] - e[h + 1 + j])
    reset_block(e, X_POS, 2, var)
    for m in range(HIST_N):
        e[E_HIST + m * HIST_STRIDE] = -1.0


@jitable
def reset_to_gps_vel(e, s, h, var):
    """The velocity reset to the GPS reading (as ``reset_to_gps_pos``; the history's times
    are kept)."""
    for j in range(3):
        e[E_V + j] = s[S_GPS_VEL + j] + (e[E_V + j] - e[h + 4 + j])
    reset_block(e, X_VEL, 3, var)


@jitable
def fuse_gps(e, q, s, t):
    """GPS horizontal position and 3D velocity, against the state GPS1_DELAY_MS ago;
    only a GPS that passes the quality checks starts the position or resets it."""
    gps_quality(e, q, s, t)
    good = e[E_GPS_GOOD] != 0.0
    h = history_at(e, s[S_GPS_T] - q[Q_GPS_DELAY])
    if e[E_HAVE_POS] == 0.0:             # the first fix: the horizontal state from it
        if not good:
            return
        reset_to_gps_pos(e, s, h, q[Q_POSNE] ** 2)
        reset_to_gps_vel(e, s, h, q[Q_VELNE] ** 2)
        e[E_HAVE_POS] = 1.0
        e[E_POS_OK_T] = e[E_VEL_OK_T] = t
        e[E_GPS_N] += 1.0
        return
    # EKF3's gpsNoiseScaler: 1 with 6 satellites or more, 1.4 with 5, 2 with fewer
    sats = s[S_GPS_SATS]
    scaler = 1.0 if sats >= 6.0 else (1.4 if sats >= 5.0 else 2.0)
    # velocity: one test over the three axes, as EKF3 (velTestRatio), on the nominal
    # noise (a reported accuracy does not widen the gate); fused with the reported one
    r_ne, r_d = q[Q_VELNE] ** 2, q[Q_VELD] ** 2
    P = E_COV
    nu0 = s[S_GPS_VEL] - e[h + 4]
    nu1 = s[S_GPS_VEL + 1] - e[h + 5]
    nu2 = s[S_GPS_VEL + 2] - e[h + 6]
    s0 = e[P + (X_VEL) * (NX + 1)] + r_ne
    s1 = e[P + (X_VEL + 1) * (NX + 1)] + r_ne
    s2 = e[P + (X_VEL + 2) * (NX + 1)] + r_d
    g = q[Q_VEL_GATE]
    ratio = (nu0 * nu0 + nu1 * nu1 + nu2 * nu2) / (g * g * (s0 + s1 + s2))
    e[E_R_VEL] = ratio
    if ratio <= 1.0:
        sacc = s[S_GPS_SACC]
        rf_ne = reported_variance(r_ne, sacc, q[Q_VELNE], MAX_SACC_M_S, scaler)
        rf_d = reported_variance(r_d, sacc, q[Q_VELD], MAX_SACC_M_S, scaler)
        for j in range(3):
            nu = s[S_GPS_VEL + j] - e[h + 4 + j]
            fuse_scalar(e, X_VEL + j, 1.0, nu, rf_d if j == 2 else rf_ne)
        accepted(e, E_VEL_OK_T, E_VEL_REJ_T, t)
    elif rejected_for(e, E_VEL_REJ_T, t) > q[Q_RETRY_S] and good:
        reset_to_gps_vel(e, s, h, r_ne)
        accepted(e, E_VEL_OK_T, E_VEL_REJ_T, t)
        e[E_RESETS] += 1.0
    # horizontal position (posTestRatio), on the reported accuracy
    r_p = reported_variance(q[Q_POSNE] ** 2, s[S_GPS_HACC], q[Q_POSNE], MAX_HACC_M, 1.0)
    nu0 = s[S_GPS_POS] - e[h + 1]
    nu1 = s[S_GPS_POS + 1] - e[h + 2]
    s0 = e[P + X_POS * (NX + 1)] + r_p
    s1 = e[P + (X_POS + 1) * (NX + 1)] + r_p
    g = q[Q_POS_GATE]
    ratio = (nu0 * nu0 + nu1 * nu1) / (g * g * (s0 + s1))
    e[E_R_POS] = ratio
    if ratio <= 1.0:
        rf_p = r_p * scaler * scaler
        fuse_scalar(e, X_POS, 1.0, nu0, rf_p)
        fuse_scalar(e, X_POS + 1, 1.0, s[S_GPS_POS + 1] - e[h + 2], rf_p)
        accepted(e, E_POS_OK_T, E_POS_REJ_T, t)
    elif rejected_for(e, E_POS_REJ_T, t) > q[Q_RETRY_S] and good:
        # EKF3: reset to the GPS after the retry time, if the GPS passes its checks
        reset_to_gps_pos(e, s, h, r_p)
        accepted(e, E_POS_OK_T, E_POS_REJ_T, t)
        e[E_RESETS] += 1.0
    e[E_GPS_N] += 1.0
    if t - e[E_BARO_T] > BARO_TIMEOUT_S:      # no barometer: the GPS height (EKF3's fallback)
        lo = GPS_HGT_NSE_SCALE * q[Q_POSNE]
        r_h = reported_variance(lo * lo, s[S_GPS_VACC], lo, MAX_HACC_M, 1.0)
        nu = -s[S_GPS_POS + 2] + e[h + 3]
        sv = e[P + (X_POS + 2) * (NX + 1)] + r_h
        g = q[Q_HGT_GATE]
        ratio = nu * nu / (g * g * sv)
        e[E_R_HGT] = ratio
        if ratio <= 1.0:
            fuse_scalar(e, X_POS + 2, -1.0, nu, r_h)
            e[E_HGT_OK_T] = t


@jitable
def fuse_baro(e, q, s, t):
    """Barometric height: h = -p_d."""
    r = q[Q_ALT] ** 2
    nu = s[S_BARO_ALT] + e[E_P + 2]
    sv = e[E_COV + X_POS * (NX + 1) + 2 * (NX + 1)] + r
    g = q[Q_HGT_GATE]
    ratio = nu * nu / (g * g * sv)
    e[E_R_HGT] = ratio
    if ratio <= 1.0:
        fuse_scalar(e, X_POS + 2, -1.0, nu, r)
        accepted(e, E_HGT_OK_T, E_HGT_REJ_T, t)
    elif rejected_for(e, E_HGT_REJ_T, t) > q[Q_HGT_RETRY_S]:
        e[E_P + 2] = -s[S_BARO_ALT]
        reset_block(e, X_POS + 2, 1, r)
        accepted(e, E_HGT_OK_T, E_HGT_REJ_T, t)
        e[E_RESETS] += 1.0


@jitable
def fuse_mag(e, q, s, t):
    """The compass as a heading: ν = ψ_mag - ψ̂, H = ∂ψ/∂δθ = (-R20·R00, -R20·R10,
    R00² + R10²) / (R00² + R10²)."""
    roll, pitch, yaw = quat_to_euler(e[E_Q], e[E_Q + 1], e[E_Q + 2], e[E_Q + 3])
    psi = mag_heading(roll, pitch, s[S_MAG], s[S_MAG + 1], s[S_MAG + 2], q[Q_DECL])
    nu = wrap_pi(psi - yaw)
    r = rot(e)
    d = r[0] * r[0] + r[3] * r[3]
    if d < 1.0e-6:
        return
    c0, c1 = -r[6] * r[0] / d, -r[6] * r[3] / d
    r_var = q[Q_YAW] ** 2
    sv = innovation_variance(e, (X_ATT, X_ATT + 1, X_ATT + 2), (c0, c1, 1.0), 3, r_var)
    g = q[Q_MAG_GATE]
    ratio = nu * nu / (g * g * sv)
    e[E_R_MAG] = ratio
    if ratio <= 1.0:
        correct(e, sv, nu, False)
        e[E_MAG_OK_T] = t
