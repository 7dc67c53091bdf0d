#!/usr/bin/env python3
"""How well a vehicle's onboard state estimate matches the simulator's truth, over MAVLink only.

Flies GUIDED: take-off to 10 m, a 20 m square of SET_POSITION_TARGET_LOCAL_NED corners (each
reached within 1 m, held ``--hold`` vehicle s), back over home, LAND, until disarmed. While
armed after the take-off was accepted it pairs every ATTITUDE (estimate) with the next
SIMSTATE (ardupilotmega 164, the truth ArduPilot's SITL and fc-sim send in EXTRA1): roll,
pitch, yaw error (deg, yaw wrapped); and every GLOBAL_POSITION_INT with the next SIMSTATE
lat/lng: horizontal position error (m, flat earth, ArduPilot's scaling). It reports RMS, 99th
percentile and max of each, the pair counts and rates, the vehicle (HEARTBEAT,
AUTOPILOT_VERSION), the flight's duration and the SIM_* noise parameters read back (null:
no such parameter); JSON with ``--out``. The same script runs against ArduPilot and fc-sim:

    python tools/estimator_accuracy.py --connect tcp:127.0.0.1:5760 --out ap.json
    python tools/estimator_accuracy.py --connect udpin:127.0.0.1:14550 --out fcsim.json

Limits: SIMSTATE carries no altitude and no velocity, so vertical position and velocity
errors are not measured here. SIMSTATE has no timestamp: pairing relies on its place in the
stream (right after the ATTITUDE and GLOBAL_POSITION_INT of the same instant, in both
vehicles). Errors are sampled at message rates, not at the estimator's.
"""
from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import click
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
# mavlink_link sets MAVLINK20 before it imports pymavlink (MAVLink 2, as both vehicles speak)
from mavlink_link import Link, MissionError, cmd_result_name, ml  # noqa: E402

M_PER_E7 = 0.011131884502145034     # ArduPilot's LOCATION_SCALING_FACTOR (m per 1e-7 deg lat)
SIM_PARAMS = ("SIM_GYR1_RND", "SIM_ACC1_RND", "SIM_BARO_RND", "SIM_GPS1_NOISE", "SIM_MAG_RND",
              "SIM_DRIFT_SPEED")
POS_ONLY = 0b110111111000           # SET_POSITION_TARGET type_mask: position, nothing else
EKF_OK = (ml.EKF_ATTITUDE | ml.EKF_VELOCITY_HORIZ | ml.EKF_VELOCITY_VERT | ml.EKF_POS_HORIZ_REL
          | ml.EKF_PRED_POS_HORIZ_REL | ml.EKF_POS_HORIZ_ABS | ml.EKF_POS_VERT_ABS
          | ml.EKF_PRED_POS_HORIZ_ABS)   # autotest's wait_ekf_happy(require_absolute=True)
EKF_BAD = ml.EKF_CONST_POS_MODE | ml.ESTIMATOR_ACCEL_ERROR | ml.ESTIMATOR_GPS_GLITCH


# ---- the math (tests/tools/test_tools_estimator_accuracy.py) ---------------------------
def wrap_deg(a: float) -> float:
    """a in [-180, 180)."""
    return (a + 180.0) % 360.0 - 180.0


def attitude_error_deg(att, sim) -> tuple[float, float, float]:
    """(roll, pitch, yaw) of ATTITUDE minus SIMSTATE's, deg; yaw wrapped."""
    return (math.degrees(att.roll - sim.roll), math.degrees(att.pitch - sim.pitch),
            wrap_deg(math.degrees(att.yaw - sim.yaw)))


def horizontal_error_m(lat_e7: int, lon_e7: int, lat2_e7: int, lon2_e7: int) -> float:
    """Horizontal distance (m) between two lat/lon in degE7, flat earth (ArduPilot's)."""
    dn = (lat_e7 - lat2_e7) * M_PER_E7
    de = (lon_e7 - lon2_e7) * M_PER_E7 * math.cos(math.radians((lat_e7 + lat2_e7) * 0.5e-7))
    return math.hypot(dn, de)


