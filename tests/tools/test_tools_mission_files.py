"""tools/mission_files.py (file formats) and the mission protocol of tools/mission.py
(tools/mavlink_link.py).

The protocol tests run `upload`, `download` and `clear` against a tiny fake vehicle
written here with pymavlink on 127.0.0.1 UDP sockets, so they do not depend on fc-sim.
"""
from __future__ import annotations

import importlib.util
import json
import math
import os
import socket
import sys
import threading
import time
import warnings
from pathlib import Path

import pytest

os.environ["MAVLINK20"] = "1"   # before pymavlink is imported: it picks the wire version from it
from pymavlink import mavutil  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
TOOLS = ROOT / "tools"
EXAMPLES = ROOT / "examples"
sys.path.insert(0, str(TOOLS))
import mission_files as mf  # noqa: E402
import mission_stored as ms  # noqa: E402


def _load_tool():
    spec = importlib.util.spec_from_file_location("mission_tool", TOOLS / "mission.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["mission_tool"] = mod
    spec.loader.exec_module(mod)
    return mod


tool = _load_tool()
import mavlink_link as tool_link  # noqa: E402  (tools/ is on sys.path now)
import mission_geometry as geometry  # noqa: E402
ml = mavutil.mavlink
HOME = (-35.363261, 149.165230, 584.0)
EXAMPLE_NAMES = ("square", "survey", "jump")


def sample_items() -> list[mf.Item]:
    return [
        mf.home_item(*HOME),
        mf.Item(1, 3, ml.MAV_CMD_NAV_TAKEOFF, param4=math.nan, z=12.5),
        mf.Item(2, 2, ml.MAV_CMD_DO_CHANGE_SPEED, param1=1, param2=3.3, param3=-1),
        mf.Item(3, 3, ml.MAV_CMD_NAV_WAYPOINT, param1=2, param4=math.nan,
                x=-353631230, y=1491654560, z=10.1),
        mf.Item(4, 3, ml.MAV_CMD_NAV_WAYPOINT, x=-353632610, y=1491653010, z=7.25),
        mf.Item(5, 2, ml.MAV_CMD_DO_JUMP, param1=3, param2=2),
        mf.Item(6, 0, ml.MAV_CMD_NAV_LOITER_TIME, param1=5, x=-353630000, y=1491650000, z=590),
        mf.Item(7, 2, ml.MAV_CMD_NAV_RETURN_TO_LAUNCH, autocontinue=0),
    ]


# ---------------------------------------------------------------- conversions
@pytest.mark.parametrize("e7", [0, 1, -1, 9, -353632610, -353632611, 1491652301, 900000000,
                                -900000000, 1800000000, -1800000000, 2**31 - 1, -2**31])
def test_deg_e7_round_trip_exact(e7):
    assert mf.deg_to_e7(mf.e7_to_deg(e7)) == e7
    assert mf.e7_to_deg(e7) == e7 / 1e7


def test_deg_e7_round_trip_exact_dense():
    import random
    rng = random.Random(1)
    for _ in range(20000):
        e7 = rng.randint(-1800000000, 1800000000)
        assert mf.deg_to_e7(mf.e7_to_deg(e7)) == e7
    assert mf.deg_to_e7(-35.363261) == -353632610
    assert mf.deg_to_e7(149.1652301) == 1491652301


def test_item_stores_float32_params_and_nan_compares_equal():
    a = mf.Item(1, 3, 16, param1=10.1, param4=math.nan, z=10.1)
    assert a.param1 == mf.f32(10.1) != 10.1
    assert a == mf.Item(1, 3, 16, param1=10.1, param4=math.nan, z=10.1)
    assert a != mf.Item(1, 3, 16, param1=10.1, param4=0.0, z=10.1)


def test_item_mavlink_messages_round_trip():
    for it in sample_items():
        assert mf.Item.from_msg(it.to_int_msg(1, 1)) == it
        assert mf.Item.from_msg(it.to_float_msg(1, 1)) == it


# ---------------------------------------------------------------- .plan
def test_plan_round_trip_exact(tmp_path):
    items = sample_items()
    p = tmp_path / "a.plan"
    mf.write_plan(p, items)
    back = mf.read_plan(p)
    assert back == items
    mf.write_plan(tmp_path / "b.plan", back)
    assert (tmp_path / "b.plan").read_text() == p.read_text()


def test_plan_layout_is_qgc(tmp_path):
    p = tmp_path / "a.plan"
    mf.write_plan(p, sample_items())
    doc = json.loads(p.read_text())
    assert doc["fileType"] == "Plan" and doc["version"] == 1
    assert set(doc) >= {"geoFence", "rallyPoints", "mission", "groundStation"}
    m = doc["mission"]
    assert m["version"] == 2 and m["firmwareType"] == 3 and m["vehicleType"] == 2
    assert m["plannedHomePosition"] == list(HOME)
    assert {"cruiseSpeed", "hoverSpeed"} <= set(m)
    first = m["items"][0]
    assert first["type"] == "SimpleItem" and first["command"] == ml.MAV_CMD_NAV_TAKEOFF
    assert first["params"][3] is None           # NaN as null, as QGC writes it
    assert len(first["params"]) == 7 and first["doJumpId"] == 1
    wp = m["items"][2]
    assert wp["params"][4:6] == [-35.363123, 149.165456] and wp["params"][6] == 10.1


def test_plan_do_jump_uses_doJumpId(tmp_path):
    """In a .plan DO_JUMP's param1 is the target's doJumpId (QGC remaps it to a seq)."""
    doc = mf.items_to_plan(sample_items())
    for k, it in enumerate(doc["mission"]["items"]):
        it["doJumpId"] = 100 + k              # ids need not be seqs
    jump = doc["mission"]["items"][4]
    assert jump["command"] == ml.MAV_CMD_DO_JUMP
    jump["params"][0] = 102                   # -> the item at index 2 = seq 3
    items = mf.plan_to_items(doc)
    assert items[5].param1 == 3 and items[5].param2 == 2
    jump["params"][0] = 7
    with pytest.raises(mf.MissionFileError, match="doJumpId"):
        mf.plan_to_items(doc)


def test_plan_rejects_complex_items_and_non_plans(tmp_path):
    doc = mf.items_to_plan(sample_items())
    doc["mission"]["items"].append({"type": "ComplexItem", "complexItemType": "survey"})
    with pytest.raises(mf.MissionFileError, match="SimpleItem"):
        mf.plan_to_items(doc)
    with pytest.raises(mf.MissionFileError, match="Plan"):
        mf.plan_to_items({"fileType": "GeoFence"})


# ---------------------------------------------------------------- .waypoints
def test_waypoints_round_trip_via_mavwp(tmp_path):
    items = sample_items()
    p = tmp_path / "a.waypoints"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        mf.write_waypoints(p, items)
    text = p.read_text()
    assert text.startswith("QGC WPL 110\n")
    assert len(text.splitlines()) == len(items) + 1
    assert mf.read_waypoints(p) == items


def test_waypoints_precision_loss_is_reported(tmp_path):
    items = [mf.home_item(*HOME), mf.Item(1, 3, 16, x=-353632611, y=1491652301, z=10)]
    with pytest.warns(mf.PrecisionWarning):
        mf.write_waypoints(tmp_path / "a.waypoints", items)


def test_plan_and_waypoints_equivalent(tmp_path):
    items = sample_items()
    mf.write_plan(tmp_path / "a.plan", items)
    mf.write_waypoints(tmp_path / "a.waypoints", mf.read_mission(tmp_path / "a.plan"))
    mf.write_plan(tmp_path / "b.plan", mf.read_mission(tmp_path / "a.waypoints"))
    assert mf.read_mission(tmp_path / "a.waypoints") == items
    assert (tmp_path / "b.plan").read_text() == (tmp_path / "a.plan").read_text()


def test_kind_by_content(tmp_path):
    mf.write_plan(tmp_path / "x.json", sample_items())
    mf.write_waypoints(tmp_path / "y.mission_file", sample_items())
    assert mf.file_kind(tmp_path / "x.json") == "plan"
    assert mf.file_kind(tmp_path / "y.mission_file") == "waypoints"
    assert mf.read_mission(tmp_path / "x.json") == mf.read_mission(tmp_path / "y.mission_file")


# ---------------------------------------------------------------- examples
@pytest.mark.parametrize("name", EXAMPLE_NAMES)
def test_examples_parse_and_twins_agree(name):
    items = mf.read_mission(EXAMPLES / f"{name}.plan")
    assert items == mf.read_mission(EXAMPLES / f"{name}.waypoints")
    assert [it.seq for it in items] == list(range(len(items)))
    home = items[0]
    assert (home.x, home.y, home.z) == (-353632610, 1491652300, 584.0)
    assert items[1].command == ml.MAV_CMD_NAV_TAKEOFF
    for it in items[1:]:
        if it.command == ml.MAV_CMD_NAV_WAYPOINT:
            assert it.frame == ml.MAV_FRAME_GLOBAL_RELATIVE_ALT and it.z == 10.0
            n, e = geometry.ne_of(it.lat, it.lon, (home.lat, home.lon, home.z))
            assert -1 <= n <= 41 and -1 <= e <= 21


def test_example_square_geometry():
    items = mf.read_mission(EXAMPLES / "square.plan")
    cmds = [it.command for it in items[1:]]
    assert cmds == [22, 16, 16, 16, 16, 20]
    home = items[0]
    corners = [geometry.ne_of(it.lat, it.lon, (home.lat, home.lon, home.z)) for it in items[2:6]]
    for (n, e), (n0, e0) in zip(corners, [(20, 0), (20, 20), (0, 20), (0, 0)]):
        assert abs(n - n0) < 0.2 and abs(e - e0) < 0.2


def test_example_jump_and_survey():
    jump = mf.read_mission(EXAMPLES / "jump.plan")
    assert [it.command for it in jump[1:]] == [22, 16, 16, 177, 16, 20]
    assert jump[4].param1 == 2 and jump[4].param2 == 2          # back to WP A (seq 2), twice
    assert geometry.expected_sequence(jump) == [1, 2, 3, 2, 3, 2, 3, 5, 6]
    survey = mf.read_mission(EXAMPLES / "survey.plan")
    assert survey[2].command == ml.MAV_CMD_DO_CHANGE_SPEED and survey[2].param2 == 3.0
    assert sum(it.command == 16 for it in survey[1:]) == 8 and survey[-1].command == 21


def test_cross_track():
    import numpy as np
    poly = np.array([(0.0, 0.0), (10.0, 0.0), (10.0, 10.0)])
    pts = np.array([(5.0, 1.0), (12.0, 5.0), (-3.0, 0.0), (10.0, 10.0)])
    assert np.allclose(geometry.cross_track(pts, poly), [1.0, 2.0, 3.0, 0.0])


# ---------------------------------------------------------------- protocol
def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class FakeVehicle(threading.Thread):
    """An ArduCopter-ish mission server on udpin:127.0.0.1:PORT (sysid 1, compid 1).

    ``legacy``: asks for items with MISSION_REQUEST, as ArduCopter does (it takes
    MISSION_ITEM_INT and MISSION_ITEM in answer, like ArduCopter). ``boot``: how the
    first MISSION_COUNTs are answered, as by an ArduCopter that is still booting:
    "unsupported" (MISSION_ACK UNSUPPORTED), "nospace" (NO_SPACE + "Only 0 items are
    supported"), "silent" (nothing). Items are stored as they came (no normalisation).
    """

    def __init__(self, capacity=100, legacy=False, ignore_first_count=False, boot=(),
                 arm_refusals=0, streams_after=0):
        super().__init__(daemon=True)
        self.port = _free_port()
        self.m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{self.port}", source_system=1,
                                            source_component=1)
        self.capacity, self.legacy, self.ignore_first_count = capacity, legacy, ignore_first_count
        self.boot = list(boot) + (["silent"] if ignore_first_count else [])
        self.stored: list[mf.Item] = []
        self.counts_seen = 0
        self.item_types: set[str] = set()
        # commands: DO_SET_MODE and ARM (refused arm_refusals times, as before a position
        # estimate); GLOBAL_POSITION_INT once streams_after REQUEST_DATA_STREAMs came
        self.arm_refusals, self.streams_after = arm_refusals, streams_after
        self.stream_requests = 0
        self.armed, self.custom_mode = False, 0
        self.stop = threading.Event()
        self._rx: list[mf.Item] | None = None
        self._expect = 0

    def _request(self, seq):
        if self.legacy:
            self.m.mav.mission_request_send(255, 190, seq, 0)
        else:
            self.m.mav.mission_request_int_send(255, 190, seq, 0)

    def _count(self, msg):
        self.counts_seen += 1
        if self.counts_seen <= len(self.boot):
            how = self.boot[self.counts_seen - 1]
            if how == "unsupported":
                self.m.mav.mission_ack_send(255, 190, ml.MAV_MISSION_UNSUPPORTED, 0)
            elif how == "nospace":
                self.m.mav.mission_ack_send(255, 190, ml.MAV_MISSION_NO_SPACE, 0)
                self.m.mav.statustext_send(ml.MAV_SEVERITY_WARNING,
                                           b"Only 0 items are supported")
            return
        if msg.count > self.capacity:
            self.m.mav.mission_ack_send(255, 190, ml.MAV_MISSION_NO_SPACE, 0)
            return
        self._rx, self._expect = [], msg.count
        if msg.count == 0:
            self.stored = []
            self.m.mav.mission_ack_send(255, 190, ml.MAV_MISSION_ACCEPTED, 0)
        else:
            self._request(0)

    def _command(self, msg):
        res = ml.MAV_RESULT_ACCEPTED
        if msg.command == ml.MAV_CMD_DO_SET_MODE:
            self.custom_mode = int(msg.param2)
        elif msg.command == ml.MAV_CMD_COMPONENT_ARM_DISARM and self.arm_refusals > 0:
            self.arm_refusals -= 1
            res = ml.MAV_RESULT_FAILED
            self.m.mav.statustext_send(ml.MAV_SEVERITY_CRITICAL, b"Arm: Need Position Estimate")
        elif msg.command == ml.MAV_CMD_COMPONENT_ARM_DISARM:
            self.armed = msg.param1 == 1
        self.m.mav.command_ack_send(msg.command, res)

    def run(self):
        last_hb = 0.0
        while not self.stop.is_set():
            if self.streams_after and self.stream_requests >= self.streams_after:
                self.m.mav.global_position_int_send(0, -353632610, 1491652300, 584000, 0,
                                                    0, 0, 0, 0)
            if time.monotonic() - last_hb > 0.5:
                last_hb = time.monotonic()
                try:
                    self.m.mav.heartbeat_send(
                        ml.MAV_TYPE_QUADROTOR, ml.MAV_AUTOPILOT_ARDUPILOTMEGA,
                        ml.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED |
                        (ml.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0),
                        self.custom_mode, ml.MAV_STATE_STANDBY)
                except OSError:
                    pass          # no GCS address yet
            msg = self.m.recv_match(blocking=True, timeout=0.05)
            if msg is None or msg.get_srcSystem() != 255:
                continue
            t = msg.get_type()
            if t == "MISSION_COUNT":
                self._count(msg)
            elif t == "COMMAND_LONG":
                self._command(msg)
                last_hb = 0.0                     # show the new state at once
            elif t == "REQUEST_DATA_STREAM":
                self.stream_requests += 1
            elif t in ("MISSION_ITEM_INT", "MISSION_ITEM") and self._rx is not None:
                self.item_types.add(t)
                if msg.seq != len(self._rx):
                    self.m.mav.mission_ack_send(255, 190, ml.MAV_MISSION_INVALID_SEQUENCE, 0)
                    self._rx = None
                    continue
                self._rx.append(mf.Item.from_msg(msg))
                if len(self._rx) == self._expect:
                    self.stored, self._rx = self._rx, None
                    self.m.mav.mission_ack_send(255, 190, ml.MAV_MISSION_ACCEPTED, 0)
                else:
                    self._request(len(self._rx))
            elif t == "MISSION_REQUEST_LIST":
                self.m.mav.mission_count_send(255, 190, len(self.stored), 0)
            elif t in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and msg.seq < len(self.stored):
                it = self.stored[msg.seq]
                self.m.mav.send(it.to_int_msg(255, 190) if t == "MISSION_REQUEST_INT"
                                else it.to_float_msg(255, 190))
            elif t == "MISSION_CLEAR_ALL":
                self.stored = []
                self.m.mav.mission_ack_send(255, 190, ml.MAV_MISSION_ACCEPTED, 0)

    def close(self):
        self.stop.set()
        self.join(2)
        self.m.close()


