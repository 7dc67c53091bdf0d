"""Mission executor (AUTO): pure, driven by a kinematic vehicle (no plant, no clock)."""
import math

from hypothesis import given, settings, strategies as st

from fc.laws.command_filter import sqrt_controller
from fc.flight.demands import FlyPosition
from fc.flight.mission import MissionExecutor
from fc.flight.mission_types import Descend, MissionStep
from fc.flight.mission_items import Mission, MissionCmd as C, MissionItem
from fc.params import ParamStore
from vehicle.frames import wrap_pi
from vehicle.types import SensorSample

DT = 0.02
HOME = (0.0, 0.0, 0.0)
NAN = math.nan


def mission(*specs):
    """specs: (command, pos or None, params...) -> Mission with seq 1..N."""
    items = []
    for i, spec in enumerate(specs, start=1):
        cmd, pos, *params = spec
        params = tuple(params) + (0.0,) * (4 - len(params))
        items.append(MissionItem(i, cmd, pos, params))
    return Mission(tuple(items))


class Vehicle:
    """Perfect velocity tracking of what the position loop would command (first order)."""

    def __init__(self, params, pos=(0.0, 0.0, -10.0), yaw=0.0):
        self.p = params
        self.pos = pos
        self.vel = (0.0, 0.0, 0.0)
        self.yaw = yaw
        self.on_ground = pos[2] >= 0.0
        self.t = 0.0
        self.max_ff_excess = 0.0

    def sample(self):
        return SensorSample(self.t, self.pos, self.vel, (0.0, 0.0, self.yaw), (0.0, 0.0, 0.0))

    def apply(self, step: MissionStep):
        g = self.p.get
        kp, a = g("PSC_POSXY_P"), 0.5 * g("WPNAV_ACCEL") / 100.0
        up, dn = g("WPNAV_SPEED_UP") / 100.0, g("WPNAV_SPEED_DN") / 100.0
        d = step.demand
        yaw_target = None
        if isinstance(d, FlyPosition):
            sp = d.setpoint
            ff = sp.vel_ned_m_s
            assert all(math.isfinite(x) for x in (*sp.pos_ned_m, *ff))
            self.max_ff_excess = max(self.max_ff_excess, math.hypot(ff[0], ff[1]) - d.speed_m_s)
            en, ee = sp.pos_ned_m[0] - self.pos[0], sp.pos_ned_m[1] - self.pos[1]
            dist = math.hypot(en, ee)
            sc = sqrt_controller(dist, kp, a) / dist if dist > 1e-9 else 0.0
            vn, ve = ff[0] + sc * en, ff[1] + sc * ee
            h = math.hypot(vn, ve)
            if h > d.speed_m_s:
                vn, ve = vn * d.speed_m_s / h, ve * d.speed_m_s / h
            vd = max(-up, min(dn, ff[2] + 1.0 * (sp.pos_ned_m[2] - self.pos[2])))
            yaw_target = sp.yaw_rad
        elif isinstance(d, Descend):
            en, ee = d.n_m - self.pos[0], d.e_m - self.pos[1]
            vn, ve, vd = kp * en, kp * ee, g("LAND_SPEED") / 100.0
            yaw_target = d.yaw_rad
        else:
            vn = ve = vd = 0.0
        if self.on_ground and vd >= 0.0:
            vn = ve = vd = 0.0
        n, e, z = self.pos[0] + vn * DT, self.pos[1] + ve * DT, self.pos[2] + vd * DT
        if z >= 0.0:
            z, vd = 0.0, 0.0
            self.on_ground = True
        else:
            self.on_ground = False
        self.pos, self.vel = (n, e, z), (vn, ve, vd)
        if yaw_target is not None:
            err = wrap_pi(yaw_target - self.yaw)
            self.yaw = wrap_pi(self.yaw + max(-math.radians(90) * DT, min(math.radians(90) * DT, err)))
        self.t += DT


def run(ex, veh, t_max, until=None, home=HOME, speed=5.0):
    """Step until t_max (or until(step) is true); returns the log of (t, pos, vel, step)."""
    log = []
    while veh.t < t_max:
        st_ = ex.step(veh.sample(), home, speed, veh.on_ground)
        log.append((veh.t, veh.pos, veh.vel, st_))
        veh.apply(st_)
        if until is not None and until(st_):
            break
    return log


