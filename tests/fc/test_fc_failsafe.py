"""Failsafe decisions (fc.safety.failsafe): GCS heartbeat, battery, geofence."""
import math

import pytest

from fc.flight.demands import ControlFeedback
from fc.commands import FlightMode
from fc.safety.failsafe import FailsafeState, Situation, check_battery, check_fence, check_gcs
from fc.params import ParamStore
from vehicle.types import SensorSample

FLYING = ControlFeedback(thrust_frac=0.25)  # what the laws did last tick: about a hover


def sample(t=0.0, v=12.4, used=100.0, pos=(0.0, 0.0, -5.0)):
    return SensorSample(t, pos, (0, 0, 0), (0, 0, 0), (0, 0, 0), battery_v=v, battery_used_mah=used)


AIR = dict(armed=True, on_ground=False, landing=False)


def sit(mode=FlightMode.GUIDED, **kw):
    return Situation(mode, **{**AIR, **kw})


@pytest.mark.parametrize("enable,mode,options,expected,text", [
    (1, FlightMode.GUIDED, 16, FlightMode.RTL, "GCS Failsafe"),
    (5, FlightMode.GUIDED, 16, FlightMode.LAND, "GCS Failsafe"),
    (2, FlightMode.GUIDED, 16, FlightMode.RTL, "GCS Failsafe"),    # 2: removed, treated as RTL
    (7, FlightMode.AUTO, 16, FlightMode.BRAKE, "GCS Failsafe"),
    (1, FlightMode.AUTO, 2, None, "GCS Failsafe - Continuing Auto Mode"),
    (1, FlightMode.LOITER, 16, None, "GCS Failsafe - Continuing Pilot Control"),
    (1, FlightMode.ALT_HOLD, 0, FlightMode.RTL, "GCS Failsafe"),
    (1, FlightMode.LAND, 16, FlightMode.RTL, "GCS Failsafe"),      # ArduCopter: RTL from LAND
])
def test_gcs_lost_after_timeout_then_cleared(enable, mode, options, expected, text):
    p = ParamStore(overrides={"FS_GCS_ENABLE": enable, "FS_GCS_TIMEOUT": 5, "FS_OPTIONS": options})
    st, act = check_gcs(FailsafeState(), 4.9, p, sit(mode))
    assert act is None and not st.gcs_lost
    st, act = check_gcs(st, 5.1, p, sit(mode))
    assert st.gcs_lost and act.mode == expected and act.text == text and not act.disarm
    st, act = check_gcs(st, 6.0, p, sit(mode))  # latched, no repeated action
    assert act is None
    st, act = check_gcs(st, 0.2, p, sit(mode))
    assert not st.gcs_lost and act.mode is None and act.text == "GCS Failsafe Cleared"


def test_gcs_failsafe_disarmed_on_the_ground_landing_and_its_latch():
    p = ParamStore(overrides={"FS_GCS_TIMEOUT": 5})
    st, act = check_gcs(FailsafeState(), 6.0, p, sit(armed=False, on_ground=True))
    assert st.gcs_lost and act.text == "GCS Failsafe" and act.mode is None and not act.disarm
    st, act = check_gcs(st, 0.5, p, sit(armed=False, on_ground=True))   # cleared disarmed too
    assert not st.gcs_lost and act.text == "GCS Failsafe Cleared"
    _, act = check_gcs(FailsafeState(), 6.0, p, sit(on_ground=True))
    assert act.disarm and act.texts_after == ("GCS Failsafe - Disarming",)
    p.set("FS_OPTIONS", 8)
    _, act = check_gcs(FailsafeState(), 6.0, p, sit(FlightMode.RTL, landing=True))
    assert act.mode == FlightMode.LAND and act.text == "GCS Failsafe - Continuing Landing"
    # FS_GCS_ENABLE 0 stops the check where it is: a failsafe already on stays on
    p.set("FS_GCS_ENABLE", 0)
    st, act = check_gcs(FailsafeState(gcs_lost=True), 0.1, p, sit())
    assert st.gcs_lost and act is None


