"""fc-sim flown by a plain pymavlink script, as one would fly an ArduCopter SITL."""
import math
import os
import signal
import time

from conftest import client, free_udp_port, free_udp_ports, mavutil, wait_for, wait_ready_to_arm

MAV = mavutil.mavlink


def ack(conn, command, timeout_s=10.0):
    return wait_for(conn, lambda m: m.command == command, "COMMAND_ACK", timeout_s)


def test_guided_takeoff_goto_rtl_land(sitl_factory):
    port = free_udp_port()
    sitl = sitl_factory("--speedup", "0", "--gcs", f"udpout:127.0.0.1:{port}")
    m = client(port)
    hb = m.wait_heartbeat(timeout=20)
    assert hb is not None, (sitl.proc.poll(), sitl.banner, sitl.stop())  # say why, if ever
    assert hb.type == MAV.MAV_TYPE_QUADROTOR and hb.autopilot == MAV.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert "GUIDED" in m.mode_mapping()

    # the complete parameter list, each index exactly once
    m.mav.param_request_list_send(m.target_system, m.target_component)
    seen = {}
    while True:
        p = wait_for(m, lambda _m: True, "PARAM_VALUE", 10)
        seen[p.param_index] = p.param_id
        if len(seen) == p.param_count:
            break
    assert set(seen) == set(range(p.param_count)) and "RTL_ALT" in seen.values()

    m.set_mode("GUIDED")
    assert ack(m, MAV.MAV_CMD_DO_SET_MODE).result == MAV.MAV_RESULT_ACCEPTED
    wait_for(m, lambda h: h.custom_mode == 4, "HEARTBEAT")
    wait_ready_to_arm(m)
    m.arducopter_arm()
    assert ack(m, MAV.MAV_CMD_COMPONENT_ARM_DISARM).result == MAV.MAV_RESULT_ACCEPTED
    m.motors_armed_wait()

    m.mav.command_long_send(m.target_system, m.target_component, MAV.MAV_CMD_NAV_TAKEOFF,
                            0, 0, 0, 0, 0, 0, 0, 5.0)
    assert ack(m, MAV.MAV_CMD_NAV_TAKEOFF).result == MAV.MAV_RESULT_ACCEPTED
    wait_for(m, lambda s: abs(s.z + 5.0) < 0.1 and abs(s.vz) < 0.1, "LOCAL_POSITION_NED")
    wait_for(m, lambda s: s.landed_state == MAV.MAV_LANDED_STATE_IN_AIR, "EXTENDED_SYS_STATE")

    mask = 0b110111111000  # position only
    m.mav.set_position_target_local_ned_send(0, m.target_system, m.target_component,
                                             MAV.MAV_FRAME_LOCAL_NED, mask, 10.0, 0.0, -5.0,
                                             0, 0, 0, 0, 0, 0, 0, 0)
    first = wait_for(m, lambda s: math.dist((s.x, s.y, s.z), (10, 0, -5)) < 0.2,
                     "LOCAL_POSITION_NED", 60)
    # hold within 0.2 m for 5 s of simulation time
    t_end = first.time_boot_ms + 5000
    while True:
        s = wait_for(m, lambda _s: True, "LOCAL_POSITION_NED")
        assert math.dist((s.x, s.y, s.z), (10, 0, -5)) < 0.2, s
        if s.time_boot_ms >= t_end:
            break
    g = wait_for(m, lambda _g: True, "GLOBAL_POSITION_INT")
    assert abs(g.relative_alt - 5000) < 200

    m.set_mode_rtl()
    assert ack(m, MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH).result == MAV.MAV_RESULT_ACCEPTED
    m.motors_disarmed_wait()
    s = wait_for(m, lambda _s: True, "LOCAL_POSITION_NED")
    assert math.hypot(s.x, s.y) < 1.0 and abs(s.z) < 0.05
    wait_for(m, lambda e: e.landed_state == MAV.MAV_LANDED_STATE_ON_GROUND, "EXTENDED_SYS_STATE")


def test_two_ground_stations_see_the_same_vehicle(sitl_factory):
    p1, p2 = free_udp_ports(2)
    sitl_factory("--speedup", "5", "--gcs", f"udpout:127.0.0.1:{p1}",
                 "--gcs", f"udpout:127.0.0.1:{p2}")
    a, b = client(p1), client(p2)
    assert a.wait_heartbeat(timeout=20) and b.wait_heartbeat(timeout=20)
    a.set_mode("GUIDED")
    wait_for(b, lambda h: h.custom_mode == 4, "HEARTBEAT", 20)


