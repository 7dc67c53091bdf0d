"""Mission protocol: pure conversion/validation tests, and real sockets on 127.0.0.1 with pymavlink.

The socket harness drives the bridge from a thread (simulation time +10 ms every ~2 ms
of wall time) with short protocol timeouts (``mission_timeout_s``) so a timed-out
upload takes well under a second.
"""
from __future__ import annotations

import math
import struct
import time
from dataclasses import fields

import pymap3d
import pytest

from mavlink_bridge.dialect import mavlink as ml, mavutil, packer  # MAVLINK20 before connections
from fc.commands import (ACCEPTED, ClearMission, FlightMode, LoadMission, SetCurrentItem, StartMission)
from fc.mission_items import Mission, MissionCmd
from fc.status import FlightStatus, LandedState, SystemStatus
from mavlink_bridge import inbound
from mavlink_bridge.missions import ItemError, MissionServer, RawItem, convert_item
from mavlink_bridge.streams import STREAM_GROUPS, StreamScheduler
from mavlink_bridge.telemetry import ENCODERS, TelemetryContext
from pymavlink import mavwp
from vehicle.types import ControlOutput, MixerLimits, SensorSample

from bridge_harness import HOME, BridgeHarness
DT_S = 0.01
TIMEOUT_S = 0.5   # wall s; well above a thread hand-over delay on a loaded machine
RETRIES = 3
HAS_MISSION_FIELDS = "mission_current" in {f.name for f in fields(FlightStatus)}


def make_status(t: float = 0.0, home_ned=(0.0, 0.0, 0.0), mode=FlightMode.STABILIZE,
                mission_current: int = 0, mission_count: int = 0) -> FlightStatus:
    sample = SensorSample(time_s=t, pos_ned_m=(1.0, 2.0, -3.0), vel_ned_m_s=(0.0, 0.0, 0.0),
                          euler_rad=(0.0, 0.0, 0.5), gyro_b_rad_s=(0.0, 0.0, 0.0))
    extra = dict(mission_current=mission_current, mission_count=mission_count) if HAS_MISSION_FIELDS else {}
    return FlightStatus(time_s=t, armed=False, mode=mode, landed=LandedState.ON_GROUND,
                        system_status=SystemStatus.STANDBY, sample=sample, home_ned_m=home_ned,
                        control=ControlOutput(t, 0.0, (0.0, 0.0, 0.0)),
                        motor_omega_rad_s=(0.0, 0.0, 0.0, 0.0), limits=MixerLimits(),
                        prearm_ok=True, prearm_reason="", plant_link_ok=True, **extra)


def e7(deg: float) -> int:
    return int(round(deg * 1e7))


# A mission as (frame, command, p1, p2, p3, p4, x, y, z) for MISSION_ITEM_INT; item 0 = home.
REL = ml.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
MIS = ml.MAV_FRAME_MISSION
MISSION_INT = [
    (ml.MAV_FRAME_GLOBAL_INT, 16, 0, 0, 0, 0, e7(HOME[0]), e7(HOME[1]), HOME[2]),
    (REL, 22, 0, 0, 0, math.nan, 0, 0, 10.0),
    (REL, 16, 2.0, 0, 0, math.nan, e7(47.3980), e7(8.5460), 20.0),
    (MIS, 178, 1, 3.0, -1, 0, 0, 0, 0.0),
    (ml.MAV_FRAME_GLOBAL_INT, 19, 5.0, 0, 0, 0, e7(47.3982), e7(8.5458), HOME[2] + 15.0),
    (MIS, 112, 1.5, 0, 0, 0, 0, 0, 0.0),
    (MIS, 115, 90.0, 30.0, 1, 0, 0, 0, 0.0),
    (ml.MAV_FRAME_LOCAL_NED, 16, 0, 0, 0, 0, 50_000, -20_000, -12.0),     # 5 m N, -2 m E
    (MIS, 177, 2, 1, 0, 0, 0, 0, 0.0),
    (REL, 17, 0, 0, 0, 0, 0, 0, 8.0),
    (REL, 20, 0, 0, 0, 0, 0, 0, 0.0),
    (REL, 21, 0, 0, 0, 0, 0, 0, 0.0),
]


