"""A flight's time series from its log, for the review page (tools/review.py): a DataFlash
log (.bin: pymavlink's DFReader) or a MAVLink telemetry log (.tlog: pymavlink's mavutil),
read into the same names, so the page is the same for both. Times in seconds from boot.

Names (each a dict of equally long lists, "t" first): ``path`` (lat, lon), ``plan`` (lat,
lon of the mission's items), ``alt`` (alt, desired), ``att`` (roll, pitch, yaw and their
desired, deg), ``rate`` (the same for the body rates, deg/s), ``est`` (the adaptive
estimates; DataFlash only), ``motors`` (PWM of motors 1-4, and ``sat``: 1 while the mixer
was at a limit), ``batt`` (volt, amp), ``ekf`` (the innovation test ratios), ``loop``
(worst lateness µs, late ticks), and the events: ``modes`` [(t, name)], ``messages``
[(t, text)].
"""
from __future__ import annotations

import math
from pathlib import Path

from fc.commands import FlightMode

MODE_NAMES = {int(m): m.name for m in FlightMode}
EVENT_NAMES = {10: "armed", 11: "disarmed", 15: "auto armed", 17: "land complete maybe",
               18: "land complete", 28: "not landed"}     # AP_Logger's LogEvent


def _add(series: dict, name: str, t: float, **values) -> None:
    s = series.setdefault(name, {"t": []})
    s["t"].append(t)
    for k, v in values.items():
        s.setdefault(k, []).append(v)


def read_bin(path: str | Path) -> dict:
    from pymavlink import DFReader
    r = DFReader.DFReader_binary(str(path))
    out: dict = {"modes": [], "messages": [], "format": "DataFlash"}
    while True:
        m = r.recv_msg()
        if m is None:
            break
        k = m.get_type()
        t = getattr(m, "TimeUS", 0) / 1e6
        if k == "GPS" and m.Status >= 3:
            _add(out, "path", t, lat=m.Lat, lon=m.Lng)
        elif k == "CMD" and (m.Lat or m.Lng):
            _add(out, "plan", t, lat=m.Lat, lon=m.Lng, seq=m.CNum)
        elif k == "CTUN":
            _add(out, "alt", t, alt=m.Alt, desired=m.DAlt, baro=m.BAlt)
        elif k == "ATT":
            _add(out, "att", t, roll=m.Roll, roll_des=m.DesRoll, pitch=m.Pitch,
                 pitch_des=m.DesPitch, yaw=m.Yaw, yaw_des=m.DesYaw)
        elif k == "RATE":
            _add(out, "rate", t, roll=m.R, roll_des=m.RDes, pitch=m.P, pitch_des=m.PDes,
                 yaw=m.Y, yaw_des=m.YDes)
        elif k == "ABSE":
            _add(out, "est", t, **{c: getattr(m, c) for c in ("Eps", "Eps2", "Rho", "Eta", "Mu",
                                                              "SigZ", "SigR", "SigP", "SigY",
                                                              "DstR", "DstP", "DstY")})
        elif k == "RCOU":
            _add(out, "motors", t, m1=m.C1, m2=m.C2, m3=m.C3, m4=m.C4)
        elif k == "ABSU":
            _add(out, "sat", t, sat=1.0 if m.Lim else 0.0)
        elif k == "BAT":
            _add(out, "batt", t, volt=m.Volt, amp=m.Curr)
        elif k == "XKF4":
            _add(out, "ekf", t, velocity=m.SV, pos_horiz=m.SP, pos_vert=m.SH, compass=m.SM)
        elif k == "PM":
            _add(out, "loop", t, max_late_us=m.MaxT, late_ticks=m.NLon)
        elif k == "MODE":
            out["modes"].append((t, MODE_NAMES.get(int(m.Mode), str(m.Mode))))
        elif k == "MSG":
            out["messages"].append((t, m.Message))
        elif k == "EV":
            out["messages"].append((t, f"event: {EVENT_NAMES.get(m.Id, m.Id)}"))
    return out