def reached(log):
    return [s for *_, step in log for s in step.reached]


def texts(log):
    return [t for *_, step in log for t in step.texts]


def first_time(log, pred):
    return next(t for t, pos, vel, step in log if pred(t, pos, vel, step))


def speed_xy(vel):
    return math.hypot(vel[0], vel[1])


# ----------------------------------------------------------------------------- waypoints
def test_square_reaches_each_waypoint_in_order():
    p = ParamStore()
    corners = [(20.0, 0.0, -10.0), (20.0, 20.0, -10.0), (0.0, 20.0, -10.0), (0.0, 0.0, -10.0)]
    ex = MissionExecutor(mission(*[(C.NAV_WAYPOINT, c) for c in corners]), p)
    assert ex.current_seq == 0 and not ex.finished
    veh = Vehicle(p)
    log = run(ex, veh, 60.0, until=lambda s: ex.finished)
    assert reached(log) == [1, 2, 3, 4]
    assert ex.finished and "Mission: 4 WP" in texts(log)
    assert "Reached command #3" in texts(log)
    for seq, corner in enumerate(corners, start=1):
        t, pos, *_ = next(e for e in log if seq in e[3].reached)
        assert math.dist(pos, corner) <= 2.0 + 1e-9
    # fast waypoints (next is a waypoint, no hold) are passed without stopping, slowed for
    # the 90° turn (corner speed sqrt(a·R) = 1.58 m/s at the corner); the last one is a stop
    t2, _, vel2, _ = next(e for e in log if 2 in e[3].reached)
    assert 1.5 < speed_xy(vel2) < 4.0
    assert math.dist(veh.pos, corners[-1]) < 2.0
    # the vehicle stays near the legs (corners cut inside the acceptance radius only)
    assert all(min(abs(pos[0]), abs(pos[0] - 20), abs(pos[1]), abs(pos[1] - 20)) < 2.5
               for _, pos, *_ in log)
    assert veh.max_ff_excess <= 1e-9
    # finished: no demand (the commander holds), stays finished
    st_ = ex.step(veh.sample(), HOME, 5.0, False)
    assert st_.demand is None and ex.finished and st_.reached == ()


def test_leg_speed_and_heading_follow_the_leg():
    p = ParamStore()
    ex = MissionExecutor(mission((C.NAV_WAYPOINT, (0.0, 40.0, -10.0))), p)
    veh = Vehicle(p)
    log = run(ex, veh, 30.0, until=lambda s: ex.finished)
    cruise = max(speed_xy(v) for _, _, v, _ in log)
    assert 4.5 < cruise <= 5.0 + 1e-9
    assert math.isclose(log[5][3].yaw_rad, math.pi / 2)  # facing east, towards the waypoint
    assert abs(veh.pos[1] - 40.0) < 2.0


def test_waypoint_hold_time_honoured_at_the_point():
    p = ParamStore()
    wp1 = (20.0, 0.0, -10.0)
    ex = MissionExecutor(mission((C.NAV_WAYPOINT, wp1, 3.0), (C.NAV_WAYPOINT, (20.0, 20.0, -10.0))), p)
    veh = Vehicle(p)
    log = run(ex, veh, 40.0, until=lambda s: ex.finished)
    assert reached(log) == [1, 2]
    t_in = first_time(log, lambda t, pos, v, s: math.dist(pos, wp1) <= 2.0)
    t_done = first_time(log, lambda t, pos, v, s: 1 in s.reached)
    assert t_done - t_in >= 3.0 - 1e-9
    # it stops at the point: near it and slow for the end of the hold
    near = [(pos, v) for t, pos, v, s in log if t_done - 1.5 <= t < t_done]
    assert all(math.dist(pos, wp1) < 0.3 and speed_xy(v) < 0.3 for pos, v in near)
    assert all(math.dist(pos, wp1) <= 2.0 + 1e-6 for t, pos, v, s in log if t_in <= t <= t_done)


def test_acceptance_radius_param2():
    p = ParamStore()
    wp = (30.0, 0.0, -10.0)
    ex = MissionExecutor(mission((C.NAV_WAYPOINT, wp, 0.0, 8.0),
                                 (C.NAV_WAYPOINT, (30.0, 30.0, -10.0))), p)
    veh = Vehicle(p)
    log = run(ex, veh, 30.0, until=lambda s: 1 in s.reached)
    assert 7.0 < math.dist(log[-1][1], wp) <= 8.0


