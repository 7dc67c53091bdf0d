"""Failsafe decisions (fc.failsafe): GCS heartbeat, battery, geofence."""
import math

import pytest

from fc.commander import ControlFeedback
from fc.commands import FlightMode
from fc.failsafe import FailsafeState, check_battery, check_fence, check_gcs
from fc.params import ParamStore
from vehicle.types import SensorSample

FLYING = ControlFeedback(thrust_frac=0.25)  # what the laws did last tick: about a hover


def sample(t=0.0, v=12.4, used=100.0, pos=(0.0, 0.0, -5.0)):
    return SensorSample(t, pos, (0, 0, 0), (0, 0, 0), (0, 0, 0), battery_v=v, battery_used_mah=used)


@pytest.mark.parametrize("enable,mode,expected", [(1, FlightMode.GUIDED, FlightMode.RTL),
                                                  (5, FlightMode.GUIDED, FlightMode.LAND),
                                                  (2, FlightMode.AUTO, None),
                                                  (2, FlightMode.GUIDED, FlightMode.RTL)])
def test_gcs_lost_after_timeout_then_cleared(enable, mode, expected):
    p = ParamStore(overrides={"FS_GCS_ENABLE": enable, "FS_GCS_TIMEOUT": 5})
    st, act = check_gcs(FailsafeState(), 4.9, p, mode, armed=True)
    assert act is None and not st.gcs_lost
    st, act = check_gcs(st, 5.1, p, mode, armed=True)
    assert st.gcs_lost and act.mode == expected
    st, act = check_gcs(st, 6.0, p, mode, armed=True)  # latched, no repeated action
    assert act is None
    st, act = check_gcs(st, 0.2, p, mode, armed=True)
    assert not st.gcs_lost and act.mode is None and "Cleared" in act.text


def test_gcs_failsafe_needs_a_first_heartbeat_and_can_be_off():
    p = ParamStore()
    assert check_gcs(FailsafeState(), None, p, FlightMode.GUIDED, True) == (FailsafeState(), None)
    p.set("FS_GCS_ENABLE", 0)
    assert check_gcs(FailsafeState(), 100.0, p, FlightMode.GUIDED, True)[1] is None


def test_battery_low_needs_the_timer_then_rtl_and_critical_lands():
    p = ParamStore(overrides={"BATT_LOW_VOLT": 11.0, "BATT_CRT_VOLT": 10.5, "BATT_LOW_TIMER": 2})
    st, act = check_battery(FailsafeState(), sample(0.0, v=10.9), p, True)
    assert act is None and st.batt_low_since_s == 0.0
    st, act = check_battery(st, sample(1.0, v=11.2), p, True)  # recovered: timer restarts
    assert act is None and st.batt_low_since_s is None
    st, _ = check_battery(st, sample(2.0, v=10.9), p, True)
    st, act = check_battery(st, sample(4.1, v=10.9), p, True)
    assert st.batt_low and act.mode == FlightMode.RTL
    st, _ = check_battery(st, sample(5.0, v=10.4), p, True)
    st, act = check_battery(st, sample(7.1, v=10.4), p, True)
    assert st.batt_crit and act.mode == FlightMode.LAND


def test_battery_capacity_thresholds_and_unknown_battery():
    p = ParamStore(overrides={"BATT_CAPACITY": 2000, "BATT_LOW_MAH": 500, "BATT_LOW_TIMER": 0,
                              "BATT_LOW_VOLT": 0, "BATT_CRT_VOLT": 0})
    st, act = check_battery(FailsafeState(), sample(0.0, used=1600), p, True)
    assert st.batt_low and act.mode == FlightMode.RTL
    assert check_battery(FailsafeState(), sample(v=math.nan), p, True)[1] is None


def test_fence_altitude_and_radius_breach_then_clear_with_margin():
    p = ParamStore(overrides={"FENCE_ALT_MAX": 20, "FENCE_RADIUS": 50, "FENCE_MARGIN": 2})
    home = (0.0, 0.0, 0.0)
    st, act = check_fence(FailsafeState(), (0, 0, -19.0), home, p, True)
    assert act is None
    st, act = check_fence(st, (0, 0, -20.5), home, p, True)
    assert st.fence_breached and act.mode == FlightMode.RTL and "altitude" in act.text
    st, act = check_fence(st, (0, 0, -19.0), home, p, True)  # inside, but not by the margin
    assert st.fence_breached and act is None
    st, act = check_fence(st, (0, 0, -17.0), home, p, True)
    assert not st.fence_breached and "cleared" in act.text
    st, act = check_fence(FailsafeState(), (40.0, 31.0, -5.0), home, p, True)
    assert st.fence_breached and "radius" in act.text
    p.set("FENCE_ENABLE", 0)
    assert check_fence(FailsafeState(), (400.0, 0.0, -500.0), home, p, True)[1] is None


# ---------------------------------------------------------------- check rates (Commander)
def _flying_commander(**params):
    from fc.commander import Commander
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
    # BATT_LOW_TIMER 0: the first evaluation that sees the low voltage acts
    c = _flying_commander(BATT_LOW_TIMER=0, BATT_LOW_VOLT=11.0, BATT_CRT_VOLT=0)
    assert _first_action_time(c, 0.002, 1.0, lambda t: sample(t, v=12.0), "Battery") is None
    # the voltage drops just after the check of the slot starting at 1.0 s: seen at 1.1 s
    t = _first_action_time(c, 1.002, 2.0, lambda t: sample(t, v=10.8), "Battery low")
    assert t == pytest.approx(1.1, abs=1e-9)
    assert c.failsafe.batt_low and c.mode == FlightMode.RTL


def test_fence_is_evaluated_at_25_hz_of_simulation_time():
    c = _flying_commander(FENCE_ALT_MAX=20)
    assert _first_action_time(c, 0.002, 1.0, lambda t: sample(t, pos=(0, 0, -19.0)), "Fence") is None
    t = _first_action_time(c, 1.002, 2.0, lambda t: sample(t, pos=(0, 0, -21.0)), "Fence breach")
    assert t == pytest.approx(1.04, abs=1e-9)
    assert c.failsafe.fence_breached and c.mode == FlightMode.RTL


def test_gcs_failsafe_is_evaluated_at_3_hz_of_simulation_time():
    c = _flying_commander()
    c.gcs_age_s = 1.0
    assert _first_action_time(c, 0.002, 1.1, lambda t: sample(t), "GCS") is None
    c.gcs_age_s = 6.0                  # older than FS_GCS_TIMEOUT from 1.1 s on
    t = _first_action_time(c, 1.102, 2.0, lambda t: sample(t), "GCS Failsafe")
    assert t == pytest.approx(1.334, abs=1e-9)    # the first tick of the slot starting at 4/3 s
