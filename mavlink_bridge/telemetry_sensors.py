"""Pure encoders of the sensors, the truth and the estimator (as ArduCopter fills them):
RAW_IMU, SCALED_IMU, SCALED_PRESSURE and GPS_RAW_INT from the raw readings the flight
controller received (``SensorSample.sensors``, ``vehicle.sensor_layout``), SIMSTATE from the
simulator's truth (ArduPilot SITL's), EKF_STATUS_REPORT from the estimator's status and
WIND from its wind estimate. Without raw readings (a plant with no sensor models) the
IMU and GPS messages are filled from the sample the laws flew on, as before.
"""
from __future__ import annotations

import math

from fc.status import FlightStatus
from mavlink_bridge import units as u
from mavlink_bridge.dialect import mavlink as ml
from vehicle.sensor_layout import (GPS_HDOP, GPS_VDOP, S_ACC, S_BARO_ALT, S_BARO_T, S_GPS_FIX,
                                   S_GPS_HACC, S_GPS_POS, S_GPS_SACC, S_GPS_SATS, S_GPS_T,
                                   S_GPS_VACC, S_GPS_VEL, S_GYRO, S_MAG)

G0 = 9.80665                       # mG per m/s² as ArduPilot scales RAW_IMU
# the International Standard Atmosphere below 11 km (AP_Baro's SITL pressure model)
ISA_P0_PA, ISA_T0_K, ISA_LAPSE_K_M = 101325.0, 288.15, 0.0065
ISA_EXP = 5.25588


def isa_pressure_pa(alt_amsl_m: float) -> float:
    return ISA_P0_PA * (1.0 - ISA_LAPSE_K_M * alt_amsl_m / ISA_T0_K) ** ISA_EXP


def isa_temperature_c(alt_amsl_m: float) -> float:
    return ISA_T0_K - ISA_LAPSE_K_M * alt_amsl_m - 273.15


def _i16(x: float) -> int:
    return u.clamp_int(x, -u.INT16_MAX, u.INT16_MAX)


def _imu(status: FlightStatus):
    """(accel mG, gyro mrad/s, mag mGauss) triples: the raw readings, else the sample's."""
    raw = status.sample.sensors
    if raw:
        acc, gyr = raw[S_ACC:S_ACC + 3], raw[S_GYRO:S_GYRO + 3]
        mag = raw[S_MAG:S_MAG + 3]
    else:
        acc, gyr, mag = status.sample.accel_b_m_s2, status.sample.gyro_b_rad_s, (0.0,) * 3
    return ([_i16(a / G0 * 1000.0) for a in acc], [_i16(g * 1000.0) for g in gyr],
            [_i16(m * 1000.0) for m in mag])


def encode_raw_imu(mav, status: FlightStatus, ctx=None):
    """RAW_IMU as ArduPilot fills it: accel in mG, gyro in mrad/s, compass in mGauss."""
    a, g, m = _imu(status)
    return mav.raw_imu_encode(u.s_to_us(status.time_s), *a, *g, *m)


def encode_scaled_imu(mav, status: FlightStatus, ctx=None):
    a, g, m = _imu(status)
    return mav.scaled_imu_encode(u.s_to_ms_u32(status.time_s), *a, *g, *m, 0)


def encode_scaled_pressure(mav, status: FlightStatus, ctx):
    """SCALED_PRESSURE: the barometer's altitude as ISA pressure (hPa) and temperature
    (cdegC) at home's altitude plus the reading; nothing to read: home's."""
    raw = status.sample.sensors
    alt = ctx.home_lla[2] + (raw[S_BARO_ALT] if raw and raw[S_BARO_T] >= 0.0 else 0.0)
    return mav.scaled_pressure_encode(u.s_to_ms_u32(status.time_s),
                                      isa_pressure_pa(alt) / 100.0, 0.0,
                                      _i16(isa_temperature_c(alt) * 100.0), 0)


