"""MAVLink 2 signing: a bridge with a key against stock pymavlink clients on 127.0.0.1."""
from __future__ import annotations

import hashlib
import logging
import os
import time

import pytest

from mavlink_bridge.dialect import mavlink as ml, mavutil, packer  # sets MAVLINK20 first
from fc.commands import ACCEPTED, Arm
from fc.params import ParamStore
from mavlink_bridge import signing as sg
from mavlink_bridge.bridge import MavlinkBridge
from bridge_harness import BridgeHarness
from test_bridge_sockets import HOME, fixed_status, free_udp_port, wait_ack

KEY = hashlib.sha256(b"correct horse battery staple").digest()
WRONG = hashlib.sha256(b"wrong").digest()


class Harness(BridgeHarness):
    """A bridge (any MavlinkBridge keyword) with the fixed status, 10 ms of sim time per ~2 ms."""

    def __init__(self, endpoints: list[str], **kw) -> None:
        super().__init__(endpoints, fixed_status, 0.01, **kw)


@pytest.fixture
def signed_bridge():
    port = free_udp_port()
    clients = []

    def client(key: bytes | None, allow_bad=False):
        c = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}" if not clients else
                                       f"udpin:127.0.0.1:{port}", source_system=255)
        if key is not None:
            c.setup_signing(key, sign_outgoing=True,
                            allow_unsigned_callback=(lambda _m, _i: True) if allow_bad else None)
        clients.append(c)
        return c

    h_box = {}

    def start():
        h_box["h"] = Harness([f"udpout:127.0.0.1:{port}"], signing_key=KEY)
        return h_box["h"]
    yield client, start
    if "h" in h_box:
        h_box["h"].close()
    for c in clients:
        c.close()


def test_signed_client_arms_and_telemetry_is_signed(signed_bridge):
    client_of, start = signed_bridge
    c = client_of(KEY)
    h = start()
    hb = c.wait_heartbeat(timeout=5)
    assert hb is not None and hb.get_signed()          # pymavlink checked our signature
    assert hb._header.incompat_flags & ml.MAVLINK_IFLAG_SIGNED
    assert hb.get_link_id() == 1                        # link_id per link: first link = 1
    c.arducopter_arm()
    ack = wait_ack(c, ml.MAV_CMD_COMPONENT_ARM_DISARM)
    assert ack is not None and ack.result == ml.MAV_RESULT_ACCEPTED and ack.get_signed()
    assert Arm(force=False) in h.commands
    assert h.bridge.stats["signed_ok"] >= 1 and h.bridge.stats["unsigned_refused"] == 0


def test_unsigned_client_cannot_command_or_read(signed_bridge):
    client_of, start = signed_bridge
    c = client_of(None)
    h = start()
    hb = c.wait_heartbeat(timeout=5)                    # telemetry still flows (signed)
    assert hb is not None and hb._header.incompat_flags & ml.MAVLINK_IFLAG_SIGNED
    c.arducopter_arm()
    c.mav.param_request_list_send(1, 1)
    c.mav.command_long_send(1, 1, ml.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 10)
    assert c.recv_match(type=["COMMAND_ACK", "PARAM_VALUE"], blocking=True, timeout=1.0) is None
    assert h.commands == []
    assert h.bridge.stats["unsigned_refused"] >= 3


def test_wrong_key_cannot_command(signed_bridge):
    client_of, start = signed_bridge
    c = client_of(WRONG, allow_bad=True)
    h = start()
    assert c.wait_heartbeat(timeout=5) is not None
    c.arducopter_arm()
    assert wait_ack(c, ml.MAV_CMD_COMPONENT_ARM_DISARM, timeout=1.0) is None
    assert h.commands == [] and h.bridge.stats["bad_signature"] >= 1


def test_replayed_command_refused(signed_bridge):
    client_of, start = signed_bridge
    c = client_of(KEY)
    h = start()
    assert c.wait_heartbeat(timeout=5) is not None
    captured = c.mav.command_long_encode(1, 1, ml.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                         1, 0, 0, 0, 0, 0, 0).pack(c.mav)
    c.write(captured)
    assert wait_ack(c, ml.MAV_CMD_COMPONENT_ARM_DISARM).result == ml.MAV_RESULT_ACCEPTED
    assert h.commands == [Arm(force=False)]
    time.sleep(0.5)
    c.write(captured)                                   # the same bytes, later
    assert wait_ack(c, ml.MAV_CMD_COMPONENT_ARM_DISARM, timeout=1.0) is None
    assert h.commands == [Arm(force=False)] and h.bridge.stats["replay_refused"] == 1
    # a correctly signed frame of a new stream, more than a minute old: refused as stale
    old = packer(255, 190)
    sg.setup_outgoing(old, KEY, 7, sg.timestamp_now() - 2 * sg.ONE_MINUTE)
    c.write(old.command_long_encode(1, 1, ml.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                    1, 0, 0, 0, 0, 0, 0).pack(old))
    deadline = time.monotonic() + 10.0               # until the bridge thread has read it
    while h.bridge.stats["stale_refused"] == 0 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert h.commands == [Arm(force=False)] and h.bridge.stats["stale_refused"] == 1


def test_radio_status_accepted_unsigned():
    h = MavlinkBridge([], params=ParamStore(), home_lla=HOME, handler=lambda c: ACCEPTED,
                      signing_key=KEY)
    v = h.verifier
    radio = packer(ord("3"), ord("D"))
    buf = radio.radio_status_encode(200, 190, 50, 40, 30, 0, 0).pack(radio)
    assert v.check(ml.MAVLINK_MSG_ID_RADIO_STATUS, buf).accepted
    hb = radio.heartbeat_encode(ml.MAV_TYPE_GCS, 8, 0, 0, 0).pack(radio)
    assert v.check(ml.MAVLINK_MSG_ID_HEARTBEAT, hb).reason == sg.UNSIGNED


def test_forged_frame_does_not_advance_the_stream():
    """A badly signed frame with a huge timestamp must not lock out the real sender."""
    v = sg.Verifier(KEY)
    good, bad = packer(255, 190), packer(255, 190)
    now = sg.timestamp_now()
    sg.setup_outgoing(good, KEY, 3, now)
    sg.setup_outgoing(bad, WRONG, 3, now + 10 * sg.ONE_MINUTE)
    fb = bad.heartbeat_encode(6, 8, 0, 0, 0).pack(bad)
    assert v.check(0, fb).reason == sg.BAD_SIGNATURE
    assert v.check(0, good.heartbeat_encode(6, 8, 0, 0, 0).pack(good)).accepted


def test_key_file_hex_passphrase_and_permissions(tmp_path, caplog):
    hexfile = tmp_path / "key.hex"
    hexfile.write_text(KEY.hex() + "\n")
    os.chmod(hexfile, 0o600)
    with caplog.at_level(logging.WARNING):
        assert sg.load_key_file(str(hexfile)) == KEY
    assert "readable" not in caplog.text
    phrase = tmp_path / "key.txt"
    phrase.write_text("correct horse battery staple\n")
    os.chmod(phrase, 0o644)
    with caplog.at_level(logging.WARNING):
        assert sg.load_key_file(str(phrase)) == KEY     # MAVProxy: sha256(passphrase)
    assert "group/others" in caplog.text
    empty = tmp_path / "empty"
    empty.write_text("  \n")
    with pytest.raises(sg.KeyFileError):
        sg.load_key_file(str(empty))
