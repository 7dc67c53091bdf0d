"""The estimator's parameters: ArduCopter's names, units and defaults (AP_NavEKF3's
copter defaults, AP_AHRS, AP_GPS, ArduCopter's EKF failsafe), listed in the flight
controller's table (``fc.params``) and packed for the kernel (``pack``)."""
from __future__ import annotations

import math

from vehicle.param_spec import I8, I16, ParamSpec
from vehicle.world import MAG_DECLINATION_DEG, MAG_INCLINATION_DEG, MAG_INTENSITY_GAUSS

from fc.estimation.layout import (N_Q, Q_ABIAS_NSE, Q_ACC_NSE, Q_ALT, Q_DECL, Q_G,
                                  Q_GBIAS_NSE, Q_GPS_DELAY, Q_GYRO_NSE, Q_HGT_GATE,
                                  Q_HGT_RETRY_S, Q_MAG_GATE, Q_POS_GATE, Q_POSNE, Q_PREDICT_DT,
                                  Q_NOAID, Q_RETRY_S, Q_VEL_GATE, Q_VELD, Q_VELNE, Q_YAW,
                                  Q_CHECK_SCALE, Q_GPS_CHECK)

AHRS_EKF3, AHRS_SITL = 3, 10        # AHRS_EKF_TYPE: ArduPilot's EKF3, SITL's ideal AHRS
EKF_SPECS = (
    ParamSpec("AHRS_EKF_TYPE", AHRS_EKF3, 3, 10, "-",
              "state estimate the laws fly on: 3 the onboard EKF (EKF3-like) on the "
              "sensors, 10 the simulator's truth (ArduPilot's SITL AHRS; the thesis "
              "reproduction); read at start", I8),
    ParamSpec("EK3_GYRO_P_NSE", 0.015, 0.0001, 0.1, "rad/s", "rate gyro noise"),
    ParamSpec("EK3_ACC_P_NSE", 0.35, 0.01, 1.0, "m/s/s", "accelerometer noise"),
    ParamSpec("EK3_GBIAS_P_NSE", 0.001, 0.00001, 0.001, "rad/s/s", "rate gyro bias stability"),
    ParamSpec("EK3_ABIAS_P_NSE", 0.02, 0.00001, 0.02, "m/s/s/s", "accelerometer bias stability"),
    ParamSpec("EK3_POSNE_M_NSE", 0.5, 0.1, 10.0, "m", "GPS horizontal position noise"),
    ParamSpec("EK3_VELNE_M_NSE", 0.3, 0.05, 5.0, "m/s", "GPS horizontal velocity noise"),
    ParamSpec("EK3_VELD_M_NSE", 0.5, 0.05, 5.0, "m/s", "GPS vertical velocity noise"),
    ParamSpec("EK3_ALT_M_NSE", 2.0, 0.1, 100.0, "m", "altitude measurement noise"),
    ParamSpec("EK3_MAG_M_NSE", 0.05, 0.01, 0.5, "Gauss", "magnetometer measurement noise"),
    ParamSpec("EK3_NOAID_M_NSE", 10.0, 0.5, 50.0, "m",
              "position uncertainty held while the GPS is lost (constant position mode)"),
    ParamSpec("EK3_POS_I_GATE", 500, 100, 1000, "-",
              "GPS position innovation gate, standard deviations x 100", I16),
    ParamSpec("EK3_VEL_I_GATE", 500, 100, 1000, "-",
              "GPS velocity innovation gate, standard deviations x 100", I16),
    ParamSpec("EK3_HGT_I_GATE", 500, 100, 1000, "-",
              "height innovation gate, standard deviations x 100", I16),
    ParamSpec("EK3_MAG_I_GATE", 300, 100, 1000, "-",
              "magnetometer innovation gate, standard deviations x 100", I16),
    ParamSpec("EK3_GPS_CHECK", 31, 0, 255, "-",
              "GPS quality checks before the GPS is used (bitmask: 1 satellites >= 6, 2 HDOP "
              "<= 2.5, 4 speed accuracy <= 1 m/s, 8 position accuracy <= 5 m horizontal and "
              "7.5 m vertical, 16 compass consistent; 32, 64, 128 ArduPilot's on-ground "
              "drift and speed checks, not made here)", I16),
    ParamSpec("EK3_CHECK_SCALE", 100, 50, 200, "%",
              "scale of the GPS quality checks' thresholds", I16),
    ParamSpec("GPS1_DELAY_MS", 0, 0, 250, "ms",
              "GPS delay (0: the receiver's own, 120 ms for a u-blox M8)", I16),
    ParamSpec("EK3_DRAG_MCOEF", 0.15, 0.0, 1.0, "1/s",
              "momentum drag coefficient for the wind estimate (ArduPilot's default 0: no "
              "estimate; fc-sim's: its default airframe's rotor drag at hover)"),
    ParamSpec("FS_EKF_ACTION", 1, 0, 3, "-",
              "EKF failsafe: 0 report only, 1 LAND, 2 ALT_HOLD, 3 LAND even in STABILIZE", I8),
    ParamSpec("FS_EKF_THRESH", 0.8, 0.0, 1.0, "-",
              "EKF failsafe variance threshold (0: off)"),
)
UBLOX_M8_LAG_S = 0.12               # AP_GPS_UBLOX::get_lag for the 7 and 8 series
PREDICT_DT_S = 0.01                 # the covariance's rate (EKF3's EKF_TARGET_DT: 12 ms)
GPS_RETRY_S = 10.0                  # EKF3's gpsRetryTimeNoTAS_ms
HGT_RETRY_S = 5.0                   # EKF3's hgtRetryTimeMode0_ms
# the compass noise as a heading noise: EK3_MAG_M_NSE over the horizontal field
MAG_HORIZONTAL_GAUSS = MAG_INTENSITY_GAUSS * math.cos(math.radians(MAG_INCLINATION_DEG))


