"""Scripted missions against fc-sim with plain pymavlink (the calls a real ArduCopter takes)."""
import math
import subprocess
import sys
import time
from pathlib import Path

from conftest import client, free_udp_port, mavutil, ne_to_latlon_e7, upload_mission, wait_for, wait_ready_to_arm

MAV = mavutil.mavlink
HOME = (-35.363261, 149.165230, 584.0)
REL = MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
ROOT = Path(__file__).resolve().parents[2]


def wp(n, e, alt=10.0, hold=0.0, radius=0.0):
    lat, lon = ne_to_latlon_e7(n, e, HOME)
    return (REL, MAV.MAV_CMD_NAV_WAYPOINT, hold, radius, 0, math.nan, lat, lon, alt)


TAKEOFF = (REL, MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, 10.0)
RTL = (REL, MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, 0, 0, 0, 0)
SQUARE = [TAKEOFF, wp(20, 0), wp(20, 20), wp(0, 20), wp(0, 0), RTL]


def start_vehicle(sitl_factory, *extra):
    port = free_udp_port()
    sitl_factory("--speedup", "0", "--gcs", f"udpout:127.0.0.1:{port}", *extra)
    m = client(port)
    m.wait_heartbeat(timeout=20)
    return m, port


def fly_auto(m):
    m.set_mode("GUIDED")
    wait_for(m, lambda a: a.command == MAV.MAV_CMD_DO_SET_MODE, "COMMAND_ACK")
    wait_ready_to_arm(m)
    m.arducopter_arm()
    m.motors_armed_wait()
    m.set_mode("AUTO")
    ack = wait_for(m, lambda a: a.command == MAV.MAV_CMD_DO_SET_MODE, "COMMAND_ACK")
    assert ack.result == MAV.MAV_RESULT_ACCEPTED
    # on the ground, ArduCopter's AUTO takes off only once the throttle is up or the GCS
    # sends MISSION_START (QGroundControl's "start mission"), which counts as that
    m.mav.command_long_send(m.target_system, m.target_component, MAV.MAV_CMD_MISSION_START,
                            0, 0, 0, 0, 0, 0, 0, 0)
    ack = wait_for(m, lambda a: a.command == MAV.MAV_CMD_MISSION_START, "COMMAND_ACK")
    assert ack.result == MAV.MAV_RESULT_ACCEPTED


def collect_until_disarmed(m, timeout_s=600.0):  # a hang guard, not a speed check
    """MISSION_ITEM_REACHED seqs with the LOCAL_POSITION_NED at each, until disarmed."""
    reached, last_pos = [], None
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        msg = m.recv_match(type=["MISSION_ITEM_REACHED", "LOCAL_POSITION_NED", "HEARTBEAT"],
                           blocking=True, timeout=1.0)
        if msg is None:
            continue
        t = msg.get_type()
        if t == "LOCAL_POSITION_NED":
            last_pos = (msg.x, msg.y, msg.z)
        elif t == "MISSION_ITEM_REACHED":
            reached.append((msg.seq, last_pos))
        elif t == "HEARTBEAT" and not msg.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED and reached:
            return reached, last_pos
    raise AssertionError(f"mission did not end; reached {reached}")


def test_square_reaches_every_waypoint_in_order_then_rtl_lands_home(sitl_factory):
    m, _ = start_vehicle(sitl_factory)
    assert upload_mission(m, SQUARE) == MAV.MAV_MISSION_ACCEPTED
    fly_auto(m)
    reached, final = collect_until_disarmed(m)
    seqs = [s for s, _ in reached]
    assert seqs[:5] == [1, 2, 3, 4, 5], seqs
    corners = {2: (20, 0), 3: (20, 20), 4: (0, 20), 5: (0, 0)}
    for seq, pos in reached:
        if seq in corners:  # within the default acceptance radius (WPNAV_RADIUS 2 m)
            # LOCAL_POSITION_NED arrives at 10 Hz: allow the distance flown since the last one
            assert math.dist(pos[:2], corners[seq]) < 2.0 + 0.6, (seq, pos)
    assert math.hypot(final[0], final[1]) < 1.0 and abs(final[2]) < 0.05