def test_loiter_time_holds_then_continues():
    p = ParamStore()
    pt = (10.0, 0.0, -10.0)
    ex = MissionExecutor(mission((C.NAV_LOITER_TIME, pt, 4.0), (C.NAV_WAYPOINT, (10.0, 10.0, -10.0))), p)
    veh = Vehicle(p)
    log = run(ex, veh, 40.0, until=lambda s: ex.finished)
    assert reached(log) == [1, 2]
    t_in = first_time(log, lambda t, pos, v, s: math.dist(pos, pt) <= 2.0)
    t_done = first_time(log, lambda t, pos, v, s: 1 in s.reached)
    assert t_done - t_in >= 4.0 - 1e-9


def test_loiter_unlimited_never_advances():
    p = ParamStore()
    pt = (10.0, 5.0, -12.0)
    ex = MissionExecutor(mission((C.NAV_LOITER_UNLIM, pt), (C.NAV_WAYPOINT, (0.0, 0.0, -10.0))), p)
    veh = Vehicle(p)
    log = run(ex, veh, 40.0)
    assert reached(log) == [] and not ex.finished and ex.current_seq == 1
    assert math.dist(veh.pos, pt) < 0.05


# ----------------------------------------------------------------------------- DO_JUMP
def jump_mission(repeat, target=1):
    """WP1 WP2 JUMP(target, repeat) WP3 -- seqs 1 2 3 4 (WP3 is seq 4)."""
    return mission((C.NAV_WAYPOINT, (10.0, 0.0, -10.0)), (C.NAV_WAYPOINT, (10.0, 10.0, -10.0)),
                   (C.DO_JUMP, None, float(target), float(repeat)),
                   (C.NAV_WAYPOINT, (0.0, 0.0, -10.0)))


def test_do_jump_repeats_the_right_items():
    p = ParamStore()
    ex = MissionExecutor(jump_mission(2), p)
    veh = Vehicle(p)
    log = run(ex, veh, 200.0, until=lambda s: ex.finished)
    assert reached(log) == [1, 2, 1, 2, 1, 2, 4]
    assert ex.finished
    # restarting resets the counters
    ex.start()
    log = run(ex, veh, veh.t + 200.0, until=lambda s: ex.finished)
    assert reached(log) == [1, 2, 1, 2, 1, 2, 4]


def test_do_jump_zero_repeats_and_forever():
    p = ParamStore()
    ex = MissionExecutor(jump_mission(0), p)
    log = run(ex, Vehicle(p), 100.0, until=lambda s: ex.finished)
    assert reached(log) == [1, 2, 4]
    ex = MissionExecutor(jump_mission(-1), p)
    log = run(ex, Vehicle(p), 80.0)
    seqs = reached(log)
    assert not ex.finished and 4 not in seqs and len(seqs) >= 8
    assert seqs[:6] == [1, 2, 1, 2, 1, 2]


def test_do_jump_to_missing_item_is_skipped_with_text():
    p = ParamStore()
    ex = MissionExecutor(jump_mission(2, target=42), p)
    log = run(ex, Vehicle(p), 100.0, until=lambda s: ex.finished)
    assert reached(log) == [1, 2, 4]
    assert any("jump" in t and "#42" in t for t in texts(log))


def test_resume_and_set_current_keep_jump_counters():
    p = ParamStore()
    ex = MissionExecutor(jump_mission(1), p)
    veh = Vehicle(p)
    log = run(ex, veh, 100.0, until=lambda s: 2 in s.reached)  # first pass done, jump next
    log += run(ex, veh, veh.t + 100.0, until=lambda s: 1 in s.reached)  # jumped back once
    ex.resume()  # e.g. AUTO re-entered: continues at the current item, the jump is used up
    log += run(ex, veh, veh.t + 100.0, until=lambda s: ex.finished)
    assert reached(log) == [1, 2, 1, 2, 4]


