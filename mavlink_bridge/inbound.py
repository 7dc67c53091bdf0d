"""Pure decoders: MAVLink message -> flight-controller Command (or a refusal), with validation.

Nothing here calls the handler. A value that is required but NaN/inf or far out of
range gives ``Refused(DENIED, reason)``; an unknown command gives UNSUPPORTED.
Frames: everything returned is local NED (origin ``home_lla``), SI units.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from fc.commands import (Arm, AttitudeTarget, ChangeSpeed, Command, ConditionYaw, Disarm,
                         FlightMode, GuidedTarget, Land, ManualControl, ResetBattery, Result,
                         ReturnToLaunch, SetHome, SetMode, StartMission, Takeoff)
from fc.params import ParamError, ParamStore
from fc.status import FlightStatus
from mavlink_bridge import units as u
from mavlink_bridge.dialect import mavlink as ml
from vehicle.frames import quat_to_euler, wrap_pi
from vehicle.types import Vec3

FORCE_MAGIC = 21196            # COMPONENT_ARM_DISARM param2: skip checks
MAX_TAKEOFF_ALT_M = 1000.0
MAX_SPEED_M_S = 50.0
MAX_RANGE_M = 100_000.0        # setpoints farther from the origin are refused
MAX_VEL_M_S = 100.0
MAX_ACC_M_S2 = 100.0
MAX_YAW_RATE_RAD_S = 20.0


@dataclass(frozen=True, slots=True)
class Refused:
    result: Result
    reason: str


@dataclass(frozen=True, slots=True)
class NoChange:
    """Valid command that asks for nothing (e.g. DO_CHANGE_SPEED with -1): ACK ACCEPTED."""


# Requests the bridge answers itself (streams, capabilities).
@dataclass(frozen=True, slots=True)
class SetMessageInterval:
    msg_id: int
    interval_us: float


@dataclass(frozen=True, slots=True)
class GetMessageInterval:
    msg_id: int


@dataclass(frozen=True, slots=True)
class RequestMessage:
    msg_id: int


@dataclass(frozen=True, slots=True)
class SetMissionCurrent:
    """MAV_CMD_DO_SET_MISSION_CURRENT: the bridge checks seq against the stored mission."""
    seq: int


Decoded = (Command | Refused | NoChange | SetMessageInterval | GetMessageInterval | RequestMessage
           | SetMissionCurrent)


@dataclass(frozen=True, slots=True)
class CommandArgs:
    """COMMAND_LONG and COMMAND_INT in one shape.

    lat_deg/lon_deg: param5/6 (LONG) or x/y degE7 (INT) in degrees; alt: param7 / z.
    frame: COMMAND_INT's frame, None for COMMAND_LONG.
    """

    command: int
    p1: float
    p2: float
    p3: float
    p4: float
    p5: float
    p6: float
    p7: float
    frame: int | None = None


def command_args(msg) -> CommandArgs:
    if msg.get_type() == "COMMAND_INT":
        return CommandArgs(msg.command, msg.param1, msg.param2, msg.param3, msg.param4,
                           u.e7_to_deg(msg.x), u.e7_to_deg(msg.y), msg.z, msg.frame)
    return CommandArgs(msg.command, msg.param1, msg.param2, msg.param3, msg.param4,
                       msg.param5, msg.param6, msg.param7)


def addressed_to_us(target_system: int, target_component: int | None, sysid: int, compid: int) -> bool:
    """MAVLink routing: 0 is broadcast; target_component None = message has none."""
    if target_system not in (0, sysid):
        return False
    return target_component is None or target_component in (0, compid)


MAV_FRAMES = frozenset(k for k, v in ml.enums["MAV_FRAME"].items() if not v.name.endswith("_ENUM_END"))


def _mode(custom_mode: int) -> SetMode | Refused:
    """ArduCopter's mode numbers are a uint8 (Mode::Number): those reach the handler, which
    answers a mode this vehicle does not fly as an ArduCopter built without it does
    ("No such mode N", FAILED); larger numbers are refused here."""
    if not 0 <= custom_mode <= 255:
        return _deny(f"set mode: custom mode {custom_mode} is not an ArduCopter mode")
    return SetMode(int(custom_mode))


def _finite(*xs: float) -> bool:
    return all(math.isfinite(x) for x in xs)


def _deny(reason: str) -> Refused:
    return Refused(Result.DENIED, reason)


def _is_int(x: float) -> bool:
    return math.isfinite(x) and x == round(x)


RELATIVE_ALT_FRAMES = {ml.MAV_FRAME_GLOBAL_RELATIVE_ALT, ml.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
AMSL_FRAMES = {ml.MAV_FRAME_GLOBAL, ml.MAV_FRAME_GLOBAL_INT}


def _global_to_ned(lat: float, lon: float, alt: float, relative: bool,
                   status: FlightStatus, home_lla: u.LatLonAlt) -> Vec3 | Refused:
    """lat/lon deg and alt (AMSL, or above home if relative) -> local NED, validated."""
    if not _finite(lat, lon, alt):
        return _deny("position not finite")
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0) or (lat == 0.0 and lon == 0.0):
        return _deny("invalid latitude/longitude")
    if relative:
        n, e, _ = u.lla_to_ned(lat, lon, home_lla[2], home_lla)
        d = status.home_ned_m[2] - alt
    else:
        n, e, d = u.lla_to_ned(lat, lon, alt, home_lla)
    if math.hypot(n, e) > MAX_RANGE_M or abs(d) > MAX_RANGE_M:
        return _deny("position too far from home")
    return (n, e, d)


def decode_command(a: CommandArgs, status: FlightStatus, home_lla: u.LatLonAlt,
                   params: ParamStore | None = None) -> Decoded:
    """One COMMAND_LONG/COMMAND_INT -> what to do. See docs/mavlink.md for the table."""
    c = a.command
    if a.frame is not None and a.frame not in MAV_FRAMES:
        return _deny(f"command {c}: unknown frame {a.frame}")
    if c == ml.MAV_CMD_COMPONENT_ARM_DISARM:
        if not _finite(a.p1):
            return _deny("arm: param1 not finite")
        force = _finite(a.p2) and int(round(a.p2)) == FORCE_MAGIC
        if a.p1 == 1.0:
            return Arm(force=force)
        if a.p1 == 0.0:
            return Disarm(force=force)
        return _deny("arm: param1 must be 0 or 1")
    if c == ml.MAV_CMD_NAV_TAKEOFF:
        alt = a.p7
        if a.frame is not None and a.frame in AMSL_FRAMES and _finite(alt):
            alt = alt - (home_lla[2] - status.home_ned_m[2])   # AMSL -> above home
        if not _finite(alt) or not 0.0 < alt <= MAX_TAKEOFF_ALT_M:
            return _deny(f"takeoff: altitude must be in (0, {MAX_TAKEOFF_ALT_M:g}] m")
        return Takeoff(alt_m=float(alt))
    if c == ml.MAV_CMD_NAV_LAND:
        return Land()
    if c == ml.MAV_CMD_NAV_RETURN_TO_LAUNCH:
        return ReturnToLaunch()
    if c == ml.MAV_CMD_NAV_LOITER_UNLIM:
        return SetMode(int(FlightMode.LOITER))
    if c == ml.MAV_CMD_DO_SET_MODE:
        if not _is_int(a.p1) or not int(a.p1) & ml.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return _deny("set mode: param1 needs MAV_MODE_FLAG_CUSTOM_MODE_ENABLED")
        if not _is_int(a.p2) or not 0 <= a.p2 <= u.UINT32_MAX:
            return _deny("set mode: bad custom mode")
        return _mode(int(a.p2))
    if c == ml.MAV_CMD_DO_CHANGE_SPEED:
        return _change_speed(a, params)
    if c == ml.MAV_CMD_DO_SET_HOME:
        if not _finite(a.p1):
            return _deny("set home: param1 not finite")
        if a.p1 == 1.0:
            return SetHome(tuple(status.sample.pos_ned_m))
        relative = a.frame is not None and a.frame in RELATIVE_ALT_FRAMES
        ned = _global_to_ned(a.p5, a.p6, a.p7, relative, status, home_lla)
        return ned if isinstance(ned, Refused) else SetHome(ned)
    if c == ml.MAV_CMD_CONDITION_YAW:
        if not _finite(a.p1, a.p2, a.p3, a.p4):
            return _deny("condition yaw: parameter not finite")
        if abs(a.p1) > 360.0 or not 0.0 <= a.p2 <= 360.0:
            return _deny("condition yaw: angle in [-360, 360] deg, rate in [0, 360] deg/s")
        direction = 0 if a.p3 == 0 else (1 if a.p3 > 0 else -1)
        return ConditionYaw(math.radians(a.p1), math.radians(a.p2), direction, a.p4 != 0)
    if c == ml.MAV_CMD_SET_MESSAGE_INTERVAL:
        if not _is_int(a.p1) or not 0 <= a.p1 < 2**24 or not _finite(a.p2):
            return _deny("bad message id or interval")
        if a.p2 < -1:
            return _deny("interval must be -1, 0 or > 0 us")
        return SetMessageInterval(int(a.p1), a.p2)
    if c == ml.MAV_CMD_GET_MESSAGE_INTERVAL:
        if not _is_int(a.p1) or not 0 <= a.p1 < 2**24:
            return _deny("bad message id")
        return GetMessageInterval(int(a.p1))
    if c == ml.MAV_CMD_REQUEST_MESSAGE:
        if not _is_int(a.p1) or not 0 <= a.p1 < 2**24:
            return _deny("bad message id")
        return RequestMessage(int(a.p1))
    if c == ml.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
        return RequestMessage(ml.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    if c == ml.MAV_CMD_GET_HOME_POSITION:
        return RequestMessage(ml.MAVLINK_MSG_ID_HOME_POSITION)
    if c == ml.MAV_CMD_MISSION_START:
        if not (_is_int(a.p1) and _is_int(a.p2) and 0 <= a.p1 <= u.UINT16_MAX
                and 0 <= a.p2 <= u.UINT16_MAX):
            return _deny("mission start: first/last item must be integers >= 0")
        if a.p2 != 0 and a.p2 < a.p1:
            return _deny("mission start: last item before first item")
        return StartMission(int(a.p1), int(a.p2))
    if c == ml.MAV_CMD_BATTERY_RESET:
        return ResetBattery()
    if c == ml.MAV_CMD_DO_SET_MISSION_CURRENT:
        if not (_is_int(a.p1) and 0 <= a.p1 <= u.UINT16_MAX):
            return _deny("set mission current: item must be an integer >= 0")
        return SetMissionCurrent(int(a.p1))
    return Refused(Result.UNSUPPORTED, f"command {c} not supported")


def _change_speed(a: CommandArgs, params: ParamStore | None) -> Decoded:
    if not _is_int(a.p1) or not 0 <= a.p1 <= 3:
        return _deny("change speed: param1 speed type 0..3")
    kind = int(a.p1)
    speed = a.p2
    if not _finite(speed):
        return _deny("change speed: speed not finite")
    if speed == -1.0:
        return NoChange()
    if speed == -2.0:                        # back to the configured default
        if params is None:
            return _deny("change speed: no default known")
        name = {2: "WPNAV_SPEED_UP", 3: "WPNAV_SPEED_DN"}.get(kind, "WPNAV_SPEED")
        try:
            speed = params.get(name) / 100.0     # cm/s -> m/s
        except ParamError:
            return _deny("change speed: no default known")
    if not 0.0 < speed <= MAX_SPEED_M_S:
        return _deny(f"change speed: speed must be in (0, {MAX_SPEED_M_S:g}] m/s")
    return ChangeSpeed(speed_m_s=float(speed), kind=kind)


def decode_set_mode(msg) -> SetMode | Refused:
    """Legacy SET_MODE (id 11): only custom modes, as ArduPilot's _set_mode_common."""
    if not msg.base_mode & ml.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return _deny("SET_MODE needs MAV_MODE_FLAG_CUSTOM_MODE_ENABLED")
    return _mode(int(msg.custom_mode))