@pytest.fixture
def vehicle(request):
    kw = getattr(request, "param", {})
    v = FakeVehicle(**kw)
    v.start()
    yield v
    v.close()


def _link(v):
    link = tool.Link(f"udpout:127.0.0.1:{v.port}", quiet=True)
    link.wait_vehicle(5.0)
    return link


def test_protocol_upload_download_clear(vehicle):
    items = mf.read_mission(EXAMPLES / "jump.plan")
    link = _link(vehicle)
    try:
        assert (link.target_system, link.target_component) == (1, 1)
        assert tool.upload(link, items) == ml.MAV_MISSION_ACCEPTED
        assert vehicle.stored == items
        assert tool.download(link) == items
        assert tool.clear(link) == ml.MAV_MISSION_ACCEPTED
        assert vehicle.stored == [] and tool.download(link) == []
    finally:
        link.close()


@pytest.mark.parametrize("vehicle", [{"legacy": True}], indirect=True)
def test_protocol_mission_request_is_answered_with_mission_item_int(vehicle):
    """ArduCopter asks with MISSION_REQUEST: the answer is still MISSION_ITEM_INT (a float
    MISSION_ITEM's lat/lon would go through float32 there), so the items arrive exactly."""
    items = sample_items()
    link = _link(vehicle)
    try:
        assert tool.upload(link, items) == ml.MAV_MISSION_ACCEPTED
        assert vehicle.item_types == {"MISSION_ITEM_INT"}
        assert vehicle.stored == items
    finally:
        link.close()


