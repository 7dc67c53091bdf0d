"""The ArduCopter rules the mission tools apply, checked against what a real ArduCopter did.

* ``mission_stored.ardupilot_stored``: the upload/download normalisation, against a
  25-item upload and its download recorded on ArduCopter 4.7.0-dev SITL (2598e9d4);
* ``mission_progress.Progress``: completion from MISSION_ITEM_REACHED / MISSION_CURRENT / the
  disarm, against the event order of two ArduCopter SITL flights (an RTL ending, a LAND
  ending) and the survey example.
All pure: no sockets, no vehicle.
"""
from __future__ import annotations

import math
import os
import sys
from pathlib import Path

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools"))
import mission_files as mf  # noqa: E402
import mission_stored as ms  # noqa: E402
from mission_geometry import expected_sequence, flown_sequence  # noqa: E402
from mission_progress import Progress  # noqa: E402

ml = mavutil.mavlink
NAN = math.nan


# (seq, frame, cmd, autocontinue, p1, p2, p3, p4, x, y, z): the MISSION_ITEM_INTs uploaded
# to the SITL over MAVLink 2, and the MISSION_ITEM_INTs it gave back on download.
UPLOADED = [
    (0, 0, 16, 1, 9, 9, 9, 9, -350000000, 1490000000, 123.0),
    (1, 3, 22, 0, 15, 1, 2, NAN, -353632610, 1491652300, 10.07),
    (2, 2, 178, 1, 2.9, 7.5, 40, 5, 123, 456, 7),
    (3, 6, 16, 1, 2.7, 3, 4, NAN, -353630813, 1491652300, 15.005),
    (4, 5, 17, 1, 1, 2, -25.6, NAN, -353630813, 1491652300, 600),
    (5, 3, 19, 1, 12.9, 1, -30, 1, -353630813, 1491652300, 20),
    (6, 2, 112, 1, 4.5, 1, 2, 3, 9, 9, 9),
    (7, 2, 115, 1, 90.5, 20, -1, 2.7, 0, 0, 0),
    (8, 2, 177, 1, 3, 2.9, 1, 1, 0, 0, 0),
    (9, 0, 179, 1, 1, 2, 3, 4, -353630813, 1491652300, 590),
    (10, 3, 21, 1, 5, 1, 1, -90, -353630813, 1491652300, 0),
    (11, 2, 20, 1, 0, 0, 0, 0, 0, 0, 0),
    (12, 10, 16, 1, 0, 0, 0, 0, -353630813, 1491652300, 30),
    (13, 11, 16, 1, 0, 0, 0, 0, -353630813, 1491652300, 31),
    (14, 0, 16, 1, 0, 0, 0, 0, -353630813, 1491652300, 600.29),
    (15, 3, 16, 1, -1, 0, 0, 0, -353630813, 1491652300, -5.5),
    (16, 3, 16, 1, 70000.5, 0, 0, 0, -353630813, 1491652300, 0.29),
    (17, 3, 19, 1, 3, 0, 0, 0, -353630813, 1491652300, 20),
    (18, 2, 21, 1, 0, 0, 0, NAN, 0, 0, 0),
    (19, 3, 22, 1, 0, 0, 0, 0, 0, 0, 10),
    (20, 2, 178, 1, 1, -1, -2, 0, 0, 0, 0),
    (21, 2, 115, 1, 370, 0, 0.5, 0, 0, 0, 0),
    (22, 2, 112, 1, -3, 0, 0, 0, 0, 0, 0),
    (23, 2, 177, 1, 1, -1, 0, 0, 0, 0, 0),
    (24, 3, 179, 1, 0, 0, 0, 0, 0, 0, 0),
]
DOWNLOADED = [
    (0, 0, 16, 1, 0, 0, 0, 0, -353632610, 1491652299, 584.0899658203125),
    (1, 3, 22, 1, 15, 0, 0, 0, -353632610, 1491652300, 10.069999694824219),
    (2, 0, 178, 1, 2, 7.5, 40, 0, 0, 0, 0),
    (3, 3, 16, 1, 2, 0, 0, 0, -353630813, 1491652300, 15.0),
    (4, 0, 17, 1, 0, 0, -25, 0, -353630813, 1491652300, 600.0),
    (5, 3, 19, 1, 12, 0, -1, 1, -353630813, 1491652300, 20.0),
    (6, 0, 112, 1, 4.5, 0, 0, 0, 0, 0, 0),
    (7, 0, 115, 1, 90.5, 20, -1, 2, 0, 0, 0),
    (8, 0, 177, 1, 3, 2, 0, 0, 0, 0, 0),
    (9, 0, 179, 1, 1, 0, 0, 0, -353630813, 1491652300, 590.0),
    (10, 3, 21, 1, 5, 0, 0, -1, -353630813, 1491652300, 0.0),
    (11, 0, 20, 1, 0, 0, 0, 0, 0, 0, 0),
    (12, 10, 16, 1, 0, 0, 0, 0, -353630813, 1491652300, 30.0),
    (13, 10, 16, 1, 0, 0, 0, 0, -353630813, 1491652300, 31.0),
    (14, 0, 16, 1, 0, 0, 0, 0, -353630813, 1491652300, 600.2799682617188),
    (15, 3, 16, 1, 65535, 0, 0, 0, -353630813, 1491652300, -5.5),
    (16, 3, 16, 1, 4464, 0, 0, 0, -353630813, 1491652300, 0.28999999165534973),
    (17, 3, 19, 1, 3, 0, 1, 0, -353630813, 1491652300, 20.0),
    (18, 0, 21, 1, 0, 0, 0, 1, 0, 0, 0),
    (19, 3, 22, 1, 0, 0, 0, 0, 0, 0, 10.0),
    (20, 0, 178, 1, 1, -1, -2, 0, 0, 0, 0),
    (21, 0, 115, 1, 370, 0, 0, 0, 0, 0, 0),
    (22, 0, 112, 1, -3, 0, 0, 0, 0, 0, 0),
    (23, 0, 177, 1, 1, -1, 0, 0, 0, 0, 0),
    (24, 3, 179, 1, 0, 0, 0, 0, 0, 0, 0),
]


