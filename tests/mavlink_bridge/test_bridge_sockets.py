"""Real sockets on 127.0.0.1: a MavlinkBridge against a stock pymavlink client (mavutil helpers).

The bridge is driven by a small thread advancing simulation time by 10 ms every
~2 ms of wall time; the client runs in the test thread, as a user's script would.
"""
from __future__ import annotations

import math
import os
import random
import time

import pytest

from mavlink_bridge.dialect import mavlink as ml, mavutil  # sets MAVLINK20 before any connection
from fc.commands import (Arm, FlightMode, SetMode)
from fc.status import FlightStatus, LandedState, Severity, StatusText, SystemStatus
from vehicle.types import ControlOutput, MixerLimits, SensorSample

from bridge_harness import HOME, BridgeHarness  # noqa: F401 (HOME is re-exported to the other tests)
DT_S = 0.01


from netports import free_udp_port, free_udp_ports  # noqa: E402,F401 (re-exported)


def fixed_status(t: float) -> FlightStatus:
    sample = SensorSample(time_s=t, pos_ned_m=(1.0, 2.0, -3.0), vel_ned_m_s=(0.0, 0.0, 0.0),
                          euler_rad=(0.0, 0.0, 0.5), gyro_b_rad_s=(0.0, 0.0, 0.0))
    return FlightStatus(time_s=t, armed=False, mode=FlightMode.STABILIZE, landed=LandedState.ON_GROUND,
                        system_status=SystemStatus.STANDBY, sample=sample, home_ned_m=(0.0, 0.0, 0.0),
                        control=ControlOutput(t, 0.0, (0.0, 0.0, 0.0)),
                        motor_omega_rad_s=(0.0, 0.0, 0.0, 0.0), limits=MixerLimits(),
                        prearm_ok=True, prearm_reason="", plant_link_ok=True)


class Harness(BridgeHarness):
    """Bridge on udpout endpoints with the fixed status; records accepted PARAM_SETs."""

    def __init__(self, ports: list[int]) -> None:
        self.param_sets: list = []
        super().__init__([f"udpout:127.0.0.1:{p}" for p in ports], fixed_status, DT_S,
                         on_param_set=lambda n, v: self.param_sets.append((n, v)))


@pytest.fixture
def link():
    port = free_udp_port()
    client = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
    h = Harness([port])
    try:
        hb = client.wait_heartbeat(timeout=5)
        assert hb is not None, "no heartbeat from the bridge"
        yield h, client
    finally:
        h.close()
        client.close()


def wait_ack(client, command, timeout=3.0):
    return client.recv_match(type="COMMAND_ACK", blocking=True, timeout=timeout,
                             condition=f"COMMAND_ACK.command=={command}")


def test_heartbeat_mode_map_and_mavlink2(link):
    h, client = link
    assert client.target_system == 1          # learnt from our HEARTBEAT
    assert "GUIDED" in client.mode_mapping()
    assert client.mavlink20()
    hb = client.messages["HEARTBEAT"]
    assert hb.autopilot == ml.MAV_AUTOPILOT_ARDUPILOTMEGA and hb.type == ml.MAV_TYPE_QUADROTOR
    assert client.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=3) is not None
    assert client.recv_match(type="SYS_STATUS", blocking=True, timeout=3) is not None


def test_set_mode_guided_and_arm(link):
    h, client = link
    client.set_mode("GUIDED")
    ack = wait_ack(client, ml.MAV_CMD_DO_SET_MODE)
    assert ack is not None and ack.result == ml.MAV_RESULT_ACCEPTED
    assert ack.target_system == 255
    assert SetMode(4) in h.commands
    client.arducopter_arm()
    ack = wait_ack(client, ml.MAV_CMD_COMPONENT_ARM_DISARM)
    assert ack is not None and ack.result == ml.MAV_RESULT_ACCEPTED
    assert Arm(force=False) in h.commands
    h.deny.add(Arm)
    client.arducopter_arm()
    ack = wait_ack(client, ml.MAV_CMD_COMPONENT_ARM_DISARM)
    assert ack.result == ml.MAV_RESULT_DENIED
    assert "STATUSTEXT" not in client.messages    # a refusal ArduCopter makes silently
    h.deny_say = True                             # input ArduCopter would take: said
    client.arducopter_arm()
    ack = wait_ack(client, ml.MAV_CMD_COMPONENT_ARM_DISARM)
    assert ack.result == ml.MAV_RESULT_DENIED
    txt = client.messages.get("STATUSTEXT")      # sent just before the ACK, as ArduPilot does
    assert txt is not None and "not now" in txt.text


def test_nan_takeoff_denied_without_handler(link):
    h, client = link
    client.mav.command_long_send(1, 1, ml.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, math.nan)
    ack = wait_ack(client, ml.MAV_CMD_NAV_TAKEOFF)
    assert ack.result == ml.MAV_RESULT_DENIED and h.commands == []
    client.mav.command_long_send(1, 1, 31999, 0, 0, 0, 0, 0, 0, 0, 0)
    assert wait_ack(client, 31999).result == ml.MAV_RESULT_UNSUPPORTED