@pytest.mark.parametrize("vehicle", [{"boot": ("unsupported", "nospace", "silent")}],
                         indirect=True)
def test_protocol_upload_waits_for_a_booting_vehicle(vehicle):
    """UNSUPPORTED, then NO_SPACE with "Only 0 items are supported", then silence: what an
    ArduCopter answers MISSION_COUNT with while its mission protocol does not exist yet."""
    lines = []
    link = _link(vehicle)
    try:
        assert tool.upload(link, sample_items(), timeout=0.3, log=lines.append) == \
            ml.MAV_MISSION_ACCEPTED
    finally:
        link.close()
    assert vehicle.counts_seen == 4 and vehicle.stored == sample_items()
    assert len(lines) == 1 and "MAV_MISSION_UNSUPPORTED" in lines[0] and "retrying" in lines[0]


@pytest.mark.parametrize("vehicle", [{"boot": ("unsupported",) * 100}], indirect=True)
def test_protocol_upload_gives_up_on_a_vehicle_that_never_gets_ready(vehicle):
    link = _link(vehicle)
    t0 = time.monotonic()
    try:
        with pytest.raises(tool.MissionError, match="MAV_MISSION_UNSUPPORTED.*did not start"):
            tool.upload(link, sample_items(), timeout=0.2, retries=2, boot_wait=1.5,
                        log=lambda s: None)
    finally:
        link.close()
    assert 1.4 < time.monotonic() - t0 < 4.0


