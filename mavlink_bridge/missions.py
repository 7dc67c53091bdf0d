"""The MAVLink mission protocol (mavlink.io "Mission Protocol"), as an ArduCopter answers it.

Two parts:

* Pure functions: ``RawItem`` (the wire fields of one MISSION_ITEM / MISSION_ITEM_INT,
  kept verbatim so a download returns what was uploaded), ``convert_item`` (validate
  one item and turn it into an ``fc.mission_items.MissionItem`` in local NED) and
  ``home_item``.
* ``MissionServer``: the upload/download state machine. It never touches a socket:
  the bridge gives it ``send(link, msg)``, ``send_all(msg)``, ``call(Command)`` and
  ``warn(text)``.

Timeouts of the transfer are measured on the **wall clock** (``clock``, default
``time.monotonic``), not in simulation time: the ground station retries on its own
wall clock, and a simulation that runs faster than real time, or is paused, must not
make the vehicle give up too early or never.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

from fc.commands import (ClearMission, Command, CommandResult, LoadMission, Result,
                         SetCurrentItem)
from fc.mission_items import Mission, MissionCmd, MissionItem
from fc.status import FlightStatus
from mavlink_bridge import units as u
from mavlink_bridge.dialect import mavlink as ml
from mavlink_bridge.telemetry import mission_current_message

MAX_ITEMS = 1000                  # MISSION_COUNT above this (home included) -> NO_SPACE
MAX_RANGE_M = 100_000.0           # positions farther from the origin are refused
MAX_ALT_ABOVE_HOME_M = 1000.0     # take-off altitude limit (as inbound's NAV_TAKEOFF)
MAX_SPEED_M_S = 50.0
LOCAL_INT_SCALE = 1e4             # MISSION_ITEM_INT x/y in local frames: metres x 1e4

MISSION = ml.MAV_MISSION_TYPE_MISSION
FENCE = ml.MAV_MISSION_TYPE_FENCE
RALLY = ml.MAV_MISSION_TYPE_RALLY
ALL = ml.MAV_MISSION_TYPE_ALL

GLOBAL_FRAMES = frozenset({ml.MAV_FRAME_GLOBAL, ml.MAV_FRAME_GLOBAL_INT,
                           ml.MAV_FRAME_GLOBAL_RELATIVE_ALT, ml.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})
RELATIVE_FRAMES = frozenset({ml.MAV_FRAME_GLOBAL_RELATIVE_ALT, ml.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})
POSITION_FRAMES = GLOBAL_FRAMES | {ml.MAV_FRAME_LOCAL_NED}

# Commands that carry a position in x/y/z; the others ignore the frame (as AP_Mission,
# which only looks at the frame for commands "stored in location").
POSITIONAL_CMDS = frozenset({MissionCmd.NAV_WAYPOINT, MissionCmd.NAV_LOITER_UNLIM,
                             MissionCmd.NAV_LOITER_TIME, MissionCmd.NAV_LAND,
                             MissionCmd.NAV_TAKEOFF})
SUPPORTED_CMDS = frozenset(int(c) for c in MissionCmd)

R = ml  # MAV_MISSION_RESULT names below

_RESULT_OF_COMMAND = {Result.DENIED: R.MAV_MISSION_DENIED,
                      Result.TEMPORARILY_REJECTED: R.MAV_MISSION_DENIED,
                      Result.UNSUPPORTED: R.MAV_MISSION_UNSUPPORTED}


def mission_result(res: CommandResult) -> int:
    """The handler's CommandResult as a MAV_MISSION_RESULT."""
    if res.ok:
        return R.MAV_MISSION_ACCEPTED
    return _RESULT_OF_COMMAND.get(res.result, R.MAV_MISSION_ERROR)


