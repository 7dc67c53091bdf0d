#!/usr/bin/env python3
"""Mission runner: upload / download / clear / fly a mission over MAVLink, as a GCS does.

Works unchanged against any MAVLink endpoint that speaks the mission protocol: this
emulator (``fc-sim`` sends to udpout:127.0.0.1:14550, so listen with
``--connect udpin:127.0.0.1:14550``) or a real ArduCopter (``udpin:...``, ``udpout:...``,
``tcp:host:port``, ``/dev/ttyUSB0 --baud 57600``).

    python tools/mission.py upload examples/square.plan --connect udpin:127.0.0.1:14550
    python tools/mission.py download got.plan --connect udpin:127.0.0.1:14550
    python tools/mission.py clear --connect udpin:127.0.0.1:14550
    python tools/mission.py fly examples/square.plan --connect udpin:127.0.0.1:14550 --plot sq.png
    python tools/mission.py demo --speedup 5        # starts its own fc-sim

Files: QGroundControl ``.plan`` or ``QGC WPL 110`` ``.waypoints`` (see mission_files.py).
"""
from __future__ import annotations

import os

# pymavlink chooses the wire version (MAVLink 1 or 2 message classes) from MAVLINK20 at
# import time; MAVLink 2 is needed for mission_type and is what fc-sim and ArduPilot speak.
os.environ["MAVLINK20"] = "1"

import math  # noqa: E402
import socket  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402
from pathlib import Path  # noqa: E402

import click  # noqa: E402
import numpy as np  # noqa: E402
import pymap3d  # noqa: E402
from pymavlink import mavutil  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import mission_files as mf  # noqa: E402

ml = mavutil.mavlink
ROOT = Path(__file__).resolve().parents[1]
GCS_SYSID = 255
GCS_COMPID = ml.MAV_COMP_ID_MISSIONPLANNER
MAV_CMD_NAV_LAST = 95          # MAV_CMD ids below this are NAV commands (MAVLink convention)
ON_GROUND_ENDINGS = (ml.MAV_CMD_NAV_LAND, ml.MAV_CMD_NAV_RETURN_TO_LAUNCH)


class MissionError(click.ClickException):
    """A protocol failure or refusal; exit status 1 with the message."""


def result_name(code: int) -> str:
    e = ml.enums["MAV_MISSION_RESULT"].get(code)
    return e.name if e else f"MAV_MISSION_RESULT {code}"


def cmd_result_name(code: int) -> str:
    e = ml.enums["MAV_RESULT"].get(code)
    return e.name if e else f"MAV_RESULT {code}"


