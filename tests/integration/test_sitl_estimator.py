"""fc-sim on its estimator, seen by a pymavlink ground station over UDP: the sensor and
estimator messages ArduCopter sends (GPS_RAW_INT, SCALED_PRESSURE, RAW_IMU, SIMSTATE,
EKF_STATUS_REPORT at the EXTRA3 rate it is asked for), and the GPS switched off by
PARAM_SET SIM_GPS1_ENABLE 0 while flying: fix lost, EKF failsafe, LAND, disarmed; then
SIM_GPS1_JAM 1 on the ground, checked as ArduPilot's own Rover.JammingSimulation checks it."""
import math
import time

from conftest import client, free_udp_port, mavutil, wait_for, wait_ready_to_arm

MAV = mavutil.mavlink
EKF_GOOD = (MAV.EKF_ATTITUDE | MAV.EKF_VELOCITY_HORIZ | MAV.EKF_VELOCITY_VERT
            | MAV.EKF_POS_HORIZ_REL | MAV.EKF_POS_HORIZ_ABS | MAV.EKF_POS_VERT_ABS)


def _ack(m, command):
    return wait_for(m, lambda a: a.command == command, "COMMAND_ACK", 10)


def test_sensor_and_estimator_messages_then_gps_loss_lands(sitl_factory):
    port = free_udp_port()
    sitl_factory("--speedup", "2", "--no-param-store", "--gcs", f"udpout:127.0.0.1:{port}")
    m = client(port)
    m.wait_heartbeat(timeout=20)
    for stream, hz in ((MAV.MAV_DATA_STREAM_EXTRA3, 4), (MAV.MAV_DATA_STREAM_RAW_SENSORS, 4),
                       (MAV.MAV_DATA_STREAM_EXTRA1, 10)):
        m.mav.request_data_stream_send(m.target_system, m.target_component, stream, hz, 1)
    wait_ready_to_arm(m)
    ekf = wait_for(m, lambda e: e.flags & EKF_GOOD == EKF_GOOD, "EKF_STATUS_REPORT", 20)
    assert ekf.velocity_variance < 0.5 and ekf.pos_horiz_variance < 0.5
    # EKF_STATUS_REPORT at the EXTRA3 rate asked (4 Hz), counted against the simulated
    # clock of ATTITUDE's time_boot_ms (EXTRA1)
    first_ms = last_ms = None
    count = 0
    while last_ms is None or last_ms - first_ms < 4000:
        msg = m.recv_match(type=["EKF_STATUS_REPORT", "ATTITUDE"], blocking=True, timeout=5)
        assert msg is not None
        if msg.get_type() == "ATTITUDE":
            first_ms = msg.time_boot_ms if first_ms is None else first_ms
            last_ms = msg.time_boot_ms
        elif first_ms is not None:
            count += 1
    rate = count / ((last_ms - first_ms) / 1000.0)
    assert 3.4 < rate < 4.6, rate
    gps = wait_for(m, lambda g: True, "GPS_RAW_INT", 10)
    assert gps.fix_type == 3 and gps.satellites_visible == 10 and gps.eph == 121
    assert gps.h_acc == gps.v_acc == 300 and gps.vel_acc == 0      # SIM_GPS1_ACC 0.3 m
    assert abs(gps.lat * 1e-7 + 35.363261) < 1e-5 and abs(gps.lon * 1e-7 - 149.16523) < 1e-5
    press = wait_for(m, lambda p: True, "SCALED_PRESSURE", 10)
    assert 940.0 < press.press_abs < 948.0         # ISA at 584 m AMSL: 944 hPa
    imu = wait_for(m, lambda r: True, "RAW_IMU", 10)
    assert abs(imu.zacc + 1000) < 30 and math.hypot(imu.xmag, imu.ymag, imu.zmag) > 500
    sim = wait_for(m, lambda s: True, "SIMSTATE", 10)
    assert abs(sim.lat * 1e-7 + 35.363261) < 1e-5 and abs(sim.roll) < 0.05
    # fly, then lose the GPS
    m.set_mode("GUIDED")
    wait_for(m, lambda h: h.custom_mode == 4, "HEARTBEAT", 10)
    m.arducopter_arm()
    assert _ack(m, MAV.MAV_CMD_COMPONENT_ARM_DISARM).result == MAV.MAV_RESULT_ACCEPTED
    m.mav.command_long_send(m.target_system, m.target_component, MAV.MAV_CMD_NAV_TAKEOFF,
                            0, 0, 0, 0, 0, 0, 0, 5.0)
    wait_for(m, lambda s: s.z < -4.8, "LOCAL_POSITION_NED", 30)
    m.mav.param_set_send(m.target_system, m.target_component, b"SIM_GPS1_ENABLE", 0.0,
                         MAV.MAV_PARAM_TYPE_INT8)
    wait_for(m, lambda g: g.fix_type == 0, "GPS_RAW_INT", 10)
    t0 = time.time()
    wait_for(m, lambda t: t.text == "EKF Failsafe: changed to LAND Mode", "STATUSTEXT", 30)
    wait_for(m, lambda h: h.custom_mode == 9, "HEARTBEAT", 5)
    ekf = wait_for(m, lambda e: True, "EKF_STATUS_REPORT", 5)
    assert not ekf.flags & MAV.EKF_POS_HORIZ_ABS
    wait_for(m, lambda h: not h.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED, "HEARTBEAT", 60)
    assert time.time() - t0 < 60
    # on the ground, the GPS back and jammed: ArduPilot's Rover.JammingSimulation, as written
    m.mav.param_set_send(m.target_system, m.target_component, b"SIM_GPS1_ENABLE", 1.0,
                         MAV.MAV_PARAM_TYPE_INT8)
    start = wait_for(m, lambda g: g.fix_type == 3, "GPS_RAW_INT", 10)
    m.mav.param_set_send(m.target_system, m.target_component, b"SIM_GPS1_JAM", 1.0,
                         MAV.MAV_PARAM_TYPE_INT8)
    need = {"v_acc": 50000, "h_acc": 50000, "vel_acc": 1000, "vel": 10000}
    low_sats = bad_loc = False
    t0 = time.time()
    while need or not (low_sats and bad_loc):
        assert time.time() - t0 < 60, (need, low_sats, bad_loc)
        g = wait_for(m, lambda g: True, "GPS_RAW_INT", 5)
        need = {k: v for k, v in need.items() if getattr(g, k) <= v}
        low_sats |= g.satellites_visible < 6
        bad_loc |= g.fix_type >= 3 and _distance_m(start, g) > 100.0


def _distance_m(a, b):
    import pymap3d
    n, e, _ = pymap3d.geodetic2ned(b.lat * 1e-7, b.lon * 1e-7, 0.0, a.lat * 1e-7,
                                   a.lon * 1e-7, 0.0)
    return math.hypot(n, e)