# ----------------------------------------------------------------- setpoints
T = ml
POS_IGNORE = (T.POSITION_TARGET_TYPEMASK_X_IGNORE | T.POSITION_TARGET_TYPEMASK_Y_IGNORE
              | T.POSITION_TARGET_TYPEMASK_Z_IGNORE)
VEL_IGNORE = (T.POSITION_TARGET_TYPEMASK_VX_IGNORE | T.POSITION_TARGET_TYPEMASK_VY_IGNORE
              | T.POSITION_TARGET_TYPEMASK_VZ_IGNORE)
ACC_IGNORE = (T.POSITION_TARGET_TYPEMASK_AX_IGNORE | T.POSITION_TARGET_TYPEMASK_AY_IGNORE
              | T.POSITION_TARGET_TYPEMASK_AZ_IGNORE)
LOCAL_FRAMES = {ml.MAV_FRAME_LOCAL_NED, ml.MAV_FRAME_LOCAL_OFFSET_NED,
                ml.MAV_FRAME_BODY_NED, ml.MAV_FRAME_BODY_OFFSET_NED}
BODY_FRAMES = {ml.MAV_FRAME_BODY_NED, ml.MAV_FRAME_BODY_OFFSET_NED}


def _heading_to_ned(v: Vec3, yaw: float) -> Vec3:
    """Rotate a heading-frame vector (x forward, y right, z down) into NED by yaw only."""
    c, s = math.cos(yaw), math.sin(yaw)
    return (c * v[0] - s * v[1], s * v[0] + c * v[1], v[2])


