"""Pure encoders: (MAVLink packer, FlightStatus, context) -> one MAVLink message.

Each encoder only builds a message with the packer's ``*_encode`` method; the
bridge decides when and where it is sent. time_boot_ms is simulation time.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from fc.commands import FlightMode
from fc.status import FlightStatus, Severity, SystemStatus
from mavlink_bridge import units as u
from mavlink_bridge.dialect import mavlink as ml
from mavlink_bridge.telemetry_sensors import ENCODERS as SENSOR_ENCODERS
from vehicle.sensor_layout import S_BARO_T, S_GPS_FIX

STATUSTEXT_LEN = 50           # characters (bytes) per STATUSTEXT message

# Modes in which ArduCopter runs its horizontal position controller and therefore
# reports MAV_MODE_FLAG_GUIDED_ENABLED (ArduCopter GCS_Mavlink.cpp base_mode():
# "pos_control->is_active_xy()"; older versions listed AUTO, RTL, LOITER,
# GUIDED, CIRCLE, POSHOLD, BRAKE explicitly).
POSITION_CONTROLLED_MODES = frozenset({FlightMode.AUTO, FlightMode.GUIDED, FlightMode.LOITER,
                                       FlightMode.RTL, FlightMode.LAND, FlightMode.BRAKE})
ALTITUDE_CONTROLLED_MODES = POSITION_CONTROLLED_MODES | {FlightMode.ALT_HOLD}

S = ml  # short alias for the sensor bit names below
SENSORS_PRESENT = (S.MAV_SYS_STATUS_SENSOR_3D_GYRO | S.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                   | S.MAV_SYS_STATUS_SENSOR_3D_MAG | S.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
                   | S.MAV_SYS_STATUS_SENSOR_GPS | S.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
                   | S.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
                   | S.MAV_SYS_STATUS_SENSOR_YAW_POSITION
                   | S.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
                   | S.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
                   | S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | S.MAV_SYS_STATUS_AHRS
                   | S.MAV_SYS_STATUS_PREARM_CHECK)
SENSOR_BITS = (S.MAV_SYS_STATUS_SENSOR_3D_GYRO | S.MAV_SYS_STATUS_SENSOR_3D_ACCEL
               | S.MAV_SYS_STATUS_SENSOR_3D_MAG | S.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
               | S.MAV_SYS_STATUS_SENSOR_GPS | S.MAV_SYS_STATUS_AHRS)

CAPABILITIES = (ml.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | ml.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | ml.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | ml.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | ml.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
                | ml.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                | ml.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | ml.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT)


@dataclass(frozen=True, slots=True)
class TelemetryContext:
    """What encoders need besides the status.

    home_lla: (lat deg, lon deg, alt m AMSL) of the local NED origin.
    omega_range_rad_s: rotor speeds mapped to PWM 1000 and 2000.
    unix_at_zero_s: wall-clock unix time corresponding to simulation time 0.
    version: (major, minor, patch) of the flight software.
    mission_count: items stored by the bridge (seq 1..N), MISSION_CURRENT.total when
        the status has no ``mission_count``.
    """

    home_lla: u.LatLonAlt
    omega_range_rad_s: tuple[float, float] = (0.0, 400.0)
    unix_at_zero_s: float = 0.0
    version: tuple[int, int, int] = (0, 1, 0)
    mission_count: int = 0


def base_mode(status: FlightStatus) -> int:
    """HEARTBEAT.base_mode as ArduCopter computes it."""
    mode = (ml.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | ml.MAV_MODE_FLAG_STABILIZE_ENABLED
            | ml.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED)
    if status.mode in POSITION_CONTROLLED_MODES:
        mode |= ml.MAV_MODE_FLAG_GUIDED_ENABLED
    if status.armed:
        mode |= ml.MAV_MODE_FLAG_SAFETY_ARMED
    return mode


def encode_heartbeat(mav: ml.MAVLink, status: FlightStatus, ctx: TelemetryContext | None = None):
    return mav.heartbeat_encode(ml.MAV_TYPE_QUADROTOR, ml.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                base_mode(status), int(status.mode),
                                int(SystemStatus(status.system_status)), 3)


def sensor_bits(status: FlightStatus) -> tuple[int, int, int]:
    """(present, enabled, health) of SYS_STATUS."""
    present = SENSORS_PRESENT
    enabled = (SENSOR_BITS | S.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
               | S.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
               | S.MAV_SYS_STATUS_SENSOR_YAW_POSITION | S.MAV_SYS_STATUS_PREARM_CHECK)
    if status.mode in ALTITUDE_CONTROLLED_MODES:
        enabled |= S.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    if status.mode in POSITION_CONTROLLED_MODES:
        enabled |= S.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    if status.armed:
        enabled |= S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    health = present & ~S.MAV_SYS_STATUS_PREARM_CHECK
    if not status.plant_link_ok:           # no samples: sensors and estimate are stale
        health &= ~SENSOR_BITS
    raw = status.sample.sensors
    if raw and raw[S_GPS_FIX] < 3.0:       # AP_GPS: no 3D fix, the GPS bit unhealthy
        health &= ~S.MAV_SYS_STATUS_SENSOR_GPS
    if raw and (raw[S_BARO_T] < 0.0 or status.time_s - raw[S_BARO_T] > 0.5):
        health &= ~S.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE     # AP_Baro: stale
    nav = status.nav                       # AP_AHRS::healthy: the EKF has its attitude
    if nav is not None and not nav.flags & 1:
        health &= ~S.MAV_SYS_STATUS_AHRS
    if status.prearm_ok:
        health |= S.MAV_SYS_STATUS_PREARM_CHECK
    if getattr(status, "fence_enabled", False):
        present |= S.MAV_SYS_STATUS_GEOFENCE
        enabled |= S.MAV_SYS_STATUS_GEOFENCE
    # as ArduPilot: the geofence bit is healthy unless the fence has failed (breached),
    # also when no fence is configured (MAVProxy reads a clear bit as "fence breach")
    if "fence" not in str(getattr(status, "failsafe", "")).split(","):
        health |= S.MAV_SYS_STATUS_GEOFENCE
    return present, enabled, health


def _battery_mv(volts: float) -> int:
    """Battery voltage, V -> mV for a uint16 field (UINT16_MAX: unknown)."""
    return u.clamp_int(volts * 1000.0, 0, u.UINT16_MAX - 1) if math.isfinite(volts) else u.UINT16_MAX


def _battery_ca(amps: float) -> int:
    """Battery current, A -> cA for an int16 field (-1: not measured)."""
    return u.clamp_int(amps * 100.0, 0, u.INT16_MAX) if math.isfinite(amps) else -1


def _battery_remaining(status: FlightStatus) -> int:
    """battery_remaining_pct of the status (the FC computes it from BATT_CAPACITY), 0..100; -1 unknown."""
    pct = getattr(status, "battery_remaining_pct", -1)
    if pct is None or not math.isfinite(pct) or pct < 0:
        return -1
    return u.clamp_int(pct, 0, 100)


def encode_sys_status(mav, status: FlightStatus, ctx=None):
    present, enabled, health = sensor_bits(status)
    # load: not measured (0). Battery from the FC's sample (sitl battery monitor):
    # voltage mV, current cA, remaining %; with no monitor (NaN) UINT16_MAX, -1, -1,
    # the spec's "not sent by autopilot" values, and no battery sensor bits.
    volts = status.sample.battery_v
    if math.isfinite(volts):
        present |= S.MAV_SYS_STATUS_SENSOR_BATTERY
        enabled |= S.MAV_SYS_STATUS_SENSOR_BATTERY
        # unhealthy while the reading is stale or a battery failsafe is active (as ArduPilot)
        if status.plant_link_ok and "battery" not in str(getattr(status, "failsafe", "")).split(","):
            health |= S.MAV_SYS_STATUS_SENSOR_BATTERY
    return mav.sys_status_encode(present, enabled, health, 0, _battery_mv(volts),
                                 _battery_ca(status.sample.battery_a), _battery_remaining(status),
                                 0, 0, 0, 0, 0, 0)


def encode_attitude(mav, status: FlightStatus, ctx=None):
    s = status.sample
    roll, pitch, yaw = s.euler_rad
    p, q, r = s.gyro_b_rad_s
    return mav.attitude_encode(u.s_to_ms_u32(status.time_s), roll, pitch, yaw, p, q, r)


def encode_local_position_ned(mav, status: FlightStatus, ctx=None):
    x, y, z = status.sample.pos_ned_m
    vx, vy, vz = status.sample.vel_ned_m_s
    return mav.local_position_ned_encode(u.s_to_ms_u32(status.time_s), x, y, z, vx, vy, vz)


_LLA_MEMO: list = [None, None, None]   # [status, home_lla, (lat, lon, alt)]: the last conversion


def _vehicle_lla(status: FlightStatus, ctx: TelemetryContext) -> u.LatLonAlt:
    """The vehicle's (lat, lon, alt AMSL); converted once per status snapshot (GLOBAL_POSITION_INT,
    GPS_RAW_INT and VFR_HUD often go out in the same tick)."""
    memo = _LLA_MEMO
    if memo[0] is status and memo[1] == ctx.home_lla:
        return memo[2]
    lla = u.ned_to_lla(status.sample.pos_ned_m, ctx.home_lla)
    memo[0], memo[1], memo[2] = status, ctx.home_lla, lla
    return lla


def _alt_above_home_m(status: FlightStatus) -> float:
    return status.home_ned_m[2] - status.sample.pos_ned_m[2]


def encode_global_position_int(mav, status: FlightStatus, ctx: TelemetryContext):
    lat, lon, alt = _vehicle_lla(status, ctx)
    vn, ve, vd = status.sample.vel_ned_m_s
    return mav.global_position_int_encode(
        u.s_to_ms_u32(status.time_s), u.deg_to_e7(lat), u.deg_to_e7(lon), u.m_to_mm(alt),
        u.m_to_mm(_alt_above_home_m(status)), u.m_s_to_cm_s(vn), u.m_s_to_cm_s(ve),
        u.m_s_to_cm_s(vd), u.heading_cdeg(status.sample.euler_rad[2]))


def _ground_speed(status: FlightStatus) -> float:
    vn, ve, _ = status.sample.vel_ned_m_s
    return math.hypot(vn, ve)


def _throttle_frac(status: FlightStatus, ctx: TelemetryContext) -> float:
    pwms = servo_pwms(status, ctx)
    return sum(u.pwm_fraction(p) for p in pwms) / len(pwms)


def encode_vfr_hud(mav, status: FlightStatus, ctx: TelemetryContext):
    _, _, alt = _vehicle_lla(status, ctx)
    gs = _ground_speed(status)
    # No wind model: airspeed = ground speed.
    return mav.vfr_hud_encode(gs, gs, u.heading_deg(status.sample.euler_rad[2]),
                              u.clamp_int(100.0 * _throttle_frac(status, ctx), 0, 100),
                              alt, -status.sample.vel_ned_m_s[2])


def encode_extended_sys_state(mav, status: FlightStatus, ctx=None):
    return mav.extended_sys_state_encode(ml.MAV_VTOL_STATE_UNDEFINED, int(status.landed))


def battery_cell_fields(volts: float) -> list[int]:
    """BATTERY_STATUS.voltages for a monitor without cell sensing (MAVLink spec, as
    ArduPilot and PX4 send it): the pack voltage in mV in cell 0, the rest UINT16_MAX;
    above UINT16_MAX - 1 mV, cell 0 holds UINT16_MAX - 1 and the remainder follows."""
    cells = [u.UINT16_MAX] * 10
    if not math.isfinite(volts) or volts <= 0.0:
        return cells
    mv = u.clamp_int(volts * 1000.0, 0, 10 * (u.UINT16_MAX - 1))
    for i in range(10):
        if mv <= 0:
            break
        cells[i] = min(mv, u.UINT16_MAX - 1)
        mv -= u.UINT16_MAX - 1
    return cells


def encode_battery_status(mav, status: FlightStatus, ctx=None):
    # Battery from the FC's sample; with no monitor (NaN) every value is the spec's "unknown".
    s = status.sample
    if not math.isfinite(s.battery_v):
        return mav.battery_status_encode(0, ml.MAV_BATTERY_FUNCTION_UNKNOWN,
                                         ml.MAV_BATTERY_TYPE_UNKNOWN, u.INT16_MAX,
                                         [u.UINT16_MAX] * 10, -1, -1, -1, -1)
    used = (u.clamp_int(s.battery_used_mah, 0, u.INT32_MAX) if math.isfinite(s.battery_used_mah)
            else -1)
    # temperature not measured (INT16_MAX), energy consumed not computed (-1),
    # time remaining not estimated (0), charge state undefined (0)
    return mav.battery_status_encode(0, ml.MAV_BATTERY_FUNCTION_ALL, ml.MAV_BATTERY_TYPE_LIPO,
                                     u.INT16_MAX, battery_cell_fields(s.battery_v),
                                     _battery_ca(s.battery_a), used, -1, _battery_remaining(status))


def servo_pwms(status: FlightStatus, ctx: TelemetryContext) -> list[int]:
    lo, hi = ctx.omega_range_rad_s
    return [u.omega_to_pwm(w, lo, hi, status.armed) for w in status.motor_omega_rad_s]


def encode_servo_output_raw(mav, status: FlightStatus, ctx: TelemetryContext):
    pwms = servo_pwms(status, ctx)
    return mav.servo_output_raw_encode(u.s_to_us_u32(status.time_s), 0, *pwms, 0, 0, 0, 0)


def encode_system_time(mav, status: FlightStatus, ctx: TelemetryContext):
    return mav.system_time_encode(u.s_to_us(ctx.unix_at_zero_s + status.time_s),
                                  u.s_to_ms_u32(status.time_s))


def encode_loop_timing(mav, status: FlightStatus, ctx=None):
    """The fixed-rate loop's own timing as DEBUG_VECT "LOOP_US": x = lateness p99 (µs),
    y = worst lateness (µs), z = missed deadlines (count); time_usec = simulation time."""
    t = status.timing
    return mav.debug_vect_encode(b"LOOP_US", u.s_to_us(status.time_s),
                                 t.lateness_p99_s * 1e6, t.lateness_max_s * 1e6,
                                 float(t.missed_deadlines))


def encode_home_position(mav, status: FlightStatus, ctx: TelemetryContext):
    lat, lon, alt = u.ned_to_lla(status.home_ned_m, ctx.home_lla)
    x, y, z = status.home_ned_m
    return mav.home_position_encode(u.deg_to_e7(lat), u.deg_to_e7(lon), u.m_to_mm(alt),
                                    x, y, z, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                                    u.s_to_us(status.time_s))


def encode_position_target_local_ned(mav, status: FlightStatus, ctx=None):
    """The position target being flown; None (nothing sent) when there is none."""
    if status.target_pos_ned_m is None:
        return None
    mask = (ml.POSITION_TARGET_TYPEMASK_VX_IGNORE | ml.POSITION_TARGET_TYPEMASK_VY_IGNORE
            | ml.POSITION_TARGET_TYPEMASK_VZ_IGNORE | ml.POSITION_TARGET_TYPEMASK_AX_IGNORE
            | ml.POSITION_TARGET_TYPEMASK_AY_IGNORE | ml.POSITION_TARGET_TYPEMASK_AZ_IGNORE
            | ml.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)
    yaw = status.target_yaw_rad
    if yaw is None:
        mask |= ml.POSITION_TARGET_TYPEMASK_YAW_IGNORE
    x, y, z = status.target_pos_ned_m
    return mav.position_target_local_ned_encode(u.s_to_ms_u32(status.time_s), ml.MAV_FRAME_LOCAL_NED,
                                                mask, x, y, z, 0, 0, 0, 0, 0, 0,
                                                0.0 if yaw is None else yaw, 0)


def encode_autopilot_version(mav, status: FlightStatus | None, ctx: TelemetryContext):
    major, minor, patch = ctx.version
    sw = ((major & 0xFF) << 24) | ((minor & 0xFF) << 16) | ((patch & 0xFF) << 8) \
        | ml.FIRMWARE_VERSION_TYPE_DEV
    return mav.autopilot_version_encode(CAPABILITIES, sw, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8,
                                        0, 0, 0)


def mission_state(status: FlightStatus, total: int) -> int:
    """MISSION_CURRENT.mission_state: the status's own ``mission_state`` if it has one, else
    NO_MISSION without items, COMPLETE after the last item, ACTIVE in AUTO, NOT_STARTED at
    the first item, PAUSED otherwise."""
    if total <= 0:
        return ml.MISSION_STATE_NO_MISSION
    st = getattr(status, "mission_state", None)
    if st is not None:
        return int(st)
    if getattr(status, "mission_finished", False):
        return ml.MISSION_STATE_COMPLETE
    if status.mode == FlightMode.AUTO:
        return ml.MISSION_STATE_ACTIVE
    return (ml.MISSION_STATE_NOT_STARTED if getattr(status, "mission_current", 0) <= 1
            else ml.MISSION_STATE_PAUSED)


def mission_current_message(mav, status: FlightStatus, seq: int, total: int):
    """MISSION_CURRENT for seq; total = flown items (home excluded, as ArduPilot);
    mission_mode 1 in AUTO."""
    return mav.mission_current_encode(u.clamp_int(seq, 0, u.UINT16_MAX - 1),
                                      u.clamp_int(total, 0, u.UINT16_MAX - 1),
                                      mission_state(status, total),
                                      int(status.mode == FlightMode.AUTO))


def encode_mission_current(mav, status: FlightStatus, ctx: TelemetryContext):
    """seq = status.mission_current, total = status.mission_count (else ctx.mission_count)."""
    total = getattr(status, "mission_count", None)
    if total is None:
        total = ctx.mission_count
    return mission_current_message(mav, status, getattr(status, "mission_current", 0), total)


Encoder = Callable[[ml.MAVLink, FlightStatus, TelemetryContext], object]

ENCODERS: dict[int, Encoder] = {
    ml.MAVLINK_MSG_ID_HEARTBEAT: encode_heartbeat,
    ml.MAVLINK_MSG_ID_SYS_STATUS: encode_sys_status,
    ml.MAVLINK_MSG_ID_ATTITUDE: encode_attitude,
    ml.MAVLINK_MSG_ID_LOCAL_POSITION_NED: encode_local_position_ned,
    ml.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: encode_global_position_int,
    ml.MAVLINK_MSG_ID_VFR_HUD: encode_vfr_hud,
    ml.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: encode_extended_sys_state,
    ml.MAVLINK_MSG_ID_BATTERY_STATUS: encode_battery_status,
    ml.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: encode_servo_output_raw,
    ml.MAVLINK_MSG_ID_SYSTEM_TIME: encode_system_time,
    ml.MAVLINK_MSG_ID_HOME_POSITION: encode_home_position,
    ml.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: encode_position_target_local_ned,
    ml.MAVLINK_MSG_ID_AUTOPILOT_VERSION: encode_autopilot_version,
    ml.MAVLINK_MSG_ID_DEBUG_VECT: encode_loop_timing,
    ml.MAVLINK_MSG_ID_MISSION_CURRENT: encode_mission_current,
}
ENCODERS.update(SENSOR_ENCODERS)   # RAW_IMU, SCALED_*, GPS_RAW_INT, SIMSTATE, EKF, WIND


def encode_statustext(mav, severity: Severity, text: str):
    """One STATUSTEXT: the text cut to 50 bytes (never inside a UTF-8 character), as
    ArduPilot's GCS::send_text formats into a 50-byte buffer; it never sends the MAVLink 2
    chunks (id/chunk_seq 0). The whole text is in fc-sim's log."""
    data = text.encode("utf-8", errors="replace")
    if len(data) > STATUSTEXT_LEN:
        data = data[:STATUSTEXT_LEN].decode("utf-8", errors="ignore").encode("utf-8")
    return mav.statustext_encode(int(severity), data, 0, 0)