# ----------------------------------------------------------------------------- DO / CONDITION
def test_do_change_speed_changes_following_legs():
    p = ParamStore()
    ex = MissionExecutor(mission((C.NAV_WAYPOINT, (30.0, 0.0, -10.0)),
                                 (C.DO_CHANGE_SPEED, None, 1.0, 2.0, -1.0),
                                 (C.NAV_WAYPOINT, (30.0, 40.0, -10.0)),
                                 (C.DO_CHANGE_SPEED, None, 1.0, -1.0),  # -1: no change
                                 (C.NAV_WAYPOINT, (0.0, 40.0, -10.0))), p)
    veh = Vehicle(p)
    log = run(ex, veh, 120.0, until=lambda s: ex.finished)
    # DO commands are reported reached too, when verified (ArduCopter's verify_command)
    assert reached(log) == [1, 2, 3, 4, 5]
    assert "Mission: 2 ChangeSpeed" in texts(log)
    t1 = first_time(log, lambda t, pos, v, s: 1 in s.reached)
    leg1 = [speed_xy(v) for t, _, v, s in log if t < t1]
    later = [(speed_xy(v), s.speed_m_s) for t, _, v, s in log if t > t1 + 0.1]
    assert max(leg1) > 4.5
    assert max(v for v, _ in later) <= 2.0 + 1e-9 and all(sp == 2.0 for _, sp in later)
    assert isinstance(log[-2][3].demand, FlyPosition) and log[-2][3].demand.speed_m_s == 2.0
    # a new start resets the speed to the commander's
    ex.start()
    assert ex.step(veh.sample(), HOME, 5.0, False).speed_m_s == 5.0


def test_do_commands_before_first_nav_run_at_start():
    p = ParamStore()
    ex = MissionExecutor(mission((C.DO_CHANGE_SPEED, None, 1.0, 3.0),
                                 (C.NAV_WAYPOINT, (30.0, 0.0, -10.0))), p)
    veh = Vehicle(p)
    log = run(ex, veh, 60.0, until=lambda s: ex.finished)
    assert ex.current_seq == 2 and reached(log) == [1, 2]
    assert max(speed_xy(v) for _, _, v, _ in log) <= 3.0 + 1e-9
    assert log[0][3].speed_m_s == 3.0


def test_condition_delay_gates_the_following_do_commands():
    p = ParamStore()
    ex = MissionExecutor(mission((C.NAV_WAYPOINT, (10.0, 0.0, -10.0)),
                                 (C.CONDITION_DELAY, None, 3.0),
                                 (C.DO_CHANGE_SPEED, None, 1.0, 1.5),
                                 (C.NAV_WAYPOINT, (10.0, 60.0, -10.0))), p)
    veh = Vehicle(p)
    log = run(ex, veh, 120.0, until=lambda s: ex.finished)
    assert reached(log) == [1, 2, 3, 4]
    t1 = first_time(log, lambda t, pos, v, s: 1 in s.reached)
    t_delay = first_time(log, lambda t, pos, v, s: 2 in s.reached)   # when the delay is over
    assert 3.0 - 1e-9 <= t_delay - t1 <= 3.0 + 2 * DT
    t_speed = first_time(log, lambda t, pos, v, s: s.speed_m_s == 1.5)
    assert 3.0 - 1e-9 <= t_speed - t1 <= 3.0 + 2 * DT
    # the vehicle flies on during the delay (AP_Mission: conditions gate DO items, not NAV)
    during = [speed_xy(v) for t, _, v, s in log if t1 + 1.5 < t < t1 + 2.9]
    assert min(during) > 3.0
    assert max(speed_xy(v) for t, _, v, s in log if t > t_speed + 0.1) <= 1.5 + 1e-9


def test_unfinished_condition_is_dropped_when_its_nav_completes():
    p = ParamStore()
    ex = MissionExecutor(mission((C.NAV_WAYPOINT, (10.0, 0.0, -10.0)),
                                 (C.CONDITION_DELAY, None, 30.0),
                                 (C.DO_CHANGE_SPEED, None, 1.0, 1.5),
                                 (C.NAV_WAYPOINT, (10.0, 20.0, -10.0)),
                                 (C.NAV_WAYPOINT, (0.0, 20.0, -10.0))), p)
    log = run(ex, Vehicle(p), 120.0, until=lambda s: ex.finished)
    assert reached(log) == [1, 4, 5]
    assert all(s.speed_m_s == 5.0 for *_, s in log)