def raw(seq, frame, cmd, p1=0.0, p2=0.0, p3=0.0, p4=0.0, x=0, y=0, z=0.0, is_int=True) -> RawItem:
    return RawItem(seq, frame, cmd, 0, 1, p1, p2, p3, p4, x, y, z, is_int)


# ------------------------------------------------------------------ pure
def test_convert_global_relative_and_amsl():
    st = make_status(home_ned=(3.0, 4.0, -5.0))      # home moved 5 m up from the origin
    it = convert_item(raw(1, REL, 16, 2.0, x=e7(47.398), y=e7(8.546), z=20.0), 5, st, HOME)
    n, e, _ = pymap3d.geodetic2ned(47.398, 8.546, HOME[2], *HOME)
    assert it.command == MissionCmd.NAV_WAYPOINT and it.seq == 1 and not it.keep_xy
    assert it.pos_ned_m == pytest.approx((n, e, -25.0), abs=0.02)   # 20 m above the *current* home
    assert it.params[0] == 2.0
    it = convert_item(raw(1, ml.MAV_FRAME_GLOBAL_INT, 16, x=e7(47.398), y=e7(8.546), z=HOME[2] + 30),
                      5, st, HOME)
    assert it.pos_ned_m[2] == pytest.approx(-30.0, abs=0.05)         # AMSL: absolute
    legacy = convert_item(raw(1, ml.MAV_FRAME_GLOBAL_RELATIVE_ALT, 16, x=47.398, y=8.546, z=20.0,
                              is_int=False), 5, st, HOME)
    assert legacy.pos_ned_m == pytest.approx(it.pos_ned_m[:2] + (-25.0,), abs=0.2)


def test_convert_local_and_keep_xy():
    st = make_status()
    it = convert_item(raw(1, ml.MAV_FRAME_LOCAL_NED, 16, x=50_000, y=-20_000, z=-12.0), 3, st, HOME)
    assert it.pos_ned_m == pytest.approx((5.0, -2.0, -12.0))
    it = convert_item(raw(1, ml.MAV_FRAME_LOCAL_NED, 16, x=5.0, y=-2.0, z=-12.0, is_int=False), 3, st, HOME)
    assert it.pos_ned_m == pytest.approx((5.0, -2.0, -12.0))
    for cmd in (21, 17, 19, 22, 16):
        it = convert_item(raw(1, REL, cmd, z=10.0), 3, st, HOME)
        assert it.keep_xy and it.pos_ned_m == pytest.approx((0.0, 0.0, -10.0)), cmd
    # NAV_TAKEOFF always climbs where it is (ArduCopter ignores its lat/lon)
    it = convert_item(raw(1, REL, 22, x=e7(47.4), y=e7(8.55), z=10.0), 3, st, HOME)
    assert it.keep_xy and it.pos_ned_m == (0.0, 0.0, -10.0)
    it = convert_item(raw(1, MIS, 112, 3.0), 3, st, HOME)
    assert it.pos_ned_m is None and it.command == MissionCmd.CONDITION_DELAY


