"""The land detector (fc.safety.land_detector) and the commander's use of it, with no plant."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal

from fc.flight.commander import Commander
from fc.flight.demands import ControlFeedback, MotorsIdle
from fc.commands import Arm, FlightMode, GuidedTarget, SetMode, Takeoff
from fc.safety.land_detector import (LAND_ACCEL_TAU_S, LAND_DETECTOR_TRIGGER_S, LandDetector,
                              landed_criteria)
from fc.params import ParamStore
from fc.status import LandedState
from vehicle.types import SensorSample

DT = 0.002
STILL = (0.0, 0.0, 0.0)


def run(det, n, vel=STILL, gyro=STILL, low=True, descent=True, tilt=0.0, err=0.0):
    landed = False
    for _ in range(n):
        landed = det.update(DT, vel, gyro, low, descent, tilt, err)
    return landed


def test_lands_after_the_trigger_time_and_not_before():
    det = LandDetector()
    n = int(round(LAND_DETECTOR_TRIGGER_S / DT))
    assert not run(det, n - 1)
    assert det.maybe                          # LAND_DETECTOR_MAYBE_S passed long ago
    assert run(det, 1)


@pytest.mark.parametrize("kw", [dict(low=False), dict(descent=False), dict(vel=(0.0, 0.0, 1.2)),
                                dict(tilt=math.radians(16)), dict(err=math.radians(31)),
                                dict(gyro=(0.0, 0.0, math.radians(25)))])
def test_each_criterion_is_needed(kw):
    assert not run(LandDetector(), 2000, **kw)


def test_one_tick_of_motion_restarts_the_count():
    det = LandDetector()
    run(det, 400)
    assert det.held_s > 0.7
    det.update(DT, STILL, STILL, False, True, 0.0, 0.0)   # the thrust left its lower limit
    assert det.held_s == 0.0 and not run(det, 400)


def test_an_accelerating_vehicle_is_not_landed():
    """Falling with the motors at their lower limit: |v_d| < 1 m/s for its first 0.1 s, but
    the filtered acceleration says it is not resting on anything."""
    det = LandDetector()
    det.update(DT, STILL, STILL, True, True, 0.0, 0.0)
    landed = False
    for k in range(1, 300):             # free fall for 0.6 s
        landed |= det.update(DT, (0.0, 0.0, 9.81 * k * DT), STILL, True, True, 0.0, 0.0)
    assert not landed and det.held_s == 0.0


def test_filtered_acceleration_against_scipy():
    """(v - v_f)/τ is the 1 Hz low-pass of dv/dt: checked against scipy's lsim of
    s/(τs + 1) on a velocity ramp-and-hold (a landing: descend, stop)."""
    t = np.arange(0.0, 3.0, DT)
    v = np.where(t < 1.0, -0.5 * t, -0.5)            # accelerate down for 1 s, then steady
    _, ref, _ = signal.lsim(([1.0, 0.0], [LAND_ACCEL_TAU_S, 1.0]), v, t)
    det, ours = LandDetector(), []
    for vd in v:
        det.update(DT, (0.0, 0.0, float(vd)), STILL, False, False, 0.0, 0.0)
        ours.append((vd - det.vel_f[2]) / LAND_ACCEL_TAU_S)
    assert np.max(np.abs(np.array(ours) - ref)) < 0.01     # m/s² (the peak is 0.5)


@settings(max_examples=60, deadline=None)
@given(vd=st.floats(-20, 20), tilt=st.floats(0, 1.5), err=st.floats(0, 1.5),
       rate=st.floats(0, 10), acc=st.floats(0, 30), descent=st.booleans())
def test_never_landed_off_the_lower_limit(vd, tilt, err, rate, acc, descent):
    # a flying vehicle, whatever it weighs, is not at the lower thrust limit
    assert not landed_criteria(False, descent, tilt, err, acc, vd, rate)


def _flying(params=None):
    c = Commander(ParamStore(overrides=params))
    c.step(SensorSample(0.0, STILL, STILL, STILL, STILL))
    assert c.handle(SetMode(FlightMode.GUIDED)).ok and c.handle(Arm()).ok
    assert c.handle(Takeoff(5.0)).ok
    return c


def _hover(c, t0, t1, alt, fb, vel=STILL):
    k = 0
    while t0 + k * DT < t1:
        t = round(t0 + k * DT, 6)
        c.step(SensorSample(t, (0.0, 0.0, -alt), vel, STILL, STILL), fb)
        k += 1


def test_a_light_vehicle_hovering_far_below_the_modelled_weight_is_flying():
    """Issue 10: a vehicle lighter than 75 % of its model hovers on little thrust (the old
    detector called that landed and cut the motors at 5 m). Only the lower limit counts."""
    c = _flying()
    _hover(c, 0.002, 20.0, 5.0, ControlFeedback(thrust_frac=0.12))  # half the modelled hover
    assert c.armed and c.landed == LandedState.IN_AIR
    assert not any("Landed" in e.text for e in c.drain_events())


def test_touchdown_in_land_disarms_and_in_guided_idles():
    low = ControlFeedback(thrust_frac=0.0, at_lower_limit=True, climb_ref_m_s=-0.5)
    c = _flying()
    _hover(c, 0.002, 3.0, 5.0, ControlFeedback(thrust_frac=0.25))
    assert c.handle(SetMode(FlightMode.LAND)).ok
    _hover(c, 3.0, 5.0, 0.0, low)
    assert not c.armed and [e.text for e in c.drain_events()][-1] == "Disarming motors"

    c = _flying()
    _hover(c, 0.002, 3.0, 5.0, ControlFeedback(thrust_frac=0.25))
    # GUIDED with a target below the ground, resting on it: landed, ground idle
    assert c.handle(GuidedTarget(pos_ned_m=(0.0, 0.0, 1.0))).ok
    _hover(c, 3.0, 5.0, 0.0, ControlFeedback(0.0, True, 0.0))
    assert c.armed and c.landed == LandedState.ON_GROUND
    d = c.step(SensorSample(5.1, STILL, STILL, STILL, STILL))
    assert isinstance(d, MotorsIdle)


def test_lower_limit_while_hovering_at_the_target_is_not_a_landing():
    # no descent demanded (target at the vehicle, reference still): ArduCopter's throttle
    # mix stays high and the detector does not run
    c = _flying()
    _hover(c, 0.002, 3.0, 5.0, ControlFeedback(thrust_frac=0.25))
    _hover(c, 3.0, 8.0, 5.0, ControlFeedback(0.0, True, 0.0))
    assert c.landed != LandedState.ON_GROUND