def test_param_download_and_refused_set(link):
    h, client = link
    names = h.params.names
    client.mav.param_request_list_send(1, 1)
    got: dict[str, list] = {}
    deadline = time.time() + 10
    while len(got) < len(names) and time.time() < deadline:
        m = client.recv_match(type="PARAM_VALUE", blocking=True, timeout=1)
        if m is not None:
            got.setdefault(m.param_id, []).append(m)
    assert set(got) == set(names)
    assert all(len(v) == 1 for v in got.values()), "a parameter came twice"
    for name, (m,) in got.items():
        assert m.param_count == len(names) and m.param_index == names.index(name)
        assert m.param_value == pytest.approx(h.params.get(name))
    client.param_set_send("ANGLE_MAX", 99999.0)
    m = client.recv_match(type="PARAM_VALUE", blocking=True, timeout=3)
    assert m.param_id == "ANGLE_MAX" and m.param_value == 3000.0 and h.param_sets == []
    client.param_set_send("ANGLE_MAX", 4500.0)
    m = client.recv_match(type="PARAM_VALUE", blocking=True, timeout=3,
                          condition="PARAM_VALUE.param_value==4500")
    assert m is not None and h.param_sets == [("ANGLE_MAX", 4500.0)]
    client.param_fetch_one("WPNAV_SPEED")       # by name: index 65535, as ArduCopter answers
    m = client.recv_match(type="PARAM_VALUE", blocking=True, timeout=3)
    assert m.param_id == "WPNAV_SPEED" and m.param_index == 65535
    client.param_fetch_one(names.index("WPNAV_SPEED"))     # by index: the index
    m = client.recv_match(type="PARAM_VALUE", blocking=True, timeout=3)
    assert m.param_id == "WPNAV_SPEED" and m.param_index == names.index("WPNAV_SPEED")
    # ArduCopter 4.7's names of the same parameters (aliases, answered under the name asked)
    client.param_fetch_one("MAV_SYSID")
    m = client.recv_match(type="PARAM_VALUE", blocking=True, timeout=3)
    assert m.param_id == "MAV_SYSID" and m.param_value == 1.0
    client.param_set_send("MAV1_POSITION", 3.0)
    m = client.recv_match(type="PARAM_VALUE", blocking=True, timeout=3,
                          condition="PARAM_VALUE.param_id=='MAV1_POSITION'")
    assert m.param_value == 3.0 and h.param_sets[-1] == ("SR0_POSITION", 3.0)


def attitude_rate_hz(client, wall_s: float = 1.5) -> float:
    """Rate in simulation time, from ATTITUDE.time_boot_ms."""
    stamps = []
    deadline = time.time() + wall_s
    while time.time() < deadline:
        m = client.recv_match(type="ATTITUDE", blocking=True, timeout=0.5)
        if m is not None:
            stamps.append(m.time_boot_ms)
    assert len(stamps) > 5
    return (len(stamps) - 1) / ((stamps[-1] - stamps[0]) / 1000.0)


def test_set_message_interval_changes_rate(link):
    h, client = link
    assert attitude_rate_hz(client) == pytest.approx(10.0, rel=0.15)
    client.mav.command_long_send(1, 1, ml.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                 ml.MAVLINK_MSG_ID_ATTITUDE, 40_000, 0, 0, 0, 0, 0)
    assert wait_ack(client, ml.MAV_CMD_SET_MESSAGE_INTERVAL).result == ml.MAV_RESULT_ACCEPTED
    assert attitude_rate_hz(client) == pytest.approx(25.0, rel=0.15)
    client.mav.command_long_send(1, 1, ml.MAV_CMD_GET_MESSAGE_INTERVAL, 0,
                                 ml.MAVLINK_MSG_ID_ATTITUDE, 0, 0, 0, 0, 0, 0)
    mi = client.recv_match(type="MESSAGE_INTERVAL", blocking=True, timeout=3)
    assert mi.message_id == ml.MAVLINK_MSG_ID_ATTITUDE and mi.interval_us == 40_000
    # legacy REQUEST_DATA_STREAM (EXTRA1 holds ATTITUDE) at 5 Hz
    client.mav.request_data_stream_send(1, 1, ml.MAV_DATA_STREAM_EXTRA1, 5, 1)
    time.sleep(0.2)
    assert attitude_rate_hz(client) == pytest.approx(5.0, rel=0.2)