@pytest.mark.parametrize("item,result", [
    (raw(1, REL, 31000), ml.MAV_MISSION_UNSUPPORTED),
    (raw(1, REL, 183, 1, 1500), ml.MAV_MISSION_UNSUPPORTED),                 # DO_SET_SERVO
    (raw(1, ml.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, 16, z=10.0), ml.MAV_MISSION_UNSUPPORTED_FRAME),
    (raw(1, MIS, 16, x=e7(47.4), y=e7(8.5), z=10.0), ml.MAV_MISSION_UNSUPPORTED_FRAME),
    (raw(1, MIS, 177, 7, 1), ml.MAV_MISSION_INVALID_PARAM1),                 # beyond the mission
    (raw(1, MIS, 177, 0, 1), ml.MAV_MISSION_INVALID_PARAM1),                 # home is not a target
    (raw(1, MIS, 177, 2.5, 1), ml.MAV_MISSION_INVALID_PARAM1),
    (raw(1, MIS, 177, 2, -3), ml.MAV_MISSION_INVALID_PARAM2),
    (raw(1, REL, 16, -1.0, x=e7(47.4), y=e7(8.5), z=10.0), ml.MAV_MISSION_INVALID_PARAM1),
    (raw(1, REL, 19, math.nan, z=10.0), ml.MAV_MISSION_INVALID_PARAM1),
    (raw(1, MIS, 112, -2.0), ml.MAV_MISSION_INVALID_PARAM1),
    (raw(1, MIS, 115, 400.0), ml.MAV_MISSION_INVALID_PARAM1),
    (raw(1, MIS, 178, 7, 3.0), ml.MAV_MISSION_INVALID_PARAM1),
    (raw(1, MIS, 178, 1, 0.0), ml.MAV_MISSION_INVALID_PARAM2),
    (raw(1, REL, 16, x=e7(91.0), y=e7(8.5), z=10.0), ml.MAV_MISSION_INVALID_PARAM5_X),
    (raw(1, ml.MAV_FRAME_GLOBAL, 16, x=95.0, y=8.5, z=10.0, is_int=False), ml.MAV_MISSION_INVALID_PARAM5_X),
    (raw(1, REL, 16, x=e7(47.0), y=e7(181.0), z=10.0), ml.MAV_MISSION_INVALID_PARAM6_Y),
    (raw(1, REL, 16, x=e7(48.5), y=e7(8.5), z=10.0), ml.MAV_MISSION_INVALID_PARAM5_X),   # > 100 km
    (raw(1, REL, 16, x=e7(47.4), y=e7(8.5), z=math.nan), ml.MAV_MISSION_INVALID_PARAM7),
    (raw(1, REL, 22, z=0.0), ml.MAV_MISSION_INVALID_PARAM7),
    (raw(1, REL, 21, p4=math.inf), ml.MAV_MISSION_INVALID_PARAM4),
])
def test_convert_refusals(item, result):
    out = convert_item(item, 4, make_status(), HOME)
    assert isinstance(out, ItemError) and out.result == result, out


def test_mission_current_encoder_stream_and_inbound():
    mav = packer()
    st = make_status(mode=FlightMode.AUTO, mission_current=3, mission_count=7)
    m = ENCODERS[ml.MAVLINK_MSG_ID_MISSION_CURRENT](mav, st, TelemetryContext(HOME, mission_count=2))
    if HAS_MISSION_FIELDS:
        assert (m.seq, m.total) == (3, 7)
    assert m.mission_state == ml.MISSION_STATE_ACTIVE and m.mission_mode == 1
    m = ENCODERS[ml.MAVLINK_MSG_ID_MISSION_CURRENT](mav, make_status(), TelemetryContext(HOME))
    assert m.mission_state == ml.MISSION_STATE_NO_MISSION and m.mission_mode == 0
    assert ml.MAVLINK_MSG_ID_MISSION_CURRENT in STREAM_GROUPS[ml.MAV_DATA_STREAM_EXTENDED_STATUS]
    assert StreamScheduler().interval_us(ml.MAVLINK_MSG_ID_MISSION_CURRENT) == 1_000_000
    args = inbound.CommandArgs(ml.MAV_CMD_MISSION_START, 2, 5, 0, 0, 0, 0, 0)
    assert inbound.decode_command(args, st, HOME) == StartMission(2, 5)
    args = inbound.CommandArgs(ml.MAV_CMD_MISSION_START, math.nan, 0, 0, 0, 0, 0, 0)
    assert isinstance(inbound.decode_command(args, st, HOME), inbound.Refused)
    args = inbound.CommandArgs(ml.MAV_CMD_DO_SET_MISSION_CURRENT, 4, 0, 0, 0, 0, 0, 0)
    assert inbound.decode_command(args, st, HOME) == inbound.SetMissionCurrent(4)


