"""Mission files: QGroundControl ``.plan`` (JSON) and ``QGC WPL 110`` ``.waypoints``.

Pure functions, no sockets. The in-memory form is a list of :class:`Item`, one per
MAVLink MISSION_ITEM_INT, *including* item 0 = home (the ArduPilot convention), so a
list read from either format is exactly what is uploaded and what a download gives.

Numbers
  * x / y are int32 as on the wire: for global frames latitude / longitude in degE7
    (``deg_to_e7`` / ``e7_to_deg``); for MAV_FRAME_MISSION the raw value (rounded to an
    int); for local frames metres * 1e4 (MISSION_ITEM_INT's convention).
  * param1..4 and z are float32 on the wire; :class:`Item` stores them rounded to
    float32 so that a list survives an upload/download unchanged, and ``.plan`` files
    get the shortest decimal that reads back as the same float32 (``10.1``, not
    ``10.100000381469727``). NaN (allowed by MAVLink for "unchanged", e.g. yaw) is
    written as JSON ``null``, as QGroundControl does.

.plan (QGroundControl's file format, docs.qgroundcontrol.com "Plan File Format")
  ``{"fileType": "Plan", "version": 1, "groundStation": ..., "geoFence": {...},
  "rallyPoints": {...}, "mission": {"version": 2, "firmwareType": 3 (ArduPilot),
  "vehicleType": 2 (quadrotor), "cruiseSpeed", "hoverSpeed", "globalPlanAltitudeMode",
  "plannedHomePosition": [lat, lon, alt AMSL], "items": [SimpleItem...]}}``.
  A SimpleItem has ``command``, ``frame``, ``params`` [p1, p2, p3, p4, lat, lon, alt],
  ``autoContinue`` and ``doJumpId``. The home is *not* an item there, so the item at
  index i has MAVLink seq i + 1. DO_JUMP's param1 holds the target's ``doJumpId``
  (QGC's MissionController remaps it to the target's sequence number on load and
  does the reverse on save); this module does the same, and numbers doJumpId = seq,
  so in files it writes the two coincide. ComplexItems (survey grids etc.) are
  QGC-side generators with no MAVLink equivalent and are refused with a clear error;
  geofence and rally points are not read (written empty).

ArduCopter's storage (what a download gives back after an upload) is in
  mission_stored.py, on top of the vehicle's own ``mavlink_bridge.mission_codec``.

.waypoints (QGC WPL 110): read and written by pymavlink's ``mavwp.MAVWPLoader``.
  Note that ``MAVWPLoader.save`` prints every number with ``%f`` (6 decimals): a
  coordinate with a 7th decimal (degE7 not a multiple of 10, ~1 cm) or a tiny param
  does not survive; ``write_waypoints`` checks its output by reading it back and
  warns (:class:`PrecisionWarning`) when anything changed. ``.plan`` is always exact.
"""
from __future__ import annotations

import json
import math
import os
import struct
import warnings
from dataclasses import dataclass, fields, replace
from pathlib import Path

# pymavlink picks its wire version (and the message classes mavwp builds) from this
# variable when it is first imported: set it before any pymavlink import.
os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil, mavwp  # noqa: E402

import numpy as np  # noqa: E402

ml = mavutil.mavlink

# Frames whose x / y are latitude / longitude (degE7 in MISSION_ITEM_INT).
GLOBAL_FRAMES = frozenset({
    ml.MAV_FRAME_GLOBAL, ml.MAV_FRAME_GLOBAL_RELATIVE_ALT, ml.MAV_FRAME_GLOBAL_INT,
    ml.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, ml.MAV_FRAME_GLOBAL_TERRAIN_ALT,
    ml.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
})
LOCAL_FRAMES = frozenset({
    ml.MAV_FRAME_LOCAL_NED, ml.MAV_FRAME_LOCAL_ENU, ml.MAV_FRAME_LOCAL_OFFSET_NED,
    ml.MAV_FRAME_BODY_NED, ml.MAV_FRAME_BODY_OFFSET_NED, ml.MAV_FRAME_BODY_FRD,
    ml.MAV_FRAME_LOCAL_FRD, ml.MAV_FRAME_LOCAL_FLU,
})
LOCAL_SCALE = 1e4  # MISSION_ITEM_INT: local x / y in m * 1e4

MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_TYPE_QUADROTOR = 2