def test_request_message_autopilot_version(link):
    h, client = link
    client.mav.command_long_send(1, 1, ml.MAV_CMD_REQUEST_MESSAGE, 0,
                                 ml.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
    ack = wait_ack(client, ml.MAV_CMD_REQUEST_MESSAGE)
    assert ack.result == ml.MAV_RESULT_ACCEPTED
    av = client.recv_match(type="AUTOPILOT_VERSION", blocking=True, timeout=3)
    assert av is not None and av.capabilities & ml.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert av.flight_sw_version >> 16 == 1          # version (0, 1, 0)
    client.mav.command_long_send(1, 1, ml.MAV_CMD_REQUEST_MESSAGE, 0, 9999, 0, 0, 0, 0, 0, 0)
    assert wait_ack(client, ml.MAV_CMD_REQUEST_MESSAGE).result == ml.MAV_RESULT_DENIED


def test_other_sysid_ignored_and_garbage_survived(link):
    h, client = link
    client.mav.command_long_send(42, 1, ml.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    assert wait_ack(client, ml.MAV_CMD_COMPONENT_ARM_DISARM, timeout=1.0) is None
    assert h.commands == [] and h.bridge.stats["ignored_other_target"] >= 1
    rng = random.Random(1)
    for _ in range(50):
        junk = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300)))
        if rng.random() < 0.5:
            junk = b"\xfd" + junk                  # looks like a MAVLink 2 start
        client.write(junk)
    client.write(os.urandom(2000))
    deadline = time.monotonic() + 10.0               # until the bridge thread has read some
    while h.bridge.stats["bad"] == 0 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert h.bridge.stats["bad"] > 0
    # Garbage that ends in a fake frame header can hold the next bytes until the
    # parser resynchronises, so retry like QGC/MAVSDK do after a missing ACK.
    ack = None
    for _ in range(5):
        client.arducopter_arm()
        ack = wait_ack(client, ml.MAV_CMD_COMPONENT_ARM_DISARM, timeout=0.7)
        if ack is not None:
            break
    assert ack is not None and ack.result == ml.MAV_RESULT_ACCEPTED
    assert client.wait_heartbeat(timeout=3) is not None


def test_gcs_heartbeat_timesync_statustext(link):
    h, client = link
    client.mav.heartbeat_send(ml.MAV_TYPE_GCS, ml.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    client.mav.timesync_send(0, 123456789)
    ts = client.recv_match(type="TIMESYNC", blocking=True, timeout=3)
    assert ts is not None and ts.ts1 == 123456789 and ts.tc1 > 0
    assert h.bridge.last_gcs_heartbeat_s is not None
    h.call(h.bridge.send_statustext, StatusText(Severity.NOTICE, "ready " * 15))
    m = client.recv_match(type="STATUSTEXT", blocking=True, timeout=3)
    assert m is not None and m.text == ("ready " * 15)[:50]    # ArduPilot's 50-byte cut
    assert client.recv_match(type="STATUSTEXT", blocking=True, timeout=0.5) is None


def test_two_endpoints_both_receive():
    ports = free_udp_ports(2)
    clients = [mavutil.mavlink_connection(f"udpin:127.0.0.1:{p}", source_system=255) for p in ports]
    h = Harness(ports)
    try:
        for c in clients:
            assert c.wait_heartbeat(timeout=5) is not None
            assert c.recv_match(type="ATTITUDE", blocking=True, timeout=3) is not None
        clients[1].set_mode("GUIDED")
        ack = wait_ack(clients[1], ml.MAV_CMD_DO_SET_MODE)
        assert ack is not None and ack.result == ml.MAV_RESULT_ACCEPTED
    finally:
        h.close()
        for c in clients:
            c.close()


def test_every_frame_is_a_datagram_of_its_own_and_all_arrive_in_order():
    """A UDP link sends every frame in a datagram of its own (docs/mavlink.md,
    "Datagrams": packing a call's frames together measured slower at --speedup 0 on two
    CPUs): each datagram one whole frame, in sequence order, the parameter list
    complete."""
    import socket
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.5)
    h = Harness([sock.getsockname()[1]])
    parser = ml.MAVLink(None)
    parser.robust_parsing = True
    sender = ml.MAVLink(None, srcSystem=255)
    datagrams = 0
    msgs: list = []
    try:
        deadline = time.monotonic() + 1.5
        asked = False
        while time.monotonic() < deadline:
            try:
                data, addr = sock.recvfrom(65536)
            except socket.timeout:
                continue
            if not asked:              # the whole parameter list, in bursts
                sock.sendto(sender.param_request_list_encode(1, 1).pack(sender), addr)
                asked = True
            datagrams += 1
            got = parser.parse_buffer(data) or []
            assert len(got) == 1 and len(got[0].get_msgbuf()) == len(data), len(got)
            msgs += got
    finally:
        h.close()
        sock.close()
    assert not [m for m in msgs if m.get_type() == "BAD_DATA"]
    assert len(msgs) == datagrams > 100
    seqs = [m.get_seq() for m in msgs]                    # in the order they were sent
    assert all((b - a) % 256 == 1 for a, b in zip(seqs, seqs[1:]))
    params = {m.param_index for m in msgs if m.get_type() == "PARAM_VALUE"}
    count = next(m.param_count for m in msgs if m.get_type() == "PARAM_VALUE")
    assert params == set(range(count))