def test_condition_yaw_slews_and_gates():
    p = ParamStore()
    ex = MissionExecutor(mission((C.CONDITION_YAW, None, 90.0, 45.0, 1.0, 0.0),
                                 (C.DO_CHANGE_SPEED, None, 1.0, 2.0),
                                 (C.NAV_LOITER_UNLIM, (0.0, 0.0, -10.0))), p)
    veh = Vehicle(p, yaw=0.0)
    log = run(ex, veh, 6.0)
    yaws = [s.yaw_rad for *_, s in log]
    assert math.isclose(yaws[-1], math.pi / 2)
    t_90 = first_time(log, lambda t, pos, v, s: math.isclose(s.yaw_rad, math.pi / 2))
    assert 1.9 <= t_90 <= 2.1  # 90 deg at 45 deg/s
    assert all(b >= a - 1e-12 for a, b in zip(yaws, yaws[1:]))  # clockwise, monotonic
    t_speed = first_time(log, lambda t, pos, v, s: s.speed_m_s == 2.0)
    assert t_speed >= t_90  # the speed change waited for the heading
    assert abs(wrap_pi(veh.yaw - math.pi / 2)) < math.radians(2)


def test_condition_yaw_without_a_rate_turns_at_atc_slew_yaw():
    # param2 0: the default rate, ATC_SLEW_YAW (60 deg/s); a faster param2 is capped by it
    for rate_deg_s, slew_cdeg_s, want_s in ((0.0, 6000.0, 1.5), (200.0, 6000.0, 1.5),
                                            (0.0, 3000.0, 3.0)):
        p = ParamStore()
        p.set("ATC_SLEW_YAW", slew_cdeg_s)
        ex = MissionExecutor(mission((C.CONDITION_YAW, None, 90.0, rate_deg_s, 0.0, 0.0),
                                     (C.NAV_LOITER_UNLIM, (0.0, 0.0, -10.0))), p)
        log = run(ex, Vehicle(p, yaw=0.0), 5.0)
        t_90 = first_time(log, lambda t, pos, v, s: math.isclose(s.yaw_rad, math.pi / 2))
        assert want_s - 0.05 <= t_90 <= want_s + 0.05


def test_condition_yaw_relative_counter_clockwise():
    p = ParamStore()
    ex = MissionExecutor(mission((C.CONDITION_YAW, None, 30.0, 0.0, -1.0, 1.0),
                                 (C.NAV_LOITER_UNLIM, None)), p)
    veh = Vehicle(p, yaw=math.radians(10))
    log = run(ex, veh, 2.0)
    assert math.isclose(log[-1][3].yaw_rad, math.radians(-20), abs_tol=1e-9)


# ----------------------------------------------------------------------------- takeoff / land / RTL
def test_takeoff_from_ground_climbs_at_current_xy():
    p = ParamStore()
    ex = MissionExecutor(mission((C.NAV_TAKEOFF, (50.0, 50.0, -8.0)),
                                 (C.NAV_WAYPOINT, (3.0, 14.0, -8.0))), p)
    veh = Vehicle(p, pos=(3.0, 4.0, 0.0))
    assert veh.on_ground
    log = run(ex, veh, 30.0, until=lambda s: 1 in s.reached)
    assert reached(log) == [1]
    assert abs(veh.pos[2] + 8.0) < 0.1 + 1e-9
    assert all(abs(pos[0] - 3.0) < 1e-9 and abs(pos[1] - 4.0) < 1e-9 for _, pos, *_ in log)
    d = log[0][3].demand
    assert isinstance(d, FlyPosition) and d.setpoint.pos_ned_m == (3.0, 4.0, -8.0)
    log = run(ex, veh, veh.t + 30.0, until=lambda s: ex.finished)
    assert reached(log) == [2]


def test_takeoff_already_higher_is_reached_at_once():
    p = ParamStore()
    ex = MissionExecutor(mission((C.NAV_TAKEOFF, None), (C.NAV_TAKEOFF, (0.0, 0.0, -5.0)),
                                 (C.NAV_LOITER_UNLIM, None)), p)
    veh = Vehicle(p, pos=(1.0, 2.0, -20.0))
    st_ = ex.step(veh.sample(), HOME, 5.0, False)
    assert st_.reached == (2,) and ex.current_seq == 3  # item 1 (no altitude) skipped
    assert any("skipped" in t for t in st_.texts)
    assert st_.demand.setpoint.pos_ned_m == (1.0, 2.0, -20.0)  # stays up, does not descend


