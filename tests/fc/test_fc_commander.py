"""Commander: arming, modes, refusals (ArduCopter semantics), with no plant."""
import math

import pytest

from fc.flight.commander import Commander
from fc.flight.demands import ControlFeedback, FlyPosition, MotorsIdle, MotorsOff
from fc.commands import (Arm, ConditionYaw, Disarm, FlightMode, GuidedTarget, ManualControl,
                         Result, SetMode, Takeoff)
from fc.params import ParamStore
from fc.status import LandedState
from vehicle.types import SensorSample

FLYING = ControlFeedback(thrust_frac=0.25)  # what the laws did last tick: about a hover


def sample(t=0.0, pos=(0.0, 0.0, 0.0), vel=(0.0, 0.0, 0.0), euler=(0.0, 0.0, 0.0)):
    return SensorSample(t, pos, vel, euler, (0.0, 0.0, 0.0))


def ready(mode=FlightMode.GUIDED):
    c = Commander(ParamStore())
    c.step(sample())
    assert c.handle(SetMode(mode)).ok
    return c


def test_boots_disarmed_in_stabilize_with_motors_off():
    c = Commander(ParamStore())
    assert c.mode == FlightMode.STABILIZE and not c.armed
    assert isinstance(c.step(sample()), MotorsOff)


def test_arm_in_guided_idles_on_ground():
    c = ready()
    assert c.handle(Arm()).ok and c.armed
    assert isinstance(c.step(sample(0.002)), MotorsIdle)
    assert any("Arming" in e.text for e in c.drain_events())


@pytest.mark.parametrize("mode", [FlightMode.LAND, FlightMode.RTL, FlightMode.AUTO,
                                  FlightMode.BRAKE])
def test_disarmed_every_mode_is_taken_and_arming_refuses(mode):
    # Copter::set_mode: "allow switching to any mode if disarmed" (AUTO without a mission
    # too); the arming checks refuse instead, with ArduCopter's texts
    c = ready()
    assert c.handle(SetMode(mode)).ok and c.mode == mode
    c.drain_events()
    r = c.handle(Arm())
    want = "Mode requires mission" if mode == FlightMode.AUTO else f"{mode.name} mode not armable"
    assert r.result == Result.FAILED and r.reason == want and not c.armed
    assert [e.text for e in c.drain_events()] == [f"Arm: {want}"]


def test_mode_lean_and_throttle_are_arm_time_checks_not_in_the_prearm_bit():
    # ArduCopter's PREARM_CHECK bit comes from pre_arm_checks; the mode, the lean and the
    # throttle are only checked on an attempt to arm (AP_Arming_Copter::arm_checks)
    c = ready()
    c.handle(SetMode(FlightMode.RTL))
    assert c.prearm_check() == (True, "")
    assert c.arm_check() == (False, "RTL mode not armable")
    c.handle(SetMode(FlightMode.AUTO))               # no mission: a pre-arm failure
    assert c.prearm_check() == (False, "Mode requires mission")


def test_unknown_mode_fails_with_arducopters_text_and_auto_armed_needs_a_mission():
    c = ready()
    assert c.handle(SetMode(42)).result == Result.FAILED and c.mode == FlightMode.GUIDED
    assert [e.text for e in c.drain_events()] == ["No such mode 42"]
    c.handle(Arm())
    c.drain_events()
    assert c.handle(SetMode(FlightMode.AUTO)).result == Result.FAILED
    assert c.mode == FlightMode.GUIDED
    assert [e.text for e in c.drain_events()] == ["Mode change to AUTO failed: init failed"]


def test_prearm_refuses_leaning_vehicle_unless_forced():
    c = Commander(ParamStore())
    c.step(sample(euler=(0.6, 0.0, 0.0)))
    c.handle(SetMode(FlightMode.GUIDED))
    r = c.handle(Arm())
    assert r.result == Result.FAILED and r.reason == "Leaning" and not c.armed
    assert any(e.text == "Arm: Leaning" for e in c.drain_events())   # ArduCopter's text
    assert c.handle(Arm(force=True)).ok and c.armed


def test_throttle_high_blocks_arming_in_stabilize():
    c = ready(FlightMode.STABILIZE)
    c.handle(ManualControl(0.0, 0.0, 0.8, 0.0))
    r = c.handle(Arm())
    assert r.result == Result.FAILED and r.reason == "Throttle too high"


@pytest.mark.parametrize("alt", [math.nan, math.inf, -1.0, 0.0, 5000.0])
def test_bad_takeoff_altitude_denied_and_nothing_moves(alt):
    c = ready()
    c.handle(Arm())
    r = c.handle(Takeoff(alt))
    assert r.result == Result.DENIED and c.landed == LandedState.ON_GROUND


def test_takeoff_needs_arming_and_guided():
    c = ready()
    assert c.handle(Takeoff(3.0)).result == Result.FAILED
    c.handle(Arm())
    assert c.handle(Takeoff(3.0)).ok and c.landed == LandedState.TAKEOFF
    d = c.step(sample(0.01))
    assert isinstance(d, FlyPosition) and d.setpoint.pos_ned_m == (0.0, 0.0, -3.0)


