"""Wind set by a pymavlink script while fc-sim flies (PARAM_SET SIM_WIND_*, as ArduPilot's
test suites do): the vehicle holds its position in a 5 m/s wind with turbulence, leaning
into it, and reads the parameters back."""
import math
import time

from conftest import client, command_long, free_udp_port, mavutil, wait_for

MAV = mavutil.mavlink


def _set(conn, name, value):
    conn.mav.param_set_send(1, 1, name.encode(), float(value), MAV.MAV_PARAM_TYPE_REAL32)
    return wait_for(conn, lambda m: m.param_id == name, "PARAM_VALUE", 10)


def _hover_at_5_m(conn):
    """Wait for the vehicle's own HEARTBEAT, then GUIDED, arm (retried while it is not
    ready), take off to 5 m and wait until it is there."""
    wait_for(conn, lambda m: m.system_status == MAV.MAV_STATE_STANDBY, "HEARTBEAT", 60)
    assert command_long(conn, MAV.MAV_CMD_DO_SET_MODE, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                    4) == MAV.MAV_RESULT_ACCEPTED       # GUIDED
    deadline = time.time() + 30
    while command_long(conn, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1) != MAV.MAV_RESULT_ACCEPTED:
        assert time.time() < deadline
        time.sleep(0.05)
    assert command_long(conn, MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, 5.0) \
        == MAV.MAV_RESULT_ACCEPTED
    wait_for(conn, lambda m: m.z < -4.9, "LOCAL_POSITION_NED", 30)


def test_hover_in_wind_set_over_mavlink(sitl_factory):
    port = free_udp_port()
    conn = client(port)
    sitl = sitl_factory("--no-param-store", "--speedup", "0", "--gcs",
                        f"udpout:127.0.0.1:{port}")
    try:
        assert "rotor_drag" in sitl.banner                   # the plant feels the air
        _hover_at_5_m(conn)
        # SIM_WIND_T 1: no profile (ArduPilot's default square law gives 5 m up only
        # sqrt(5/60) of the speed)
        for name, value in (("SIM_WIND_DIR", 0.0), ("SIM_WIND_TURB", 2.0), ("SIM_WIND_T", 1),
                            ("SIM_WIND_SPD", 5.0)):
            assert _set(conn, name, value).param_value == value
        start = wait_for(conn, lambda m: True, "LOCAL_POSITION_NED", 10)
        t0 = start.time_boot_ms
        errors, pitches = [], []
        while True:
            msg = conn.recv_match(type=["LOCAL_POSITION_NED", "ATTITUDE"], blocking=True,
                                  timeout=5)
            assert msg is not None
            if msg.time_boot_ms - t0 > 40000:
                break
            if msg.time_boot_ms - t0 < 15000:                # the wind rises (5 s delay, TC 5)
                continue
            if msg.get_type() == "LOCAL_POSITION_NED":
                errors.append(math.hypot(msg.x - start.x, msg.y - start.y))
            else:
                pitches.append(math.degrees(msg.pitch))
        rms = math.sqrt(sum(e * e for e in errors) / len(errors))
        mean_pitch = sum(pitches) / len(pitches)
        print(f"hold in 5 m/s + turbulence 2: RMS {rms:.2f} m, max {max(errors):.2f} m, "
              f"mean pitch {mean_pitch:.1f} deg")
        assert mean_pitch < -2.0          # nose down into a wind from the north
        assert rms < 1.0 and max(errors) < 2.5
    finally:
        conn.close()
        sitl.stop()


def test_shove_while_hovering_is_recovered_and_its_time_reads_back_zero(sitl_factory):
    """SIM_SHOVE_X 10 m/s² for 500 ms while hovering in GUIDED (as ArduPilot's autotests
    push a vehicle): it is pushed forward, comes back to where it was, and SIM_SHOVE_TIME
    reads back 0 afterwards, as on ArduPilot's SITL."""
    port = free_udp_port()
    conn = client(port)
    sitl = sitl_factory("--no-param-store", "--speedup", "0", "--gcs",
                        f"udpout:127.0.0.1:{port}")
    try:
        _hover_at_5_m(conn)
        hold = wait_for(conn, lambda m: True, "LOCAL_POSITION_NED", 10)
        _set(conn, "SIM_SHOVE_X", 10.0)
        _set(conn, "SIM_SHOVE_TIME", 500)
        t0, peak, last = hold.time_boot_ms, 0.0, hold
        while last.time_boot_ms - t0 < 15000:
            last = wait_for(conn, lambda m: True, "LOCAL_POSITION_NED", 10)
            peak = max(peak, math.hypot(last.x - hold.x, last.y - hold.y))
        assert peak > 0.5                                   # it was pushed
        assert math.hypot(last.x - hold.x, last.y - hold.y) < 0.2   # and came back
        conn.mav.param_request_read_send(1, 1, b"SIM_SHOVE_TIME", -1)
        assert wait_for(conn, lambda m: m.param_id == "SIM_SHOVE_TIME", "PARAM_VALUE",
                        10).param_value == 0.0
    finally:
        conn.close()
        sitl.stop()