def stats(errors) -> dict:
    """RMS, 99th percentile (linear interpolation) and max of |errors|, and their number."""
    a = np.abs(np.asarray(errors, dtype=float))
    if a.size == 0:
        return {"rms": None, "p99": None, "max": None, "n": 0}
    return {"rms": float(np.sqrt(np.mean(a * a))), "p99": float(np.percentile(a, 99)),
            "max": float(a.max()), "n": int(a.size)}


class Recorder:
    """Pairs each estimate with the next truth (SIMSTATE) while active and armed: both
    ArduPilot and fc-sim send SIMSTATE right after ATTITUDE in the same EXTRA1 slot, so the
    next one is the truth of the same instant (the previous is a period older)."""

    def __init__(self):
        self.truth, self.active, self.n_truth, self.last_ms = None, False, 0, 0
        self.att: list[tuple[float, float, float]] = []
        self.pos: list[float] = []
        self._att = self._pos = None         # estimates waiting for their truth

    def feed(self, msg, armed: bool = True) -> None:
        t = msg.get_type()
        if t == "ATTITUDE":
            self.last_ms = msg.time_boot_ms          # the vehicle's time
        on = self.active and armed
        if t == "SIMSTATE":
            self.truth = msg
            self.n_truth += on
            if self._att is not None:
                self.att.append(attitude_error_deg(self._att, msg))
            if self._pos is not None:
                self.pos.append(horizontal_error_m(self._pos.lat, self._pos.lon, msg.lat,
                                                   msg.lng))
            self._att = self._pos = None
        elif not on:
            self._att = self._pos = None
        elif t == "ATTITUDE":
            self._att = msg
        elif t == "GLOBAL_POSITION_INT":
            self._pos = msg

    def summary(self) -> dict:
        cols = list(zip(*self.att)) or [(), (), ()]
        return {"roll_deg": stats(cols[0]), "pitch_deg": stats(cols[1]),
                "yaw_deg": stats(cols[2]), "horizontal_m": stats(self.pos)}


# ---- the flight --------------------------------------------------------------------------
class RecLink(Link):
    """A Link that hands every message from the vehicle to a Recorder, in every wait."""

    def __init__(self, url: str, rec: Recorder, att_hz: float, pos_hz: float, **kw):
        super().__init__(url, **kw)
        self.rec, self.att_hz, self.pos_hz = rec, att_hz, pos_hz

    def _track(self, msg) -> None:
        super()._track(msg)
        self.rec.feed(msg, bool(self.armed))

    def request_streams(self) -> None:
        """REQUEST_DATA_STREAM for the groups, then SET_MESSAGE_INTERVAL per message."""
        a, p = self.att_hz, self.pos_hz
        for stream, hz in ((ml.MAV_DATA_STREAM_EXTRA1, a), (ml.MAV_DATA_STREAM_POSITION, p),
                           (ml.MAV_DATA_STREAM_EXTENDED_STATUS, 2), (ml.MAV_DATA_STREAM_EXTRA3, 2)):
            self.m.mav.request_data_stream_send(self.target_system, self.target_component,
                                                stream, int(hz), 1)
        for msg_id, hz in ((ml.MAVLINK_MSG_ID_ATTITUDE, a), (ml.MAVLINK_MSG_ID_SIMSTATE, a),
                           (ml.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, p),
                           (ml.MAVLINK_MSG_ID_LOCAL_POSITION_NED, p),
                           (ml.MAVLINK_MSG_ID_SYS_STATUS, 2),
                           (ml.MAVLINK_MSG_ID_EKF_STATUS_REPORT, 2)):
            self.command(ml.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz, wait_ack=False)

    def vehicle_s(self) -> float:
        return self.rec.last_ms / 1000.0

    def wait_vehicle_s(self, dt: float) -> None:
        until = self.vehicle_s() + dt
        while self.vehicle_s() < until:
            if self.recv({"ATTITUDE"}, 5.0) is None:
                raise MissionError("no ATTITUDE from the vehicle for 5 s")


