"""Mission items as ArduCopter stores them: what an upload keeps, what a download returns.

ArduCopter does not keep the MAVLink item it was sent. ``AP_Mission::mavlink_int_to_mission_cmd``
packs each command into its own small types (uint16 seconds, int8 flags, a location of
int32 degE7 and int32 centimetres) and ``mission_cmd_to_mavlink_int`` rebuilds a fresh,
zeroed MISSION_ITEM_INT from that. A download is therefore a normalised copy, and the
vehicle flies the normalised values. ``StoredItem`` is that packed form; everything here
follows ArduCopter 4.7.0-dev (2598e9d4), libraries/AP_Mission/AP_Mission.cpp, measured
on its SITL (docs/mavlink.md, "Missions"):

* Upload checks, in order: NaN is allowed only in param4 of NAV_WAYPOINT, LOITER_UNLIM,
  LAND and TAKEOFF, inf nowhere (INVALID_PARAMn of the first bad one); command 0/1 is
  INVALID, an unknown one UNSUPPORTED; for commands with a location, |lat| <= 90 and
  |lon| <= 180 (compared in float32, as ArduPilot's build does), z finite and
  |z| < 83000 m, and the frame one of GLOBAL(_INT), MISSION (both absolute altitude),
  GLOBAL_RELATIVE_ALT(_INT), GLOBAL_TERRAIN_ALT(_INT) (the simulated ground is flat at
  home's altitude, so terrain altitude is relative altitude); others UNSUPPORTED_FRAME.
  Commands without a location ignore the frame and x, y, z altogether.
* Stored: lat/lon as sent (MISSION_ITEM_INT) or ``int32(float32(deg) * 1e7f)`` truncated
  (the legacy float MISSION_ITEM: a float32 product, so about 3 cm of latitude and 1.3 m
  of longitude near 149° are lost); altitude ``int32(float32(z) * 100f)``; the per-command
  parameters of ``_PARAMS`` (``uint16``/``int8`` fields truncate as a C cast does).
* Download: frame GLOBAL (0) or GLOBAL_RELATIVE_ALT (3) (GLOBAL_TERRAIN_ALT 10), never an
  ``_INT`` frame number, and GLOBAL for commands without a location; autocontinue 1;
  every parameter not stored is 0 (never NaN); z = float32(alt_cm) * 0.01f.

This project is stricter than ArduCopter in a few places, where ArduCopter's answer is a
wrapped cast rather than a decision (a negative hold time becomes 65535 s there): those
checks stay in ``mavlink_bridge.mission_decode`` and docs/mavlink.md lists them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mavlink_bridge import units as u
from mavlink_bridge.dialect import mavlink as ml

R = ml   # MAV_MISSION_RESULT names

F32 = np.float32
_E7 = F32(1.0e7)
_M_E7 = F32(1.0e-7)
_CM = F32(100.0)
_PER_CM = F32(0.01)
_LAT_MAX_E7 = F32(90.0 * 1e7)
_LON_MAX_E7 = F32(180.0 * 1e7)
MAX_ALT_M = 83000.0

def _cmds(*names: str) -> frozenset[int]:
    return frozenset(getattr(ml, "MAV_CMD_" + n) for n in names if hasattr(ml, "MAV_CMD_" + n))


# AP_Mission::stored_in_location: the commands kept with a location (lat, lon, alt, frame)
LOCATION_CMDS = _cmds(
    "NAV_WAYPOINT", "NAV_LOITER_UNLIM", "NAV_LOITER_TURNS", "NAV_LOITER_TIME", "NAV_LAND",
    "NAV_TAKEOFF", "NAV_CONTINUE_AND_CHANGE_ALT", "NAV_LOITER_TO_ALT", "NAV_SPLINE_WAYPOINT",
    "NAV_GUIDED_ENABLE", "DO_SET_HOME", "DO_RETURN_PATH_START", "DO_LAND_START",
    "DO_GO_AROUND", "DO_SET_ROI_LOCATION", "DO_SET_ROI", "NAV_VTOL_TAKEOFF", "NAV_VTOL_LAND",
    "NAV_PAYLOAD_PLACE")
NAN_P4_CMDS = frozenset({ml.MAV_CMD_NAV_WAYPOINT, ml.MAV_CMD_NAV_LOITER_UNLIM,
                         ml.MAV_CMD_NAV_LAND, ml.MAV_CMD_NAV_TAKEOFF})

ABSOLUTE, RELATIVE, TERRAIN = 0, 1, 2          # the stored altitude reference
_FRAME_KIND = {ml.MAV_FRAME_GLOBAL: ABSOLUTE, ml.MAV_FRAME_MISSION: ABSOLUTE,
               ml.MAV_FRAME_GLOBAL_INT: ABSOLUTE,
               ml.MAV_FRAME_GLOBAL_RELATIVE_ALT: RELATIVE,
               ml.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: RELATIVE,
               ml.MAV_FRAME_GLOBAL_TERRAIN_ALT: TERRAIN,
               ml.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: TERRAIN}
_DOWNLOAD_FRAME = {ABSOLUTE: ml.MAV_FRAME_GLOBAL, RELATIVE: ml.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                   TERRAIN: ml.MAV_FRAME_GLOBAL_TERRAIN_ALT}


def _c_int(x: float, bits: int, signed: bool) -> int:
    """A C cast of a float to an integer field on x86: truncate to int32, keep ``bits``."""
    v = int(x) & ((1 << bits) - 1)            # int() truncates towards zero
    return v - (1 << bits) if signed and v >= 1 << (bits - 1) else v


def _u8(x: float) -> float:
    return float(_c_int(x, 8, False))


def _i8(x: float) -> float:
    return float(_c_int(x, 8, True))


def _u16(x: float) -> float:
    return float(_c_int(x, 16, False))


def _i16(x: float) -> float:
    return float(_c_int(x, 16, True))


def _f32(x: float) -> float:
    return float(F32(x))


def _sign(x: float, negative: bool) -> float:
    return -1.0 if negative else 1.0


def _loiter_turns(p1, p2, p3, p4):
    """NAV_LOITER_TURNS: turns (<1 as 1/256ths) and the radius (>255 m in tens) share p1."""
    turns = p1 * 256.0 if 0.0 < p1 < 1.0 else p1
    turns = float(_c_int(min(255.0, turns), 8, False)) / (256.0 if 0.0 < p1 < 1.0 else 1.0)
    r = abs(p3)
    radius = float(_c_int(r, 8, False)) if r <= 255.0 else \
        float(_c_int(min(255.0, r * 0.1), 8, False)) * 10.0
    return (turns, 0.0, _sign(p3, p3 < 0.0) * radius, 1.0 if p4 > 0.0 else 0.0)


_ZERO4 = lambda p1, p2, p3, p4: (0.0, 0.0, 0.0, 0.0)     # noqa: E731
_P1_U16 = lambda p1, p2, p3, p4: (_u16(p1), 0.0, 0.0, 0.0)   # noqa: E731
# per command: the four parameters a download returns, from the four uploaded
# (AP_Mission::mavlink_int_to_mission_cmd, then mission_cmd_to_mavlink_int; the Copter build)
_PARAMS = {
    ml.MAV_CMD_NAV_WAYPOINT: _P1_U16,                                   # hold s
    ml.MAV_CMD_NAV_LOITER_UNLIM: lambda p1, p2, p3, p4: (
        0.0, 0.0, _sign(p3, p3 < 0.0) * _u16(abs(p3)), 0.0),           # radius, ccw
    ml.MAV_CMD_NAV_LOITER_TURNS: _loiter_turns,
    ml.MAV_CMD_NAV_LOITER_TIME: lambda p1, p2, p3, p4: (
        _u16(p1), 0.0, _sign(p3, p3 < 0.0), 1.0 if p4 > 0.0 else 0.0),
    ml.MAV_CMD_NAV_RETURN_TO_LAUNCH: _ZERO4,
    ml.MAV_CMD_NAV_LAND: lambda p1, p2, p3, p4: (_u16(p1), 0.0, 0.0, _sign(p4, p4 < 0.0)),
    ml.MAV_CMD_NAV_TAKEOFF: _P1_U16,
    ml.MAV_CMD_NAV_CONTINUE_AND_CHANGE_ALT: _P1_U16,
    ml.MAV_CMD_NAV_LOITER_TO_ALT: lambda p1, p2, p3, p4: (
        0.0, _sign(p2, p2 < 0.0) * _u16(abs(p2)), 0.0, 1.0 if p4 > 0.0 else 0.0),
    ml.MAV_CMD_NAV_SPLINE_WAYPOINT: _P1_U16,
    ml.MAV_CMD_NAV_GUIDED_ENABLE: _P1_U16,
    ml.MAV_CMD_NAV_DELAY: lambda p1, p2, p3, p4: (_f32(p1), _i8(p2), _i8(p3), _i8(p4)),
    ml.MAV_CMD_CONDITION_DELAY: lambda p1, p2, p3, p4: (_f32(p1), 0.0, 0.0, 0.0),
    ml.MAV_CMD_CONDITION_DISTANCE: lambda p1, p2, p3, p4: (_f32(p1), 0.0, 0.0, 0.0),
    ml.MAV_CMD_CONDITION_YAW: lambda p1, p2, p3, p4: (_f32(p1), _f32(p2), _i8(p3), _u8(p4)),
    ml.MAV_CMD_DO_JUMP: lambda p1, p2, p3, p4: (_u16(p1), _i16(p2), 0.0, 0.0),
    ml.MAV_CMD_DO_CHANGE_SPEED: lambda p1, p2, p3, p4: (_u8(p1), _f32(p2), _f32(p3), 0.0),
    ml.MAV_CMD_DO_SET_HOME: _P1_U16,
    ml.MAV_CMD_DO_LAND_START: _ZERO4,
    ml.MAV_CMD_DO_SET_ROI_LOCATION: _P1_U16,
    ml.MAV_CMD_DO_SET_ROI: _P1_U16,
    ml.MAV_CMD_DO_SET_RELAY: lambda p1, p2, p3, p4: (_u8(p1), _u8(p2), 0.0, 0.0),
    ml.MAV_CMD_DO_REPEAT_RELAY: lambda p1, p2, p3, p4: (_u8(p1), _i16(p2), _f32(p3), 0.0),
    ml.MAV_CMD_DO_SET_SERVO: lambda p1, p2, p3, p4: (_u8(p1), _u16(p2), 0.0, 0.0),
    ml.MAV_CMD_DO_REPEAT_SERVO: lambda p1, p2, p3, p4: (_u8(p1), _u16(p2), _i16(p3), _f32(p4)),
    ml.MAV_CMD_DO_DIGICAM_CONTROL: lambda p1, p2, p3, p4: (_u8(p1), _u8(p2), _i8(p3), _u8(p4)),
    ml.MAV_CMD_DO_MOUNT_CONTROL: lambda p1, p2, p3, p4: (_f32(p1), _f32(p2), _f32(p3), 0.0),
    ml.MAV_CMD_DO_SET_CAM_TRIGG_DIST: lambda p1, p2, p3, p4: (_f32(p1), 0.0, _u8(p3), 0.0),
    ml.MAV_CMD_DO_GRIPPER: lambda p1, p2, p3, p4: (_u8(p1), _u8(p2), 0.0, 0.0),
}
STORABLE_CMDS = frozenset(_PARAMS)


def _xyz(command: int, x: int, y: int, z: float) -> tuple[int, int, float]:
    """x, y, z a download gives back for a command without a location: DIGICAM_CONTROL
    keeps two uint8 in x and y, MOUNT_CONTROL returns z = MAV_MOUNT_MODE_MAVLINK_TARGETING."""
    if command == ml.MAV_CMD_DO_DIGICAM_CONTROL:
        return _c_int(x, 8, False), _c_int(y, 8, False), 0.0
    if command == ml.MAV_CMD_DO_MOUNT_CONTROL:
        return 0, 0, float(ml.MAV_MOUNT_MODE_MAVLINK_TARGETING)
    return 0, 0, 0.0


@dataclass(frozen=True, slots=True)
class ItemError:
    result: int                   # MAV_MISSION_RESULT
    reason: str
    fatal: bool = True            # False: the upload goes on (the item is asked for again)
    say: bool = False             # a refusal of this project's, not ArduCopter's: said as text


@dataclass(frozen=True, slots=True)
class StoredItem:
    """One item as ArduCopter keeps it: seq, command, the parameters a download returns,
    and for commands with a location lat/lon (degE7), altitude (cm) and its reference."""

    seq: int
    command: int
    params: tuple[float, float, float, float]
    lat_e7: int = 0
    lon_e7: int = 0
    alt_cm: int = 0
    alt_kind: int = ABSOLUTE
    xyz: tuple[int, int, float] = (0, 0, 0.0)   # without a location: x, y, z downloaded

    @property
    def has_location(self) -> bool:
        return self.command in LOCATION_CMDS

    @property
    def frame(self) -> int:
        return _DOWNLOAD_FRAME[self.alt_kind] if self.has_location else ml.MAV_FRAME_GLOBAL

    @property
    def z_m(self) -> float:
        """The altitude a download returns: float32(alt_cm) * 0.01f."""
        return float(F32(self.alt_cm) * _PER_CM) if self.has_location else 0.0

    @property
    def lat_deg(self) -> float:
        return self.lat_e7 * 1e-7

    @property
    def lon_deg(self) -> float:
        return self.lon_e7 * 1e-7

    def encode_int(self, mav, target_system: int, target_component: int, current: int):
        p1, p2, p3, p4 = self.params
        x, y, z = (self.lat_e7, self.lon_e7, self.z_m) if self.has_location else self.xyz
        return mav.mission_item_int_encode(target_system, target_component, self.seq,
                                           self.frame, self.command, current, 1, p1, p2, p3, p4,
                                           x, y, z, ml.MAV_MISSION_TYPE_MISSION)

    def encode_float(self, mav, target_system: int, target_component: int, current: int):
        """The legacy MISSION_ITEM: lat/lon as float32(degE7) * 1e-7f."""
        p1, p2, p3, p4 = self.params
        if self.has_location:
            x, y, z = float(F32(self.lat_e7) * _M_E7), float(F32(self.lon_e7) * _M_E7), self.z_m
        else:
            x, y, z = float(self.xyz[0]), float(self.xyz[1]), self.xyz[2]
        return mav.mission_item_encode(target_system, target_component, self.seq, self.frame,
                                       self.command, current, 1, p1, p2, p3, p4, x, y, z,
                                       ml.MAV_MISSION_TYPE_MISSION)


def _sanity(command: int, params: tuple[float, float, float, float]) -> ItemError | None:
    """AP_Mission::sanity_check_params: NaN only in param4 of NAV_WAYPOINT, LOITER_UNLIM,
    LAND and TAKEOFF; an infinity nowhere."""
    nan_p4 = command in NAN_P4_CMDS
    for i, p in enumerate(params):
        if math.isinf(p) or (math.isnan(p) and not (i == 3 and nan_p4)):
            return ItemError(R.MAV_MISSION_INVALID_PARAM1 + i,
                             f"param{i + 1} must be a finite number")
    return None


def float_location_e7(x: float, y: float) -> tuple[int, int] | ItemError:
    """A legacy float MISSION_ITEM's lat/lon (deg) as ArduCopter converts them
    (``convert_MISSION_ITEM_to_MISSION_ITEM_INT``): range-checked in float32, then
    ``int32(float32(deg) * 1e7f)``. An error here does not end the upload."""
    lat, lon = F32(x), F32(y)
    if not abs(lat) <= 90.0:
        return ItemError(R.MAV_MISSION_INVALID_PARAM5_X, "latitude outside +-90 deg", False)
    if not abs(lon) <= 180.0:
        return ItemError(R.MAV_MISSION_INVALID_PARAM6_Y, "longitude outside +-180 deg", False)
    return int(lat * _E7), int(lon * _E7)


def store_item(seq: int, frame: int, command: int, params: tuple[float, float, float, float],
               x_e7: int, y_e7: int, z: float) -> StoredItem | ItemError:
    """AP_Mission::mavlink_int_to_mission_cmd for the commands of ``_PARAMS`` (more than this
    vehicle flies: ground tools compare plans with it): the item as it will be stored, or the
    MAV_MISSION_RESULT that refuses it (module docstring); other commands UNSUPPORTED.
    x_e7, y_e7: lat/lon in degE7 (a float item's already converted by float_location_e7)."""
    err = _sanity(command, params)
    if err is not None:
        return err
    if command in (0, 1):
        return ItemError(R.MAV_MISSION_INVALID, f"command {command} is not a mission command")
    pack = _PARAMS.get(command)
    if pack is None:
        return ItemError(R.MAV_MISSION_UNSUPPORTED, f"command {command} not supported")
    stored = pack(*params)
    if command not in LOCATION_CMDS:
        return StoredItem(seq, command, stored, xyz=_xyz(command, x_e7, y_e7, z))
    if not abs(F32(x_e7)) <= _LAT_MAX_E7:
        return ItemError(R.MAV_MISSION_INVALID_PARAM5_X, "latitude outside +-90 deg")
    if not abs(F32(y_e7)) <= _LON_MAX_E7:
        return ItemError(R.MAV_MISSION_INVALID_PARAM6_Y, "longitude outside +-180 deg")
    if not (math.isfinite(z) and abs(z) < MAX_ALT_M):
        return ItemError(R.MAV_MISSION_INVALID_PARAM7, "altitude not finite or beyond 83 km")
    kind = _FRAME_KIND.get(frame)
    if kind is None:
        return ItemError(R.MAV_MISSION_UNSUPPORTED_FRAME, f"frame {frame} not supported")
    return StoredItem(seq, command, stored, int(x_e7), int(y_e7), int(F32(z) * _CM), kind)


def home_stored(home_lla: u.LatLonAlt) -> StoredItem:
    """Item 0 of a download: home as a NAV_WAYPOINT with an absolute altitude (frame 0)."""
    lat, lon, alt = home_lla
    return StoredItem(0, ml.MAV_CMD_NAV_WAYPOINT, (0.0, 0.0, 0.0, 0.0), u.deg_to_e7(lat),
                      u.deg_to_e7(lon), int(round(alt * 100.0)), ABSOLUTE)


def download_current(item: StoredItem, current_index: int) -> int:
    """ArduCopter's ``current`` flag on a downloaded item: 1 when the *command id* equals the
    current NAV index (MissionItemProtocol_Waypoints.cpp compares the two), else 0.
    A quirk of the firmware, kept so a download reads the same."""
    return int(item.command == current_index)