def pack(get, gravity_m_s2: float) -> list:
    """The kernel's Q_* parameters from a parameter getter (``ParamStore.get``)."""
    q = [0.0] * N_Q
    q[Q_GYRO_NSE] = get("EK3_GYRO_P_NSE")
    q[Q_ACC_NSE] = get("EK3_ACC_P_NSE")
    q[Q_GBIAS_NSE] = get("EK3_GBIAS_P_NSE")
    q[Q_ABIAS_NSE] = get("EK3_ABIAS_P_NSE")
    q[Q_POSNE] = get("EK3_POSNE_M_NSE")
    q[Q_VELNE] = get("EK3_VELNE_M_NSE")
    q[Q_VELD] = get("EK3_VELD_M_NSE")
    q[Q_ALT] = get("EK3_ALT_M_NSE")
    q[Q_YAW] = get("EK3_MAG_M_NSE") / MAG_HORIZONTAL_GAUSS
    q[Q_POS_GATE] = get("EK3_POS_I_GATE") / 100.0
    q[Q_VEL_GATE] = get("EK3_VEL_I_GATE") / 100.0
    q[Q_HGT_GATE] = get("EK3_HGT_I_GATE") / 100.0
    q[Q_MAG_GATE] = get("EK3_MAG_I_GATE") / 100.0
    delay_ms = get("GPS1_DELAY_MS")
    q[Q_GPS_DELAY] = delay_ms / 1000.0 if delay_ms > 0 else UBLOX_M8_LAG_S
    q[Q_G] = gravity_m_s2
    q[Q_DECL] = math.radians(MAG_DECLINATION_DEG)   # COMPASS_AUTODEC: the table's
    q[Q_PREDICT_DT] = PREDICT_DT_S
    q[Q_RETRY_S] = GPS_RETRY_S
    q[Q_HGT_RETRY_S] = HGT_RETRY_S
    q[Q_NOAID] = get("EK3_NOAID_M_NSE")
    q[Q_CHECK_SCALE] = get("EK3_CHECK_SCALE") / 100.0
    q[Q_GPS_CHECK] = float(get("EK3_GPS_CHECK"))
    return q