def test_gcs_failsafe_needs_a_first_heartbeat_and_can_be_off():
    p = ParamStore()
    assert check_gcs(FailsafeState(), None, p, sit()) == (FailsafeState(), None)
    p.set("FS_GCS_ENABLE", 0)
    assert check_gcs(FailsafeState(), 100.0, p, sit())[1] is None


def test_battery_low_needs_the_timer_then_rtl_and_critical_lands_and_it_latches():
    p = ParamStore(overrides={"BATT_LOW_VOLT": 11.0, "BATT_CRT_VOLT": 10.5, "BATT_LOW_TIMER": 2})
    st, act = check_battery(FailsafeState(), sample(0.0, v=10.9), p, sit())
    assert act is None and st.batt_low_since_s == 0.0
    st, act = check_battery(st, sample(1.0, v=11.2), p, sit())  # recovered: timer restarts
    assert act is None and st.batt_low_since_s is None
    st, _ = check_battery(st, sample(2.0, v=10.9), p, sit())
    st, act = check_battery(st, sample(4.1, v=10.9), p, sit())
    assert st.batt_low and act.mode == FlightMode.RTL
    assert act.text == "Battery 1 is low 10.90V used 100 mAh" and act.texts_after == ("Battery Failsafe",)
    st, _ = check_battery(st, sample(5.0, v=10.4), p, sit())
    st, act = check_battery(st, sample(7.1, v=10.4), p, sit())
    assert st.batt_crit and act.mode == FlightMode.LAND and "critical" in act.text
    # latched: the voltage coming back changes nothing, nor does disarming
    st2, act = check_battery(st, sample(8.0, v=12.6), p, sit(armed=False))
    assert st2 == st and act is None and st.batt_low and st.batt_crit


def test_battery_on_the_ground_disarms_whatever_the_action():
    p = ParamStore(overrides={"BATT_LOW_VOLT": 11.0, "BATT_LOW_TIMER": 0, "BATT_LOW_MAH": 1900,
                              "BATT_CAPACITY": 2000, "BATT_FS_LOW_ACT": 0})
    st, act = check_battery(FailsafeState(), sample(0.0, used=150.0), p, sit(on_ground=True))
    assert act.disarm and act.texts_after == ("Battery Failsafe - Disarming",)
    st, act = check_battery(FailsafeState(), sample(0.0, used=150.0), p, sit())
    assert act.mode is None and not act.disarm      # action 0: announced only


def test_battery_capacity_thresholds_and_unknown_battery():
    p = ParamStore(overrides={"BATT_CAPACITY": 2000, "BATT_LOW_MAH": 500, "BATT_LOW_TIMER": 0,
                              "BATT_LOW_VOLT": 0, "BATT_CRT_VOLT": 0})
    st, act = check_battery(FailsafeState(), sample(0.0, used=1600), p, sit())
    assert st.batt_low and act.mode == FlightMode.RTL
    assert check_battery(FailsafeState(), sample(v=math.nan), p, sit())[1] is None