def test_land_flies_over_the_point_then_descends_and_finishes_when_landed():
    p = ParamStore()
    ex = MissionExecutor(mission((C.NAV_LAND, (15.0, 5.0, 0.0))), p)
    veh = Vehicle(p, pos=(0.0, 0.0, -10.0))
    log = run(ex, veh, 60.0, until=lambda s: ex.finished)
    assert reached(log) == [1] and ex.finished
    t_desc = first_time(log, lambda t, pos, v, s: isinstance(s.demand, Descend))
    assert all(abs(pos[2] + 10.0) < 1e-6 for t, pos, *_ in log if t < t_desc)
    desc = [s.demand for t, _, _, s in log if t >= t_desc and s.demand is not None]
    assert all(isinstance(d, Descend) and (d.n_m, d.e_m) == (15.0, 5.0) for d in desc)
    assert veh.on_ground and math.hypot(veh.pos[0] - 15.0, veh.pos[1] - 5.0) < 0.05
    # not finished before touchdown
    assert not any(s.demand is None for t, pos, v, s in log if pos[2] < -0.01)


def test_land_keep_xy_descends_where_it_is():
    p = ParamStore()
    item = MissionItem(1, C.NAV_LAND, (0.0, 0.0, 0.0), keep_xy=True)
    ex = MissionExecutor(Mission((item,)), p)
    veh = Vehicle(p, pos=(7.0, -3.0, -4.0))
    st_ = ex.step(veh.sample(), HOME, 5.0, False)
    assert isinstance(st_.demand, Descend) and (st_.demand.n_m, st_.demand.e_m) == (7.0, -3.0)


def phase_times(log_phases):
    """{phase: first time} from [(t, phase)] (the executor's nav_phase after each step)."""
    out = {}
    for t, ph in log_phases:
        out.setdefault(ph, t)
    return out


def test_rtl_climbs_returns_loiters_and_lands_at_home():
    p = ParamStore(overrides={"RTL_ALT": 1500.0, "RTL_LOIT_TIME": 2000.0})
    home = (2.0, 1.0, 0.0)
    ex = MissionExecutor(mission((C.NAV_RETURN_TO_LAUNCH, None)), p)
    veh = Vehicle(p, pos=(30.0, 0.0, -5.0))
    phases = []
    log = run(ex, veh, 120.0, until=lambda s: (phases.append((veh.t, ex.nav_phase)),
                                               ex.finished)[1], home=home)
    assert reached(log) == [1] and ex.finished
    assert [t for t in texts(log) if t.startswith("RTL")] == []   # ArduCopter says nothing
    at = phase_times(phases)
    assert list(at)[:4] == ["climb", "return", "loiter", "land"]
    climb = [pos for t, pos, *_ in log if t < at["return"]]
    assert all(pos[:2] == (30.0, 0.0) for pos in climb)
    assert abs(climb[-1][2] + 15.0) < 0.25
    assert at["land"] - at["loiter"] >= 2.0 - 1e-9
    assert all(abs(pos[2] + 15.0) < 0.2 for t, pos, *_ in log if at["return"] <= t < at["land"])
    assert isinstance(next(s for t, _, _, s in log if t > at["land"]).demand, Descend)
    assert veh.on_ground and math.hypot(veh.pos[0] - 2.0, veh.pos[1] - 1.0) < 0.1


def test_rtl_above_rtl_alt_does_not_climb():
    p = ParamStore()
    ex = MissionExecutor(mission((C.NAV_RETURN_TO_LAUNCH, None)), p)
    veh = Vehicle(p, pos=(10.0, 0.0, -30.0))
    phases = []
    log = run(ex, veh, 3.0, until=lambda s: phases.append((veh.t, ex.nav_phase)))
    assert "return" in phase_times(phases) and all(abs(pos[2] + 30.0) < 1e-6 for _, pos, *_ in log)