class _Msg:
    """Just enough of a pymavlink message for MissionServer."""

    def __init__(self, mtype, src=(255, 190), **kw):
        self._t, self._src = mtype, src
        self.mission_type = 0
        self.__dict__.update(kw)

    def get_type(self):
        return self._t

    def get_srcSystem(self):
        return self._src[0]

    def get_srcComponent(self):
        return self._src[1]


def test_server_timeouts_on_an_injected_clock():
    now = [100.0]
    sent, calls = [], []
    srv = MissionServer(packer(), send=lambda link, m: sent.append(m), send_all=sent.append,
                        call=lambda c: calls.append(c) or ACCEPTED, warn=lambda t: None,
                        home_lla=HOME, timeout_s=1.5, retries=2, clock=lambda: now[0])
    st = make_status()
    srv.handle(None, _Msg("MISSION_COUNT", count=2), st)
    assert [(m.get_type(), m.seq) for m in sent] == [("MISSION_REQUEST_INT", 0)]
    now[0] += 1.4
    srv.update()
    assert len(sent) == 1                      # not yet
    for _ in range(2):
        now[0] += 1.6
        srv.update()
    assert [m.seq for m in sent] == [0, 0, 0]  # two re-requests
    now[0] += 1.6
    srv.update()
    assert sent[-1].get_type() == "MISSION_ACK"
    assert sent[-1].type == ml.MAV_MISSION_OPERATION_CANCELLED and not srv.uploading
    assert calls == [] and srv.stats["mission_timeouts"] == 1


# ------------------------------------------------------------------ sockets
from netports import free_udp_port  # noqa: E402


class Harness(BridgeHarness):
    """Bridge with short mission timeouts; the status carries mission_current/count."""

    def __init__(self, port: int) -> None:
        self.mission_current = 0
        self.mission_count = 0
        super().__init__([f"udpout:127.0.0.1:{port}"],
                         lambda t: make_status(t, mission_current=self.mission_current,
                                               mission_count=self.mission_count),
                         DT_S, mission_timeout_s=TIMEOUT_S, mission_retries=RETRIES)

    def loads(self) -> list[Mission]:
        return [c.mission for c in self.commands if isinstance(c, LoadMission)]


@pytest.fixture
def link():
    port = free_udp_port()
    client = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
    h = Harness(port)
    try:
        assert client.wait_heartbeat(timeout=5) is not None
        yield h, client
    finally:
        h.close()
        client.close()


REQ = ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"]


def send_int(client, seq, item, mission_type=0):
    frame, cmd, p1, p2, p3, p4, x, y, z = item
    client.mav.mission_item_int_send(1, 1, seq, frame, cmd, 0, 1, p1, p2, p3, p4, x, y, z, mission_type)


def upload(client, items, answer=None, stop_after=None, timeout=3.0):
    """MISSION_COUNT, then answer each request; returns (MISSION_ACK or None, requested seqs)."""
    answer = answer or (lambda seq: send_int(client, seq, items[seq]))
    client.mav.mission_count_send(1, 1, len(items), 0)
    requested = []
    while True:
        m = client.recv_match(type=REQ, blocking=True, timeout=timeout)
        if m is None or m.get_type() == "MISSION_ACK":
            return m, requested
        requested.append(m.seq)
        if stop_after is None or m.seq < stop_after:   # a client that goes silent
            answer(m.seq)


def download(client, use_int=True, mission_type=0):
    client.mav.mission_request_list_send(1, 1, mission_type)
    cnt = client.recv_match(type="MISSION_COUNT", blocking=True, timeout=3)
    assert cnt is not None and cnt.mission_type == mission_type
    out = []
    for seq in range(cnt.count):
        if use_int:
            client.mav.mission_request_int_send(1, 1, seq, mission_type)
        else:
            client.mav.mission_request_send(1, 1, seq, mission_type)
        m = client.recv_match(type="MISSION_ITEM_INT" if use_int else "MISSION_ITEM",
                              blocking=True, timeout=3)
        assert m is not None and m.seq == seq
        out.append(m)
    client.mav.mission_ack_send(1, 1, ml.MAV_MISSION_ACCEPTED, mission_type)
    return out