class MissionFileError(ValueError):
    """A file that is not a mission this module can read."""


class PrecisionWarning(UserWarning):
    """A .waypoints file written by mavwp does not read back exactly."""


def f32(v: float) -> float:
    """v rounded to the nearest float32 (as MAVLink carries params and z)."""
    v = float(v)
    if math.isnan(v):
        return math.nan
    try:
        return struct.unpack("<f", struct.pack("<f", v))[0]
    except OverflowError:
        return math.copysign(math.inf, v)


def f32_short(v: float) -> float | None:
    """The shortest decimal (as a Python float) that reads back as float32 v; None for NaN."""
    if math.isnan(v):
        return None
    return float(np.format_float_positional(np.float32(v), unique=True, trim="-")) \
        if math.isfinite(v) else v


def deg_to_e7(deg: float) -> int:
    """Degrees to degE7 (int32), rounded to nearest. Exact inverse of e7_to_deg."""
    return int(round(float(deg) * 1e7))


def e7_to_deg(e7: int) -> float:
    """degE7 to degrees: the double nearest e7 / 10^7 (deg_to_e7 gives e7 back exactly)."""
    return int(e7) / 1e7


def xy_to_int(value: float, frame: int) -> int:
    """A MISSION_ITEM (float) x or y, or a .plan params[4]/[5], to MISSION_ITEM_INT's int."""
    value = float(value)
    if math.isnan(value):
        return 0
    if frame in GLOBAL_FRAMES:
        return deg_to_e7(value)
    if frame in LOCAL_FRAMES:
        return int(round(value * LOCAL_SCALE))
    return int(round(value))


def xy_to_float(value: int, frame: int) -> float:
    """MISSION_ITEM_INT's x or y to the float of MISSION_ITEM / .plan / .waypoints."""
    if frame in GLOBAL_FRAMES:
        return e7_to_deg(value)
    if frame in LOCAL_FRAMES:
        return int(value) / LOCAL_SCALE
    return float(int(value))


@dataclass(frozen=True)
class Item:
    """One MISSION_ITEM_INT (without target ids). See the module doc for units."""

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    mission_type: int = 0

    def __post_init__(self):
        for name in ("seq", "frame", "command", "current", "autocontinue", "x", "y",
                     "mission_type"):
            object.__setattr__(self, name, int(getattr(self, name)))
        for name in ("param1", "param2", "param3", "param4", "z"):
            object.__setattr__(self, name, f32(getattr(self, name)))

    # NaN params are legal ("unchanged"); compare them as equal so round trips compare.
    def key(self) -> tuple:
        return tuple("nan" if isinstance(v, float) and math.isnan(v) else v
                     for v in (getattr(self, f.name) for f in fields(self)))

    def __eq__(self, other):
        return isinstance(other, Item) and self.key() == other.key()

    def __hash__(self):
        return hash(self.key())

    @property
    def params(self) -> tuple[float, float, float, float]:
        return (self.param1, self.param2, self.param3, self.param4)

    @property
    def lat(self) -> float:
        return e7_to_deg(self.x)

    @property
    def lon(self) -> float:
        return e7_to_deg(self.y)

    @property
    def has_position(self) -> bool:
        """True when x / y are a real lat/lon (not the "here" 0/0 and not a DO_ item)."""
        return self.frame in GLOBAL_FRAMES and (self.x != 0 or self.y != 0)

    @property
    def name(self) -> str:
        e = ml.enums["MAV_CMD"].get(self.command)
        return e.name.removeprefix("MAV_CMD_") if e else f"CMD_{self.command}"

    # ---- MAVLink messages ------------------------------------------------
    def to_int_msg(self, target_system: int, target_component: int):
        return ml.MAVLink_mission_item_int_message(
            target_system, target_component, self.seq, self.frame, self.command, self.current,
            self.autocontinue, self.param1, self.param2, self.param3, self.param4,
            self.x, self.y, self.z, self.mission_type)

    def to_float_msg(self, target_system: int, target_component: int):
        return ml.MAVLink_mission_item_message(
            target_system, target_component, self.seq, self.frame, self.command, self.current,
            self.autocontinue, self.param1, self.param2, self.param3, self.param4,
            xy_to_float(self.x, self.frame), xy_to_float(self.y, self.frame), self.z,
            self.mission_type)

    @classmethod
    def from_msg(cls, m) -> "Item":
        """From a MISSION_ITEM_INT or a (legacy, float) MISSION_ITEM."""
        integer = m.get_type() == "MISSION_ITEM_INT"
        x = int(m.x) if integer else xy_to_int(m.x, m.frame)
        y = int(m.y) if integer else xy_to_int(m.y, m.frame)
        return cls(m.seq, m.frame, m.command, m.current, m.autocontinue, m.param1, m.param2,
                   m.param3, m.param4, x, y, m.z, getattr(m, "mission_type", 0) or 0)


