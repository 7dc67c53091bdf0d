"""Hover thrust learning (fc.safety.hover, MOT_THST_HOVER / MOT_HOVER_LEARN) and the throttle curve."""
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fc.flight.commander import Commander
from fc.flight.demands import ControlFeedback, FlyAttitude
from fc.commands import Arm, Disarm, FlightMode, ManualControl, SetMode, Takeoff
from fc.runtime.flight_controller import FlightController
from fc.laws.layout import P_MASS
from fc.safety.hover import (HOVER_MAX, HOVER_MIN, HOVER_TC_S, hover_learning_allowed, learn_hover,
                      non_takeoff_throttle, pilot_throttle)
from fc.params import HOVER_DEFAULT, ParamStore, hover_prior
from fc.status import LandedState
from fcsim.airframe_matrix import scaled_airframe
from vehicle.airframe import THESIS_AIRFRAME
from vehicle.types import SensorSample

Z = (0.0, 0.0, 0.0)


def test_learning_is_a_first_order_filter_of_ten_seconds():
    h, dt = 0.25, 0.01
    for _ in range(int(HOVER_TC_S / dt)):
        h = learn_hover(h, 0.35, dt)
    # one time constant: 63 % of the way (the discrete filter dt/(dt+TC) to 0.05 %)
    assert h == pytest.approx(0.25 + 0.10 * (1 - math.exp(-1)), abs=2e-4)


@given(h=st.floats(HOVER_MIN, HOVER_MAX), thr=st.floats(-1, 2), dt=st.floats(0, 1))
def test_learnt_value_stays_in_the_reachable_range(h, thr, dt):
    assert HOVER_MIN <= learn_hover(h, thr, dt) <= HOVER_MAX


@settings(max_examples=50)
@given(h=st.floats(HOVER_MIN, HOVER_MAX), a=st.floats(0, 1), b=st.floats(0, 1))
def test_throttle_curve_passes_the_hover_at_mid_stick_and_is_monotone(h, a, b):
    assert pilot_throttle(0.0, h) == 0.0 and pilot_throttle(1.0, h) == pytest.approx(1.0)
    assert pilot_throttle(0.5, h) == pytest.approx(h, abs=1e-12)
    lo, hi = sorted((a, b))
    assert pilot_throttle(lo, h) <= pilot_throttle(hi, h) + 1e-15
    assert non_takeoff_throttle(h) == h / 2


def test_level_hover_conditions():
    assert hover_learning_allowed(0.0, 0.1, 0.02, -0.03, 0.3)
    assert not hover_learning_allowed(0.5, 0.1, 0.0, 0.0, 0.3)       # a climb is demanded
    assert not hover_learning_allowed(0.0, 0.7, 0.0, 0.0, 0.3)       # moving vertically
    assert not hover_learning_allowed(0.0, 0.0, math.radians(6), 0.0, 0.3)   # leaning
    assert not hover_learning_allowed(0.0, 0.0, 0.0, 0.0, 0.0)       # no thrust


def test_prior_is_the_controllers_airframe():
    assert HOVER_DEFAULT == pytest.approx(0.486 * 9.81 / 19.09888, rel=1e-6)
    heavy = scaled_airframe(mass=1.5)
    assert ParamStore.for_airframe(heavy).get("MOT_THST_HOVER") == pytest.approx(
        1.5 * HOVER_DEFAULT) == hover_prior(heavy)
    # the law's mass is then the model's, to the bit, for the nominal airframe
    fc = FlightController(ParamStore(), THESIS_AIRFRAME)
    fc._hover_mass()
    assert fc._params_arr[P_MASS] == THESIS_AIRFRAME.mass_kg


def _hovering(params=None, t_end=30.0, thrust=0.30, saved=None):
    """A commander flying GUIDED, hovering at 5 m on ``thrust`` (fraction of the maximum)."""
    c = Commander(ParamStore(overrides=params))
    if saved is not None:
        c.on_param_saved = lambda n, v: saved.append((n, v))
    c.step(SensorSample(0.0, Z, Z, Z, Z))
    assert c.handle(SetMode(FlightMode.GUIDED)).ok and c.handle(Arm()).ok
    assert c.handle(Takeoff(5.0)).ok
    fb = ControlFeedback(thrust_frac=thrust)
    k = 1
    while k * 0.002 <= t_end:
        c.step(SensorSample(round(k * 0.002, 6), (0.0, 0.0, -5.0), Z, Z, Z), fb)
        k += 1
    assert c.landed == LandedState.IN_AIR
    return c


def test_commander_learns_the_hover_and_saves_it_on_disarm():
    saved = []
    c = _hovering(saved=saved)
    assert c.hover_frac == pytest.approx(0.30 + (HOVER_DEFAULT - 0.30) * math.exp(-3.0),
                                         abs=3e-3)
    # readable over MAVLink while flying (written once a second)
    assert c.params.get("MOT_THST_HOVER") == pytest.approx(c.hover_frac, abs=2e-3)
    assert not saved
    assert c.handle(Disarm(force=True)).ok
    assert saved == [("MOT_THST_HOVER", c.hover_frac)] == [("MOT_THST_HOVER",
                                                            c.params.get("MOT_THST_HOVER"))]


def test_learn_1_keeps_it_unsaved_and_learn_0_does_not_learn():
    saved = []
    c = _hovering({"MOT_HOVER_LEARN": 1}, saved=saved)
    assert c.hover_frac > HOVER_DEFAULT + 0.04
    c.handle(Disarm(force=True))
    assert not saved and c.params.get("MOT_THST_HOVER") == c.hover_frac
    c = _hovering({"MOT_HOVER_LEARN": 0}, saved=saved)
    assert c.hover_frac == HOVER_DEFAULT and c.params.get("MOT_THST_HOVER") == HOVER_DEFAULT


def test_a_value_set_over_mavlink_is_taken_over():
    c = _hovering({"MOT_HOVER_LEARN": 0}, t_end=1.0)
    c.params.set("MOT_THST_HOVER", 0.4)            # PARAM_SET
    c.step(SensorSample(1.1, (0.0, 0.0, -5.0), Z, Z, Z), ControlFeedback(0.3))
    assert c.hover_frac == 0.4


def test_stabilize_throttle_follows_the_learnt_hover():
    c = Commander(ParamStore(overrides={"MOT_THST_HOVER": 0.4}))
    c.step(SensorSample(0.0, Z, Z, Z, Z))
    c.handle(ManualControl(0.0, 0.0, 0.0, 0.0))
    assert c.handle(Arm()).ok
    c.handle(ManualControl(0.0, 0.0, 0.5, 0.0))
    d = c.step(SensorSample(0.01, Z, Z, Z, Z))
    assert isinstance(d, FlyAttitude) and d.thrust_frac == pytest.approx(0.4)
    assert c.landed == LandedState.TAKEOFF
    # below half the hover thrust the vehicle stays landed (ArduCopter's non-takeoff throttle)
    c = Commander(ParamStore(overrides={"MOT_THST_HOVER": 0.4}))
    c.step(SensorSample(0.0, Z, Z, Z, Z))
    c.handle(ManualControl(0.0, 0.0, 0.0, 0.0))
    c.handle(Arm())
    c.handle(ManualControl(0.0, 0.0, 0.25, 0.0))   # stick 0.25 -> throttle 0.19 < 0.2
    c.step(SensorSample(0.01, Z, Z, Z, Z))
    assert c.landed == LandedState.ON_GROUND