def f32(v: float) -> float:
    return struct.unpack("<f", struct.pack("<f", v))[0]


def as_tuple(m):
    return (m.frame, m.command, m.param1, m.param2, m.param3, m.param4, m.x, m.y, m.z)


def same(a, b):
    return all((x == y) or (isinstance(x, float) and math.isnan(x) and math.isnan(y))
               for x, y in zip(a, b, strict=True))


def test_upload_int_download_equal_home_first(link):
    h, client = link
    ack, requested = upload(client, MISSION_INT)
    assert ack is not None and ack.type == ml.MAV_MISSION_ACCEPTED and ack.mission_type == 0
    assert requested == list(range(len(MISSION_INT)))
    (mission,) = h.loads()
    assert [i.seq for i in mission.items] == list(range(1, len(MISSION_INT)))
    assert [int(i.command) for i in mission.items] == [it[1] for it in MISSION_INT[1:]]
    assert mission.by_seq(7).pos_ned_m == pytest.approx((5.0, -2.0, -12.0))
    assert mission.by_seq(1).keep_xy and mission.by_seq(11).keep_xy
    got = download(client)
    assert len(got) == len(MISSION_INT)
    home = got[0]
    assert (home.seq, home.command, home.frame) == (0, 16, ml.MAV_FRAME_GLOBAL_INT)
    assert abs(home.x - e7(HOME[0])) <= 1 and abs(home.y - e7(HOME[1])) <= 1
    assert home.z == pytest.approx(HOME[2], abs=0.01)
    for m, item in zip(got[1:], MISSION_INT[1:]):
        assert same(as_tuple(m), item), (as_tuple(m), item)
    time.sleep(0.1)
    assert h.bridge.stats["missions_accepted"] == 1


def test_upload_legacy_mavwp_and_legacy_download(link):
    h, client = link
    loader = mavwp.MAVWPLoader(target_system=1, target_component=1)
    loader.add_latlonalt(HOME[0], HOME[1], 0.0)                       # item 0: home
    loader.add(ml.MAVLink_mission_item_message(1, 1, 0, ml.MAV_FRAME_GLOBAL_RELATIVE_ALT, 22, 0, 1,
                                               0, 0, 0, 0, 0, 0, 15.0))
    loader.add_latlonalt(47.3981, 8.5462, 25.0)
    loader.add_latlonalt(47.3983, 8.5459, 30.0)
    loader.add(ml.MAVLink_mission_item_message(1, 1, 0, ml.MAV_FRAME_GLOBAL_RELATIVE_ALT, 20, 0, 1,
                                               0, 0, 0, 0, 0, 0, 0))
    ack, requested = upload(client, [None] * loader.count(),
                            answer=lambda seq: client.mav.send(loader.wp(seq)))
    assert ack.type == ml.MAV_MISSION_ACCEPTED and requested == list(range(loader.count()))
    (mission,) = h.loads()
    assert len(mission) == 4 and mission.by_seq(1).command == MissionCmd.NAV_TAKEOFF
    n, e, _ = pymap3d.geodetic2ned(47.3981, 8.5462, HOME[2], *HOME)
    assert mission.by_seq(2).pos_ned_m == pytest.approx((n, e, -25.0), abs=0.5)
    got = download(client, use_int=False)
    assert got[0].frame == ml.MAV_FRAME_GLOBAL and got[0].x == pytest.approx(HOME[0], abs=1e-5)
    for seq in range(1, loader.count()):             # equal as float32 (the wire type)
        assert as_tuple(got[seq]) == tuple(f32(v) for v in as_tuple(loader.wp(seq)))