def test_do_jump_repeats_the_right_items(sitl_factory):
    m, _ = start_vehicle(sitl_factory)
    jump = (MAV.MAV_FRAME_MISSION, MAV.MAV_CMD_DO_JUMP, 2, 2, 0, 0, 0, 0, 0)  # to seq 2, twice
    items = [TAKEOFF, wp(10, 0), wp(10, 10), jump, wp(0, 10), RTL]
    assert upload_mission(m, items) == MAV.MAV_MISSION_ACCEPTED
    fly_auto(m)
    reached, _ = collect_until_disarmed(m, 200)
    seqs = [s for s, _ in reached]
    assert seqs[:8] == [1, 2, 3, 2, 3, 2, 3, 5], seqs


def test_interrupted_upload_times_out_keeps_old_mission_and_retry_works(sitl_factory):
    m, _ = start_vehicle(sitl_factory)
    assert upload_mission(m, [TAKEOFF, wp(5, 0), RTL]) == MAV.MAV_MISSION_ACCEPTED
    # start a 6-item upload, answer two requests, then go silent
    m.mav.mission_count_send(m.target_system, m.target_component, 6, MAV.MAV_MISSION_TYPE_MISSION)
    answered = 0
    while answered < 2:
        req = wait_for(m, lambda r: True, "MISSION_REQUEST", 5)   # ArduCopter asks with it
        home = (MAV.MAV_FRAME_GLOBAL, MAV.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, 0, 0, 0, 0)
        frame, cmd, p1, p2, p3, p4, x, y, z = [home, TAKEOFF][req.seq]
        m.mav.mission_item_int_send(m.target_system, m.target_component, req.seq, frame, cmd, 0,
                                    1, p1, p2, p3, p4, x, y, z, MAV.MAV_MISSION_TYPE_MISSION)
        answered += 1
    repeats = wait_for(m, lambda r: r.seq == 2, "MISSION_REQUEST", 10)  # re-requested
    assert repeats.seq == 2
    wait_for(m, lambda a: a.type != MAV.MAV_MISSION_ACCEPTED, "MISSION_ACK", 30)  # gave up
    # the previous mission is intact
    m.mav.mission_request_list_send(m.target_system, m.target_component,
                                    MAV.MAV_MISSION_TYPE_MISSION)
    assert wait_for(m, lambda c: True, "MISSION_COUNT", 10).count == 4
    # and a new upload works
    assert upload_mission(m, SQUARE) == MAV.MAV_MISSION_ACCEPTED
    m.mav.mission_request_list_send(m.target_system, m.target_component,
                                    MAV.MAV_MISSION_TYPE_MISSION)
    assert wait_for(m, lambda c: True, "MISSION_COUNT", 10).count == len(SQUARE) + 1


def test_unsupported_item_refused_with_the_right_result(sitl_factory):
    m, _ = start_vehicle(sitl_factory)
    # a spline waypoint: ArduCopter stores it, fc-sim does not fly splines and says so
    bad = (REL, MAV.MAV_CMD_NAV_SPLINE_WAYPOINT, 0, 0, 0, 0, 0, 0, 10.0)
    assert upload_mission(m, [TAKEOFF, bad]) == MAV.MAV_MISSION_UNSUPPORTED
    txt = wait_for(m, lambda t: "not flown" in t.text, "STATUSTEXT", 5)
    assert "82" in txt.text
    m.mav.mission_request_list_send(m.target_system, m.target_component,
                                    MAV.MAV_MISSION_TYPE_MISSION)
    assert wait_for(m, lambda c: True, "MISSION_COUNT", 10).count == 1   # home only
    m.set_mode("GUIDED")
    wait_ready_to_arm(m)
    m.arducopter_arm()
    m.motors_armed_wait()
    m.set_mode("AUTO")  # nothing was accepted: armed, AUTO has no mission to fly
    ack = wait_for(m, lambda a: a.command == MAV.MAV_CMD_DO_SET_MODE, "COMMAND_ACK")
    assert ack.result == MAV.MAV_RESULT_FAILED


def test_mission_tool_flies_the_example_square(sitl_factory):
    m, port = start_vehicle(sitl_factory)
    m.close()
    r = subprocess.run([sys.executable, str(ROOT / "tools" / "mission.py"), "fly",
                        str(ROOT / "examples" / "square.plan"), "--connect",
                        f"udpin:127.0.0.1:{port}", "--timeout", "600"],
                       capture_output=True, text=True, timeout=660)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "waypoints reached: 6 of 6" in r.stdout