def vehicle_info(link: Link) -> dict:
    """HEARTBEAT type/autopilot and AUTOPILOT_VERSION (null when not answered)."""
    hb = link.recv({"HEARTBEAT"}, 3.0)
    info = {"sysid": link.target_system, "mav_type": hb and ml.enums["MAV_TYPE"][hb.type].name,
            "autopilot": hb and ml.enums["MAV_AUTOPILOT"][hb.autopilot].name}
    for _ in range(3):
        link.command(ml.MAV_CMD_REQUEST_MESSAGE, ml.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                     wait_ack=False)
        if (av := link.recv({"AUTOPILOT_VERSION"}, 2.0)) is not None:
            v, c = av.flight_sw_version, bytes(av.flight_custom_version).rstrip(b"\0")
            info |= {"flight_sw_version": f"{v >> 24}.{(v >> 16) & 255}.{(v >> 8) & 255} "
                     f"type {v & 255}", "flight_custom_version": c.decode("ascii", "replace"),
                     "capabilities": av.capabilities}
            break
    return info


def read_params(link: Link, names) -> dict:
    """PARAM_REQUEST_READ each name (3 tries): its value, None when the vehicle has none."""
    out = dict.fromkeys(names)
    for name in names:
        for _ in range(3):
            link.m.mav.param_request_read_send(link.target_system, link.target_component,
                                               name.encode(), -1)
            until = time.monotonic() + 1.0
            while out[name] is None and (p := link.recv({"PARAM_VALUE"},
                                                         until - time.monotonic())) is not None:
                if p.param_id == name:
                    out[name] = round(float(p.param_value), 6)
            if out[name] is not None:
                break
    return out


def wait_ready_to_arm(link: RecLink, timeout: float) -> None:
    """As autotest's wait_ready_to_arm: EKF_STATUS_REPORT flags good (for 2 s), then
    SYS_STATUS's PREARM_CHECK bit present, enabled and healthy."""
    bit, deadline, good_since = ml.MAV_SYS_STATUS_PREARM_CHECK, time.monotonic() + timeout, None
    while time.monotonic() < deadline:
        m = link.recv({"SYS_STATUS", "EKF_STATUS_REPORT"}, 3.0)
        if m is None:
            link.request_streams()
        elif m.get_type() == "EKF_STATUS_REPORT":
            ok = m.flags & EKF_OK == EKF_OK and not m.flags & EKF_BAD
            good_since = (good_since or link.vehicle_s()) if ok else None
        elif good_since is not None and link.vehicle_s() - good_since > 2.0 and \
                m.onboard_control_sensors_present & m.onboard_control_sensors_enabled & \
                m.onboard_control_sensors_health & bit:
            return
    raise MissionError(f"not ready to arm within {timeout:g} s (EKF flags / PREARM_CHECK); "
                       f"last: {link.text_since(0, 'PreArm:')}")


def local_pos(link: Link) -> tuple[float, float, float]:
    if (m := link.recv({"LOCAL_POSITION_NED"}, 5.0)) is None:
        raise MissionError("no LOCAL_POSITION_NED from the vehicle")
    return m.x, m.y, m.z


def goto(link: Link, target, tol: float, deadline: float) -> None:
    """Send a LOCAL_NED position target (again every second) until within tol m of it."""
    sent = 0.0
    while time.monotonic() < deadline:
        if time.monotonic() - sent > 1.0:
            link.m.mav.set_position_target_local_ned_send(
                0, link.target_system, link.target_component, ml.MAV_FRAME_LOCAL_NED, POS_ONLY,
                *target, 0, 0, 0, 0, 0, 0, 0, 0)
            sent = time.monotonic()
        m = link.recv({"LOCAL_POSITION_NED"}, 1.0)
        if m is not None and math.dist((m.x, m.y, m.z), target) < tol:
            return
        if link.armed is False:
            raise MissionError("the vehicle disarmed in flight")
    raise MissionError(f"position target {target} not reached in time")