@dataclass(frozen=True, slots=True)
class RawItem:
    """One mission item's wire fields, as received.

    is_int: it came as MISSION_ITEM_INT, so x/y are integers (degE7 in global frames,
    m x 1e4 in local frames, as sent otherwise); else MISSION_ITEM floats (deg / m).
    """

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: float
    y: float
    z: float
    is_int: bool

    @classmethod
    def from_msg(cls, msg) -> "RawItem":
        return cls(msg.seq, msg.frame, msg.command, msg.current, msg.autocontinue,
                   msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z,
                   msg.get_type() == "MISSION_ITEM_INT")

    @property
    def params(self) -> tuple[float, float, float, float]:
        return (self.param1, self.param2, self.param3, self.param4)

    def _scales(self) -> tuple[float, float]:
        """(int -> float, float -> int) factor for x/y."""
        if self.command in POSITIONAL_CMDS and self.frame == ml.MAV_FRAME_LOCAL_NED:
            return 1.0 / LOCAL_INT_SCALE, LOCAL_INT_SCALE
        if self.command in POSITIONAL_CMDS or self.frame in GLOBAL_FRAMES:
            return 1e-7, 1e7
        return 1.0, 1.0                 # MAV_FRAME_MISSION: x/y sent as they are

    def xy(self) -> tuple[float, float]:
        """x/y as floats: degrees (global frames) or metres (local)."""
        if not self.is_int:
            return float(self.x), float(self.y)
        k, _ = self._scales()
        return self.x * k, self.y * k

    def xy_int(self) -> tuple[int, int]:
        if self.is_int:
            return int(self.x), int(self.y)
        _, k = self._scales()
        lo, hi = -u.INT32_MAX - 1, u.INT32_MAX
        return u.clamp_int(self.x * k, lo, hi), u.clamp_int(self.y * k, lo, hi)

    def encode_int(self, mav, target_system: int, target_component: int, current: int):
        x, y = self.xy_int()
        return mav.mission_item_int_encode(target_system, target_component, self.seq, self.frame,
                                           self.command, current, self.autocontinue,
                                           self.param1, self.param2, self.param3, self.param4,
                                           x, y, self.z, MISSION)

    def encode_float(self, mav, target_system: int, target_component: int, current: int):
        x, y = self.xy()
        return mav.mission_item_encode(target_system, target_component, self.seq, self.frame,
                                       self.command, current, self.autocontinue,
                                       self.param1, self.param2, self.param3, self.param4,
                                       x, y, self.z, MISSION)


def home_item(status: FlightStatus, home_lla: u.LatLonAlt, as_int: bool) -> RawItem:
    """Item 0 of a download: the current home, NAV_WAYPOINT, altitude AMSL
    (frame GLOBAL_INT in MISSION_ITEM_INT, GLOBAL in MISSION_ITEM)."""
    lat, lon, alt = u.ned_to_lla(tuple(status.home_ned_m), home_lla)
    if as_int:
        return RawItem(0, ml.MAV_FRAME_GLOBAL_INT, ml.MAV_CMD_NAV_WAYPOINT, 0, 1, 0.0, 0.0, 0.0, 0.0,
                       u.deg_to_e7(lat), u.deg_to_e7(lon), alt, True)
    return RawItem(0, ml.MAV_FRAME_GLOBAL, ml.MAV_CMD_NAV_WAYPOINT, 0, 1, 0.0, 0.0, 0.0, 0.0,
                   lat, lon, alt, False)


@dataclass(frozen=True, slots=True)
class ItemError:
    result: int                   # MAV_MISSION_RESULT
    reason: str


def _fin(x: float) -> bool:
    return math.isfinite(x)


def _is_int(x: float) -> bool:
    return math.isfinite(x) and x == round(x)


def _bad(result: int, reason: str) -> ItemError:
    return ItemError(result, reason)


