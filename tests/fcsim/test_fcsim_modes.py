"""One closed-loop flight per flight mode, through the in-process plant port (no sockets)."""
import math

import pytest

from fc.commands import (Arm, AttitudeTarget, FlightMode, GuidedTarget, Land, ManualControl,
                         SetMode, Takeoff)
from fc.runtime.flight_controller import FlightController
from fc.runtime.loop import FlightLoop
from fc.status import LandedState
from fcsim.inprocess_port import InProcessPlantPort
from fcsim.scenario import ScenarioLink, TimedCommand
from sitl import Plant
from vehicle.airframe import THESIS_AIRFRAME
from truth import truth_params  # noqa: E402 - the logic flies on the truth


def fly(commands, duration_s, every=None):
    """Fly a list of (t, Command); ``every`` = (t0, t1, command) repeated each tick in [t0, t1)."""
    fc = FlightController(truth_params(), THESIS_AIRFRAME)
    port = InProcessPlantPort(Plant("rigid_body"))
    scen = ScenarioLink([TimedCommand(t, c) for t, c in commands], fc.commander.handle)
    links = [scen]
    if every:
        class Repeater:
            def poll(self, now_s, status):
                for t0, t1, cmd in every:
                    if t0 <= now_s < t1:
                        fc.commander.handle(cmd)
                return 0
            def send_telemetry(self, now_s, status): pass
            def send_statustext(self, st): pass
        links.append(Repeater())
    states = {}

    def on_tick(t, state, cmd):
        states[round(t, 3)] = state
    FlightLoop(fc, port, links, speedup=0, on_tick=on_tick).run(duration_s)
    refused = [(t, c, r) for t, c, r in scen.results if not r.ok]
    assert not refused, refused
    return fc, states


def at(states, t):
    return states[round(t, 3)]


TAKEOFF = [(0.1, SetMode(FlightMode.GUIDED)), (0.2, Arm()), (0.3, Takeoff(3.0))]


def test_guided_takeoff_and_goto():
    fc, st = fly(TAKEOFF + [(5.0, GuidedTarget(pos_ned_m=(3.0, -2.0, -4.0), yaw_rad=1.0))], 14.0)
    s = at(st, 14.0)
    assert math.dist(s.pos_ned_m, (3.0, -2.0, -4.0)) < 0.05 and abs(s.euler_rad[2] - 1.0) < 0.01
    assert fc.commander.landed == LandedState.IN_AIR


def test_guided_attitude_target_leans_and_holds_altitude():
    tgt = AttitudeTarget(0.0, -0.1, 0.0, 0.0, 0.5)  # nose down 0.1 rad, thrust 0.5 = hold altitude
    fc, st = fly(TAKEOFF, 9.0, every=[(5.0, 7.0, tgt)])
    s = at(st, 6.5)
    assert abs(s.euler_rad[1] + 0.1) < 0.01 and abs(s.pos_ned_m[2] + 3.0) < 0.2
    assert s.vel_ned_m_s[0] > 0.5  # leaning forward accelerates north (yaw 0)


def test_loiter_sticks_move_and_release_holds():
    sticks = ManualControl(0.5, 0.0, 0.5, 0.0)  # half forward, throttle centred
    fc, st = fly(TAKEOFF + [(5.0, SetMode(FlightMode.LOITER))], 17.0, every=[(6.0, 8.0, sticks)])
    moved = at(st, 8.0).pos_ned_m[0]
    assert moved > 3.0
    s1, s2 = at(st, 15.0), at(st, 17.0)
    assert math.dist(s1.pos_ned_m, s2.pos_ned_m) < 0.05 and abs(s2.pos_ned_m[2] + 3.0) < 0.1


def test_alt_hold_throttle_climbs_and_holds():
    fc, st = fly(TAKEOFF + [(5.0, SetMode(FlightMode.ALT_HOLD))], 12.0,
                 every=[(5.0, 12.0, ManualControl(0.0, 0.0, 0.5, 0.0)),
                        (6.0, 8.0, ManualControl(0.0, 0.0, 1.0, 0.0))])
    climbed = -at(st, 8.5).pos_ned_m[2]
    assert 6.0 < climbed < 9.0  # 2 s at PILOT_SPEED_UP 2.5 m/s above 3 m
    assert abs(at(st, 12.0).pos_ned_m[2] - at(st, 10.0).pos_ned_m[2]) < 0.1


