"""Fly the emulator (or a real ArduCopter) with plain pymavlink: GUIDED, arm, take off, go, RTL.

    fc-sim --gcs udpout:127.0.0.1:14550 &      # or just `fc-sim`
    python examples/fly_guided.py udpin:127.0.0.1:14550
    python examples/fly_guided.py tcp:127.0.0.1:5760     # an ArduCopter SITL

As a ground station must for a real ArduCopter, it sends a GCS heartbeat every second,
asks for the telemetry it reads (ArduCopter streams nothing unasked), retries arming
while the vehicle is not ready (a SITL needs ~40 s after boot for a position estimate),
and gives every wait a timeout with a message.
"""
import os
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

ml = mavutil.mavlink
url = sys.argv[1] if len(sys.argv) > 1 else "udpin:127.0.0.1:14550"
m = mavutil.mavlink_connection(url, source_system=255, source_component=190)
last_beat = 0.0


def wait(what, timeout_s, types, ok=lambda msg: True, fatal=True):
    """The first message of types for which ok() holds, sending a GCS heartbeat every second
    and printing the vehicle's STATUSTEXTs; after timeout_s (wall) exit, or None if not fatal."""
    global last_beat
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if time.monotonic() - last_beat >= 1.0:
            last_beat = time.monotonic()
            m.mav.heartbeat_send(ml.MAV_TYPE_GCS, ml.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        msg = m.recv_match(type=types + ["STATUSTEXT"], blocking=True, timeout=0.1)
        if msg is not None and msg.get_type() == "STATUSTEXT":
            print("  vehicle:", msg.text)
        elif msg is not None and ok(msg):
            return msg
    if fatal:
        sys.exit(f"error: {what}: nothing within {timeout_s} s")
    return None


def command(cmd, *params, ack=True):
    m.mav.command_long_send(m.target_system, m.target_component, cmd, 0,
                            *(list(params) + [0] * (7 - len(params))))
    if ack:
        return wait(f"COMMAND_ACK of command {cmd}", 5, ["COMMAND_ACK"],
                    lambda a: a.command == cmd)


hb = wait(f"vehicle heartbeat on {url}", 30, ["HEARTBEAT"], lambda h: h.type != ml.MAV_TYPE_GCS)
m.target_system, m.target_component = hb.get_srcSystem(), hb.get_srcComponent()
print("vehicle", m.target_system, "mode", m.flightmode)

# LOCAL_POSITION_NED at 10 Hz, asked again until it comes (it needs a position estimate)
for _ in range(24):
    m.mav.request_data_stream_send(m.target_system, m.target_component,
                                   ml.MAV_DATA_STREAM_POSITION, 10, 1)
    command(ml.MAV_CMD_SET_MESSAGE_INTERVAL, ml.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 100000,
            ack=False)
    if wait("", 5, ["LOCAL_POSITION_NED"], fatal=False):
        break
else:
    sys.exit("error: no LOCAL_POSITION_NED within 120 s, although requested")

print("GUIDED and arming (retried while the vehicle is not ready, up to 120 s) ...")
deadline = time.monotonic() + 120
while not m.motors_armed():
    if time.monotonic() > deadline:
        sys.exit("error: the vehicle did not arm within 120 s (see its PreArm messages above)")
    arming = m.flightmode == "GUIDED"
    if arming:
        m.arducopter_arm()
    else:
        m.set_mode("GUIDED")
    wait("", 2, ["HEARTBEAT"], lambda h: m.motors_armed() if arming else m.flightmode == "GUIDED",
         fatal=False)
print("armed; taking off to 5 m")
ack = command(ml.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5.0)
if ack.result != ml.MAV_RESULT_ACCEPTED:
    sys.exit(f"error: take-off refused (MAV_RESULT {ack.result})")
wait("climb to 5 m", 60, ["LOCAL_POSITION_NED"], lambda p: p.z < -4.9)
print("at 5 m; flying to (10, 0, -5) NED")
m.mav.set_position_target_local_ned_send(0, m.target_system, m.target_component,
                                         ml.MAV_FRAME_LOCAL_NED, 0b110111111000,
                                         10, 0, -5, 0, 0, 0, 0, 0, 0, 0, 0)
wait("arrival at (10, 0, -5)", 60, ["LOCAL_POSITION_NED"],
     lambda p: abs(p.x - 10) < 0.2 and abs(p.vx) < 0.1)
print("there; returning to launch")
m.set_mode_rtl()
wait("landing and disarm in RTL", 180, ["HEARTBEAT"], lambda h: not m.motors_armed())
print("landed and disarmed")