def test_refusals_keep_previous_mission(link):
    h, client = link
    good = MISSION_INT[:4]
    assert upload(client, good)[0].type == ml.MAV_MISSION_ACCEPTED
    cases = [
        ((REL, 31000, 0, 0, 0, 0, 0, 0, 0.0), ml.MAV_MISSION_UNSUPPORTED),
        ((ml.MAV_FRAME_BODY_FRD, 16, 0, 0, 0, 0, 0, 0, 5.0), ml.MAV_MISSION_UNSUPPORTED_FRAME),
        ((MIS, 177, 9, 1, 0, 0, 0, 0, 0.0), ml.MAV_MISSION_INVALID_PARAM1),
    ]
    for bad, result in cases:
        ack, requested = upload(client, good[:2] + [bad] + good[2:])
        assert ack.type == result and requested == [0, 1, 2], (bad, ack)
    assert len(h.loads()) == 1                     # the handler never saw the bad missions
    h.deny.add(LoadMission)
    ack, _ = upload(client, MISSION_INT)
    assert ack.type == ml.MAV_MISSION_DENIED and len(h.loads()) == 2
    got = download(client)                         # still the first mission
    assert len(got) == len(good)
    for m, item in zip(got[1:], good[1:]):
        assert same(as_tuple(m), item)


def test_interrupted_upload_times_out_then_new_upload_works(link):
    h, client = link
    assert upload(client, MISSION_INT[:3])[0].type == ml.MAV_MISSION_ACCEPTED
    t0 = time.monotonic()
    ack, requested = upload(client, MISSION_INT, stop_after=2, timeout=8.0)
    elapsed = time.monotonic() - t0
    assert ack is not None and ack.type == ml.MAV_MISSION_OPERATION_CANCELLED
    assert requested[:2] == [0, 1] and requested[2:] == [2] * (RETRIES + 1)   # re-requests first
    assert elapsed >= TIMEOUT_S * RETRIES
    assert len(h.loads()) == 1 and h.bridge.stats["mission_timeouts"] == 1
    assert len(download(client)) == 3               # previous mission intact
    ack, _ = upload(client, MISSION_INT)
    assert ack.type == ml.MAV_MISSION_ACCEPTED and len(h.loads()[-1]) == len(MISSION_INT) - 1


def test_new_count_restarts_and_out_of_order_is_rerequested(link):
    h, client = link
    client.mav.mission_count_send(1, 1, 5, 0)
    m = client.recv_match(type="MISSION_REQUEST_INT", blocking=True, timeout=3)
    assert m.seq == 0
    send_int(client, 0, MISSION_INT[0])
    assert client.recv_match(type="MISSION_REQUEST_INT", blocking=True, timeout=3).seq == 1
    send_int(client, 3, MISSION_INT[3])            # out of order: dropped, 1 asked again
    m = client.recv_match(type=REQ, blocking=True, timeout=3)
    assert m.get_type() == "MISSION_REQUEST_INT" and m.seq == 1
    ack, requested = upload(client, MISSION_INT[:3])   # a new MISSION_COUNT restarts at 0
    assert requested[0] == 0 and ack.type == ml.MAV_MISSION_ACCEPTED
    assert len(h.loads()) == 1 and len(h.loads()[0]) == 2
    assert h.bridge.stats["mission_restarts"] == 1 and h.bridge.stats["mission_out_of_sequence"] >= 1


def test_fence_and_rally_unsupported(link):
    h, client = link
    for mt in (ml.MAV_MISSION_TYPE_FENCE, ml.MAV_MISSION_TYPE_RALLY):
        client.mav.mission_count_send(1, 1, 3, mt)
        ack = client.recv_match(type="MISSION_ACK", blocking=True, timeout=3)
        assert ack.type == ml.MAV_MISSION_UNSUPPORTED and ack.mission_type == mt
        assert download(client, mission_type=mt) == []          # MISSION_COUNT 0 of that type
        client.mav.mission_clear_all_send(1, 1, mt)
        ack = client.recv_match(type="MISSION_ACK", blocking=True, timeout=3)
        assert ack.type == ml.MAV_MISSION_ACCEPTED and ack.mission_type == mt
    assert h.commands == []