def test_stabilize_full_throttle_climbs_level():
    cmds = [(0.1, SetMode(FlightMode.STABILIZE)), (0.2, Arm())]
    fc, st = fly(cmds, 3.0, every=[(0.0, 0.15, ManualControl(0.0, 0.0, 0.0, 0.0)),
                                   (0.5, 3.0, ManualControl(0.0, 0.0, 0.6, 0.0))])
    s = at(st, 3.0)
    assert s.pos_ned_m[2] < -1.0 and max(abs(s.euler_rad[0]), abs(s.euler_rad[1])) < 0.02


def test_land_mode_lands_and_disarms():
    fc, st = fly(TAKEOFF + [(5.0, Land())], 16.0)
    assert not fc.commander.armed and fc.commander.landed == LandedState.ON_GROUND
    assert abs(at(st, 16.0).pos_ned_m[2]) < 1e-6


@pytest.mark.parametrize("mode", [FlightMode.BRAKE])
def test_brake_holds_position(mode):
    fc, st = fly(TAKEOFF + [(4.0, GuidedTarget(vel_ned_m_s=(2.0, 0.0, 0.0))),
                            (6.0, SetMode(mode))], 12.0)
    a, b = at(st, 10.0), at(st, 12.0)
    assert math.dist(a.pos_ned_m, b.pos_ned_m) < 0.05


def _square_mission():
    from fc.flight.mission_items import Mission, MissionCmd, MissionItem
    pts = [(10.0, 0.0, -5.0), (10.0, 10.0, -5.0), (0.0, 10.0, -5.0)]
    items = [MissionItem(1, MissionCmd.NAV_TAKEOFF, (0.0, 0.0, -5.0), keep_xy=True)]
    items += [MissionItem(i + 2, MissionCmd.NAV_WAYPOINT, p) for i, p in enumerate(pts)]
    items.append(MissionItem(5, MissionCmd.NAV_LAND, (0.0, 10.0, 0.0)))
    return Mission(tuple(items))


def test_auto_pause_in_loiter_and_resume_continues_from_the_current_item():
    from fc.commands import LoadMission, StartMission
    fc = FlightController(truth_params(), THESIS_AIRFRAME)
    port = InProcessPlantPort(Plant("rigid_body"))
    cmds = [(0.05, LoadMission(_square_mission())), (0.1, SetMode(FlightMode.GUIDED)),
            (0.2, Arm()), (0.3, StartMission()), (7.0, SetMode(FlightMode.LOITER)),
            (12.0, SetMode(FlightMode.AUTO))]
    scen = ScenarioLink([TimedCommand(t, c) for t, c in cmds], fc.commander.handle)
    reached, states = [], {}

    class Recorder:
        def poll(self, now_s, status): return 0
        def send_telemetry(self, now_s, status): pass
        def send_statustext(self, st): pass
        def send_mission_item_reached(self, seq): reached.append((round(now[0], 3), seq))

    now = [0.0]

    def on_tick(t, state, cmd):
        now[0] = t
        states[round(t, 3)] = state
    FlightLoop(fc, port, [scen, Recorder()], speedup=0, on_tick=on_tick).run(60.0)
    assert all(r.ok for _, _, r in scen.results), scen.results
    seqs = [s for _, s in reached]
    # nothing repeated or skipped across the pause; the final LAND is not reported (it
    # disarms instead, as ArduCopter's verify_land)
    assert seqs == [1, 2, 3, 4], reached
    paused = [at(states, t).pos_ned_m for t in (9.0, 11.9)]
    assert math.dist(*paused) < 0.3  # LOITER held (braked to its stopping point) while paused
    assert not fc.commander.armed and fc.commander.landed == LandedState.ON_GROUND
    assert math.dist(at(states, 60.0).pos_ned_m[:2], (0.0, 10.0)) < 0.5