@pytest.mark.parametrize("vehicle", [{"ignore_first_count": True}], indirect=True)
def test_protocol_upload_retries_on_timeout(vehicle):
    link = _link(vehicle)
    try:
        assert tool.upload(link, sample_items(), timeout=0.3) == ml.MAV_MISSION_ACCEPTED
        assert vehicle.counts_seen >= 2
        assert vehicle.stored == sample_items()
    finally:
        link.close()


@pytest.mark.parametrize("vehicle", [{"arm_refusals": 2}], indirect=True)
def test_arm_retries_while_the_vehicle_is_not_ready(vehicle):
    lines = []
    link = _link(vehicle)
    try:
        link.arm("GUIDED", timeout=20, log=lines.append)
    finally:
        link.close()
    assert vehicle.armed and vehicle.custom_mode == 4 and vehicle.arm_refusals == 0
    assert "Arm: Need Position Estimate" in lines[0] and "retrying" in lines[0]


@pytest.mark.parametrize("vehicle", [{"arm_refusals": 1000}], indirect=True)
def test_arm_gives_up_with_the_reason(vehicle):
    link = _link(vehicle)
    try:
        with pytest.raises(tool.MissionError, match=r"did not arm within 2 s: arming "
                           r"MAV_RESULT_FAILED \(Arm: Need Position Estimate\)"):
            link.arm("GUIDED", timeout=2, log=lambda s: None)
    finally:
        link.close()