def items(rows) -> list[mf.Item]:
    return [mf.Item(seq, frame, cmd, 0, auto, p1, p2, p3, p4, x, y, z)
            for seq, frame, cmd, auto, p1, p2, p3, p4, x, y, z in rows]


# ---------------------------------------------------------------- normalisation
def test_stored_form_is_what_arducopter_gave_back():
    got = ms.ardupilot_stored(items(UPLOADED), home=items(DOWNLOADED)[0])
    want = items(DOWNLOADED)
    for a, b in zip(got, want):
        assert a == b, (a, b)
    assert len(got) == len(want)


def test_stored_form_is_idempotent_on_a_download():
    down = items(DOWNLOADED)
    assert ms.ardupilot_stored(down, from_vehicle=True) == down
    # an upload's altitude is truncated to the centimetre: 0.53 m -> 52 cm on ArduCopter;
    # a download's is kept
    wp = mf.Item(1, 3, 16, z=0.53)
    assert ms.ardupilot_stored([down[0], wp])[1].z == mf.f32(0.52)
    assert ms.ardupilot_stored([down[0], wp], from_vehicle=True)[1].z == mf.f32(0.53)


def test_stored_form_home_and_refused_frames():
    plan = mf.read_mission(ROOT / "examples" / "survey.plan")
    st = ms.ardupilot_stored(plan, home=(-35.0, 149.0, 600.5))
    assert (st[0].frame, st[0].command, st[0].current) == (0, 16, 0)
    assert (st[0].x, st[0].y, st[0].z) == (-350000000, 1490000000, 600.5)
    assert all(not math.isnan(p) for it in st for p in it.params)
    assert st[2].command == ml.MAV_CMD_DO_CHANGE_SPEED and st[2].frame == 0
    assert st[-1].command == ml.MAV_CMD_NAV_LAND and st[-1].param4 == 1.0
    bad = [plan[0], mf.Item(1, ml.MAV_FRAME_LOCAL_NED, 16, x=1, y=2, z=3)]
    with pytest.raises(mf.MissionFileError, match="UNSUPPORTED_FRAME"):
        ms.ardupilot_stored(bad)
    # a command without a location takes any frame (ArduCopter does not look at it)
    assert ms.ardupilot_stored([plan[0], mf.Item(1, 1, 20)])[1].frame == 0


def test_mission_diff():
    up, down = items(UPLOADED), items(DOWNLOADED)
    assert ms.mission_diff(up, down) == []
    changed = list(down)
    changed[3] = mf.Item(3, 3, 16, param1=3, x=-353630813, y=1491652300, z=15.0)
    (d,) = ms.mission_diff(up, changed)
    assert d.startswith("item 3: param1 2.0 planned, 3.0 on the vehicle")
    assert ms.mission_diff(up, down[:-1])[0] == "23 items on the vehicle, 24 planned"
    assert ms.mission_diff(up, []) == ["the vehicle has no mission"]


