"""Fly the emulator (or a real ArduCopter) with plain pymavlink: GUIDED, arm, take off, go, RTL.

    fc-sim --gcs udpout:127.0.0.1:14550 &      # or just `fc-sim`
    python examples/fly_guided.py udpin:127.0.0.1:14550
"""
import os
import sys

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

url = sys.argv[1] if len(sys.argv) > 1 else "udpin:127.0.0.1:14550"
m = mavutil.mavlink_connection(url, source_system=255)
m.wait_heartbeat()
print("vehicle", m.target_system, "mode", m.flightmode)
m.set_mode("GUIDED")
m.arducopter_arm()
m.motors_armed_wait()
m.mav.command_long_send(m.target_system, m.target_component,
                        mavutil.mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 5.0)
while m.recv_match(type="LOCAL_POSITION_NED", blocking=True).z > -4.9:
    pass
print("at 5 m; flying to (10, 0, -5) NED")
m.mav.set_position_target_local_ned_send(0, m.target_system, m.target_component,
                                         mavutil.mavlink.MAV_FRAME_LOCAL_NED, 0b110111111000,
                                         10, 0, -5, 0, 0, 0, 0, 0, 0, 0, 0)
while True:
    p = m.recv_match(type="LOCAL_POSITION_NED", blocking=True)
    if abs(p.x - 10) < 0.2 and abs(p.vx) < 0.1:
        break
print("there; returning to launch")
m.set_mode_rtl()
m.motors_disarmed_wait()
print("landed and disarmed")
