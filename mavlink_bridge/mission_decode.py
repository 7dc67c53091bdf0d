"""One uploaded mission item: decoded as ArduCopter stores it, checked, and converted to the
``fc.flight.mission_items.MissionItem`` the flight controller flies.

``decode_item`` takes a MISSION_ITEM(_INT) through ``mission_codec`` (ArduCopter's own
checks and storage), then this project's stricter checks (``_check_params``: values that
ArduCopter stores after a wrapping cast) and the conversion to local NED
(``to_mission_item``). Refusals are ``mission_codec.ItemError``s carrying the
MAV_MISSION_RESULT; ``mission_result`` maps the flight controller's answer to one.
Pure functions: the protocol around them is ``missions.MissionServer``.
"""
from __future__ import annotations

import math

from fc.commands import CommandResult, Result
from fc.flight.mission_items import MissionCmd, MissionItem
from fc.status import FlightStatus
from mavlink_bridge import units as u
from mavlink_bridge.dialect import mavlink as ml
from mavlink_bridge.mission_codec import (ABSOLUTE, LOCATION_CMDS, ItemError, StoredItem,
                                          float_location_e7, store_item)

MAX_RANGE_M = 100_000.0           # positions farther from the origin are refused
MAX_ALT_ABOVE_HOME_M = 1000.0     # take-off altitude limit (as inbound's NAV_TAKEOFF)
MAX_SPEED_M_S = 50.0

R = ml  # MAV_MISSION_RESULT names below

_RESULT_OF_COMMAND = {Result.DENIED: R.MAV_MISSION_DENIED,
                      Result.TEMPORARILY_REJECTED: R.MAV_MISSION_DENIED,
                      Result.UNSUPPORTED: R.MAV_MISSION_UNSUPPORTED}


def mission_result(res: CommandResult) -> int:
    """The handler's CommandResult as a MAV_MISSION_RESULT."""
    if res.ok:
        return R.MAV_MISSION_ACCEPTED
    return _RESULT_OF_COMMAND.get(res.result, R.MAV_MISSION_ERROR)


def _bad(result: int, reason: str, say: bool = True) -> ItemError:
    """A refusal of this project's (ArduCopter would store the item): said as a STATUSTEXT."""
    return ItemError(result, reason, say=say)


FLOWN_CMDS = frozenset(int(c) for c in MissionCmd)


def _is_int(x: float) -> bool:
    return math.isfinite(x) and x == round(x)


def _check_params(command: int, params: tuple[float, float, float, float],
                  count: int) -> ItemError | None:
    """This project's checks beyond ArduCopter's (which casts such values with wrap-around:
    a hold time of -1 s becomes 65535 s there). count: MISSION_COUNT, home included."""
    p1, p2, p3, p4 = params
    c = command
    if c in (MissionCmd.NAV_WAYPOINT, MissionCmd.NAV_LOITER_TIME, MissionCmd.CONDITION_DELAY):
        if not p1 >= 0.0:
            return _bad(R.MAV_MISSION_INVALID_PARAM1, "time must be >= 0 s")
    elif c == MissionCmd.CONDITION_YAW:
        if not abs(p1) <= 360.0:
            return _bad(R.MAV_MISSION_INVALID_PARAM1, "yaw angle must be in [-360, 360] deg")
        if not 0.0 <= p2 <= 360.0:
            return _bad(R.MAV_MISSION_INVALID_PARAM2, "yaw rate must be in [0, 360] deg/s")
    elif c == MissionCmd.DO_JUMP:
        if not (_is_int(p1) and 1 <= p1 <= count - 1):   # ArduCopter's own check: ERROR
            return _bad(R.MAV_MISSION_ERROR, f"jump target must be in 1..{count - 1}", say=False)
        if not (_is_int(p2) and p2 >= -1):
            return _bad(R.MAV_MISSION_INVALID_PARAM2, "jump repeat count must be >= -1")
    elif c == MissionCmd.DO_CHANGE_SPEED:
        if not (_is_int(p1) and 0 <= p1 <= 3):
            return _bad(R.MAV_MISSION_INVALID_PARAM1, "speed type must be 0..3")
        if not (p2 in (-1.0, -2.0) or 0.0 < p2 <= MAX_SPEED_M_S):
            return _bad(R.MAV_MISSION_INVALID_PARAM2,
                        f"speed must be -1, -2 or in (0, {MAX_SPEED_M_S:g}] m/s")
    return None