def test_disarm_in_flight_needs_force():
    c = ready()
    c.handle(Arm())
    c.handle(Takeoff(3.0))
    c.step(sample(0.01, pos=(0, 0, -3.0)), FLYING)
    c.drain_events()
    r = c.handle(Disarm())
    assert r.result == Result.FAILED and c.armed and not r.say   # ArduCopter: no text
    assert c.drain_events() == []
    assert c.handle(Disarm(force=True)).ok and not c.armed
    assert [e.text for e in c.drain_events()] == ["Disarming motors"]


def test_nan_setpoint_denied_and_target_kept():
    c = ready()
    c.handle(Arm())
    c.handle(Takeoff(3.0))
    c.step(sample(0.01, pos=(0, 0, -3.0)), FLYING)
    assert c.handle(GuidedTarget(pos_ned_m=(5.0, 0.0, -3.0))).ok
    r = c.handle(GuidedTarget(pos_ned_m=(math.nan, 0.0, -3.0)))
    assert r.result == Result.DENIED
    d = c.step(sample(0.02, pos=(0, 0, -3.0)), FLYING)
    assert d.setpoint.pos_ned_m == (5.0, 0.0, -3.0)


def test_setpoint_outside_guided_rejected():
    c = ready(FlightMode.LOITER)
    assert c.handle(GuidedTarget(pos_ned_m=(1.0, 0.0, -1.0))).result == Result.TEMPORARILY_REJECTED


def test_velocity_target_times_out_to_hold():
    c = ready()
    c.handle(Arm())
    c.handle(Takeoff(3.0))
    c.step(sample(0.01, pos=(0, 0, -3.0)), FLYING)
    assert c.handle(GuidedTarget(vel_ned_m_s=(1.0, 0.0, 0.0))).ok
    d = c.step(sample(1.0, pos=(1, 0, -3.0)), FLYING)
    assert d.setpoint.pos_ned_m is None and d.setpoint.vel_ned_m_s == (1.0, 0.0, 0.0)
    d = c.step(sample(3.5, pos=(3, 0, -3.0)), FLYING)  # GUID_TIMEOUT = 3 s
    assert d.setpoint.pos_ned_m == (3, 0, -3.0)


def flying_guided(params=None):
    c = Commander(params or ParamStore())
    c.step(sample())
    assert c.handle(SetMode(FlightMode.GUIDED)).ok
    c.handle(Arm())
    c.handle(Takeoff(3.0))
    c.step(sample(0.01, pos=(0, 0, -3.0)), FLYING)
    return c


def yaw_at(c, t):
    d = c.step(sample(t, pos=(0, 0, -3.0)), FLYING)
    return math.degrees(d.setpoint.yaw_rad)


def test_condition_yaw_relative_and_absolute():
    c = flying_guided()
    assert c.handle(ConditionYaw(math.radians(90))).ok
    assert yaw_at(c, 5.0) == pytest.approx(90.0)
    assert c.handle(ConditionYaw(math.radians(30), direction=-1, relative=True)).ok
    assert yaw_at(c, 10.0) == pytest.approx(60.0)
    assert c.handle(ConditionYaw(math.radians(300), direction=1)).ok    # the long way, cw
    assert yaw_at(c, 10.5) == pytest.approx(90.0)
    assert c.handle(ConditionYaw(math.nan)).result == Result.DENIED


def test_condition_yaw_turns_the_target_at_atc_slew_yaw():
    # ArduCopter's AutoYaw::set_fixed_yaw: the target slews at ATC_SLEW_YAW (60 deg/s by
    # default), or at param2 if that is positive and slower
    c = flying_guided()
    assert c.handle(ConditionYaw(math.radians(90))).ok
    assert yaw_at(c, 0.01) == pytest.approx(0.0, abs=1e-9)
    assert yaw_at(c, 0.76) == pytest.approx(45.0)
    assert yaw_at(c, 1.51) == pytest.approx(90.0)
    assert yaw_at(c, 3.0) == pytest.approx(90.0)
    assert c.handle(ConditionYaw(math.radians(30), math.radians(10), relative=True)).ok
    assert yaw_at(c, 4.5) == pytest.approx(105.0)          # 10 deg/s: 1.5 s, 15 deg
    assert c.handle(ConditionYaw(math.radians(0), math.radians(500))).ok
    assert yaw_at(c, 5.0) == pytest.approx(105.0 - 30.0)   # 500 deg/s asked: 60 deg/s
    slow = ParamStore()
    slow.set("ATC_SLEW_YAW", 3000.0)
    c = flying_guided(slow)
    assert c.handle(ConditionYaw(math.radians(90))).ok
    assert yaw_at(c, 1.01) == pytest.approx(30.0)


def test_a_yaw_in_a_guided_target_replaces_a_condition_yaw_turn():
    c = flying_guided()
    assert c.handle(ConditionYaw(math.radians(90))).ok
    assert yaw_at(c, 0.51) == pytest.approx(30.0)
    assert c.handle(GuidedTarget(pos_ned_m=(0.0, 0.0, -3.0), yaw_rad=math.radians(-20))).ok
    assert yaw_at(c, 2.0) == pytest.approx(-20.0)
    assert yaw_at(c, 4.0) == pytest.approx(-20.0)


def test_auto_disarm_after_delay_on_ground():
    c = ready()
    c.handle(Arm())
    c.step(sample(0.1))
    assert c.armed
    c.step(sample(10.2))
    assert not c.armed
