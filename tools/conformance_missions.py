"""Mission-protocol exchanges for the conformance scenarios (tools/conformance.py).

Unlike tools/mavlink_link.py, which hides what a vehicle does differently, these
functions record it: which message asked for which item, what was acknowledged, what a
download returns, what was said. Everything returned is JSON-ready and free of timing,
so two recordings of the same vehicle are equal.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import mission_files as mf
from conformance_probe import Probe, ml, result_name

#: an item as a tuple: (frame, command, p1, p2, p3, p4, x, y, z), seq = its index
ItemT = tuple
EARTH_R_M = 6378137.0
EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


@dataclass(frozen=True)
class Ctx:
    home: tuple[float, float, float]       # deg, deg, m AMSL: the vehicle's --home
    flight_timeout_s: float = 180.0        # wall seconds a flight scenario may take


def offset(home, north_m: float, east_m: float) -> tuple[int, int]:
    """degE7 lat/lon north_m / east_m from home (flat earth: tens of metres)."""
    lat = home[0] + math.degrees(north_m / EARTH_R_M)
    lon = home[1] + math.degrees(east_m / (EARTH_R_M * math.cos(math.radians(home[0]))))
    return round(lat * 1e7), round(lon * 1e7)


def wp(home, north_m: float, east_m: float, alt_m: float, cmd=ml.MAV_CMD_NAV_WAYPOINT,
       p1: float = 0.0) -> ItemT:
    x, y = offset(home, north_m, east_m)
    return (ml.MAV_FRAME_GLOBAL_RELATIVE_ALT, cmd, p1, 0.0, 0.0, 0.0, x, y, alt_m)


def home_item(home) -> ItemT:
    return (ml.MAV_FRAME_GLOBAL, ml.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, 0,
            round(home[0] * 1e7), round(home[1] * 1e7), home[2])


def takeoff_item(alt_m: float) -> ItemT:
    return (ml.MAV_FRAME_GLOBAL_RELATIVE_ALT, ml.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt_m)


def do_item(cmd: int, *params: float) -> ItemT:
    q = (list(params) + [0.0] * 4)[:4]
    return (ml.MAV_FRAME_MISSION, cmd, *q, 0, 0, 0.0)


def example(name: str) -> list[ItemT]:
    """examples/<name>.waypoints as item tuples."""
    return [(i.frame, i.command, i.param1, i.param2, i.param3, i.param4, i.x, i.y, i.z)
            for i in mf.read_mission(EXAMPLES / f"{name}.waypoints")]


def f4(v: float):
    """A float32 value as JSON keeps it: 4 decimals, NaN as the string 'nan'."""
    return "nan" if math.isnan(v) else round(float(v), 4)


def item_key(m) -> list:
    """What a downloaded MISSION_ITEM_INT says, timing-free."""
    return [m.seq, m.frame, m.command, m.current, m.autocontinue, f4(m.param1), f4(m.param2),
            f4(m.param3), f4(m.param4), int(m.x), int(m.y), f4(m.z)]


def send_item(p: Probe, seq: int, it: ItemT, as_float: bool = False,
              mission_type: int = ml.MAV_MISSION_TYPE_MISSION, send_seq: int | None = None):
    frame, cmd, p1, p2, p3, p4, x, y, z = it
    s = seq if send_seq is None else send_seq
    if as_float:
        fx = x / 1e7 if frame in (0, 3, 10, 5, 6, 11) else float(x)
        fy = y / 1e7 if frame in (0, 3, 10, 5, 6, 11) else float(y)
        p.send("mission_item", p.sysid, p.compid, s, frame, cmd, 0, 1, p1, p2, p3, p4,
               fx, fy, z, mission_type)
    else:
        p.send("mission_item_int", p.sysid, p.compid, s, frame, cmd, 0, 1, p1, p2, p3, p4,
               int(x), int(y), z, mission_type)


def upload(p: Probe, items: list[ItemT], as_float: bool = False,
           mission_type: int = ml.MAV_MISSION_TYPE_MISSION, stop_after: int | None = None,
           wrong_seq_once: int | None = None, timeout: float = 20.0) -> dict:
    """Upload items (item 0 = home) and record the exchange.

    stop_after: answer only that many requests, then stay silent (an abandoned upload:
    the result says whether the vehicle gave up with an ack or a text).
    wrong_seq_once: answer the first request for this seq with the next item's seq.
    """
    t0 = time.monotonic()
    p.send("mission_count", p.sysid, p.compid, len(items), mission_type, 0)
    req_types, seqs, acks = set(), [], []
    answered = 0
    wrong_done = False
    deadline = t0 + timeout
    while time.monotonic() < deadline:
        m = p.recv(["MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"],
                   deadline - time.monotonic())
        if m is None:
            break
        if m.get_type() == "MISSION_ACK":
            acks.append(result_name("MAV_MISSION_RESULT", m.type))
            if m.type not in (ml.MAV_MISSION_INVALID_SEQUENCE, ml.MAV_MISSION_DENIED):
                break
            continue
        req_types.add(m.get_type())
        if m.seq not in seqs:
            seqs.append(m.seq)
        if stop_after is not None and answered >= stop_after:
            continue
        if not 0 <= m.seq < len(items):
            continue
        if wrong_seq_once == m.seq and not wrong_done:
            wrong_done = True
            send_item(p, m.seq, items[min(m.seq + 1, len(items) - 1)], as_float, mission_type,
                      send_seq=m.seq + 1)
            continue
        send_item(p, m.seq, items[m.seq], as_float, mission_type)
        answered += 1
    p.pump(0.5)                         # texts after the ack ('Flight plan received')
    return {"requested_with": sorted(req_types), "seqs": seqs, "acks": acks,
            "texts": texts_of_interest(p.texts_since(t0))}


def download(p: Probe, mission_type: int = ml.MAV_MISSION_TYPE_MISSION,
             timeout: float = 3.0) -> dict:
    """MISSION_REQUEST_LIST, then every item with MISSION_REQUEST_INT; the result holds
    the count and each item (item_key), or where it stopped."""
    for _ in range(3):
        p.send("mission_request_list", p.sysid, p.compid, mission_type)
        c = p.recv(["MISSION_COUNT", "MISSION_ACK"], timeout)
        if c is not None:
            break
    if c is None:
        return {"count": None}
    if c.get_type() == "MISSION_ACK":
        return {"count": None, "ack": result_name("MAV_MISSION_RESULT", c.type)}
    out = {"count": c.count, "items": []}
    for seq in range(c.count):
        it = None
        for _ in range(3):
            p.send("mission_request_int", p.sysid, p.compid, seq, mission_type)
            it = p.recv(["MISSION_ITEM_INT", "MISSION_ACK"], timeout,
                        lambda m: m.get_type() == "MISSION_ACK" or m.seq == seq)
            if it is not None:
                break
        if it is None or it.get_type() == "MISSION_ACK":
            out["stopped_at"] = seq
            if it is not None:
                out["ack"] = result_name("MAV_MISSION_RESULT", it.type)
            return out
        out["items"].append(item_key(it))
    p.send("mission_ack", p.sysid, p.compid, ml.MAV_MISSION_ACCEPTED, mission_type, 0)
    return out


def clear(p: Probe, mission_type: int = ml.MAV_MISSION_TYPE_MISSION) -> str:
    p.send("mission_clear_all", p.sysid, p.compid, mission_type)
    a = p.recv("MISSION_ACK", 3.0)
    return result_name("MAV_MISSION_RESULT", None if a is None else a.type)


def home_check(d: dict, home: tuple[float, float, float]) -> dict:
    """Replace item 0's position in a download by whether it is the vehicle's home (the
    last digits of a GPS home are the vehicle's business)."""
    items = d.get("items") or []
    if items and items[0][0] == 0:
        it = items[0]
        near = (abs(it[9] / 1e7 - home[0]) < 2e-5 and abs(it[10] / 1e7 - home[1]) < 2e-5
                and abs(it[11] - home[2]) < 1.0)
        items[0] = it[:9] + ["home" if near else "not home"] * 3
    return d


#: STATUSTEXT an ArduCopter sends about its sensors, estimator and boot: not compared
NOISE = ("EKF", "AHRS", "GPS ", "PreArm", "Field Elevation", "RCInput", "Barometer",
         "Calibrating", "ArduPilot Ready", "MAG", "IMU", "RC7", "Frame", "ArduCopter V",
         "Initialising", "u-blox", "SIM Hit ground", "Logging", "Failed to", "Home",
         "Hit ground")


def texts_of_interest(texts: list[str]) -> list[str]:
    return [t for t in texts if not t.startswith(NOISE) and not _is_hex_id(t)]


def _is_hex_id(t: str) -> bool:
    return len(t) >= 24 and all(c in "0123456789abcdefABCDEF" for c in t)


def mission_state(p: Probe) -> list | None:
    """The last MISSION_CURRENT as [seq, total, mission_state]."""
    m = p.recv("MISSION_CURRENT", 3.0)
    return None if m is None else [m.seq, m.total, m.mission_state]


# ---------------------------------------------------------------------------- scenarios
MISSION_SCENARIOS: list = []


def mission_scenario(fn):
    MISSION_SCENARIOS.append(fn)
    return fn


def mis_total(p: Probe):
    v = p.param("MIS_TOTAL")
    return None if v is None else int(v.param_value)


@mission_scenario
def mission_round_trip(p: Probe, ctx: Ctx) -> dict:
    """The examples uploaded as MISSION_ITEM_INT and downloaded: what is stored."""
    out = {}
    for name in ("square", "jump", "survey"):
        up = upload(p, example(name))
        out[name] = {"upload": up, "download": home_check(download(p), ctx.home),
                     "MIS_TOTAL": mis_total(p)}
    return out


@mission_scenario
def mission_float_upload(p: Probe, ctx: Ctx) -> dict:
    """square as legacy float MISSION_ITEMs: the warning, and float32 lat/lon stored."""
    up = upload(p, example("square"), as_float=True)
    return {"upload": up, "download": home_check(download(p), ctx.home)}


@mission_scenario
def mission_clear(p: Probe, ctx: Ctx) -> dict:
    upload(p, example("square"))
    out = {"clear": clear(p), "MIS_TOTAL": mis_total(p)}
    out["download"] = home_check(download(p), ctx.home)
    out["empty_upload"] = upload(p, [])
    return out


#: one bad item (after home and a take-off) each; a square is stored before each upload
BAD_ITEMS = {
    "unknown_command": (3, 31000, 0, 0, 0, 0, 0, 0, 10.0),
    "do_set_servo": (2, ml.MAV_CMD_DO_SET_SERVO, 5, 1500, 0, 0, 0, 0, 0.0),
    "spline_waypoint": (3, ml.MAV_CMD_NAV_SPLINE_WAYPOINT, 0, 0, 0, 0, -353632610, 1491652300,
                        10.0),
    "local_ned_frame": (1, ml.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, 0, 10, 10, -10.0),
    "latitude_out_of_range": (3, ml.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, 0, 950000000, 1491652300,
                              10.0),
    "jump_to_nowhere": (2, ml.MAV_CMD_DO_JUMP, 40, 1, 0, 0, 0, 0, 0.0),
    "negative_loiter_time": (3, ml.MAV_CMD_NAV_LOITER_TIME, -5, 0, 0, 0, -353632610,
                             1491652300, 10.0),
}


@mission_scenario
def mission_bad_items(p: Probe, ctx: Ctx) -> dict:
    out = {}
    for name, item in BAD_ITEMS.items():
        upload(p, example("square"))
        up = upload(p, [home_item(ctx.home), takeoff_item(10.0), item])
        d = download(p)
        out[name] = {"acks": up["acks"], "texts": up["texts"], "count_after": d.get("count"),
                     "stored": (d.get("items") or [None])[-1] if d.get("count") == 3 else None}
    return out


@mission_scenario
def mission_sequence_errors(p: Probe, ctx: Ctx) -> dict:
    out = {"wrong_seq": upload(p, example("square"), wrong_seq_once=2)}
    out["wrong_seq_count"] = download(p).get("count")
    upload(p, example("square"))
    out["abandoned"] = upload(p, example("survey"), stop_after=2, timeout=15.0)
    d = download(p)
    out["abandoned_count"] = d.get("count")
    out["too_many"] = upload(p, [home_item(ctx.home)] * 2000, stop_after=0, timeout=3.0)
    return out


@mission_scenario
def mission_set_current(p: Probe, ctx: Ctx) -> dict:
    upload(p, example("square"))
    out = {}
    p.send("mission_set_current", p.sysid, p.compid, 3)
    p.pump(0.5)
    out["set_current_3"] = mission_state(p)
    out["do_set_2"] = p.command(ml.MAV_CMD_DO_SET_MISSION_CURRENT, 2)
    p.pump(0.5)
    out["after_do_set_2"] = mission_state(p)
    out["do_set_99"] = p.command(ml.MAV_CMD_DO_SET_MISSION_CURRENT, 99)
    p.pump(0.5)
    out["after_do_set_99"] = mission_state(p)
    return out


@mission_scenario
def mission_other_types(p: Probe, ctx: Ctx) -> dict:
    out = {}
    for name, t in (("fence", ml.MAV_MISSION_TYPE_FENCE), ("rally", ml.MAV_MISSION_TYPE_RALLY)):
        out[name] = {"download": download(p, t), "clear": clear(p, t)}
    out["all_clear"] = clear(p, ml.MAV_MISSION_TYPE_ALL)
    out["mission_after_all_clear"] = download(p).get("count")
    return out
