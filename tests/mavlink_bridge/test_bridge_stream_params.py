"""Stream rates as ArduCopter's SRn_* parameters, per link, over real sockets on 127.0.0.1."""
from __future__ import annotations

import time

import pytest

from mavlink_bridge.dialect import mavlink as ml, mavutil  # MAVLINK20 before any connection
from fc.params import ParamStore
from mavlink_bridge.streams import STREAM_GROUPS, StreamScheduler, link_rates

from bridge_harness import BridgeHarness
from netports import free_udp_ports
from test_bridge_sockets import fixed_status

ARDUCOPTER_ZERO = {f"SR0_{g}": 0 for g in ("RAW_SENS", "EXT_STAT", "RC_CHAN", "RAW_CTRL",
                                          "POSITION", "EXTRA1", "EXTRA2", "EXTRA3")}


def types_seen(client, wall_s: float) -> dict[str, int]:
    seen: dict[str, int] = {}
    deadline = time.time() + wall_s
    while time.time() < deadline:
        m = client.recv_match(blocking=True, timeout=0.2)
        if m is not None:
            seen[m.get_type()] = seen.get(m.get_type(), 0) + 1
    return seen


@pytest.fixture
def two_links():
    """A bridge with two links: SR0 at ArduCopter's all-zero defaults, SR1 at fc-sim's."""
    ports = free_udp_ports(2)
    clients = [mavutil.mavlink_connection(f"udpin:127.0.0.1:{p}", source_system=255)
               for p in ports]
    h = BridgeHarness([f"udpout:127.0.0.1:{p}" for p in ports], fixed_status, 0.01,
                      params=ParamStore(overrides=ARDUCOPTER_ZERO))
    try:
        for c in clients:
            assert c.wait_heartbeat(timeout=5) is not None
        yield h, clients
    finally:
        h.close()
        for c in clients:
            c.close()


def test_each_link_streams_at_its_own_srn_rates(two_links):
    h, (zero, friendly) = two_links
    seen = types_seen(zero, 1.0)
    # a factory ArduCopter: only HEARTBEAT streams (and HOME_POSITION once, when home is set)
    assert set(seen) - {"HOME_POSITION"} == {"HEARTBEAT"} and seen.get("HOME_POSITION", 0) <= 1, seen
    seen = types_seen(friendly, 1.0)
    assert {"ATTITUDE", "GLOBAL_POSITION_INT", "SYS_STATUS", "VFR_HUD"} <= set(seen), seen


def test_request_data_stream_sets_the_link_rate_in_ram_and_param_set_applies_at_once(two_links):
    h, (zero, _) = two_links
    zero.mav.request_data_stream_send(1, 1, ml.MAV_DATA_STREAM_POSITION, 4, 1)
    seen = types_seen(zero, 1.0)
    assert {"GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"} <= set(seen) and "ATTITUDE" not in seen
    assert h.params.get("SR0_POSITION") == 4.0 and h.params.get("SR1_POSITION") == 10.0
    zero.param_set_send("SR0_EXTRA1", 2.0)            # the attitude group, now, on link 0
    m = zero.recv_match(type="PARAM_VALUE", blocking=True, timeout=3)
    assert m.param_id == "SR0_EXTRA1" and m.param_value == 2.0
    assert "ATTITUDE" in types_seen(zero, 1.2)
    zero.mav.request_data_stream_send(1, 1, ml.MAV_DATA_STREAM_ALL, 0, 0)   # stop everything
    types_seen(zero, 0.3)
    assert set(types_seen(zero, 1.0)) == {"HEARTBEAT"}


def test_scheduler_group_rates_and_the_default_interval():
    s = StreamScheduler(link_rates(ParamStore(), 0))
    assert s.interval_us(ml.MAVLINK_MSG_ID_ATTITUDE) == 100_000          # SR0_EXTRA1 10 Hz
    s.set_interval_us(ml.MAVLINK_MSG_ID_ATTITUDE, 50_000)
    s.set_group_rate(ml.MAV_DATA_STREAM_EXTRA1, 2.0)    # a group rate overrides it (ArduCopter)
    assert s.interval_us(ml.MAVLINK_MSG_ID_ATTITUDE) == 500_000
    s.set_interval_us(ml.MAVLINK_MSG_ID_ATTITUDE, 0)    # 0: back to the group's rate now
    assert s.interval_us(ml.MAVLINK_MSG_ID_ATTITUDE) == 500_000
    zero = StreamScheduler(link_rates(ParamStore(overrides=ARDUCOPTER_ZERO), 0))
    assert [m for m in STREAM_GROUPS[ml.MAV_DATA_STREAM_ALL] if zero.interval_us(m) != -1] == []
    assert zero.interval_us(ml.MAVLINK_MSG_ID_HEARTBEAT) == 1_000_000