# ---------------------------------------------------------------------------
# Link: a pymavlink connection with the vehicle found, GCS heartbeats and filtering
# ---------------------------------------------------------------------------
class Link:
    def __init__(self, url: str, baud: int = 57600, log=click.echo, quiet: bool = False):
        self.url = url
        self.log = log
        self.quiet = quiet
        self.m = mavutil.mavlink_connection(url, baud=baud, source_system=GCS_SYSID,
                                            source_component=GCS_COMPID)
        self.target_system = 0
        self.target_component = 0
        self._last_hb = 0.0
        self.armed: bool | None = None
        self.mode: str | None = None
        self.custom_mode: int | None = None
        self.home: tuple[float, float, float] | None = None   # from HOME_POSITION
        self.last_gpi = None

    def close(self):
        try:
            self.m.close()
        except Exception:  # noqa: BLE001 - closing a dead link is not an error
            pass

    def heartbeat(self, force: bool = False) -> None:
        now = time.monotonic()
        if force or now - self._last_hb >= 1.0:
            self._last_hb = now
            self.m.mav.heartbeat_send(ml.MAV_TYPE_GCS, ml.MAV_AUTOPILOT_INVALID, 0, 0,
                                      ml.MAV_STATE_ACTIVE)

    def _from_vehicle(self, msg) -> bool:
        if not self.target_system:
            return True
        if msg.get_srcSystem() != self.target_system:
            return False
        tgt = getattr(msg, "target_system", None)
        return tgt in (None, 0, GCS_SYSID)

    def _track(self, msg) -> None:
        t = msg.get_type()
        if t == "HEARTBEAT" and msg.get_srcComponent() == self.target_component:
            self.armed = bool(msg.base_mode & ml.MAV_MODE_FLAG_SAFETY_ARMED)
            self.custom_mode = msg.custom_mode
            self.mode = mavutil.mode_string_v10(msg)
        elif t == "STATUSTEXT" and not self.quiet:
            self.log(f"  vehicle: {msg.text}")
        elif t == "HOME_POSITION":
            self.home = (msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0)
        elif t == "GLOBAL_POSITION_INT":
            self.last_gpi = msg

    def recv(self, types, timeout: float):
        """The next message from the vehicle of one of types (None = any), or None at timeout."""
        deadline = time.monotonic() + timeout
        while True:
            self.heartbeat()
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            msg = self.m.recv_match(blocking=True, timeout=min(left, 0.1))
            if msg is None or msg.get_type() == "BAD_DATA" or not self._from_vehicle(msg):
                continue
            self._track(msg)
            if types is None or msg.get_type() in types:
                return msg

    def wait_vehicle(self, timeout: float = 15.0) -> None:
        """Wait for an autopilot's HEARTBEAT (not another GCS's) and target it."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.heartbeat(force=True)
            hb = self.recv({"HEARTBEAT"}, min(1.0, max(0.01, deadline - time.monotonic())))
            if hb is None or hb.type == ml.MAV_TYPE_GCS or \
                    hb.autopilot == ml.MAV_AUTOPILOT_INVALID:
                continue
            self.target_system, self.target_component = hb.get_srcSystem(), hb.get_srcComponent()
            self.m.target_system, self.m.target_component = self.target_system, self.target_component
            self._track(hb)
            return
        raise MissionError(f"no vehicle heartbeat on {self.url} within {timeout:g} s")

    # ---- commands ---------------------------------------------------------
    def command(self, cmd: int, *params: float, timeout: float = 2.0, retries: int = 3,
                wait_ack: bool = True) -> int | None:
        """COMMAND_LONG with retries; the COMMAND_ACK result (None when nothing answered)."""
        p = list(params) + [0.0] * (7 - len(params))
        for attempt in range(retries + 1):
            self.m.mav.command_long_send(self.target_system, self.target_component, cmd,
                                         attempt, *p)
            if not wait_ack:
                return None
            deadline = time.monotonic() + timeout
            while True:
                ack = self.recv({"COMMAND_ACK"}, deadline - time.monotonic())
                if ack is None:
                    break
                if ack.command != cmd:
                    continue
                if ack.result == ml.MAV_RESULT_IN_PROGRESS:
                    deadline = time.monotonic() + timeout
                    continue
                return ack.result
        return None

    def request_streams(self) -> None:
        """Ask for position and mission progress: SET_MESSAGE_INTERVAL, plus ArduPilot's streams."""
        for msg_id, hz in ((ml.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 5.0),
                           (ml.MAVLINK_MSG_ID_MISSION_CURRENT, 2.0),
                           (ml.MAVLINK_MSG_ID_HOME_POSITION, 0.5)):
            self.command(ml.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz, wait_ack=False)
        for stream, hz in ((ml.MAV_DATA_STREAM_POSITION, 5), (ml.MAV_DATA_STREAM_EXTENDED_STATUS, 2)):
            self.m.mav.request_data_stream_send(self.target_system, self.target_component,
                                                stream, hz, 1)

    def set_mode(self, name: str, timeout: float = 5.0) -> None:
        mapping = {v: k for k, v in mavutil.mode_mapping_acm.items()}   # ArduCopter name -> number
        if name not in mapping:
            raise MissionError(f"unknown ArduCopter mode {name}")
        custom = mapping[name]
        res = self.command(ml.MAV_CMD_DO_SET_MODE, ml.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom)
        if res not in (ml.MAV_RESULT_ACCEPTED, None):
            if res == ml.MAV_RESULT_UNSUPPORTED:       # older firmware: legacy SET_MODE
                self.m.mav.set_mode_send(self.target_system, ml.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                         custom)
            else:
                raise MissionError(f"mode {name} refused: {cmd_result_name(res)}")
        deadline = time.monotonic() + timeout
        while self.custom_mode != custom:
            if self.recv({"HEARTBEAT"}, deadline - time.monotonic()) is None:
                raise MissionError(f"vehicle did not report mode {name} within {timeout:g} s")

    def arm(self, timeout: float = 60.0) -> None:
        """Arm, retrying while pre-arm checks fail (their STATUSTEXTs are shown), until armed."""
        deadline = time.monotonic() + timeout
        last_res = None
        while time.monotonic() < deadline:
            res = self.command(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1, retries=1)
            last_res = res
            until = time.monotonic() + (3.0 if res == ml.MAV_RESULT_ACCEPTED else 1.0)
            while time.monotonic() < until:
                if self.armed:
                    return
                self.recv({"HEARTBEAT"}, until - time.monotonic())
            if self.armed:
                return
        raise MissionError("vehicle did not arm within "
                           f"{timeout:g} s (last answer: "
                           f"{cmd_result_name(last_res) if last_res is not None else 'none'})")