# ---------------------------------------------------------------- completion rules
def mission(*cmds) -> list[mf.Item]:
    """Items from (command, p1, p2) tuples; item 0 = home."""
    out = [mf.home_item(-35.363261, 149.16523, 584)]
    for c in cmds:
        cmd, p1, p2 = (c + (0, 0))[:3]
        out.append(mf.Item(len(out), 3 if cmd < 95 else 2, cmd, param1=p1, param2=p2,
                           x=1 if cmd == 16 else 0, z=10))
    return out


TAKEOFF, WP, RTL, LAND, SPEED, JUMP = 22, 16, 20, 21, 178, 177


def test_flown_sequence_unrolls_jumps():
    jump = mf.read_mission(ROOT / "examples" / "jump.plan")
    assert flown_sequence(jump) == [1, 2, 3, 2, 3, 2, 3, 5, 6]
    survey = mf.read_mission(ROOT / "examples" / "survey.plan")
    assert flown_sequence(survey) == list(range(1, 12))
    assert expected_sequence(survey) == [1] + list(range(3, 12))


def test_rtl_ending_as_arducopter_reports_it():
    """SITL flight 1: TAKEOFF, CHANGE_SPEED, WP, RTL -> REACHED 2, 3, 4, then the disarm."""
    p = Progress(mission((TAKEOFF,), (SPEED, 1, 3), (WP,), (RTL,)))
    assert p.reached(2, 1.0) == [(1, "implied"), (2, "reported")]   # only seq 2 is sent
    assert p.reached(3, 2.0) == [(3, "reported")]
    p.current(4, armed=True)
    assert p.reached(4, 8.0) == [(4, "reported")] and p.complete
    p.current(0, armed=False)               # reset on disarm: MISSION_CURRENT seq 0
    assert p.disarmed(8.1) and [s for s, _, _ in p.done] == [1, 3, 4]


def test_land_ending_is_complete_on_the_disarm():
    """SITL flight 2: ... WP, LAND: REACHED 2, 3, no report for the LAND; after the disarm
    the mission restarts (MISSION_CURRENT 1, "Mission: 1 Takeoff"), maybe before the
    disarmed HEARTBEAT is seen."""
    p = Progress(mission((TAKEOFF,), (SPEED, 1, 3), (WP,), (LAND,)))
    p.reached(2, 1.0)
    p.reached(3, 2.0)
    assert p.final_started and not p.complete
    p.current(1, armed=True)                # the restarted mission, the disarm not yet seen
    assert p.disarmed(5.0)
    assert p.done[-1] == (4, 5.0, "landed") and p.complete


def test_land_started_seen_only_through_mission_current():
    """The WP's report is lost: MISSION_CURRENT showing the final LAND while armed still
    tells that it started."""
    p = Progress(mission((TAKEOFF,), (WP,), (WP,), (LAND,)))
    p.reached(1, 1.0)
    p.reached(2, 2.0)
    assert not p.final_started
    p.current(4, armed=True)
    assert p.final_started
    assert not p.disarmed(9.0)              # item 3 was never done: not complete


def test_disarm_before_the_final_land_started_is_not_complete():
    p = Progress(mission((TAKEOFF,), (WP,), (WP,), (LAND,)))
    p.reached(1, 1.0)
    p.current(2, armed=True)
    p.current(4, armed=False)               # after a disarm: ignored
    assert not p.final_started and not p.disarmed(3.0)


def test_jump_reports_and_duplicates():
    p = Progress(mf.read_mission(ROOT / "examples" / "jump.plan"))
    for k, seq in enumerate([1, 2, 3, 2, 3, 2, 3, 5]):
        assert p.reached(seq, float(k)) == [(seq, "reported")]
        assert p.reached(seq, k + 0.1) == []        # the same report twice
    assert p.reached(2, 20.0) == []                 # stale: no 2 left to fly
    assert p.reached(6, 30.0) == [(6, "reported")] and p.complete
    assert [s for s, _, _ in p.done] == [1, 2, 3, 2, 3, 2, 3, 5, 6]


def test_a_later_report_completes_the_items_before_it():
    """Two items done within one loop: only the later seq is reported."""
    p = Progress(mf.read_mission(ROOT / "examples" / "jump.plan"))
    p.reached(1, 0.0)
    assert p.reached(3, 1.0) == [(2, "implied"), (3, "reported")]
    assert p.reached(3, 5.0) == [(2, "implied"), (3, "reported")]   # second pass