def _vec_ok(v: Vec3, limit: float) -> bool:
    return _finite(*v) and all(abs(x) <= limit for x in v)


def _common_target(msg, pos: Vec3 | None, yaw_base: float) -> GuidedTarget | Refused:
    """The velocity/accel/yaw part shared by both SET_POSITION_TARGET messages.

    An axis group counts as ignored if any of its three bits is set (as ArduCopter
    masks it). pos is already in local NED (or None).
    """
    mask = msg.type_mask
    if mask & T.POSITION_TARGET_TYPEMASK_FORCE_SET:
        return Refused(Result.UNSUPPORTED, "setpoint: force setpoints not supported")
    vel = None if mask & VEL_IGNORE else (msg.vx, msg.vy, msg.vz)
    acc = None if mask & ACC_IGNORE else (msg.afx, msg.afy, msg.afz)
    yaw = None if mask & T.POSITION_TARGET_TYPEMASK_YAW_IGNORE else msg.yaw
    yaw_rate = None if mask & T.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE else msg.yaw_rate
    if vel is not None and not _vec_ok(vel, MAX_VEL_M_S):
        return _deny("setpoint: bad velocity")
    if acc is not None and not _vec_ok(acc, MAX_ACC_M_S2):
        return _deny("setpoint: bad acceleration")
    if yaw is not None and (not _finite(yaw) or abs(yaw) > 4 * math.pi):
        return _deny("setpoint: bad yaw")
    if yaw_rate is not None and (not _finite(yaw_rate) or abs(yaw_rate) > MAX_YAW_RATE_RAD_S):
        return _deny("setpoint: bad yaw rate")
    if pos is None and vel is None and acc is None and yaw is None and yaw_rate is None:
        return _deny("setpoint: type_mask ignores everything")
    return GuidedTarget(pos, vel, acc, None if yaw is None else wrap_pi(yaw_base + yaw), yaw_rate)