def fly(link: RecLink, alt: float, side: float, hold: float, timeout: float, log) -> dict:
    log("GUIDED and arming ...")
    link.arm("GUIDED", 120.0, log)
    home = local_pos(link)
    t0_wall = time.monotonic()
    deadline = t0_wall + timeout
    r = link.command(ml.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, alt)
    if r != ml.MAV_RESULT_ACCEPTED:
        raise MissionError(f"take-off refused: {cmd_result_name(r)}")
    link.rec.active, t0 = True, link.vehicle_s()
    log(f"take-off to {alt:g} m accepted; recording")
    while (m := link.recv({"GLOBAL_POSITION_INT"}, 5.0)) is None or m.relative_alt < 950 * alt:
        if time.monotonic() > deadline or link.armed is False:
            raise MissionError("the take-off did not reach 95 % of its altitude")
    z = local_pos(link)[2]
    for dn, de in ((side, 0), (side, side), (0, side), (0, 0)):
        log(f"  corner N {dn:g} E {de:g} m ...")
        goto(link, (home[0] + dn, home[1] + de, z), 1.0, deadline)
        link.wait_vehicle_s(hold)
    log("over home: LAND, waiting for disarm ...")
    link.set_mode("LAND")
    while link.armed:
        if time.monotonic() > deadline:
            raise MissionError(f"not disarmed within {timeout:g} s of the take-off")
        link.recv({"HEARTBEAT"}, 1.0)
    link.rec.active = False
    return {"vehicle_s": round(link.vehicle_s() - t0, 3),
            "wall_s": round(time.monotonic() - t0_wall, 2)}


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--connect", "url", required=True, metavar="URL",
              help="tcp:127.0.0.1:5760, udpin:127.0.0.1:PORT, ...")
@click.option("--out", type=click.Path(dir_okay=False), help="Write the result here (JSON).")
@click.option("--alt", default=10.0, show_default=True, help="Take-off altitude, m.")
@click.option("--side", default=20.0, show_default=True, help="The square's side, m.")
@click.option("--hold", default=3.0, show_default=True, help="Vehicle s held at each corner.")
@click.option("--att-hz", default=50.0, show_default=True, help="ATTITUDE, SIMSTATE rate.")
@click.option("--pos-hz", default=10.0, show_default=True, help="GLOBAL_POSITION_INT rate.")
@click.option("--ready-timeout", default=180.0, show_default=True,
              help="Wall s to wait until ready to arm.")
@click.option("--timeout", default=300.0, show_default=True, help="Wall s, take-off to disarm.")
def main(url, out, alt, side, hold, att_hz, pos_hz, ready_timeout, timeout):
    """Fly a square and measure the estimate's attitude and horizontal position error."""
    log, rec = click.echo, Recorder()
    link = RecLink(url, rec, att_hz, pos_hz, quiet=True)
    try:
        link.wait_vehicle(30.0)
        log(f"vehicle {link.target_system}/{link.target_component} on {url}, mode {link.mode}")
        link.wait_streams(("SIMSTATE",), 20.0)
        info, params = vehicle_info(link), read_params(link, SIM_PARAMS)
        log(f"{info}\nSIM params: {params}\nwaiting until ready to arm ...")
        wait_ready_to_arm(link, ready_timeout)
        duration = fly(link, alt, side, hold, timeout, log)
    finally:
        link.close()
    res = {"connect": url, "vehicle": info, "sim_params": params, "duration_s": duration,
           **rec.summary()}
    vs = duration["vehicle_s"] or math.nan
    res["rates_hz"] = {"attitude": res["roll_deg"]["n"] / vs, "simstate": rec.n_truth / vs,
                       "global_position_int": res["horizontal_m"]["n"] / vs}
    for k in ("roll_deg", "pitch_deg", "yaw_deg", "horizontal_m"):
        s = res[k]
        log(f"{k:>13}: n {s['n']:5d}  " + "  ".join(
            f"{q} {math.nan if s[q] is None else s[q]:8.4f}" for q in ("rms", "p99", "max")))
    log(f"flight: {duration}, rates received {res['rates_hz']}")
    if out:
        Path(out).write_text(json.dumps(res, indent=2) + "\n")
        log(f"written: {out}")


if __name__ == "__main__":
    main()