def to_mission_item(st: StoredItem, status: FlightStatus,
                    home_lla: u.LatLonAlt) -> MissionItem | ItemError:
    """The stored item in local NED for the flight controller (what it flies is what a
    download shows). Relative altitudes are above the *current* home (status.home_ned_m);
    lat = lon = 0 means "here" (ArduCopter), and NAV_TAKEOFF always climbs where it is."""
    cmd = MissionCmd(st.command)
    if not st.has_location:
        return MissionItem(st.seq, cmd, None, st.params, False)
    keep_xy = (st.lat_e7 == 0 and st.lon_e7 == 0) or cmd == MissionCmd.NAV_TAKEOFF
    lat, lon = (home_lla[0], home_lla[1]) if keep_xy else (st.lat_deg, st.lon_deg)
    z = st.alt_cm / 100.0
    if st.alt_kind == ABSOLUTE:
        n, e, d = u.lla_to_ned(lat, lon, z, home_lla)
    else:                     # relative, and terrain: the simulated ground is flat at home
        n, e, _ = u.lla_to_ned(lat, lon, home_lla[2], home_lla)
        d = status.home_ned_m[2] - z
    if keep_xy:
        n, e = 0.0, 0.0
    if math.hypot(n, e) > MAX_RANGE_M:
        return _bad(R.MAV_MISSION_INVALID_PARAM5_X, "position too far from the origin")
    if abs(d) > MAX_RANGE_M:
        return _bad(R.MAV_MISSION_INVALID_PARAM7, "altitude out of range")
    if cmd == MissionCmd.NAV_TAKEOFF and not 0.0 < status.home_ned_m[2] - d <= MAX_ALT_ABOVE_HOME_M:
        return _bad(R.MAV_MISSION_INVALID_PARAM7,
                    f"take-off altitude must be in (0, {MAX_ALT_ABOVE_HOME_M:g}] m above home")
    return MissionItem(st.seq, cmd, (float(n), float(e), float(d)), st.params, keep_xy)


def decode_item(msg, count: int, status: FlightStatus,
                home_lla: u.LatLonAlt) -> tuple[StoredItem, MissionItem | None] | ItemError:
    """One MISSION_ITEM(_INT) as ArduCopter stores it and as the FC flies it (None for seq 0,
    home, which is validated and never stored). A float item's lat/lon errors are not fatal."""
    params = (msg.param1, msg.param2, msg.param3, msg.param4)
    if msg.get_type() == "MISSION_ITEM_INT":
        x, y = msg.x, msg.y
    elif msg.command in LOCATION_CMDS:
        xy = float_location_e7(msg.x, msg.y)
        if isinstance(xy, ItemError):
            return xy
        x, y = xy
    else:                     # no location: the float fields as the int item's (a C cast)
        x, y = (int(v) if math.isfinite(v) and abs(v) < 2**31 else 0 for v in (msg.x, msg.y))
    st = store_item(msg.seq, msg.frame, msg.command, params, x, y, msg.z)
    if isinstance(st, ItemError):
        return st
    if msg.seq != 0 and msg.command not in FLOWN_CMDS:    # ArduCopter stores it, fc-sim
        return _bad(R.MAV_MISSION_UNSUPPORTED,              # cannot fly it
                    f"cmd {msg.command} not flown by fc-sim")
    err = _check_params(msg.command, params, count)
    if err is not None:
        return err
    if msg.seq == 0:
        return st, None
    item = to_mission_item(st, status, home_lla)
    return item if isinstance(item, ItemError) else (st, item)