def home_item(lat: float, lon: float, alt_amsl: float) -> Item:
    """Item 0 as ArduPilot keeps it: a NAV_WAYPOINT in the global (AMSL) frame, current."""
    return Item(0, ml.MAV_FRAME_GLOBAL, ml.MAV_CMD_NAV_WAYPOINT, current=1,
                x=deg_to_e7(lat), y=deg_to_e7(lon), z=alt_amsl)


def renumber(items: list[Item]) -> list[Item]:
    return [replace(it, seq=i) for i, it in enumerate(items)]


# ---------------------------------------------------------------------------
# .plan
# ---------------------------------------------------------------------------
def _num(v) -> float:
    return math.nan if v is None else float(v)


def read_plan(path) -> list[Item]:
    """A QGC .plan file to items (item 0 = plannedHomePosition)."""
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise MissionFileError(f"{path}: not JSON: {exc}") from None
    return plan_to_items(doc, str(path))


def plan_to_items(doc: dict, where: str = ".plan") -> list[Item]:
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise MissionFileError(f"{where}: fileType is not \"Plan\"")
    if doc.get("version") != 1:
        raise MissionFileError(f"{where}: unsupported plan version {doc.get('version')!r}")
    mission = doc.get("mission")
    if not isinstance(mission, dict) or not isinstance(mission.get("items"), list):
        raise MissionFileError(f"{where}: no mission.items")
    if mission.get("version") != 2:
        raise MissionFileError(f"{where}: unsupported mission version {mission.get('version')!r}")
    home = mission.get("plannedHomePosition")
    if not (isinstance(home, list) and len(home) == 3):
        raise MissionFileError(f"{where}: mission.plannedHomePosition must be [lat, lon, alt]")
    items = [home_item(*(float(v) for v in home))]
    jump_ids: dict[int, int] = {}
    for i, raw in enumerate(mission["items"]):
        seq = i + 1
        if raw.get("type") != "SimpleItem":
            raise MissionFileError(
                f"{where}: item {i} is a {raw.get('type')!r} "
                f"({raw.get('complexItemType', '?')}); only SimpleItems are supported "
                "(in QGC, load the plan, upload it and download it to a .plan to flatten it)")
        try:
            params = [_num(v) for v in raw["params"]]
            frame = int(raw["frame"])
            command = int(raw["command"])
            auto = 1 if raw.get("autoContinue", True) else 0
        except (KeyError, TypeError, ValueError) as exc:
            raise MissionFileError(f"{where}: item {i}: bad or missing field {exc}") from None
        if len(params) != 7:
            raise MissionFileError(f"{where}: item {i}: params must have 7 values")
        if "doJumpId" in raw:
            jump_ids[int(raw["doJumpId"])] = seq
        items.append(Item(seq, frame, command, 0, auto, *params[:4],
                          xy_to_int(params[4], frame), xy_to_int(params[5], frame),
                          params[6]))
    # DO_JUMP: param1 is the target's doJumpId in the file; the target's seq on the wire.
    for k, it in enumerate(items):
        if it.command == ml.MAV_CMD_DO_JUMP:
            target = int(it.param1)
            if target not in jump_ids:
                raise MissionFileError(f"{where}: DO_JUMP (item {it.seq - 1}) targets doJumpId "
                                       f"{target}, which no item has")
            items[k] = replace(it, param1=jump_ids[target])
    return items


