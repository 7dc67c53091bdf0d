"""tools/estimator_accuracy.py: its statistics and the pairing of estimates with the truth.

Pure functions and the Recorder, fed with pymavlink message objects; no process, no socket.
"""
from __future__ import annotations

import math
import os
import sys
from pathlib import Path

import pytest

os.environ["MAVLINK20"] = "1"   # before pymavlink is imported: it picks the wire version from it
from pymavlink import mavutil  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
import estimator_accuracy as ea  # noqa: E402

ml = mavutil.mavlink
LAT, LON = -353632610, 1491652300          # degE7, ArduPilot's SITL home


def att(roll, pitch, yaw, t_ms=0):
    return ml.MAVLink_attitude_message(t_ms, roll, pitch, yaw, 0.0, 0.0, 0.0)


def sim(roll, pitch, yaw, lat=LAT, lng=LON):
    return ml.MAVLink_simstate_message(roll, pitch, yaw, 0, 0, -9.81, 0, 0, 0, lat, lng)


def gpi(lat, lon):
    return ml.MAVLink_global_position_int_message(0, lat, lon, 594000, 10000, 0, 0, 0, 0)


@pytest.mark.parametrize("a, wrapped", [(0.0, 0.0), (190.0, -170.0), (-190.0, 170.0),
                                        (180.0, -180.0), (359.5, -0.5), (-720.25, -0.25)])
def test_wrap_deg(a, wrapped):
    assert ea.wrap_deg(a) == pytest.approx(wrapped)


def test_attitude_error_wraps_yaw_only():
    r, p, y = ea.attitude_error_deg(att(0.1, -0.2, math.pi - 0.01),
                                    sim(0.09, -0.19, -math.pi + 0.01))
    assert r == pytest.approx(math.degrees(0.01))
    assert p == pytest.approx(math.degrees(-0.01))
    assert y == pytest.approx(math.degrees(-0.02))        # across +-180, not 359 deg


def test_horizontal_error_m():
    assert ea.horizontal_error_m(LAT, LON, LAT, LON) == 0.0
    north = ea.horizontal_error_m(LAT + 1000, LON, LAT, LON)           # 1e-4 deg of latitude
    assert north == pytest.approx(11.131884502145034)
    east = ea.horizontal_error_m(LAT, LON + 1000, LAT, LON)
    assert east == pytest.approx(11.131884502145034 * math.cos(math.radians(-35.363261)))
    both = ea.horizontal_error_m(LAT + 1000, LON + 1000, LAT, LON)
    assert both == pytest.approx(math.hypot(north, east), rel=1e-6)
    # against an ellipsoid (pymap3d): flat earth is good to 0.5 % over such distances
    pymap3d = pytest.importorskip("pymap3d")
    n, e, _ = pymap3d.geodetic2ned((LAT + 1000) / 1e7, (LON + 1000) / 1e7, 0, LAT / 1e7,
                                   LON / 1e7, 0)
    assert both == pytest.approx(math.hypot(n, e), rel=5e-3)


def test_stats():
    s = ea.stats([3.0, -4.0])
    assert s["rms"] == pytest.approx(math.sqrt(12.5))
    assert s["p99"] == pytest.approx(3.99)                     # |errors|, interpolated
    assert (s["max"], s["n"]) == (4.0, 2)
    s = ea.stats(list(range(101)))                             # 0..100
    assert s["p99"] == pytest.approx(99.0)
    assert s["rms"] == pytest.approx(math.sqrt(sum(i * i for i in range(101)) / 101))
    assert ea.stats([]) == {"rms": None, "p99": None, "max": None, "n": 0}


def test_recorder_pairs_each_estimate_with_the_next_truth():
    """The vehicles send SIMSTATE right after ATTITUDE (and GLOBAL_POSITION_INT) of the same
    instant: an estimate is paired with the SIMSTATE that follows it."""
    rec = ea.Recorder()
    rec.feed(att(0.1, 0.0, 0.0, 10))                 # not active: not recorded
    rec.feed(sim(0.0, 0.0, 0.0))
    rec.active = True
    rec.feed(sim(0.0, 0.0, 0.0))                     # no estimate waiting: nothing
    rec.feed(att(0.1, 0.0, 0.0, 30))
    rec.feed(gpi(LAT, LON))
    rec.feed(sim(0.05, 0.0, 0.0, lat=LAT + 100))     # the truth after them counts
    rec.feed(sim(0.0, 0.0, 0.0))                     # and only once
    rec.feed(att(0.3, 0.0, 0.0, 40), armed=False)    # disarmed: not recorded
    rec.feed(sim(0.0, 0.0, 0.0), armed=False)
    assert rec.last_ms == 40                         # vehicle time from every ATTITUDE
    assert len(rec.att) == 1
    assert rec.att[0][0] == pytest.approx(math.degrees(0.05))
    assert rec.pos == [pytest.approx(100 * ea.M_PER_E7)]
    assert rec.n_truth == 3
    s = rec.summary()
    assert s["roll_deg"]["n"] == 1 and s["horizontal_m"]["n"] == 1
    assert s["yaw_deg"]["rms"] == 0.0


def test_recorder_summary_without_samples():
    s = ea.Recorder().summary()
    assert all(s[k]["n"] == 0 for k in ("roll_deg", "pitch_deg", "yaw_deg", "horizontal_m"))