def decode_position_target_local(msg, status: FlightStatus) -> GuidedTarget | Refused:
    """SET_POSITION_TARGET_LOCAL_NED, frames as ArduCopter handles them.

    LOCAL_NED: absolute. LOCAL_OFFSET_NED: position relative to the current one.
    BODY_NED / BODY_OFFSET_NED: position an offset in the heading frame (x forward,
    y right, z down) from the current position; velocity, acceleration rotated by
    the current yaw; yaw relative to the current heading.
    """
    frame = msg.coordinate_frame
    if frame not in LOCAL_FRAMES:
        return Refused(Result.UNSUPPORTED, f"setpoint: frame {frame} not supported")
    yaw_now = status.sample.euler_rad[2]
    body = frame in BODY_FRAMES
    pos = None
    if not msg.type_mask & POS_IGNORE:
        p = (msg.x, msg.y, msg.z)
        if not _vec_ok(p, MAX_RANGE_M):
            return _deny("setpoint: bad position")
        if body:
            p = _heading_to_ned(p, yaw_now)
        if frame != ml.MAV_FRAME_LOCAL_NED:
            cur = status.sample.pos_ned_m
            p = (cur[0] + p[0], cur[1] + p[1], cur[2] + p[2])
        pos = p
    t = _common_target(msg, pos, yaw_now if body else 0.0)
    if isinstance(t, Refused) or not body:
        return t
    return GuidedTarget(t.pos_ned_m,
                        None if t.vel_ned_m_s is None else _heading_to_ned(t.vel_ned_m_s, yaw_now),
                        None if t.acc_ned_m_s2 is None else _heading_to_ned(t.acc_ned_m_s2, yaw_now),
                        t.yaw_rad, t.yaw_rate_rad_s)


