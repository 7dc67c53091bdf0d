"""Mission protocol: pure conversion/validation tests, and real sockets on 127.0.0.1 with pymavlink.

The socket harness drives the bridge from a thread (simulation time +10 ms every ~2 ms
of wall time) with short protocol timeouts (``mission_timeout_s``) so a timed-out
upload takes well under a second. The expected normalisation is what ArduCopter 4.7.0-dev's
SITL returned for the same uploads (docs/mavlink.md, "Missions").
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
from fc.flight.mission_items import Mission, MissionCmd
from fc.status import FlightStatus, LandedState, SystemStatus
from mavlink_bridge import inbound
from mavlink_bridge.mission_codec import ItemError, StoredItem, float_location_e7, store_item
from mavlink_bridge.mission_decode import decode_item
from mavlink_bridge.missions import MissionServer
from mavlink_bridge.streams import STREAM_GROUPS, StreamScheduler
from mavlink_bridge.telemetry import ENCODERS, TelemetryContext
from pymavlink import mavwp
from vehicle.types import ControlOutput, MixerLimits, SensorSample

from bridge_harness import HOME, BridgeHarness
DT_S = 0.01
RETRY_S = 0.25    # wall s between re-requests (ArduCopter: 1 s)
TIMEOUT_S = 1.0   # wall s without an accepted item before the upload ends (ArduCopter: 8 s)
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
    (ml.MAV_FRAME_GLOBAL, 16, 0, 0, 0, 0, e7(47.3979), e7(8.5457), HOME[2] + 12.0),
    (MIS, 177, 2, 1, 0, 0, 0, 0, 0.0),
    (REL, 17, 0, 0, 0, 0, 0, 0, 8.0),
    (REL, 20, 0, 0, 0, 0, 0, 0, 0.0),
    (REL, 21, 0, 0, 0, 0, 0, 0, 0.0),
]
# ... and what ArduCopter gives back for it: frames 0/3, only the stored params, no NaN,
# z via float32 centimetres, RTL in frame 0 with no position
EXPECTED_DOWNLOAD = [
    (3, 22, 0, 0, 0, 0, 0, 0, 10.0),
    (3, 16, 2.0, 0, 0, 0, e7(47.3980), e7(8.5460), 20.0),
    (0, 178, 1, 3.0, -1, 0, 0, 0, 0.0),
    (0, 19, 5.0, 0, 1, 0, e7(47.3982), e7(8.5458), 503.0),
    (0, 112, 1.5, 0, 0, 0, 0, 0, 0.0),
    (0, 115, 90.0, 30.0, 1, 0, 0, 0, 0.0),
    (0, 16, 0, 0, 0, 0, e7(47.3979), e7(8.5457), 500.0),
    (0, 177, 2, 1, 0, 0, 0, 0, 0.0),
    (3, 17, 0, 0, 0, 0, 0, 0, 8.0),
    (0, 20, 0, 0, 0, 0, 0, 0, 0.0),
    (3, 21, 0, 0, 0, 1, 0, 0, 0.0),
]


class _Msg:
    """Just enough of a pymavlink message for MissionServer and decode_item."""

    def __init__(self, mtype, src=(255, 190), **kw):
        self._t, self._src = mtype, src
        self.mission_type = 0
        self.current = 0
        self.__dict__.update(kw)

    def get_type(self):
        return self._t

    def get_srcSystem(self):
        return self._src[0]

    def get_srcComponent(self):
        return self._src[1]


def item(seq, frame, cmd, p1=0.0, p2=0.0, p3=0.0, p4=0.0, x=0, y=0, z=0.0, is_int=True):
    return _Msg("MISSION_ITEM_INT" if is_int else "MISSION_ITEM", seq=seq, frame=frame,
                command=cmd, param1=p1, param2=p2, param3=p3, param4=p4, x=x, y=y, z=z)


def convert(msg, count=5, st=None):
    got = decode_item(msg, count, st or make_status(), HOME)
    return got if isinstance(got, ItemError) else got[1]


# ------------------------------------------------------------------ pure
def test_float_items_lose_what_float32_loses():
    """ArduCopter converts a float MISSION_ITEM with int32(float32(deg) * 1e7f): the values
    its SITL stored for these latitudes and longitudes (notes of 2026-12-16)."""
    assert float_location_e7(-35.363261, 149.16523) == (-353632608, 1491652352)
    assert float_location_e7(-35.3630813, 149.16523)[0] == -353630816
    assert float_location_e7(91.0, 0.0).result == ml.MAV_MISSION_INVALID_PARAM5_X
    assert not float_location_e7(math.nan, 0.0).fatal          # re-asked, not the end
    assert float_location_e7(0.0, 190.0).result == ml.MAV_MISSION_INVALID_PARAM6_Y


@pytest.mark.parametrize("z, back", [(10.07, 10.069999694824219), (15.005, 15.0),
                                     (600.29, 600.2799682617188), (0.29, 0.28999999165534973),
                                     (-5.5, -5.5)])
def test_altitude_goes_through_float32_centimetres(z, back):
    st = store_item(1, REL, 16, (0.0, 0.0, 0.0, 0.0), e7(47.4), e7(8.5), z)
    assert st.z_m == back


@pytest.mark.parametrize("cmd, params, back", [
    (16, (2.7, 5.0, 1.0, math.nan), (2.0, 0.0, 0.0, 0.0)),      # hold s kept (uint16), rest not
    (17, (1.0, 2.0, -25.6, math.nan), (0.0, 0.0, -25.0, 0.0)),  # radius with its direction
    (19, (12.9, 3.0, 0.0, 2.0), (12.0, 0.0, 1.0, 1.0)),          # direction +-1, xtrack 0/1
    (19, (12.0, 3.0, -30.0, 0.0), (12.0, 0.0, -1.0, 0.0)),
    (21, (3.0, 1.0, 1.0, math.nan), (3.0, 0.0, 0.0, 1.0)),
    (21, (0.0, 0.0, 0.0, -2.0), (0.0, 0.0, 0.0, -1.0)),
    (22, (15.0, 1.0, 2.0, math.nan), (15.0, 0.0, 0.0, 0.0)),
    (112, (4.5, 1.0, 2.0, 3.0), (4.5, 0.0, 0.0, 0.0)),
    (115, (90.0, 30.0, 0.5, 2.7), (90.0, 30.0, 0.0, 2.0)),
    (177, (3.0, 2.9, 1.0, 1.0), (3.0, 2.0, 0.0, 0.0)),
    (178, (2.9, 7.5, 40.0, 9.0), (2.0, 7.5, 40.0, 0.0)),
])
def test_stored_parameters_as_arducopter_returns_them(cmd, params, back):
    st = store_item(1, REL, cmd, params, e7(47.4), e7(8.5), 10.0)
    assert st.params == back


def test_frames_and_positions_as_stored():
    rel = store_item(1, ml.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 16, (0.0,) * 4, 5, 6, 10.0)
    absolute = store_item(1, ml.MAV_FRAME_MISSION, 16, (0.0,) * 4, 5, 6, 10.0)
    rtl = store_item(1, ml.MAV_FRAME_LOCAL_NED, 20, (0.0,) * 4, 5, 6, 10.0)  # frame not checked
    terrain = store_item(1, ml.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, 16, (0.0,) * 4, 5, 6, 10.0)
    assert (rel.frame, absolute.frame, rtl.frame, terrain.frame) == (3, 0, 0, 10)
    assert (rtl.lat_e7, rtl.lon_e7, rtl.z_m) == (0, 0, 0.0)
    assert isinstance(store_item(1, ml.MAV_FRAME_LOCAL_NED, 16, (0.0,) * 4, 5, 6, 1.0), ItemError)


def test_convert_global_relative_and_amsl():
    st = make_status(home_ned=(3.0, 4.0, -5.0))      # home moved 5 m up from the origin
    it = convert(item(1, REL, 16, 2.0, x=e7(47.398), y=e7(8.546), z=20.0), 5, st)
    n, e, _ = pymap3d.geodetic2ned(47.398, 8.546, HOME[2], *HOME)
    assert it.command == MissionCmd.NAV_WAYPOINT and it.seq == 1 and not it.keep_xy
    assert it.pos_ned_m == pytest.approx((n, e, -25.0), abs=0.02)   # 20 m above the *current* home
    it = convert(item(1, ml.MAV_FRAME_GLOBAL_INT, 16, x=e7(47.398), y=e7(8.546), z=HOME[2] + 30), 5, st)
    assert it.pos_ned_m == pytest.approx((n, e, -30.0), abs=0.02)
    legacy = convert(item(1, ml.MAV_FRAME_GLOBAL_RELATIVE_ALT, 16, x=47.398, y=8.546, z=20.0,
                          is_int=False), 5, st)
    assert legacy.pos_ned_m == pytest.approx(it.pos_ned_m[:2] + (-25.0,), abs=0.2)


def test_convert_keep_xy():
    st = make_status()
    for cmd in (21, 17, 19, 22, 16):
        it = convert(item(1, REL, cmd, z=10.0), 3, st)
        assert it.keep_xy and it.pos_ned_m == pytest.approx((0.0, 0.0, -10.0)), cmd
    # NAV_TAKEOFF always climbs where it is (ArduCopter ignores its lat/lon)
    it = convert(item(1, REL, 22, x=e7(47.4), y=e7(8.55), z=10.0), 3, st)
    assert it.keep_xy and it.pos_ned_m == (0.0, 0.0, -10.0)
    it = convert(item(1, MIS, 112, 3.0), 3, st)
    assert it.pos_ned_m is None and it.command == MissionCmd.CONDITION_DELAY


@pytest.mark.parametrize("msg,result", [
    (item(1, REL, 31000), ml.MAV_MISSION_UNSUPPORTED),
    (item(1, REL, 1), ml.MAV_MISSION_INVALID),
    (item(1, REL, 82, 1, z=10.0), ml.MAV_MISSION_UNSUPPORTED),    # SPLINE_WAYPOINT: stored by AC, not flown here
    (item(1, ml.MAV_FRAME_LOCAL_NED, 16, z=10.0), ml.MAV_MISSION_UNSUPPORTED_FRAME),
    (item(1, ml.MAV_FRAME_BODY_FRD, 16, z=10.0), ml.MAV_MISSION_UNSUPPORTED_FRAME),
    (item(1, MIS, 177, 7, 1), ml.MAV_MISSION_ERROR),                          # beyond the mission
    (item(1, MIS, 177, 0, 1), ml.MAV_MISSION_ERROR),                          # home is not a target
    (item(1, MIS, 177, 2, -3), ml.MAV_MISSION_INVALID_PARAM2),
    (item(1, REL, 16, -1.0, x=e7(47.4), y=e7(8.5), z=10.0), ml.MAV_MISSION_INVALID_PARAM1),
    (item(1, REL, 16, 0.0, math.nan, x=e7(47.4), y=e7(8.5), z=10.0), ml.MAV_MISSION_INVALID_PARAM2),
    (item(1, REL, 16, 0.0, math.inf, x=e7(47.4), y=e7(8.5), z=10.0), ml.MAV_MISSION_INVALID_PARAM2),
    (item(1, REL, 19, 5.0, 0.0, 0.0, math.nan, z=10.0), ml.MAV_MISSION_INVALID_PARAM4),
    (item(1, REL, 20, math.nan), ml.MAV_MISSION_INVALID_PARAM1),
    (item(1, MIS, 112, -2.0), ml.MAV_MISSION_INVALID_PARAM1),
    (item(1, MIS, 115, 400.0), ml.MAV_MISSION_INVALID_PARAM1),
    (item(1, MIS, 178, 7, 3.0), ml.MAV_MISSION_INVALID_PARAM1),
    (item(1, MIS, 178, 1, 0.0), ml.MAV_MISSION_INVALID_PARAM2),
    (item(1, MIS, 178, 1, 3.0, math.nan), ml.MAV_MISSION_INVALID_PARAM3),
    (item(1, REL, 16, x=e7(91.0), y=e7(8.5), z=10.0), ml.MAV_MISSION_INVALID_PARAM5_X),
    (item(1, ml.MAV_FRAME_GLOBAL, 16, x=95.0, y=8.5, z=10.0, is_int=False), ml.MAV_MISSION_INVALID_PARAM5_X),
    (item(1, REL, 16, x=e7(47.0), y=e7(181.0), z=10.0), ml.MAV_MISSION_INVALID_PARAM6_Y),
    (item(1, REL, 16, x=e7(48.5), y=e7(8.5), z=10.0), ml.MAV_MISSION_INVALID_PARAM5_X),  # > 100 km
    (item(1, REL, 16, x=e7(47.4), y=e7(8.5), z=math.nan), ml.MAV_MISSION_INVALID_PARAM7),
    (item(1, REL, 16, x=e7(47.4), y=e7(8.5), z=83000.0), ml.MAV_MISSION_INVALID_PARAM7),
    (item(1, REL, 22, z=0.0), ml.MAV_MISSION_INVALID_PARAM7),
    (item(1, REL, 21, p4=math.inf), ml.MAV_MISSION_INVALID_PARAM4),
])
def test_convert_refusals(msg, result):
    out = convert(msg, 4)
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
    args = inbound.CommandArgs(ml.MAV_CMD_MISSION_START, 2, 5, 0, 0, 0, 0, 0)
    assert inbound.decode_command(args, st, HOME) == StartMission(2, 5)
    args = inbound.CommandArgs(ml.MAV_CMD_MISSION_START, math.nan, 0, 0, 0, 0, 0, 0)
    assert isinstance(inbound.decode_command(args, st, HOME), inbound.Refused)
    args = inbound.CommandArgs(ml.MAV_CMD_DO_SET_MISSION_CURRENT, 4, 0, 0, 0, 0, 0, 0)
    assert inbound.decode_command(args, st, HOME) == inbound.SetMissionCurrent(4)


def test_server_retries_every_second_and_gives_up_after_8_s_on_an_injected_clock():
    now = [100.0]
    sent, calls, texts = [], [], []
    srv = MissionServer(packer(), send=lambda link, m: sent.append(m), send_all=sent.append,
                        call=lambda c: calls.append(c) or ACCEPTED,
                        warn=lambda t, *a: texts.append(t), home_lla=HOME, clock=lambda: now[0])
    st = make_status()
    srv.handle(None, _Msg("MISSION_COUNT", count=2), st)
    assert [(m.get_type(), m.seq) for m in sent] == [("MISSION_REQUEST", 0)]
    now[0] += 0.9
    srv.update()
    assert len(sent) == 1                      # not yet
    for _ in range(7):
        now[0] += 1.0
        srv.update()
    assert [m.seq for m in sent] == [0] * 8    # a re-request every second
    now[0] += 0.2
    srv.update()
    assert sent[-1].get_type() == "MISSION_ACK"
    assert sent[-1].type == ml.MAV_MISSION_OPERATION_CANCELLED and not srv.uploading
    assert calls == [] and srv.stats["mission_timeouts"] == 1 and "Mission upload timeout" in texts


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
                         DT_S, mission_retry_s=RETRY_S, mission_timeout_s=TIMEOUT_S)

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


def upload(client, items, answer=None, stop_after=None, timeout=3.0, seen=None):
    """MISSION_COUNT, then answer each request; returns (MISSION_ACK or None, requested seqs).
    seen: a list that gets the STATUSTEXTs received meanwhile."""
    answer = answer or (lambda seq: send_int(client, seq, items[seq]))
    client.mav.mission_count_send(1, 1, len(items), 0)
    requested = []
    while True:
        m = client.recv_match(type=REQ + ["STATUSTEXT"], blocking=True, timeout=timeout)
        if m is not None and m.get_type() == "STATUSTEXT":
            if seen is not None:
                seen.append(m.text)
            continue
        if m is None or m.get_type() == "MISSION_ACK":
            return m, requested
        assert m.get_type() == "MISSION_REQUEST"        # ArduCopter asks with the float request
        requested.append(m.seq)
        if stop_after is None or m.seq < stop_after:   # a client that goes silent
            answer(m.seq)


def download(client, use_int=True, mission_type=0, seen=None):
    client.mav.mission_request_list_send(1, 1, mission_type)
    cnt = client.recv_match(type="MISSION_COUNT", blocking=True, timeout=3)
    assert cnt is not None and cnt.mission_type == mission_type
    out = []
    for seq in range(cnt.count):
        if use_int:
            client.mav.mission_request_int_send(1, 1, seq, mission_type)
        else:
            client.mav.mission_request_send(1, 1, seq, mission_type)
        while (m := client.recv_match(type=["MISSION_ITEM_INT" if use_int else "MISSION_ITEM",
                                             "STATUSTEXT"], blocking=True, timeout=3)) is not None \
                and m.get_type() == "STATUSTEXT":
            if seen is not None:
                seen.append(m.text)
        assert m is not None and m.seq == seq
        out.append(m)
    client.mav.mission_ack_send(1, 1, ml.MAV_MISSION_ACCEPTED, mission_type)
    return out


def texts(client, timeout=0.5):
    out = []
    while (m := client.recv_match(type="STATUSTEXT", blocking=True, timeout=timeout)) is not None:
        out.append(m.text)
    return out


def f32(v: float) -> float:
    return struct.unpack("<f", struct.pack("<f", v))[0]


def as_tuple(m):
    return (m.frame, m.command, m.param1, m.param2, m.param3, m.param4, m.x, m.y, m.z)


def test_upload_int_download_normalised_home_first(link):
    h, client = link
    said = []
    ack, requested = upload(client, MISSION_INT, seen=said)
    assert ack is not None and ack.type == ml.MAV_MISSION_ACCEPTED and ack.mission_type == 0
    assert requested == list(range(len(MISSION_INT)))
    assert "Flight plan received" in said + texts(client)
    (mission,) = h.loads()
    assert [i.seq for i in mission.items] == list(range(1, len(MISSION_INT)))
    assert [int(i.command) for i in mission.items] == [it[1] for it in MISSION_INT[1:]]
    assert mission.by_seq(1).keep_xy and mission.by_seq(11).keep_xy
    assert mission.by_seq(2).params == (2.0, 0.0, 0.0, 0.0)      # what it flies = the download
    got = download(client)
    assert len(got) == len(MISSION_INT)
    home = got[0]
    assert (home.seq, home.command, home.frame, home.autocontinue) == (0, 16, ml.MAV_FRAME_GLOBAL, 1)
    assert abs(home.x - e7(HOME[0])) <= 1 and abs(home.y - e7(HOME[1])) <= 1
    assert home.z == pytest.approx(HOME[2], abs=0.01)
    for m, want in zip(got[1:], EXPECTED_DOWNLOAD):
        assert as_tuple(m) == want and m.autocontinue == 1, (as_tuple(m), want)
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
    said = []
    ack, requested = upload(client, [None] * loader.count(),
                            answer=lambda seq: client.mav.send(loader.wp(seq)), seen=said)
    assert ack.type == ml.MAV_MISSION_ACCEPTED and requested == list(range(loader.count()))
    said += texts(client)
    assert said.count("got MISSION_ITEM; GCS should send MISSION_ITEM_INT") == 1
    (mission,) = h.loads()
    assert len(mission) == 4 and mission.by_seq(1).command == MissionCmd.NAV_TAKEOFF
    n, e, _ = pymap3d.geodetic2ned(47.3981, 8.5462, HOME[2], *HOME)
    assert mission.by_seq(2).pos_ned_m == pytest.approx((n, e, -25.0), abs=0.5)
    got = download(client)                          # MISSION_ITEM_INT: what was kept
    lat_e7, lon_e7 = float_location_e7(47.3981, 8.5462)
    assert (got[2].x, got[2].y) == (lat_e7, lon_e7) != (e7(47.3981), e7(8.5462))
    legacy = download(client, use_int=False, seen=said)
    assert legacy[0].frame == ml.MAV_FRAME_GLOBAL and legacy[0].x == pytest.approx(HOME[0], abs=1e-5)
    assert legacy[2].x == f32(f32(lat_e7) * f32(1e-7)) and legacy[4].frame == ml.MAV_FRAME_GLOBAL
    assert "got MISSION_REQUEST; use MISSION_REQUEST_INT!" in said


def test_refusals_keep_previous_mission(link):
    h, client = link
    good = MISSION_INT[:4]
    assert upload(client, good)[0].type == ml.MAV_MISSION_ACCEPTED
    cases = [
        ((REL, 31000, 0, 0, 0, 0, 0, 0, 0.0), ml.MAV_MISSION_UNSUPPORTED),
        ((ml.MAV_FRAME_BODY_FRD, 16, 0, 0, 0, 0, 0, 0, 5.0), ml.MAV_MISSION_UNSUPPORTED_FRAME),
        ((MIS, 177, 9, 1, 0, 0, 0, 0, 0.0), ml.MAV_MISSION_ERROR),
    ]
    for bad, result in cases:
        ack, requested = upload(client, good[:2] + [bad] + good[2:])
        assert ack.type == result and requested == [0, 1, 2], (bad, ack)
    assert len(h.loads()) == 1                     # the handler never saw the bad missions
    h.deny.add(LoadMission)
    ack, _ = upload(client, MISSION_INT)
    assert ack.type == ml.MAV_MISSION_DENIED and len(h.loads()) == 2
    got = download(client)                         # still the first mission
    assert [as_tuple(m) for m in got[1:]] == EXPECTED_DOWNLOAD[:3]


def test_interrupted_upload_times_out_then_new_upload_works(link):
    h, client = link
    assert upload(client, MISSION_INT[:3])[0].type == ml.MAV_MISSION_ACCEPTED
    t0 = time.monotonic()
    said = []
    ack, requested = upload(client, MISSION_INT, stop_after=2, timeout=8.0, seen=said)
    elapsed = time.monotonic() - t0
    assert ack is not None and ack.type == ml.MAV_MISSION_OPERATION_CANCELLED
    assert requested[:2] == [0, 1] and set(requested[2:]) == {2} and len(requested) >= 4
    assert elapsed >= TIMEOUT_S
    assert len(h.loads()) == 1 and h.bridge.stats["mission_timeouts"] == 1
    assert "Mission upload timeout" in said + texts(client)
    assert len(download(client)) == 3               # previous mission intact
    ack, _ = upload(client, MISSION_INT)
    assert ack.type == ml.MAV_MISSION_ACCEPTED and len(h.loads()[-1]) == len(MISSION_INT) - 1


def test_new_count_restarts_and_out_of_order_is_refused(link):
    h, client = link
    client.mav.mission_count_send(1, 1, 5, 0)
    m = client.recv_match(type="MISSION_REQUEST", blocking=True, timeout=3)
    assert m.seq == 0
    send_int(client, 0, MISSION_INT[0])
    assert client.recv_match(type="MISSION_REQUEST", blocking=True, timeout=3).seq == 1
    send_int(client, 3, MISSION_INT[3])            # out of order: INVALID_SEQUENCE, goes on
    m = client.recv_match(type="MISSION_ACK", blocking=True, timeout=3)
    assert m.type == ml.MAV_MISSION_INVALID_SEQUENCE and h.bridge.missions.uploading
    ack, requested = upload(client, MISSION_INT[:3])   # a new MISSION_COUNT restarts at 0
    assert requested[0] == 0 and ack.type == ml.MAV_MISSION_ACCEPTED
    assert len(h.loads()) == 1 and len(h.loads()[0]) == 2
    assert h.bridge.stats["mission_restarts"] == 1 and h.bridge.stats["mission_out_of_sequence"] == 1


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
    assert len(download(client)) == 0                # ArduCopter: MIS_TOTAL 0 after a clear
    assert upload(client, MISSION_INT[:3])[0].type == ml.MAV_MISSION_ACCEPTED
    client.mav.mission_clear_all_send(1, 1, ml.MAV_MISSION_TYPE_ALL)   # ArduCopter 4.7:
    ack = client.recv_match(type="MISSION_ACK", blocking=True, timeout=3)   # UNSUPPORTED
    assert ack.type == ml.MAV_MISSION_UNSUPPORTED and ack.mission_type == ml.MAV_MISSION_TYPE_ALL
    assert len(download(client)) == 3
    h.deny.add(ClearMission)       # e.g. armed with the mission running: ArduCopter's ERROR
    client.mav.mission_clear_all_send(1, 1, 0)
    ack = client.recv_match(type="MISSION_ACK", blocking=True, timeout=3)
    assert ack.type == ml.MAV_MISSION_ERROR
    assert len(download(client)) == 3
    h.deny.clear()
    ack, requested = upload(client, [])
    assert ack.type == ml.MAV_MISSION_ACCEPTED and requested == []
    assert len(download(client)) == 0


def test_set_current_start_reached_and_mission_current(link):
    h, client = link
    assert upload(client, MISSION_INT)[0].type == ml.MAV_MISSION_ACCEPTED
    client.mav.mission_set_current_send(1, 1, 4)
    m = client.recv_match(type="MISSION_CURRENT", blocking=True, timeout=3, condition="MISSION_CURRENT.seq==4")
    assert m is not None and m.total == len(MISSION_INT) - 1 and SetCurrentItem(4) in h.commands
    client.mav.mission_set_current_send(1, 1, 99)     # refused: ArduCopter answers nothing
    assert client.recv_match(type=["STATUSTEXT", "MISSION_ACK"], blocking=True, timeout=0.5) is None
    assert SetCurrentItem(99) not in h.commands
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
    # two reports before the link sends: only the last goes out (one pending per link)
    h.call(lambda: (h.bridge.send_mission_item_reached(1), h.bridge.send_mission_item_reached(2)))
    r = client.recv_match(type="MISSION_ITEM_REACHED", blocking=True, timeout=3)
    assert r.seq == 2 and client.recv_match(type="MISSION_ITEM_REACHED", blocking=True,
                                            timeout=0.5) is None
    with h._lock:               # streamed at its rate (EXTENDED_STATUS), not on every change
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