def items_to_plan(items: list[Item], home: tuple[float, float, float] | None = None,
                  cruise_speed: float = 15.0, hover_speed: float = 5.0) -> dict:
    """items (item 0 = home) to a .plan document. home overrides item 0 (lat, lon, alt AMSL)."""
    if not items:
        raise MissionFileError("no items (item 0, the home, is needed at least)")
    items = renumber(items)
    if home is None:
        h = items[0]
        home = (h.lat, h.lon, f32_short(h.z))
    out = []
    for it in items[1:]:
        p1 = it.param1
        if it.command == ml.MAV_CMD_DO_JUMP:
            p1 = float(int(p1))  # doJumpId of the target == its seq (numbered so below)
        params = [f32_short(p1), f32_short(it.param2), f32_short(it.param3),
                  f32_short(it.param4),
                  xy_to_float(it.x, it.frame), xy_to_float(it.y, it.frame), f32_short(it.z)]
        out.append({
            "autoContinue": bool(it.autocontinue),
            "command": it.command,
            "doJumpId": it.seq,
            "frame": it.frame,
            "params": params,
            "type": "SimpleItem",
        })
    return {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "QGroundControl",
        "mission": {
            "cruiseSpeed": cruise_speed,
            "firmwareType": MAV_AUTOPILOT_ARDUPILOTMEGA,
            "globalPlanAltitudeMode": 1,
            "hoverSpeed": hover_speed,
            "items": out,
            "plannedHomePosition": [float(home[0]), float(home[1]), float(home[2])],
            "vehicleType": MAV_TYPE_QUADROTOR,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }


def write_plan(path, items: list[Item], home: tuple[float, float, float] | None = None) -> None:
    doc = items_to_plan(items, home)
    Path(path).write_text(json.dumps(doc, indent=4, allow_nan=False) + "\n", encoding="utf-8")


# ---------------------------------------------------------------------------
# .waypoints (QGC WPL 110) through pymavlink's mavwp
# ---------------------------------------------------------------------------
def read_waypoints(path) -> list[Item]:
    loader = mavwp.MAVWPLoader()
    try:
        loader.load(str(path))
    except (mavwp.MAVWPError, ValueError) as exc:
        raise MissionFileError(f"{path}: {getattr(exc, 'message', exc)}") from None
    return [Item.from_msg(loader.wp(i)) for i in range(loader.count())]


def write_waypoints(path, items: list[Item]) -> None:
    """Write with MAVWPLoader.save; warn (PrecisionWarning) if it does not read back exactly."""
    items = renumber(items)
    loader = mavwp.MAVWPLoader()
    for it in items:
        loader.add(it.to_float_msg(0, 0))
    loader.save(str(path))
    back = read_waypoints(path)
    bad = [a.seq for a, b in zip(items, back) if a != b]
    if bad or len(back) != len(items):
        warnings.warn(f"{path}: mavwp's QGC WPL writer keeps 6 decimals; items {bad} changed "
                      "(≤ 0.11 m in position). Use a .plan file for an exact copy.",
                      PrecisionWarning, stacklevel=2)


# ---------------------------------------------------------------------------
# Either
# ---------------------------------------------------------------------------
def file_kind(path) -> str:
    """'plan' or 'waypoints', by extension, else by content."""
    ext = Path(path).suffix.lower()
    if ext == ".plan":
        return "plan"
    if ext in (".waypoints", ".txt", ".mission", ".wpl"):
        return "waypoints"
    try:
        head = Path(path).read_text(encoding="utf-8").lstrip()[:64]
    except OSError:
        head = ""
    if head.startswith("{"):
        return "plan"
    if head.startswith("QGC WPL"):
        return "waypoints"
    raise MissionFileError(f"{path}: neither a .plan (JSON) nor a QGC WPL .waypoints file")


def read_mission(path) -> list[Item]:
    """A .plan or .waypoints file to items, item 0 = home."""
    items = read_plan(path) if file_kind(path) == "plan" else read_waypoints(path)
    if not items:
        raise MissionFileError(f"{path}: no items")
    return items


def write_mission(path, items: list[Item], home=None) -> None:
    """To .plan or .waypoints by the extension (anything not .plan is written as QGC WPL)."""
    if Path(path).suffix.lower() == ".plan":
        write_plan(path, items, home)
    else:
        write_waypoints(path, items)


__all__ = ["Item", "MissionFileError", "PrecisionWarning", "GLOBAL_FRAMES", "deg_to_e7",
           "e7_to_deg", "xy_to_int", "xy_to_float", "f32", "home_item", "renumber",
           "read_plan", "plan_to_items", "items_to_plan", "write_plan", "read_waypoints",
           "write_waypoints", "file_kind", "read_mission", "write_mission"]
