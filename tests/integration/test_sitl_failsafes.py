"""GCS heartbeat failsafe with a real pymavlink ground station that falls silent."""
import threading
import time

from conftest import client, free_udp_port, mavutil, wait_for, wait_ready_to_arm

MAV = mavutil.mavlink


def test_gcs_heartbeat_lost_gives_rtl_and_recovers(sitl_factory):
    port = free_udp_port()
    sitl_factory("--speedup", "1", "--gcs", f"udpout:127.0.0.1:{port}",
                 "--param", "FS_GCS_TIMEOUT=2", "--param", "FS_GCS_ENABLE=1")
    m = client(port)
    m.wait_heartbeat(timeout=20)
    beating = threading.Event()
    beating.set()
    stop = threading.Event()

    def heartbeats():
        while not stop.is_set():
            if beating.is_set():
                m.mav.heartbeat_send(MAV.MAV_TYPE_GCS, MAV.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            time.sleep(0.3)
    th = threading.Thread(target=heartbeats, daemon=True)
    th.start()
    try:
        m.set_mode("GUIDED")
        wait_for(m, lambda h: h.custom_mode == 4, "HEARTBEAT", 10)
        wait_ready_to_arm(m)
        m.arducopter_arm()
        m.motors_armed_wait()
        m.mav.command_long_send(m.target_system, m.target_component, MAV.MAV_CMD_NAV_TAKEOFF,
                                0, 0, 0, 0, 0, 0, 0, 3.0)
        wait_for(m, lambda s: s.z < -2.5, "LOCAL_POSITION_NED", 20)
        time.sleep(3.0)  # heartbeats flowing longer than the timeout: no failsafe
        assert wait_for(m, lambda h: True, "HEARTBEAT").custom_mode == 4
        beating.clear()
        t0 = time.time()
        text = wait_for(m, lambda t: "GCS Failsafe" in t.text, "STATUSTEXT", 15)
        assert text.text == "GCS Failsafe" and 1.5 < time.time() - t0 < 10.0   # ArduCopter's
        wait_for(m, lambda h: h.custom_mode == 6 and h.system_status == MAV.MAV_STATE_CRITICAL,
                 "HEARTBEAT", 5)
        beating.set()
        wait_for(m, lambda t: "GCS Failsafe Cleared" in t.text, "STATUSTEXT", 10)
    finally:
        stop.set()
        th.join(2)


def test_gcs_failsafe_clears_on_the_ground_and_arming_works_again(sitl_factory):
    """ArduCopter clears the GCS failsafe as soon as heartbeats return, armed or not: a
    disarmed vehicle that lost its GCS arms again once the GCS is back (issue 11: it
    latched here until a restart)."""
    port = free_udp_port()
    sitl_factory("--speedup", "1", "--no-param-store", "--gcs", f"udpout:127.0.0.1:{port}",
                 "--param", "FS_GCS_TIMEOUT=2", "--param", "FS_GCS_ENABLE=1")
    m = client(port)
    m.wait_heartbeat(timeout=20)
    m.mav.heartbeat_send(MAV.MAV_TYPE_GCS, MAV.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    assert wait_for(m, lambda t: t.text == "GCS Failsafe", "STATUSTEXT", 15)   # disarmed
    m.set_mode("GUIDED")
    m.arducopter_arm()
    ack = wait_for(m, lambda a: a.command == MAV.MAV_CMD_COMPONENT_ARM_DISARM, "COMMAND_ACK", 5)
    assert ack.result == MAV.MAV_RESULT_FAILED
    for _ in range(3):                                  # the GCS is back
        m.mav.heartbeat_send(MAV.MAV_TYPE_GCS, MAV.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        time.sleep(0.3)
    assert wait_for(m, lambda t: t.text == "GCS Failsafe Cleared", "STATUSTEXT", 10)
    m.mav.heartbeat_send(MAV.MAV_TYPE_GCS, MAV.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    wait_ready_to_arm(m)
    m.arducopter_arm()
    ack = wait_for(m, lambda a: a.command == MAV.MAV_CMD_COMPONENT_ARM_DISARM, "COMMAND_ACK", 5)
    assert ack.result == MAV.MAV_RESULT_ACCEPTED