# ---------------------------------------------------------------------------
# The mission protocol (GCS side)
# ---------------------------------------------------------------------------
def upload(link: Link, items: list[mf.Item], mission_type: int = ml.MAV_MISSION_TYPE_MISSION,
           timeout: float = 1.5, retries: int = 5) -> int:
    """Upload items (item 0 = home); the MAV_MISSION_RESULT of the vehicle's MISSION_ACK.

    MISSION_COUNT, then answer each MISSION_REQUEST_INT with MISSION_ITEM_INT (and a
    legacy MISSION_REQUEST with MISSION_ITEM); on a timeout resend what was sent last.
    """
    items = [mf.Item(**{**_fields(it), "seq": i, "mission_type": mission_type})
             for i, it in enumerate(items)]
    n = len(items)
    ts, tc = link.target_system, link.target_component

    def send_count():
        link.m.mav.mission_count_send(ts, tc, n, mission_type)

    resend = send_count
    resend()
    sent: set[int] = set()
    tries = 0
    while True:
        msg = link.recv({"MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"}, timeout)
        if msg is None:
            tries += 1
            if tries > retries:
                what = "MISSION_COUNT" if not sent else f"item {max(sent)}"
                raise MissionError(f"upload: no answer from the vehicle after {retries} retries "
                                   f"(last sent: {what})")
            resend()
            continue
        if (getattr(msg, "mission_type", 0) or 0) != mission_type:
            continue
        if msg.get_type() == "MISSION_ACK":
            if msg.type == ml.MAV_MISSION_ACCEPTED and n and (n - 1) not in sent:
                continue               # a stale ACK of an earlier transaction
            return msg.type
        seq = msg.seq
        if not 0 <= seq < n:
            continue                    # not ours to answer; the vehicle will time out and retry
        tries = 0
        legacy = msg.get_type() == "MISSION_REQUEST"

        def send_item(seq=seq, legacy=legacy):
            it = items[seq]
            m = it.to_float_msg(ts, tc) if legacy else it.to_int_msg(ts, tc)
            link.m.mav.send(m)

        resend = send_item
        resend()
        sent.add(seq)


def _fields(it: mf.Item) -> dict:
    return {k: getattr(it, k) for k in mf.Item.__dataclass_fields__}