# ----------------------------------------------------------------------------- set_current
def square():
    return mission((C.NAV_WAYPOINT, (10.0, 0.0, -10.0)), (C.NAV_WAYPOINT, (10.0, 10.0, -10.0)),
                   (C.DO_CHANGE_SPEED, None, 1.0, 3.0),
                   (C.NAV_WAYPOINT, (0.0, 10.0, -10.0)), (C.NAV_WAYPOINT, (0.0, 0.0, -10.0)))


def test_set_current_resumes_at_an_item():
    p = ParamStore()
    ex = MissionExecutor(square(), p)
    veh = Vehicle(p)
    log = run(ex, veh, 60.0, until=lambda s: 1 in s.reached)
    assert ex.set_current(5) and ex.current_seq == 5
    log += run(ex, veh, veh.t + 60.0, until=lambda s: ex.finished)
    assert reached(log) == [1, 5]
    # invalid seqs are refused and change nothing
    assert not ex.set_current(6) and not ex.set_current(-1) and ex.finished
    # a non-NAV item: start there (its DO command runs) with the next NAV item as current
    assert ex.set_current(3) and ex.current_seq == 4 and not ex.finished
    log = run(ex, veh, veh.t + 60.0, until=lambda s: ex.finished)
    assert reached(log) == [3, 4, 5] and log[0][3].speed_m_s == 3.0


def test_start_at_seq():
    p = ParamStore()
    ex = MissionExecutor(square(), p)
    ex.start(2)
    log = run(ex, Vehicle(p), 60.0, until=lambda s: ex.finished)
    assert reached(log) == [2, 3, 4, 5]


# ----------------------------------------------------------------------------- robustness
def test_bad_items_never_crash():
    p = ParamStore()
    bad = mission((C.NAV_WAYPOINT, (NAN, 0.0, -10.0)),
                  (C.DO_JUMP, None, NAN, 3.0),
                  (C.DO_CHANGE_SPEED, None, 1.0, NAN),
                  (C.DO_CHANGE_SPEED, None, 1.0, 1e9),
                  (C.CONDITION_YAW, None, NAN, NAN, NAN, NAN),
                  (C.CONDITION_DELAY, None, math.inf),
                  (C.NAV_WAYPOINT, (5.0, 0.0, -10.0), NAN, NAN, NAN, NAN),
                  (C.DO_JUMP, None, 3.0, -1.0),  # jump forever to DO items only
                  (C.NAV_LOITER_TIME, None, NAN))
    ex = MissionExecutor(bad, p)
    log = run(ex, Vehicle(p), 20.0, until=lambda s: ex.finished)
    assert [s for s in reached(log) if s in (1, 7, 9)][0] == 7   # the first NAV reached
    assert all(s.speed_m_s == 5.0 for *_, s in log)
    empty = MissionExecutor(Mission(), p)
    st_ = empty.step(Vehicle(p).sample(), HOME, 5.0, False)
    assert empty.finished and st_.demand is None and not empty.set_current(1)


def test_jump_loop_without_progress_is_bounded_per_tick():
    p = ParamStore()
    ex = MissionExecutor(mission((C.NAV_WAYPOINT, None), (C.DO_JUMP, None, 1.0, -1.0)), p)
    veh = Vehicle(p)
    st_ = ex.step(veh.sample(), HOME, 5.0, False)  # every WP is "here": must not hang
    assert len(st_.reached) > 0 and isinstance(st_.demand, FlyPosition) and not ex.finished


vec = st.tuples(*[st.floats(-200, 200)] * 3)


@settings(max_examples=300, deadline=None)
@given(vec, vec, vec, st.floats(0.1, 20.0), st.booleans())
def test_carrot_and_feed_forward_bounded_and_finite(origin, target, pos, speed, fast):
    ex = MissionExecutor(Mission(), ParamStore())
    carrot, ff = ex.track(origin, target, pos, speed, fast)
    assert all(math.isfinite(x) for x in (*carrot, *ff))
    assert math.hypot(ff[0], ff[1]) <= speed + 1e-9
    # the carrot lies on the segment
    seg = math.dist(origin, target)
    assert math.dist(origin, carrot) + math.dist(carrot, target) <= seg + 1e-6
    if seg > 1e-6:  # the feed-forward points along the leg
        dot = sum((target[i] - origin[i]) * ff[i] for i in range(3))
        assert dot >= -1e-9