def test_clear_all_and_count_zero(link):
    h, client = link
    assert upload(client, MISSION_INT[:3])[0].type == ml.MAV_MISSION_ACCEPTED
    client.mav.mission_clear_all_send(1, 1, 0)
    ack = client.recv_match(type="MISSION_ACK", blocking=True, timeout=3)
    assert ack.type == ml.MAV_MISSION_ACCEPTED and ClearMission() in h.commands
    assert len(download(client)) == 1                # home only
    assert upload(client, MISSION_INT[:3])[0].type == ml.MAV_MISSION_ACCEPTED
    h.deny.add(ClearMission)
    client.mav.mission_clear_all_send(1, 1, ml.MAV_MISSION_TYPE_ALL)
    ack = client.recv_match(type="MISSION_ACK", blocking=True, timeout=3)
    assert ack.type == ml.MAV_MISSION_DENIED and ack.mission_type == ml.MAV_MISSION_TYPE_ALL
    assert len(download(client)) == 3
    h.deny.clear()
    ack, requested = upload(client, [])
    assert ack.type == ml.MAV_MISSION_ACCEPTED and requested == []
    assert len(download(client)) == 1


def test_set_current_start_reached_and_mission_current(link):
    h, client = link
    assert upload(client, MISSION_INT)[0].type == ml.MAV_MISSION_ACCEPTED
    client.mav.mission_set_current_send(1, 1, 4)
    m = client.recv_match(type="MISSION_CURRENT", blocking=True, timeout=3, condition="MISSION_CURRENT.seq==4")
    assert m is not None and m.total == len(MISSION_INT) - 1 and SetCurrentItem(4) in h.commands
    client.mav.mission_set_current_send(1, 1, 99)
    txt = client.recv_match(type="STATUSTEXT", blocking=True, timeout=3)
    assert txt is not None and "99" in txt.text and SetCurrentItem(99) not in h.commands
    client.mav.command_long_send(1, 1, ml.MAV_CMD_DO_SET_MISSION_CURRENT, 0, 3, 0, 0, 0, 0, 0, 0)
    ack = client.recv_match(type="COMMAND_ACK", blocking=True, timeout=3)
    assert ack.command == ml.MAV_CMD_DO_SET_MISSION_CURRENT and ack.result == ml.MAV_RESULT_ACCEPTED
    assert SetCurrentItem(3) in h.commands
    client.mav.command_long_send(1, 1, ml.MAV_CMD_DO_SET_MISSION_CURRENT, 0, 50, 0, 0, 0, 0, 0, 0)
    ack = client.recv_match(type="COMMAND_ACK", blocking=True, timeout=3)
    assert ack.result == ml.MAV_RESULT_DENIED
    h.deny.add(StartMission)
    client.mav.command_long_send(1, 1, ml.MAV_CMD_MISSION_START, 0, 0, 0, 0, 0, 0, 0, 0)
    ack = client.recv_match(type="COMMAND_ACK", blocking=True, timeout=3)
    assert ack.command == ml.MAV_CMD_MISSION_START and ack.result == ml.MAV_RESULT_DENIED
    assert StartMission(0, 0) in h.commands
    h.call(h.bridge.send_mission_item_reached, 2)
    r = client.recv_match(type="MISSION_ITEM_REACHED", blocking=True, timeout=3)
    assert r is not None and r.seq == 2
    with h._lock:
        h.mission_current, h.mission_count = 5, 11
    m = client.recv_match(type="MISSION_CURRENT", blocking=True, timeout=3, condition="MISSION_CURRENT.seq==5")
    assert m is not None
    if HAS_MISSION_FIELDS:
        assert m.total == 11


def test_other_target_ignored(link):
    h, client = link
    client.mav.mission_count_send(42, 1, 3, 0)
    client.mav.mission_clear_all_send(1, 77, 0)
    assert client.recv_match(type=REQ, blocking=True, timeout=0.7) is None
    assert h.commands == [] and h.bridge.stats["ignored_other_target"] >= 2