def download(link: Link, mission_type: int = ml.MAV_MISSION_TYPE_MISSION, timeout: float = 1.5,
             retries: int = 5) -> list[mf.Item]:
    """MISSION_REQUEST_LIST, MISSION_REQUEST_INT for every seq, MISSION_ACK."""
    ts, tc = link.target_system, link.target_component
    count = None
    for _ in range(retries + 1):
        link.m.mav.mission_request_list_send(ts, tc, mission_type)
        msg = link.recv({"MISSION_COUNT"}, timeout)
        if msg is not None and (getattr(msg, "mission_type", 0) or 0) == mission_type:
            count = msg.count
            break
    if count is None:
        raise MissionError(f"download: no MISSION_COUNT after {retries} retries")
    items = []
    for seq in range(count):
        got = None
        for attempt in range(retries + 1):
            if attempt < (retries + 1) // 2 + 1:
                link.m.mav.mission_request_int_send(ts, tc, seq, mission_type)
            else:                                      # a vehicle that only knows the old one
                link.m.mav.mission_request_send(ts, tc, seq, mission_type)
            deadline = time.monotonic() + timeout
            while got is None:
                msg = link.recv({"MISSION_ITEM_INT", "MISSION_ITEM"}, deadline - time.monotonic())
                if msg is None:
                    break
                if msg.seq == seq and (getattr(msg, "mission_type", 0) or 0) == mission_type:
                    got = mf.Item.from_msg(msg)
            if got is not None:
                break
        if got is None:
            raise MissionError(f"download: item {seq} of {count} not received after "
                               f"{retries} retries")
        items.append(got)
    link.m.mav.mission_ack_send(ts, tc, ml.MAV_MISSION_ACCEPTED, mission_type)
    return items


def clear(link: Link, mission_type: int = ml.MAV_MISSION_TYPE_MISSION, timeout: float = 1.5,
          retries: int = 5) -> int:
    ts, tc = link.target_system, link.target_component
    for _ in range(retries + 1):
        link.m.mav.mission_clear_all_send(ts, tc, mission_type)
        msg = link.recv({"MISSION_ACK"}, timeout)
        if msg is not None and (getattr(msg, "mission_type", 0) or 0) == mission_type:
            return msg.type
    raise MissionError(f"clear: no MISSION_ACK after {retries} retries")


# ---------------------------------------------------------------------------
# Mission geometry: expected order (DO_JUMPs unrolled), planned polyline, cross-track
# ---------------------------------------------------------------------------
def is_nav(it: mf.Item) -> bool:
    return it.command < MAV_CMD_NAV_LAST


def expected_sequence(items: list[mf.Item], max_steps: int = 10000) -> list[int]:
    """Seqs of the NAV items in the order the vehicle flies them (ArduPilot DO_JUMP semantics:
    param1 = target seq, param2 = number of jumps; -1 = forever, here cut at max_steps)."""
    left: dict[int, int] = {}
    out: list[int] = []
    seq, steps = 1, 0
    while 1 <= seq < len(items) and steps < max_steps:
        steps += 1
        it = items[seq]
        if it.command == ml.MAV_CMD_DO_JUMP:
            n = left.setdefault(seq, int(it.param2))
            if n != 0 and 1 <= int(it.param1) < len(items):
                if n > 0:
                    left[seq] = n - 1
                seq = int(it.param1)
                continue
        elif is_nav(it):
            out.append(seq)
        seq += 1
    return out


def ne_of(lat: float, lon: float, origin) -> tuple[float, float]:
    n, e, _ = pymap3d.geodetic2ned(lat, lon, origin[2], origin[0], origin[1], origin[2])
    return float(n), float(e)


def planned_points(items, order, origin, start_ne=(0.0, 0.0)) -> list[tuple[int, float, float]]:
    """(seq, north, east) of the planned path; items without a position stay where they are,
    RTL returns to home (the origin)."""
    pts = [(0, *start_ne)]
    for seq in order:
        it = items[seq]
        if it.command == ml.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            pts.append((seq, 0.0, 0.0))
        elif it.has_position:
            pts.append((seq, *ne_of(it.lat, it.lon, origin)))
        else:
            pts.append((seq, pts[-1][1], pts[-1][2]))
    return pts


def cross_track(track_ne: np.ndarray, poly_ne: np.ndarray) -> np.ndarray:
    """Horizontal distance (m) of every point to the nearest segment of the polyline."""
    if len(track_ne) == 0:
        return np.zeros(0)
    if len(poly_ne) == 1:
        return np.hypot(*(track_ne - poly_ne[0]).T)
    a, b = poly_ne[:-1], poly_ne[1:]
    ab = b - a
    L2 = np.maximum((ab ** 2).sum(axis=1), 1e-12)
    p = track_ne[:, None, :]
    t = np.clip(((p - a) * ab).sum(axis=2) / L2, 0.0, 1.0)
    closest = a + t[..., None] * ab
    return np.sqrt(((p - closest) ** 2).sum(axis=2)).min(axis=1)