def test_fence_altitude_and_radius_breach_then_clear():
    p = ParamStore(overrides={"FENCE_ALT_MAX": 20, "FENCE_RADIUS": 50, "FENCE_MARGIN": 2})
    home = (0.0, 0.0, 0.0)
    st, act = check_fence(FailsafeState(), (0, 0, -19.0), home, p, sit())
    assert act is None
    st, act = check_fence(st, (0, 0, -20.5), home, p, sit())
    assert st.fence_breached and act.mode == FlightMode.RTL and act.text == "Max Alt fence breached"
    st, act = check_fence(st, (0, 0, -22.0), home, p, sit())      # still out: no new action
    assert st.fence_breached and act is None
    st, act = check_fence(st, (0, 0, -41.0), home, p, sit())      # the backup fence, 20 m on
    assert act is not None and act.mode == FlightMode.RTL
    st, act = check_fence(st, (0, 0, -19.0), home, p, sit())      # back inside: cleared
    assert not st.fence_breached and act.text == "Fence breach cleared"
    st, act = check_fence(FailsafeState(), (40.0, 31.0, -25.0), home, p, sit())
    assert st.fence_breached and act.text == "Max Alt and Circle fences breached"
    st, act = check_fence(FailsafeState(), (400.0, 31.0, -5.0), home, p, sit())
    assert act.mode == FlightMode.LAND                              # > 100 m outside: land
    # disarmed: recorded, nothing said or done; on the ground armed: disarm, no text
    st, act = check_fence(FailsafeState(), (0, 0, -25.0), home, p, sit(armed=False))
    assert st.fence_breached and act is None
    st, act = check_fence(FailsafeState(), (0, 0, -25.0), home, p, sit(on_ground=True))
    assert act.disarm and act.text == ""
    p.set("FENCE_ENABLE", 0)
    assert check_fence(FailsafeState(), (400.0, 0.0, -500.0), home, p, sit())[1] is None


# ---------------------------------------------------------------- check rates (Commander)
def _flying_commander(**params):
    from fc.flight.commander import Commander
    from fc.commands import Arm, SetMode, Takeoff
    c = Commander(ParamStore(overrides=params))
    c.step(sample(0.0, pos=(0.0, 0.0, 0.0)))
    assert c.handle(SetMode(FlightMode.GUIDED)).ok and c.handle(Arm()).ok
    assert c.handle(Takeoff(5.0)).ok
    return c


def _first_action_time(c, t0, t1, make_sample, text):
    """Step the commander at 500 Hz from t0 to t1; sim time of the first event containing text."""
    k = 0
    while True:
        t = round(t0 + k * 0.002, 6)
        if t > t1:
            return None
        c.step(make_sample(t), FLYING)
        if any(text in e.text for e in c.drain_events()):
            return t
        k += 1


def test_battery_failsafe_is_evaluated_at_10_hz_of_simulation_time():
    # a capacity threshold acts at the first evaluation that sees it crossed
    c = _flying_commander(BATT_CAPACITY=2000, BATT_LOW_MAH=500, BATT_LOW_VOLT=0, BATT_CRT_VOLT=0)
    assert _first_action_time(c, 0.002, 1.0, lambda t: sample(t, used=1000), "Battery") is None
    # the charge used crosses it just after the check of the slot starting at 1.0 s: 1.1 s
    t = _first_action_time(c, 1.002, 2.0, lambda t: sample(t, used=1600), "Battery 1 is low")
    assert t == pytest.approx(1.1, abs=1e-9)
    assert c.failsafe.batt_low and c.mode == FlightMode.RTL


def test_fence_is_evaluated_at_25_hz_of_simulation_time():
    c = _flying_commander(FENCE_ALT_MAX=20)
    assert _first_action_time(c, 0.002, 1.0, lambda t: sample(t, pos=(0, 0, -19.0)), "Fence") is None
    t = _first_action_time(c, 1.002, 2.0, lambda t: sample(t, pos=(0, 0, -21.0)), "fence breached")
    assert t == pytest.approx(1.04, abs=1e-9)
    assert c.failsafe.fence_breached and c.mode == FlightMode.RTL


def test_gcs_failsafe_is_evaluated_at_3_hz_of_simulation_time():
    c = _flying_commander()
    c.gcs_age_s = 1.0
    assert _first_action_time(c, 0.002, 1.1, lambda t: sample(t), "GCS") is None
    c.gcs_age_s = 6.0                  # older than FS_GCS_TIMEOUT from 1.1 s on
    t = _first_action_time(c, 1.102, 2.0, lambda t: sample(t), "GCS Failsafe")
    assert t == pytest.approx(1.334, abs=1e-9)    # the first tick of the slot starting at 4/3 s