@pytest.mark.parametrize("vehicle", [{"streams_after": 3}], indirect=True)
def test_streams_are_requested_again_until_they_come(vehicle):
    """The first request (2 REQUEST_DATA_STREAMs) is lost, as one sent to a booting
    ArduCopter can be: it is sent again."""
    link = _link(vehicle)
    try:
        assert link.wait_streams(timeout=10).get_type() == "GLOBAL_POSITION_INT"
    finally:
        link.close()
    assert vehicle.stream_requests > len(tool_link.STREAMS)     # asked a second time


@pytest.mark.parametrize("vehicle", [{"capacity": 3}], indirect=True)
def test_cli_upload_refused_exits_nonzero(vehicle):
    from click.testing import CliRunner
    r = CliRunner().invoke(tool.cli, ["upload", str(EXAMPLES / "square.plan"), "--connect",
                                      f"udpout:127.0.0.1:{vehicle.port}", "--wait", "5"])
    assert r.exit_code != 0
    assert "MAV_MISSION_NO_SPACE" in r.output


def test_cli_upload_then_download_files(vehicle, tmp_path):
    from click.testing import CliRunner
    url = f"udpout:127.0.0.1:{vehicle.port}"
    run = CliRunner().invoke
    r = run(tool.cli, ["upload", str(EXAMPLES / "survey.waypoints"), "--connect", url])
    assert r.exit_code == 0, r.output
    assert "MAV_MISSION_ACCEPTED" in r.output
    assert "verified" in r.output
    # the fake keeps what it got (NaN param4, DO frame 2): the download is written as
    # ArduCopter would give it back
    plan = mf.read_mission(EXAMPLES / "survey.plan")
    stored = ms.ardupilot_stored(plan)
    for name in ("got.plan", "got.waypoints"):
        r = run(tool.cli, ["download", str(tmp_path / name), "--connect", url])
        assert r.exit_code == 0, r.output
        got = mf.read_mission(tmp_path / name)
        assert got[1:] == stored[1:] and (got[0].x, got[0].y, got[0].z) == \
            (stored[0].x, stored[0].y, stored[0].z)
        assert ms.mission_diff(plan, got) == []
        assert not any(math.isnan(p) for it in got for p in it.params)
        assert got[2].command == ml.MAV_CMD_DO_CHANGE_SPEED and got[2].frame == 0
    r = run(tool.cli, ["clear", "--connect", url])
    assert r.exit_code == 0 and vehicle.stored == []


def test_udp_link_keeps_a_burst_it_has_not_read_yet():
    """A vehicle at speedup 0 streams thousands of messages a second: 2000 sent while the
    script does not read (more than the kernel's default receive buffer holds) all reach it,
    as the COMMAND_ACK among them must (tools/mavlink_link.RCVBUF_BYTES)."""
    rmem_max = int(Path("/proc/sys/net/core/rmem_max").read_text())
    if rmem_max < 2 << 20:
        pytest.skip(f"net.core.rmem_max {rmem_max} caps the receive buffer")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    link = tool_link.Link(f"udpin:127.0.0.1:{port}", quiet=True)
    sender = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1)
    try:
        n = 2000
        for i in range(n):
            sender.mav.command_ack_send(i % 400, 0)
        got = 0
        while link.m.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5) is not None:
            got += 1
        assert got == n
    finally:
        sender.close()
        link.close()
