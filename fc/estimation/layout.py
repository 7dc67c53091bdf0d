"""Layouts of the estimator's arrays (``fc.estimation.ekf``): its work array (E_*) and its
packed parameters (Q_*). Shared by the kernel and ``fc.estimation.estimator``."""
from __future__ import annotations

# numba: kernel constants (vehicle.jit hashes this file into the kernels' cache key)

NX = 15                          # error state: dθ (NED), dv, dp, d gyro bias, d accel bias
X_ATT, X_VEL, X_POS, X_BG, X_BA = 0, 3, 6, 9, 12

# the work array: nominal state, covariance, accumulators, bookkeeping, history, scratch
E_Q, E_V, E_P, E_BG, E_BA = 0, 4, 7, 10, 13         # quaternion body->NED (w, x, y, z), ...
E_COV = 16                                           # P, NX x NX row-major
E_ACC_DT = E_COV + NX * NX                           # IMU time accumulated since the last
E_ACC_F = E_ACC_DT + 1                               # covariance prediction; mean specific
E_T = E_ACC_F + 3                                    # force (bias-corrected) x dt, body
E_ALIGNED = E_T + 1          # 1.0 once the attitude has been initialised
E_HAVE_POS = E_T + 2         # 1.0 once the horizontal position came from the GPS
E_GPS_T, E_BARO_T, E_MAG_T = E_T + 3, E_T + 4, E_T + 5   # the readings last used (their time)
E_POS_OK_T, E_VEL_OK_T, E_HGT_OK_T, E_MAG_OK_T = E_T + 6, E_T + 7, E_T + 8, E_T + 9
E_POS_REJ_T, E_VEL_REJ_T, E_HGT_REJ_T = E_T + 10, E_T + 11, E_T + 12  # rejected since (-1)
E_R_VEL, E_R_POS, E_R_HGT, E_R_MAG = E_T + 13, E_T + 14, E_T + 15, E_T + 16  # test ratios
E_ALIGN_T = E_T + 17         # time of the alignment
E_FAKE_T = E_T + 18          # next constant-position fusion (no GPS yet)
E_GPS_N = E_T + 19           # GPS readings fused
E_RESETS = E_T + 20          # position/velocity/height resets to the sensors
E_FAKE_N, E_FAKE_E = E_T + 21, E_T + 22   # the position held while not aiding
E_GPS_GOOD = E_T + 23        # 1.0: the GPS passes EKF3's quality checks (gpsGoodToAlign)
E_GPS_FAIL_T, E_GPS_PASS_T = E_T + 24, E_T + 25   # the last reading that failed / passed
E_OUT = E_T + 26             # roll, pitch, yaw, gyro - bias (3), accel - bias (3), p (3), v (3)
N_OUT = 15
E_HIST_HEAD = E_OUT + N_OUT
E_HIST = E_HIST_HEAD + 1     # HIST_N x (t, pn, pe, pd, vn, ve, vd) at the prediction rate
HIST_N, HIST_STRIDE = 48, 7  # 48 at 100 Hz: 0.48 s, more than any GPS delay
E_SCR = E_HIST + HIST_N * HIST_STRIDE               # scratch: A, M (NX x NX each), PH (NX)
E_SIZE = E_SCR + 2 * NX * NX + NX

# the packed parameters (EK3_* and GPS1_DELAY_MS, from fc.estimation.estimator)
(Q_GYRO_NSE, Q_ACC_NSE, Q_GBIAS_NSE, Q_ABIAS_NSE, Q_POSNE, Q_VELNE, Q_VELD, Q_ALT, Q_YAW,
 Q_POS_GATE, Q_VEL_GATE, Q_HGT_GATE, Q_MAG_GATE, Q_GPS_DELAY, Q_G, Q_DECL, Q_PREDICT_DT,
 Q_RETRY_S, Q_HGT_RETRY_S, Q_NOAID, Q_CHECK_SCALE, Q_GPS_CHECK) = range(22)
N_Q = 22