# ---------------------------------------------------------------------------
# Fly
# ---------------------------------------------------------------------------
@dataclass
class FlightReport:
    planned: list[int]
    reached: list[tuple[int, float]] = field(default_factory=list)   # (seq, sim s)
    track: list[tuple[float, float, float, float]] = field(default_factory=list)  # t, n, e, alt
    points: list[tuple[int, float, float]] = field(default_factory=list)
    ended: str = ""
    complete: bool = False
    sim_time_s: float = 0.0
    wall_time_s: float = 0.0
    xte_max_m: float = math.nan
    xte_rms_m: float = math.nan

    def summary_lines(self, items) -> list[str]:
        nav_reached = [s for s, _ in self.reached if is_nav(items[s])] if items else []
        lines = [f"mission: {self.ended}",
                 f"waypoints reached: {len(nav_reached)} of {len(self.planned)} planned "
                 f"{nav_reached}",
                 f"planned order: {self.planned}"]
        missing = sorted(set(self.planned) - set(nav_reached))
        if missing:
            lines.append(f"never reached: {missing}")
        lines.append(f"tracking error (cross-track from the planned path): max "
                     f"{self.xte_max_m:.2f} m, RMS {self.xte_rms_m:.2f} m "
                     f"({len(self.track)} samples)")
        ratio = f" ({self.sim_time_s / self.wall_time_s:.1f}x)" if self.wall_time_s > 0 else ""
        lines.append(f"flight time: {self.sim_time_s:.1f} s vehicle time (time_boot_ms), "
                     f"{self.wall_time_s:.1f} s wall{ratio}")
        return lines