def test_bad_command_parameters_denied_and_nothing_moves(sitl_factory):
    port = free_udp_port()
    sitl_factory("--speedup", "5", "--gcs", f"udpout:127.0.0.1:{port}")
    m = client(port)
    m.wait_heartbeat(timeout=20)
    m.set_mode("GUIDED")
    ack(m, MAV.MAV_CMD_DO_SET_MODE)
    wait_ready_to_arm(m)
    m.arducopter_arm()
    ack(m, MAV.MAV_CMD_COMPONENT_ARM_DISARM)
    m.mav.command_long_send(m.target_system, m.target_component, MAV.MAV_CMD_NAV_TAKEOFF,
                            0, 0, 0, 0, 0, 0, 0, float("nan"))
    assert ack(m, MAV.MAV_CMD_NAV_TAKEOFF).result == MAV.MAV_RESULT_DENIED
    m.mav.command_long_send(m.target_system, m.target_component, 31999, 0, 0, 0, 0, 0, 0, 0, 0)
    assert ack(m, 31999).result == MAV.MAV_RESULT_UNSUPPORTED
    s = wait_for(m, lambda _s: True, "LOCAL_POSITION_NED")
    assert abs(s.z) < 0.01


def test_plant_killed_gives_failsafe_not_a_hang(sitl_factory):
    port = free_udp_port()
    sitl = sitl_factory("--speedup", "1", "--gcs", f"udpout:127.0.0.1:{port}")
    assert sitl.plant_pid, sitl.banner
    m = client(port)
    m.wait_heartbeat(timeout=20)
    os.kill(sitl.plant_pid, signal.SIGKILL)
    text = wait_for(m, lambda t: "Plant link lost" in t.text, "STATUSTEXT", 15)
    assert text.severity <= MAV.MAV_SEVERITY_CRITICAL
    wait_for(m, lambda h: h.system_status == MAV.MAV_STATE_CRITICAL, "HEARTBEAT", 10)
    # still serving the ground station: parameters answer, heartbeats keep coming
    m.mav.param_request_read_send(m.target_system, m.target_component, b"RTL_ALT", -1)
    wait_for(m, lambda p: p.param_id == "RTL_ALT", "PARAM_VALUE", 10)
    t0 = time.time()
    wait_for(m, lambda h: True, "HEARTBEAT", 5)
    assert time.time() - t0 < 3 and sitl.proc.poll() is None


def test_loop_timing_in_telemetry_in_real_time(sitl_factory):
    port = free_udp_port()
    sitl_factory("--speedup", "1", "--gcs", f"udpout:127.0.0.1:{port}")
    m = client(port)
    m.wait_heartbeat(timeout=20)
    v = wait_for(m, lambda d: d.name == "LOOP_US" and d.time_usec > 2_000_000, "DEBUG_VECT", 10)
    assert 0.0 <= v.x <= v.y and v.z >= 0.0


def test_global_int_setpoint_and_condition_yaw(sitl_factory):
    import pymap3d
    port = free_udp_port()
    sitl_factory("--speedup", "0", "--gcs", f"udpout:127.0.0.1:{port}", "--home", "47.0,8.0,500")
    m = client(port)
    m.wait_heartbeat(timeout=20)
    m.set_mode("GUIDED")
    ack(m, MAV.MAV_CMD_DO_SET_MODE)
    wait_ready_to_arm(m)
    m.arducopter_arm()
    m.motors_armed_wait()
    m.mav.command_long_send(m.target_system, m.target_component, MAV.MAV_CMD_NAV_TAKEOFF,
                            0, 0, 0, 0, 0, 0, 0, 4.0)
    wait_for(m, lambda s: abs(s.z + 4.0) < 0.1, "LOCAL_POSITION_NED")
    lat, lon, _ = pymap3d.ned2geodetic(6.0, -3.0, 0.0, 47.0, 8.0, 500.0)
    m.mav.set_position_target_global_int_send(
        0, m.target_system, m.target_component, MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        0b110111111000, int(round(lat * 1e7)), int(round(lon * 1e7)), 6.0, 0, 0, 0, 0, 0, 0, 0, 0)
    wait_for(m, lambda s: abs(s.x - 6.0) < 0.1 and abs(s.y + 3.0) < 0.1 and abs(s.z + 6.0) < 0.1
             and abs(s.vx) < 0.05, "LOCAL_POSITION_NED", 60)
    m.mav.command_long_send(m.target_system, m.target_component, MAV.MAV_CMD_CONDITION_YAW,
                            0, 90.0, 0, 1, 0, 0, 0, 0)
    assert ack(m, MAV.MAV_CMD_CONDITION_YAW).result == MAV.MAV_RESULT_ACCEPTED
    wait_for(m, lambda a: abs(a.yaw - math.pi / 2) < 0.02, "ATTITUDE", 60)
    g = wait_for(m, lambda _g: True, "GLOBAL_POSITION_INT")
    assert abs(g.lat - lat * 1e7) < 20 and abs(g.lon - lon * 1e7) < 20
    assert abs(g.hdg - 9000) < 150
