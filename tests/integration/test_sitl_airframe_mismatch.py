"""Issue 10 over MAVLink: plain pymavlink scripts fly fc-sim processes whose plant is another
airframe than the controller's (``--plant-airframe``, and the issue's own reproduction with
``sitl-plant --airframe`` + ``fc-sim --plant-addr``), at the extremes of the matrix.

Script: GUIDED, arm, NAV_TAKEOFF 5 m, 10 s hover, goto 10 m north, AUTO square (upload
with the mission protocol), RTL, LAND when RTL loiters over home; the vehicle lands and
disarms by itself. Judged on what a ground station sees: LOCAL_POSITION_NED (the
plant's sensors are exact here), EXTENDED_SYS_STATE, SERVO_OUTPUT_RAW, MISSION_ITEM_REACHED.
"""
import math
import time

import pytest

from conftest import (client, free_udp_port, mavutil, ne_to_latlon_e7, upload_mission,
                      wait_ready_to_arm)

MAV = mavutil.mavlink
HOME = (-35.363261, 149.165230, 584.0)
REL = MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
CORNERS = [(20, 0), (20, 20), (0, 20), (0, 0)]


def wp(n, e, alt=10.0):
    lat, lon = ne_to_latlon_e7(n, e, HOME)
    return (REL, MAV.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, math.nan, lat, lon, alt)


SQUARE = [(REL, MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, 10.0)] + \
    [wp(n, e) for n, e in CORNERS]


def airframe_file(tmp_path, name, **scale):
    from fcsim.airframe_matrix import scaled_airframe
    af = scaled_airframe(**scale)
    path = tmp_path / f"{name}.toml"
    lines = ["[airframe]"] + [f"{k} = {getattr(af, k)!r}" for k in
                              ("mass_kg", "ix_kg_m2", "iy_kg_m2", "iz_kg_m2")]
    path.write_text("\n".join(lines) + "\n")
    return path


class Watch:
    """Reads the vehicle's messages, keeps the state a ground station sees, and records
    every violation of the issue's checks as it happens."""

    def __init__(self, m):
        self.m, self.pos, self.vel, self.t_ms = m, None, (0.0, 0.0, 0.0), 0
        self.landed_state, self.mode, self.armed = None, "", False
        self.reached, self.texts, self.bad = [], [], []
        self.hover = []                              # (sim s, altitude) samples

    def poll(self, timeout=1.0):
        msg = self.m.recv_match(blocking=True, timeout=timeout)
        if msg is None:
            return
        t = msg.get_type()
        if t == "LOCAL_POSITION_NED":
            self.pos, self.vel, self.t_ms = (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz), \
                msg.time_boot_ms
        elif t == "EXTENDED_SYS_STATE":
            self.landed_state = msg.landed_state
            if self.pos and -self.pos[2] > 0.3 and msg.landed_state == MAV.MAV_LANDED_STATE_ON_GROUND:
                self.bad.append(("landed in the air", self.t_ms, self.pos))
        elif t == "SERVO_OUTPUT_RAW":
            pwm = [msg.servo1_raw, msg.servo2_raw, msg.servo3_raw, msg.servo4_raw]
            idle = 1000 + 0.10 * 1000 + 1    # MOT_SPIN_ARM of the PWM range, rounding
            if self.pos and -self.pos[2] > 0.3 and self.armed and self.mode != "LAND" \
                    and max(pwm) <= idle:
                self.bad.append(("motors at idle in the air", self.t_ms, self.pos, pwm))
        elif t == "HEARTBEAT" and msg.get_srcSystem() == self.m.target_system:
            self.armed = bool(msg.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED)
            self.mode = mavutil.mode_string_v10(msg)
        elif t == "MISSION_ITEM_REACHED":
            self.reached.append((msg.seq, self.pos))
        elif t == "STATUSTEXT":
            self.texts.append(msg.text)

    def until(self, cond, what, timeout_s=300.0):   # a hang guard, not a speed check
        deadline = time.time() + timeout_s
        while time.time() < deadline:
            if self.pos is not None and cond():
                return
            self.poll()
        raise AssertionError(f"{what}: not within {timeout_s} s; texts {self.texts[-8:]}")