def fly(link: Link, items: list[mf.Item], alt_takeoff: float = 10.0, timeout: float = 300.0,
        rtl_at_end: bool = True, log=click.echo) -> FlightReport:
    """Upload, GUIDED, arm, (take off), AUTO + MISSION_START, follow until the end, report."""
    if len(items) < 2:
        raise MissionError("the mission has no items after the home")
    wall0 = time.monotonic()
    link.request_streams()
    log(f"uploading {len(items) - 1} items (+ home) ...")
    res = upload(link, items)
    if res != ml.MAV_MISSION_ACCEPTED:
        raise MissionError(f"upload refused: {result_name(res)}")
    log(f"upload: {result_name(res)}")
    if link.recv({"GLOBAL_POSITION_INT"}, 10.0) is None:
        raise MissionError("no GLOBAL_POSITION_INT from the vehicle (position streams?)")
    link.set_mode("GUIDED")
    log("GUIDED; arming ...")
    link.arm()
    log("armed")
    link.command(ml.MAV_CMD_REQUEST_MESSAGE, ml.MAVLINK_MSG_ID_HOME_POSITION, wait_ack=False)
    g = link.recv({"GLOBAL_POSITION_INT"}, 5.0) or link.last_gpi
    here = (g.lat / 1e7, g.lon / 1e7, g.alt / 1000.0 - g.relative_alt / 1000.0)
    if link.home is None:
        link.recv({"HOME_POSITION"}, 1.0)
    origin = link.home or here
    start_ne = ne_of(here[0], here[1], origin)
    t_boot0 = g.time_boot_ms / 1000.0

    if items[1].command != ml.MAV_CMD_NAV_TAKEOFF:
        log(f"first item is {items[1].name}, not a take-off: GUIDED take-off to {alt_takeoff:g} m")
        r = link.command(ml.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, alt_takeoff)
        if r != ml.MAV_RESULT_ACCEPTED:
            raise MissionError(f"take-off refused: {cmd_result_name(r) if r is not None else 'no answer'}")
        deadline = wall0 + timeout
        while True:
            m = link.recv({"GLOBAL_POSITION_INT"}, max(0.0, deadline - time.monotonic()))
            if m is None:
                raise MissionError("timeout during the GUIDED take-off")
            if m.relative_alt / 1000.0 >= 0.9 * alt_takeoff:
                break
    link.set_mode("AUTO")
    r = link.command(ml.MAV_CMD_MISSION_START, 0, 0)
    if r != ml.MAV_RESULT_ACCEPTED:
        log(f"  note: MISSION_START answered {cmd_result_name(r) if r is not None else 'nothing'}"
            " (continuing in AUTO)")
    log("AUTO: mission started")

    order = expected_sequence(items)
    rep = FlightReport(planned=order)
    rep.points = planned_points(items, order, origin, start_ne)
    last_nav = order[-1] if order else len(items) - 1
    ends_on_ground = items[last_nav].command in ON_GROUND_ENDINGS
    current = None
    last_reached = False
    rtl_sent = False
    next_print = time.monotonic()
    t_sim = t_boot0
    while True:
        now = time.monotonic()
        if now - wall0 > timeout:
            rep.ended = f"timeout after {timeout:g} s wall"
            if rtl_at_end and link.armed:
                try:
                    link.set_mode("RTL", timeout=2.0)
                    rep.ended += " (RTL commanded)"
                except MissionError as exc:
                    rep.ended += f" (RTL failed: {exc.message})"
            break
        m = link.recv({"MISSION_CURRENT", "MISSION_ITEM_REACHED", "GLOBAL_POSITION_INT",
                       "HEARTBEAT"}, 0.2)
        if m is not None:
            t = m.get_type()
            if t == "MISSION_CURRENT":
                current = m.seq
            elif t == "MISSION_ITEM_REACHED":
                if not rep.reached or rep.reached[-1][0] != m.seq or \
                        t_sim - rep.reached[-1][1] > 0.5:
                    rep.reached.append((m.seq, t_sim - t_boot0))
                    name = items[m.seq].name if m.seq < len(items) else "?"
                    log(f"  reached item {m.seq} {name} at {t_sim - t_boot0:.1f} s")
                if m.seq == last_nav and len([s for s, _ in rep.reached if s == last_nav]) >= \
                        order.count(last_nav):
                    last_reached = True
            elif t == "GLOBAL_POSITION_INT":
                t_sim = m.time_boot_ms / 1000.0
                n, e = ne_of(m.lat / 1e7, m.lon / 1e7, origin)
                rep.track.append((t_sim - t_boot0, n, e, m.relative_alt / 1000.0))
        if link.armed is False:
            if last_reached or (current is not None and current >= last_nav and ends_on_ground):
                rep.ended, rep.complete = "complete (landed and disarmed)", True
                if not last_reached:     # ArduCopter ends LAND / RTL by landing, not a REACHED
                    rep.reached.append((last_nav, t_sim - t_boot0))
                    log(f"  item {last_nav} {items[last_nav].name} done: landed and disarmed")
            elif rtl_sent:
                rep.ended, rep.complete = "complete (RTL, landed and disarmed)", True
            else:
                rep.ended = f"vehicle disarmed before the end (current item {current})"
            break
        if last_reached and not ends_on_ground:
            if rtl_at_end and not rtl_sent:
                log("last item reached; RTL")
                link.set_mode("RTL")
                rtl_sent = True
            elif not rtl_at_end:
                rep.ended, rep.complete = "complete (last item reached; --no-rtl)", True
                break
        if time.monotonic() >= next_print:
            next_print += 1.0
            log(_progress_line(link, items, current, t_sim - t_boot0))
    rep.wall_time_s = time.monotonic() - wall0
    if rep.track:
        rep.sim_time_s = rep.track[-1][0]
        tr = np.array([(n, e) for _, n, e, _ in rep.track])
        poly = np.array([(n, e) for _, n, e in rep.points])
        xte = cross_track(tr, poly)
        rep.xte_max_m = float(xte.max())
        rep.xte_rms_m = float(np.sqrt((xte ** 2).mean()))
    return rep


def _progress_line(link: Link, items, current, t_rel: float) -> str:
    g = link.last_gpi
    if g is None:
        return f"  {t_rel:6.1f} s  (no position yet)"
    dist = "   -   "
    name = "-"
    if current is not None and 0 <= current < len(items):
        it = items[current]
        name = f"{current} {it.name}"
        if it.has_position:
            n, e = ne_of(it.lat, it.lon, (g.lat / 1e7, g.lon / 1e7, g.alt / 1000.0))
            dist = f"{math.hypot(n, e):6.1f} m"
    speed = math.hypot(g.vx, g.vy) / 100.0
    return (f"  {t_rel:6.1f} s  item {name:<24} dist {dist}  alt {g.relative_alt / 1000.0:6.1f} m"
            f"  speed {speed:4.1f} m/s  {link.mode or '?'}")


