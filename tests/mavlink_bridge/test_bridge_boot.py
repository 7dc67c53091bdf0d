"""The links while the vehicle boots (mavlink_bridge.boot): a stock pymavlink peer on
127.0.0.1 hears HEARTBEAT with MAV_STATE_BOOT at once, what it sends meanwhile is answered
once the bridge has taken the links over, and the vehicle's state follows."""
from __future__ import annotations

import time

import pytest

from mavlink_bridge.boot import BootLinks
from mavlink_bridge.dialect import EndpointError, mavlink as ml, mavutil
from mavlink_bridge.signing import key_from_text

from bridge_harness import BridgeHarness
from netports import free_udp_port
from test_bridge_sockets import fixed_status


def _gcs(port: int):
    return mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255,
                                      dialect="ardupilotmega")


def test_boot_heartbeat_then_the_bridge_answers_what_was_sent_meanwhile():
    port = free_udp_port()
    gcs = _gcs(port)
    boot = BootLinks([f"udpout:127.0.0.1:{port}"], sysid=7)
    harness = None
    try:
        hb = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
        assert hb is not None and hb.get_srcSystem() == 7
        assert hb.system_status == ml.MAV_STATE_BOOT
        assert hb.type == ml.MAV_TYPE_QUADROTOR and hb.autopilot == ml.MAV_AUTOPILOT_ARDUPILOTMEGA
        assert hb.custom_mode == 0 and not hb.base_mode & ml.MAV_MODE_FLAG_SAFETY_ARMED
        # asked while booting: waits in the socket, answered by the bridge
        gcs.mav.param_request_read_send(7, 1, b"SYSID_THISMAV", -1)
        time.sleep(0.3)
        conns = boot.handover()
        assert len(conns) == 1 and boot.handover() == []
        harness = BridgeHarness([f"udpout:127.0.0.1:{port}"], fixed_status, sysid=7,
                                connections=conns)
        pv = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=5)
        assert pv is not None and pv.param_id == "SYSID_THISMAV"
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline:
            hb = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=1)
            if hb is not None and hb.system_status != ml.MAV_STATE_BOOT:
                break
        assert hb.system_status == ml.MAV_STATE_STANDBY   # the vehicle's own state now
    finally:
        if harness is not None:
            harness.close()
        boot.close()
        gcs.close()


def test_boot_heartbeats_are_signed_when_a_key_is_given():
    port = free_udp_port()
    gcs = _gcs(port)
    key = key_from_text("boot test")
    boot = BootLinks([f"udpout:127.0.0.1:{port}"], sysid=1, signing_key=key)
    try:
        hb = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
        assert hb is not None
        raw = hb.get_msgbuf()
        assert raw[2] & ml.MAVLINK_IFLAG_SIGNED and raw[-13] == 1   # link id 1, as the bridge's
        first_ts = boot.connections[0].mav.signing.timestamp
        conns = boot.handover()
        harness = BridgeHarness([f"udpout:127.0.0.1:{port}"], fixed_status, signing_key=key,
                                connections=conns)
        try:
            assert harness.bridge._links[0].conn.mav.signing.timestamp >= first_ts
        finally:
            harness.close()
    finally:
        boot.close()
        gcs.close()


def test_an_endpoint_that_cannot_be_opened_leaves_nothing_open(tmp_path):
    port = free_udp_port()
    with pytest.raises(EndpointError, match="tty"):
        BootLinks([f"udpout:127.0.0.1:{port}", str(tmp_path / "tty") + ",57600"], sysid=1)


def test_the_bridge_refuses_connections_that_do_not_match_its_endpoints():
    port = free_udp_port()
    boot = BootLinks([f"udpout:127.0.0.1:{port}"], sysid=1)
    conns = boot.handover()
    with pytest.raises(ValueError, match="one open connection per endpoint"):
        BridgeHarness([f"udpout:127.0.0.1:{port}", f"udpout:127.0.0.1:{port + 1}"],
                      fixed_status, connections=conns)
    assert conns[0].port.fileno() == -1     # handed over, so closed by the refusing bridge