def read_tlog(path: str | Path) -> dict:
    from pymavlink import mavutil
    conn = mavutil.mavlink_connection(str(path))   # the dialect loaded (no set_dialect: global)
    out: dict = {"modes": [], "messages": [], "format": "MAVLink telemetry log"}
    last_mode = None
    desired = (math.nan, math.nan, math.nan)
    while True:
        m = conn.recv_match()
        if m is None:
            break
        k = m.get_type()
        t = getattr(m, "time_boot_ms", None)
        t = t / 1e3 if t is not None else math.nan
        if k == "GLOBAL_POSITION_INT":
            _add(out, "path", t, lat=m.lat * 1e-7, lon=m.lon * 1e-7)
            _add(out, "alt", t, alt=m.relative_alt * 1e-3, desired=math.nan, baro=math.nan)
        elif k == "NAV_CONTROLLER_OUTPUT":
            desired = (m.nav_roll, m.nav_pitch, m.nav_bearing)
        elif k == "ATTITUDE":
            d = math.degrees
            _add(out, "att", t, roll=d(m.roll), roll_des=desired[0], pitch=d(m.pitch),
                 pitch_des=desired[1], yaw=d(m.yaw) % 360.0, yaw_des=desired[2])
            _add(out, "rate", t, roll=d(m.rollspeed), roll_des=math.nan, pitch=d(m.pitchspeed),
                 pitch_des=math.nan, yaw=d(m.yawspeed), yaw_des=math.nan)
        elif k in ("MISSION_ITEM_INT", "MISSION_ITEM") and getattr(m, "seq", 0) > 0:
            scale = 1e-7 if k == "MISSION_ITEM_INT" else 1.0
            if m.x or m.y:
                _add(out, "plan", math.nan, lat=m.x * scale, lon=m.y * scale, seq=m.seq)
        elif k == "SERVO_OUTPUT_RAW":
            _add(out, "motors", m.time_usec / 1e6, m1=m.servo1_raw, m2=m.servo2_raw,
                 m3=m.servo3_raw, m4=m.servo4_raw)
        elif k == "SYS_STATUS":
            _add(out, "batt", _last_t(out), volt=m.voltage_battery / 1000.0,
                 amp=m.current_battery / 100.0)
        elif k == "EKF_STATUS_REPORT":
            _add(out, "ekf", _last_t(out), velocity=m.velocity_variance,
                 pos_horiz=m.pos_horiz_variance, pos_vert=m.pos_vert_variance,
                 compass=m.compass_variance)
        elif k == "HEARTBEAT" and m.get_srcComponent() == 1 and m.type != 6:
            if m.custom_mode != last_mode:
                last_mode = m.custom_mode
                out["modes"].append((_last_t(out), MODE_NAMES.get(m.custom_mode,
                                                                  str(m.custom_mode))))
        elif k == "STATUSTEXT":
            out["messages"].append((_last_t(out), m.text))
        elif k == "DEBUG_VECT" and m.name == "LOOP_US":
            _add(out, "loop", m.time_usec / 1e6, max_late_us=m.y, late_ticks=m.z)
    return out


def _last_t(out: dict) -> float:
    """The newest time seen (messages without their own time take it)."""
    for name in ("att", "path"):
        s = out.get(name)
        if s and s["t"]:
            return s["t"][-1]
    return 0.0


def read_log(path: str | Path) -> dict:
    """The series of a .bin (DataFlash) or .tlog; ValueError for anything else."""
    p = Path(path)
    head = p.read_bytes()[:3]
    if head[:2] == b"\xa3\x95":
        return read_bin(p)
    if p.suffix.lower() == ".tlog":
        return read_tlog(p)
    raise ValueError(f"{p}: neither a DataFlash log (.bin) nor a telemetry log (.tlog)")