def write_plot(path, rep: FlightReport, title: str = "mission") -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 7))
    if rep.points:
        pe = [e for _, _, e in rep.points]
        pn = [n for _, n, _ in rep.points]
        ax.plot(pe, pn, "--", color="tab:gray", lw=1.2, label="planned path")
        seen = set()
        for seq, n, e in rep.points[1:]:
            if seq in seen:
                continue
            seen.add(seq)
            ax.plot(e, n, "s", color="tab:orange", ms=7)
            ax.annotate(str(seq), (e, n), textcoords="offset points", xytext=(6, 6))
    if rep.track:
        te = [e for _, _, e, _ in rep.track]
        tn = [n for _, n, _, _ in rep.track]
        ax.plot(te, tn, "-", color="tab:blue", lw=1.5, label="flown (GLOBAL_POSITION_INT)")
    ax.plot(0, 0, "k^", ms=9, label="home")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.set_title(f"{title}: max cross-track {rep.xte_max_m:.2f} m, RMS {rep.xte_rms_m:.2f} m")
    ax.legend(loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ---------------------------------------------------------------------------
# CLI
# ---------------------------------------------------------------------------
def connect_options(f):
    f = click.option("--baud", type=int, default=57600, show_default=True,
                     help="Serial baud rate (serial ports only).")(f)
    f = click.option("--connect", "url", required=True, metavar="URL",
                     help="pymavlink connection: udpin:127.0.0.1:14550, udpout:HOST:PORT, "
                          "tcp:HOST:PORT, /dev/ttyUSB0.")(f)
    f = click.option("--wait", "wait_s", type=float, default=15.0, show_default=True,
                     help="Seconds to wait for the vehicle's heartbeat.")(f)
    return f


def open_link(url: str, baud: int, wait_s: float) -> Link:
    try:
        link = Link(url, baud)
    except (OSError, ValueError) as exc:
        raise MissionError(f"cannot open {url}: {exc}") from None
    link.wait_vehicle(wait_s)
    click.echo(f"vehicle {link.target_system}/{link.target_component} on {url}, "
               f"mode {link.mode}")
    return link


def load(path) -> list[mf.Item]:
    try:
        return mf.read_mission(path)
    except (OSError, mf.MissionFileError) as exc:
        raise MissionError(str(exc)) from None


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
def cli():
    """Upload, download, clear and fly missions over MAVLink (fc-sim or a real ArduCopter)."""


@cli.command("upload")
@click.argument("file", type=click.Path(exists=True, dir_okay=False))
@connect_options
def upload_cmd(file, url, baud, wait_s):
    """Upload a .plan or .waypoints FILE."""
    items = load(file)
    link = open_link(url, baud, wait_s)
    try:
        res = upload(link, items)
    finally:
        link.close()
    if res != ml.MAV_MISSION_ACCEPTED:
        raise MissionError(f"upload of {len(items)} items refused: {result_name(res)}")
    click.echo(f"uploaded {len(items)} items (home + {len(items) - 1}): {result_name(res)}")


@cli.command("download")
@click.argument("out", type=click.Path(dir_okay=False))
@connect_options
def download_cmd(out, url, baud, wait_s):
    """Download the vehicle's mission to OUT (.plan, else .waypoints)."""
    link = open_link(url, baud, wait_s)
    try:
        items = download(link)
    finally:
        link.close()
    if not items:
        raise MissionError("the vehicle has no mission (count 0); nothing written")
    mf.write_mission(out, items)
    click.echo(f"downloaded {len(items)} items (home + {len(items) - 1}) to {out}")


@cli.command("clear")
@connect_options
def clear_cmd(url, baud, wait_s):
    """Clear the vehicle's mission (MISSION_CLEAR_ALL)."""
    link = open_link(url, baud, wait_s)
    try:
        res = clear(link)
    finally:
        link.close()
    if res != ml.MAV_MISSION_ACCEPTED:
        raise MissionError(f"clear refused: {result_name(res)}")
    click.echo(f"cleared: {result_name(res)}")


def _fly_and_report(link, file, alt_takeoff, timeout, plot, rtl_at_end) -> FlightReport:
    items = load(file)
    rep = fly(link, items, alt_takeoff, timeout, rtl_at_end)
    click.echo("")
    for line in rep.summary_lines(items):
        click.echo(line)
    if plot:
        write_plot(plot, rep, Path(file).stem)
        click.echo(f"plot: {plot}")
    return rep


@cli.command("fly")
@click.argument("file", type=click.Path(exists=True, dir_okay=False))
@connect_options
@click.option("--alt-takeoff", type=click.FloatRange(0.5, 100), default=10.0, show_default=True,
              help="GUIDED take-off altitude (m) when the mission does not start with TAKEOFF.")
@click.option("--timeout", type=float, default=300.0, show_default=True, help="Wall seconds.")
@click.option("--plot", type=click.Path(dir_okay=False), default=None, help="Write a PNG.")
@click.option("--no-rtl", is_flag=True, help="Do not command RTL at the end / on timeout.")
def fly_cmd(file, url, baud, wait_s, alt_takeoff, timeout, plot, no_rtl):
    """Upload FILE, arm, fly it in AUTO, show progress, summarise (and plot)."""
    link = open_link(url, baud, wait_s)
    try:
        rep = _fly_and_report(link, file, alt_takeoff, timeout, plot, not no_rtl)
    finally:
        link.close()
    if not rep.complete:
        sys.exit(1)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def stop_process(proc: subprocess.Popen, wait_s: float = 5.0) -> None:
    if proc.poll() is not None:
        return
    proc.terminate()
    try:
        proc.wait(wait_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(wait_s)


@cli.command("demo")
@click.option("--speedup", type=click.FloatRange(0.1, 100), default=5.0, show_default=True,
              help="fc-sim's --speedup.")
@click.option("--plot", type=click.Path(dir_okay=False), default="demo_square.png",
              show_default=True)
@click.option("--timeout", type=float, default=180.0, show_default=True, help="Wall seconds.")
@click.option("--mission", "file", type=click.Path(exists=True, dir_okay=False),
              default=str(ROOT / "examples" / "square.plan"), show_default=True)
def demo_cmd(speedup, plot, timeout, file):
    """Start fc-sim, fly examples/square.plan on it, summarise, plot, stop fc-sim."""
    port = free_udp_port()
    url = f"udpin:127.0.0.1:{port}"
    cmd = [sys.executable, "-m", "fcsim.cli", "--speedup", f"{speedup:g}",
           "--gcs", f"udpout:127.0.0.1:{port}"]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT)] + ([os.environ["PYTHONPATH"]] if os.environ.get("PYTHONPATH") else [])))
    click.echo(f"starting: {' '.join(cmd)}")
    with tempfile.TemporaryFile(mode="w+") as out:
        proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=out, stderr=subprocess.STDOUT)
        click.echo(f"fc-sim pid {proc.pid}; GCS link {url}")
        rep = None
        try:
            link = Link(url)
            try:
                deadline = time.monotonic() + 30.0
                while True:
                    if proc.poll() is not None:
                        raise MissionError(f"fc-sim exited with {proc.returncode}")
                    try:
                        link.wait_vehicle(2.0)
                        break
                    except MissionError:
                        if time.monotonic() > deadline:
                            raise
                click.echo(f"vehicle {link.target_system} up, mode {link.mode}")
                rep = _fly_and_report(link, file, 10.0, timeout, plot, True)
            finally:
                link.close()
        except MissionError:
            out.seek(0)
            tail = out.read().splitlines()[-15:]
            if tail:
                click.echo("fc-sim output (last lines):\n  " + "\n  ".join(tail), err=True)
            raise
        finally:
            stop_process(proc)
            click.echo(f"fc-sim stopped (exit {proc.returncode})")
    if rep is None or not rep.complete:
        sys.exit(1)


if __name__ == "__main__":
    cli()