def encode_gps_raw_int(mav, status: FlightStatus, ctx):
    """GPS_RAW_INT of the receiver's last reading (fix, satellites, HDOP 1.21 and VDOP 2.0
    as ArduPilot's simulated u-blox reports them, lagged position and velocity, and the
    reported accuracies h_acc, v_acc (mm) and vel_acc (mm/s) in the MAVLink 2 extension)."""
    raw = status.sample.sensors
    acc = (0, 0, 0)
    if raw:
        fix, sats = int(raw[S_GPS_FIX]), int(raw[S_GPS_SATS])
        acc = tuple(u.clamp_int(raw[k] * 1000.0, 0, u.UINT32_MAX)
                    for k in (S_GPS_HACC, S_GPS_VACC, S_GPS_SACC))
        pos, vel = raw[S_GPS_POS:S_GPS_POS + 3], raw[S_GPS_VEL:S_GPS_VEL + 3]
        t = raw[S_GPS_T] if raw[S_GPS_T] >= 0.0 else status.time_s
        if raw[S_GPS_T] < 0.0:
            pos, vel = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        eph, epv = int(GPS_HDOP * 100), int(GPS_VDOP * 100)
    else:
        fix, sats, t = ml.GPS_FIX_TYPE_3D_FIX, 12, status.time_s
        pos, vel, eph, epv = status.sample.pos_ned_m, status.sample.vel_ned_m_s, 100, 100
    lat, lon, alt = u.ned_to_lla(pos, ctx.home_lla)
    gs = math.hypot(vel[0], vel[1])
    cog = u.heading_cdeg(math.atan2(vel[1], vel[0])) if gs > 0.01 else 0
    if fix < ml.GPS_FIX_TYPE_2D_FIX:
        return mav.gps_raw_int_encode(u.s_to_us(t), fix, 0, 0, 0, u.UINT16_MAX, u.UINT16_MAX,
                                      0, 0, sats, 0, *acc)
    return mav.gps_raw_int_encode(u.s_to_us(t), fix, u.deg_to_e7(lat), u.deg_to_e7(lon),
                                  u.m_to_mm(alt), eph, epv, u.m_s_to_cm_s_u16(gs), cog, sats,
                                  0, *acc)


def encode_simstate(mav, status: FlightStatus, ctx):
    """SIMSTATE (ardupilotmega 164) as ArduPilot's SITL sends it: the true attitude,
    specific force and rates, and position."""
    s = status.truth or status.sample
    lat, lon, _ = u.ned_to_lla(s.pos_ned_m, ctx.home_lla)
    return mav.simstate_encode(*s.euler_rad, *s.accel_b_m_s2, *s.gyro_b_rad_s,
                               u.deg_to_e7(lat), u.deg_to_e7(lon))


def encode_ekf_status_report(mav, status: FlightStatus, ctx=None):
    """EKF_STATUS_REPORT: the estimator's flags and its test ratios (AP_NavEKF3's
    send_status_report); flying on the truth (AHRS_EKF_TYPE 10), all healthy as SITL's AHRS."""
    nav = status.nav
    if nav is None:
        flags = (ml.EKF_ATTITUDE | ml.EKF_VELOCITY_HORIZ | ml.EKF_VELOCITY_VERT
                 | ml.EKF_POS_HORIZ_REL | ml.EKF_POS_HORIZ_ABS | ml.EKF_POS_VERT_ABS
                 | ml.EKF_PRED_POS_HORIZ_REL | ml.EKF_PRED_POS_HORIZ_ABS)
        return mav.ekf_status_report_encode(flags, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    return mav.ekf_status_report_encode(nav.flags, nav.velocity_ratio, nav.pos_horiz_ratio,
                                        nav.pos_vert_ratio, nav.compass_ratio, 0.0, 0.0)


def encode_wind(mav, status: FlightStatus, ctx=None):
    """WIND (ardupilotmega 168) as GCS_MAVLINK::send_wind: the direction the wind comes
    from (deg), its speed, and the NED down component."""
    n, e, d = status.wind_ned_m_s
    direction = math.degrees(math.atan2(-e, -n)) if (n or e) else 0.0
    return mav.wind_encode(direction, math.sqrt(n * n + e * e + d * d), d)


ENCODERS = {
    ml.MAVLINK_MSG_ID_RAW_IMU: encode_raw_imu,
    ml.MAVLINK_MSG_ID_SCALED_IMU: encode_scaled_imu,
    ml.MAVLINK_MSG_ID_SCALED_PRESSURE: encode_scaled_pressure,
    ml.MAVLINK_MSG_ID_GPS_RAW_INT: encode_gps_raw_int,
    ml.MAVLINK_MSG_ID_SIMSTATE: encode_simstate,
    ml.MAVLINK_MSG_ID_EKF_STATUS_REPORT: encode_ekf_status_report,
    ml.MAVLINK_MSG_ID_WIND: encode_wind,
}