def _check_params(raw: RawItem, count: int) -> ItemError | None:
    """Per-command parameter checks (param1..4). count: MISSION_COUNT (home included)."""
    c = raw.command
    p1, p2, p3, p4 = raw.params
    if c == MissionCmd.NAV_WAYPOINT:
        if not (_fin(p1) and p1 >= 0.0):
            return _bad(R.MAV_MISSION_INVALID_PARAM1, "hold time must be >= 0 s")
        if not (math.isnan(p2) or p2 >= 0.0) or math.isinf(p2):
            return _bad(R.MAV_MISSION_INVALID_PARAM2, "acceptance radius must be >= 0 m")
    elif c == MissionCmd.NAV_LOITER_TIME:
        if not (_fin(p1) and p1 >= 0.0):
            return _bad(R.MAV_MISSION_INVALID_PARAM1, "loiter time must be >= 0 s")
    elif c == MissionCmd.CONDITION_DELAY:
        if not (_fin(p1) and p1 >= 0.0):
            return _bad(R.MAV_MISSION_INVALID_PARAM1, "delay must be >= 0 s")
    elif c == MissionCmd.CONDITION_YAW:
        if not (_fin(p1) and abs(p1) <= 360.0):
            return _bad(R.MAV_MISSION_INVALID_PARAM1, "yaw angle must be in [-360, 360] deg")
        if not (_fin(p2) and 0.0 <= p2 <= 360.0):
            return _bad(R.MAV_MISSION_INVALID_PARAM2, "yaw rate must be in [0, 360] deg/s")
        if not _fin(p3):
            return _bad(R.MAV_MISSION_INVALID_PARAM3, "yaw direction must be -1, 0 or 1")
        if not _fin(p4):
            return _bad(R.MAV_MISSION_INVALID_PARAM4, "yaw relative flag must be 0 or 1")
    elif c == MissionCmd.DO_JUMP:
        if not (_is_int(p1) and 1 <= p1 <= count - 1):
            return _bad(R.MAV_MISSION_INVALID_PARAM1, f"jump target must be in 1..{count - 1}")
        if not (_is_int(p2) and p2 >= -1):
            return _bad(R.MAV_MISSION_INVALID_PARAM2, "jump repeat count must be >= -1")
    elif c == MissionCmd.DO_CHANGE_SPEED:
        if not (_is_int(p1) and 0 <= p1 <= 3):
            return _bad(R.MAV_MISSION_INVALID_PARAM1, "speed type must be 0..3")
        if not (_fin(p2) and (p2 in (-1.0, -2.0) or 0.0 < p2 <= MAX_SPEED_M_S)):
            return _bad(R.MAV_MISSION_INVALID_PARAM2,
                        f"speed must be -1, -2 or in (0, {MAX_SPEED_M_S:g}] m/s")
    if c in POSITIONAL_CMDS and math.isinf(p4):
        return _bad(R.MAV_MISSION_INVALID_PARAM4, "yaw must be finite or NaN")
    return None


def _position(raw: RawItem, status: FlightStatus,
              home_lla: u.LatLonAlt) -> tuple[tuple[float, float, float], bool] | ItemError:
    """(pos_ned_m, keep_xy) of a positional item."""
    frame = raw.frame
    if frame not in POSITION_FRAMES:
        return _bad(R.MAV_MISSION_UNSUPPORTED_FRAME, f"frame {frame} not supported")
    x, y = raw.xy()
    z = raw.z
    if not _fin(z):
        return _bad(R.MAV_MISSION_INVALID_PARAM7, "altitude not finite")
    if frame == ml.MAV_FRAME_LOCAL_NED:
        if not _fin(x) or abs(x) > MAX_RANGE_M:
            return _bad(R.MAV_MISSION_INVALID_PARAM5_X, "x not finite or too far")
        if not _fin(y) or abs(y) > MAX_RANGE_M:
            return _bad(R.MAV_MISSION_INVALID_PARAM6_Y, "y not finite or too far")
        n, e, d = x, y, z
        keep_xy = raw.command == MissionCmd.NAV_TAKEOFF
    else:
        if not (_fin(x) and -90.0 <= x <= 90.0):
            return _bad(R.MAV_MISSION_INVALID_PARAM5_X, "latitude outside +-90 deg")
        if not (_fin(y) and -180.0 <= y <= 180.0):
            return _bad(R.MAV_MISSION_INVALID_PARAM6_Y, "longitude outside +-180 deg")
        # ArduCopter: lat = lon = 0 means "here"; NAV_TAKEOFF always climbs where it is.
        keep_xy = (x == 0.0 and y == 0.0) or raw.command == MissionCmd.NAV_TAKEOFF
        lat, lon = (home_lla[0], home_lla[1]) if keep_xy else (x, y)
        if frame in RELATIVE_FRAMES:
            n, e, _ = u.lla_to_ned(lat, lon, home_lla[2], home_lla)
            d = status.home_ned_m[2] - z
        else:
            n, e, d = u.lla_to_ned(lat, lon, z, home_lla)
        if keep_xy:
            n, e = 0.0, 0.0
    if math.hypot(n, e) > MAX_RANGE_M:
        return _bad(R.MAV_MISSION_INVALID_PARAM5_X, "position too far from the origin")
    if abs(d) > MAX_RANGE_M:
        return _bad(R.MAV_MISSION_INVALID_PARAM7, "altitude out of range")
    if raw.command == MissionCmd.NAV_TAKEOFF:
        above_home = status.home_ned_m[2] - d
        if not 0.0 < above_home <= MAX_ALT_ABOVE_HOME_M:
            return _bad(R.MAV_MISSION_INVALID_PARAM7,
                        f"take-off altitude must be in (0, {MAX_ALT_ABOVE_HOME_M:g}] m above home")
    return (float(n), float(e), float(d)), keep_xy