def decode_position_target_global(msg, status: FlightStatus,
                                  home_lla: u.LatLonAlt) -> GuidedTarget | Refused:
    """SET_POSITION_TARGET_GLOBAL_INT: lat/lon degE7; alt AMSL (GLOBAL[_INT]) or above home
    (GLOBAL_RELATIVE_ALT[_INT]). Velocity/acceleration are NED."""
    frame = msg.coordinate_frame
    if frame not in AMSL_FRAMES | RELATIVE_ALT_FRAMES:
        return Refused(Result.UNSUPPORTED, f"setpoint: frame {frame} not supported")
    pos = None
    if not msg.type_mask & POS_IGNORE:
        ned = _global_to_ned(u.e7_to_deg(msg.lat_int), u.e7_to_deg(msg.lon_int), msg.alt,
                             frame in RELATIVE_ALT_FRAMES, status, home_lla)
        if isinstance(ned, Refused):
            return Refused(ned.result, "setpoint: " + ned.reason)
        pos = ned
    return _common_target(msg, pos, 0.0)


def decode_attitude_target(msg) -> AttitudeTarget | Refused:
    """SET_ATTITUDE_TARGET: q (FRD body -> NED, same as ours) to Euler angles, thrust 0..1.

    As ArduCopter: the message is ignored if the thrust is ignored; when
    body_yaw_rate is used (its ignore bit clear) it replaces q's yaw. Rate-only
    targets (attitude ignored) are not supported.
    """
    mask = msg.type_mask
    if mask & T.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE:
        return _deny("attitude target: thrust ignored")
    if mask & T.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE:
        return Refused(Result.UNSUPPORTED, "attitude target: rate-only targets not supported")
    q = tuple(msg.q)
    if not _finite(*q, msg.thrust, msg.body_yaw_rate):
        return _deny("attitude target: value not finite")
    norm = math.sqrt(sum(x * x for x in q))
    if not 0.9 <= norm <= 1.1:
        return _deny("attitude target: quaternion not unit")
    if not 0.0 <= msg.thrust <= 1.0:
        return _deny("attitude target: thrust outside 0..1")
    roll, pitch, yaw = quat_to_euler(*(x / norm for x in q))
    use_rate = not mask & T.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE
    if use_rate and abs(msg.body_yaw_rate) > MAX_YAW_RATE_RAD_S:
        return _deny("attitude target: bad yaw rate")
    return AttitudeTarget(roll, pitch, None if use_rate else yaw,
                          msg.body_yaw_rate if use_rate else 0.0, float(msg.thrust))


def decode_manual_control(msg) -> ManualControl | Refused:
    """MANUAL_CONTROL: x, y, r in ±1000 -> ±1, z 0..1000 -> 0..1 (ArduPilot's ranges).

    INT16_MAX marks an unused axis (neutral: 0, throttle 0.5).
    """
    def axis(v: int, lo: int, neutral: float) -> float | None:
        if v == u.INT16_MAX:
            return neutral
        return v / 1000.0 if lo <= v <= 1000 else None

    x, y, r = (axis(v, -1000, 0.0) for v in (msg.x, msg.y, msg.r))
    z = axis(msg.z, 0, 0.5)
    if None in (x, y, z, r):
        return _deny("manual control: axis outside its range")
    return ManualControl(x, y, z, r)