def fly_script(m):
    w = Watch(m)
    for name, hz in (("EXTENDED_SYS_STATE", 10), ("SERVO_OUTPUT_RAW", 20), ("LOCAL_POSITION_NED", 20)):
        m.mav.command_long_send(m.target_system, m.target_component,
                                MAV.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                getattr(MAV, f"MAVLINK_MSG_ID_{name}"), 1e6 / hz, 0, 0, 0, 0, 0)
    m.set_mode("GUIDED")
    w.until(lambda: w.mode == "GUIDED", "GUIDED")
    wait_ready_to_arm(m)
    m.arducopter_arm()
    w.until(lambda: w.armed, "armed")
    m.mav.command_long_send(m.target_system, m.target_component, MAV.MAV_CMD_NAV_TAKEOFF,
                            0, 0, 0, 0, 0, 0, 0, 5.0)
    w.until(lambda: abs(-w.pos[2] - 5.0) < 0.1, "take-off to 5 m")
    t0 = w.t_ms
    while w.t_ms - t0 < 10_000:                       # 10 s of hover, simulated time
        w.poll()
        if w.t_ms - t0 >= 5_000:
            w.hover.append(-w.pos[2])
    m.mav.set_position_target_local_ned_send(0, m.target_system, m.target_component,
                                             MAV.MAV_FRAME_LOCAL_NED, 0b110111111000,
                                             10.0, 0.0, -5.0, 0, 0, 0, 0, 0, 0, 0, 0)
    w.until(lambda: math.dist(w.pos, (10.0, 0.0, -5.0)) < 0.3, "goto 10 m north")
    assert upload_mission(m, SQUARE) == MAV.MAV_MISSION_ACCEPTED
    m.set_mode("AUTO")
    w.until(lambda: any(s == 5 for s, _ in w.reached), "the square's last corner")
    m.set_mode_rtl()
    # RTL climbs to RTL_ALT (15 m) over the square's last corner, which is home, then
    # loiters there (ArduCopter says nothing of its phases): LAND once it is up and still
    w.until(lambda: -w.pos[2] > 14.8 and math.hypot(w.pos[0], w.pos[1]) < 0.5
            and math.hypot(*w.vel) < 0.2, "RTL loitering over home at 15 m")
    m.set_mode("LAND")
    w.until(lambda: not w.armed, "landed and disarmed")
    return w


def check(w):
    assert not w.bad, w.bad[:5]
    assert w.hover and max(abs(a - 5.0) for a in w.hover) < 0.3
    corners = {2 + i: c for i, c in enumerate(CORNERS)}
    got = {s: p for s, p in w.reached if s in corners}
    assert sorted(got) == sorted(corners), w.reached
    for seq, p in got.items():   # LOCAL_POSITION_NED at 20 Hz: the distance flown since
        assert math.dist(p[:2], corners[seq]) < 2.0 + 0.3, (seq, p)
    assert math.hypot(w.pos[0], w.pos[1]) < 1.0 and abs(w.pos[2]) < 0.05
    assert w.texts and w.texts[-1] == "Disarming motors", w.texts[-5:]   # LAND's touchdown


@pytest.mark.parametrize("name,scale", [("light", {"mass": 0.6}), ("heavy", {"mass": 1.5})])
def test_script_flies_plant_airframe_extremes(sitl_factory, tmp_path, name, scale):
    port = free_udp_port()
    f = airframe_file(tmp_path, name, **scale)
    s = sitl_factory("--speedup", "0", "--no-param-store", "--plant-airframe", str(f),
                     "--gcs", f"udpout:127.0.0.1:{port}")
    assert f"plant airframe {f}" in s.banner, s.banner
    m = client(port)
    m.wait_heartbeat(timeout=20)
    check(fly_script(m))


def test_issue_reproduction_separate_plant_process(sitl_factory, tmp_path):
    """The issue's commands: ``sitl-plant --bind ... --airframe light.toml`` (on an
    ephemeral 127.0.0.1 port) and ``fc-sim --plant-addr ...`` (mass and inertias x 0.7),
    flown by the same script."""
    from sitl import process as plant_process
    gcs_port = free_udp_port()
    f = airframe_file(tmp_path, "light", mass=0.7, inertia=0.7)
    plant, (host, port) = plant_process.start("--airframe", str(f))
    try:
        sitl_factory("--speedup", "0", "--no-param-store", "--plant-addr", f"{host}:{port}",
                     "--gcs", f"udpout:127.0.0.1:{gcs_port}")
        m = client(gcs_port)
        m.wait_heartbeat(timeout=20)
        check(fly_script(m))
    finally:
        plant.terminate()
        plant_process.stop(plant)