def convert_item(raw: RawItem, count: int, status: FlightStatus,
                 home_lla: u.LatLonAlt) -> MissionItem | ItemError:
    """Validate one uploaded item (seq >= 1) and convert it to local NED.

    count: the MISSION_COUNT of the upload (home included), for DO_JUMP targets.
    Relative altitudes are above the *current* home (status.home_ned_m); global
    positions are absolute (origin home_lla).
    """
    if raw.command not in SUPPORTED_CMDS:
        return _bad(R.MAV_MISSION_UNSUPPORTED, f"command {raw.command} not supported")
    cmd = MissionCmd(raw.command)
    err = _check_params(raw, count)
    if err is not None:
        return err
    if cmd not in POSITIONAL_CMDS:
        return MissionItem(raw.seq, cmd, None, raw.params, False)
    pos = _position(raw, status, home_lla)
    if isinstance(pos, ItemError):
        return pos
    ned, keep_xy = pos
    return MissionItem(raw.seq, cmd, ned, raw.params, keep_xy)


@dataclass
class _Upload:
    link: object
    sysid: int
    compid: int
    count: int
    next_seq: int = 0
    raws: list = field(default_factory=list)
    items: list = field(default_factory=list)
    last_request_s: float = 0.0
    retries: int = 0


class MissionServer:
    """Mission upload/download/clear/set-current for one vehicle (all links share it).

    One upload at a time (as ArduPilot): it belongs to the link and sender that sent
    MISSION_COUNT. A pending request is re-sent after ``timeout_s`` (wall clock) of
    silence, at most ``retries`` times; then the upload is abandoned with MISSION_ACK
    OPERATION_CANCELLED and the stored mission is untouched.
    """

    def __init__(self, mav, *, send: Callable[[object, object], None],
                 send_all: Callable[[object], None], call: Callable[[Command], CommandResult],
                 warn: Callable[[str], None], home_lla: u.LatLonAlt, timeout_s: float = 1.5,
                 retries: int = 5, clock: Callable[[], float] = time.monotonic,
                 stats: dict[str, int] | None = None, max_items: int = MAX_ITEMS) -> None:
        self._mav = mav
        self._send = send
        self._send_all = send_all
        self._call = call
        self._warn = warn
        self.home_lla = home_lla
        self.timeout_s = float(timeout_s)
        self.retries = int(retries)
        self._clock = clock
        self.stats = stats if stats is not None else {}
        self.max_items = max_items
        self._home_raw: RawItem | None = None        # item 0 as uploaded (not used)
        self._raws: tuple[RawItem, ...] = ()          # seq 1..N as uploaded
        self._upload: _Upload | None = None
        self._last_done: tuple[int, int, int, int] | None = None  # sysid, compid, last seq, result
        self._dispatch = {
            "MISSION_COUNT": self._on_count,
            "MISSION_ITEM": self._on_item,
            "MISSION_ITEM_INT": self._on_item,
            "MISSION_REQUEST_LIST": self._on_request_list,
            "MISSION_REQUEST": self._on_request,
            "MISSION_REQUEST_INT": self._on_request,
            "MISSION_CLEAR_ALL": self._on_clear_all,
            "MISSION_SET_CURRENT": self._on_set_current,
            "MISSION_ACK": self._on_ack,
        }

    MESSAGE_TYPES = ("MISSION_COUNT", "MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_REQUEST_LIST",
                     "MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_CLEAR_ALL",
                     "MISSION_SET_CURRENT", "MISSION_ACK")

    # ------------------------------------------------------------ state
    @property
    def count(self) -> int:
        """Number of stored flown items (seq 1..N)."""
        return len(self._raws)

    @property
    def raw_items(self) -> tuple[RawItem, ...]:
        return self._raws

    @property
    def uploading(self) -> bool:
        return self._upload is not None

    def _bump(self, key: str) -> None:
        self.stats[key] = self.stats.get(key, 0) + 1

    # ------------------------------------------------------------ entry points
    def handle(self, link, msg, status: FlightStatus) -> None:
        self._bump("mission_messages")
        self._dispatch[msg.get_type()](link, msg, status)

    def update(self) -> None:
        """Re-send the pending request after a timeout; abandon after the retries."""
        up = self._upload
        if up is None or self._clock() - up.last_request_s < self.timeout_s:
            return
        if up.retries >= self.retries:
            self._upload = None
            self._bump("mission_timeouts")
            self._send(up.link, self._mav.mission_ack_encode(
                up.sysid, up.compid, R.MAV_MISSION_OPERATION_CANCELLED, MISSION))
            self._warn("Mission upload timed out")
            return
        up.retries += 1
        self._request(up)

    def set_current(self, seq: int) -> CommandResult:
        """Continue the mission from seq (0 means the first item, as ArduPilot)."""
        if self.count == 0:
            return CommandResult(Result.DENIED, "Mission: no mission loaded")
        if not 0 <= seq <= self.count:
            return CommandResult(Result.DENIED, f"Mission: item {seq} not in 1..{self.count}")
        return self._call(SetCurrentItem(max(1, seq)))

    # ------------------------------------------------------------ helpers
    def _ack(self, link, msg, result: int, mission_type: int = MISSION) -> None:
        self._send(link, self._mav.mission_ack_encode(msg.get_srcSystem(), msg.get_srcComponent(),
                                                      result, mission_type))

    def _request(self, up: _Upload) -> None:
        up.last_request_s = self._clock()
        self._send(up.link, self._mav.mission_request_int_encode(up.sysid, up.compid, up.next_seq,
                                                                 MISSION))

    def _from_uploader(self, msg) -> bool:
        up = self._upload
        return up is not None and (msg.get_srcSystem(), msg.get_srcComponent()) == (up.sysid, up.compid)

    def _clear(self) -> CommandResult:
        res = self._call(ClearMission())
        if res.ok:
            self._raws = ()
            self._home_raw = None
        return res

    # ------------------------------------------------------------ upload
    def _on_count(self, link, msg, status) -> None:
        mt = getattr(msg, "mission_type", MISSION)
        if mt != MISSION:
            self._ack(link, msg, R.MAV_MISSION_UNSUPPORTED, mt)
            return
        if self._upload is not None:
            if not self._from_uploader(msg):
                self._ack(link, msg, R.MAV_MISSION_DENIED)     # someone else is uploading
                return
            self._upload = None                                # same GCS: restart
            self._bump("mission_restarts")
        self._last_done = None
        if msg.count > self.max_items:
            self._ack(link, msg, R.MAV_MISSION_NO_SPACE)
            self._warn(f"Mission: only {self.max_items} items are supported")
            return
        if msg.count == 0:
            res = self._clear()
            self._ack(link, msg, mission_result(res))
            if not res.ok and res.reason:
                self._warn(res.reason)
            return
        up = _Upload(link, msg.get_srcSystem(), msg.get_srcComponent(), msg.count)
        self._upload = up
        self._request(up)

    def _on_item(self, link, msg, status) -> None:
        mt = getattr(msg, "mission_type", MISSION)
        if mt != MISSION:
            self._ack(link, msg, R.MAV_MISSION_UNSUPPORTED, mt)
            return
        up = self._upload
        if up is None:
            done = self._last_done
            if done is not None and done[:3] == (msg.get_srcSystem(), msg.get_srcComponent(), msg.seq):
                self._ack(link, msg, done[3])                  # our final ACK was lost
            else:
                self._ack(link, msg, R.MAV_MISSION_ERROR)      # no upload in progress
            return
        if not self._from_uploader(msg):
            self._ack(link, msg, R.MAV_MISSION_DENIED)
            return
        if msg.seq >= up.count:
            self._ack(link, msg, R.MAV_MISSION_INVALID_SEQUENCE)   # not part of this mission
            return
        if msg.seq != up.next_seq:
            self._bump("mission_out_of_sequence")
            self._request(up)                                  # drop it, ask for the expected one
            return
        raw = RawItem.from_msg(msg)
        if raw.seq == 0:
            up.raws.append(raw)                                # home: stored, never flown
        else:
            item = convert_item(raw, up.count, status, self.home_lla)
            if isinstance(item, ItemError):
                self._upload = None
                self._bump("missions_refused")
                self._ack(link, msg, item.result)
                self._warn(f"Mission item {raw.seq} refused: {item.reason}")
                return
            up.raws.append(raw)
            up.items.append(item)
        up.next_seq += 1
        up.retries = 0
        if up.next_seq < up.count:
            self._request(up)
            return
        self._complete(link, msg, up)

    def _complete(self, link, msg, up: _Upload) -> None:
        self._upload = None
        if up.items:
            res = self._call(LoadMission(Mission(tuple(up.items))))
            if res.ok:
                self._home_raw, self._raws = up.raws[0], tuple(up.raws[1:])
        else:
            res = self._clear()
        result = mission_result(res)
        self._bump("missions_accepted" if res.ok else "missions_refused")
        self._last_done = (up.sysid, up.compid, up.count - 1, result)
        self._ack(link, msg, result)
        if not res.ok:
            self._warn(res.reason or "Mission refused")

    def _on_ack(self, link, msg, status) -> None:
        # The GCS's ACK ends a download (nothing to do); during our upload an ACK from
        # the uploader cancels it (mavlink.io "Canceling Operations").
        if self._from_uploader(msg):
            self._upload = None
            self._bump("mission_cancelled")

    # ------------------------------------------------------------ download
    def _on_request_list(self, link, msg, status) -> None:
        mt = getattr(msg, "mission_type", MISSION)
        if mt in (FENCE, RALLY):
            self._send(link, self._mav.mission_count_encode(msg.get_srcSystem(),
                                                            msg.get_srcComponent(), 0, mt))
            return
        if mt != MISSION:
            self._ack(link, msg, R.MAV_MISSION_UNSUPPORTED, mt)
            return
        if self._upload is not None:
            self._ack(link, msg, R.MAV_MISSION_DENIED)
            return
        self._send(link, self._mav.mission_count_encode(msg.get_srcSystem(), msg.get_srcComponent(),
                                                        self.count + 1, MISSION))

    def _on_request(self, link, msg, status) -> None:
        mt = getattr(msg, "mission_type", MISSION)
        if mt != MISSION:
            self._ack(link, msg, R.MAV_MISSION_UNSUPPORTED, mt)
            return
        if self._upload is not None:
            self._ack(link, msg, R.MAV_MISSION_DENIED)
            return
        as_int = msg.get_type() == "MISSION_REQUEST_INT"
        seq = msg.seq
        if seq == 0:
            raw = home_item(status, self.home_lla, as_int)
        elif 1 <= seq <= self.count:
            raw = self._raws[seq - 1]
        else:
            self._ack(link, msg, R.MAV_MISSION_INVALID_SEQUENCE)
            return
        current = int(seq >= 1 and seq == getattr(status, "mission_current", 0))
        enc = raw.encode_int if as_int else raw.encode_float
        self._send(link, enc(self._mav, msg.get_srcSystem(), msg.get_srcComponent(), current))

    # ------------------------------------------------------------ clear, current
    def _on_clear_all(self, link, msg, status) -> None:
        mt = getattr(msg, "mission_type", MISSION)
        if mt in (FENCE, RALLY):
            self._ack(link, msg, R.MAV_MISSION_ACCEPTED, mt)   # nothing stored: nothing to clear
            return
        if mt not in (MISSION, ALL):
            self._ack(link, msg, R.MAV_MISSION_UNSUPPORTED, mt)
            return
        if self._upload is not None:
            self._ack(link, msg, R.MAV_MISSION_ERROR, mt)      # as ArduPilot while receiving
            return
        res = self._clear()
        self._ack(link, msg, mission_result(res), mt)
        if not res.ok and res.reason:
            self._warn(res.reason)

    def _on_set_current(self, link, msg, status) -> None:
        res = self.set_current(msg.seq)
        if res.ok:
            # ArduPilot answers with exactly the requested seq (some GCSs use it as the ACK).
            self._send_all(mission_current_message(self._mav, status, msg.seq, self.count))
        else:
            self._warn(res.reason or f"Mission: cannot set item {msg.seq}")
