"""Parameter table and store (fc.params)."""
from __future__ import annotations

import math

import pytest

from fc.params import (PARAM_SPECS, SPEC_BY_NAME, ParamError, ParamStore, controller_gains)


def test_defaults_inside_ranges():
    for s in PARAM_SPECS:
        assert s.minimum <= s.default <= s.maximum, s.name
        assert math.isfinite(s.default) and s.minimum < s.maximum, s.name
        if s.integer:
            assert s.default == round(s.default), s.name


def test_names_short_unique_and_indexed():
    names = [s.name for s in PARAM_SPECS]
    assert len(names) == len(set(names))
    assert all(0 < len(n) <= 16 and n.isascii() for n in names)
    assert set(SPEC_BY_NAME) == set(names)
    store = ParamStore()
    assert store.names == names
    assert [store.index(n) for n in names] == list(range(len(names)))
    assert store.as_dict() == {s.name: float(s.default) for s in PARAM_SPECS}


@pytest.mark.parametrize("name,value", [
    ("NO_SUCH_PARAM", 1.0),
    ("ABS_C1", float("nan")),
    ("ABS_C1", float("inf")),
    ("ABS_C1", float("-inf")),
    ("ABS_C1", 0.0),            # below 0.1
    ("ABS_C1", 500.0001),       # above 500
    ("ANGLE_MAX", 999.0),
    ("ABS_ADAPT", 2.0),         # integer but out of range
    ("ABS_C2", "abc"),
    ("ABS_C2", None),
])
def test_set_refuses_and_keeps_old_value(name, value):
    store = ParamStore()
    before = store.as_dict()
    with pytest.raises(ParamError):
        store.set(name, value)
    assert store.as_dict() == before


def test_unknown_name_refused_by_get_and_spec():
    store = ParamStore()
    with pytest.raises(ParamError):
        store.get("abs_c1")
    with pytest.raises(ParamError):
        store.index("X")


def test_set_accepts_and_stores_valid_values():
    store = ParamStore()
    assert store.set("ABS_C1", 500.0) == 500.0
    assert store.set("ABS_C2", 0.1) == 0.1
    assert store.set("ABS_ADAPT", 0) == 0.0
    assert store.get("ABS_C1") == 500.0 and store.get("ABS_ADAPT") == 0.0
    assert isinstance(store.get("ABS_ADAPT"), float)


def test_overrides_validated():
    assert ParamStore(overrides={"ABS_C1": 5.0}).get("ABS_C1") == 5.0
    with pytest.raises(ParamError):
        ParamStore(overrides={"ABS_C1": -1.0})


def test_controller_gains_unit_conversions():
    store = ParamStore(overrides={"ANGLE_MAX": 4500.0, "WPNAV_SPEED": 1234.0,
                                  "WPNAV_ACCEL": 300.0, "PSC_VELXY_IMAX": 250.0,
                                  "WPNAV_SPEED_UP": 300.0, "WPNAV_SPEED_DN": 120.0})
    g = controller_gains(store)
    assert g.position.max_tilt_rad == pytest.approx(math.pi / 4, rel=1e-15)
    assert g.position.max_speed_xy_m_s == pytest.approx(12.34)
    assert g.position.max_accel_xy_m_s2 == pytest.approx(3.0)
    assert g.position.vel_i_max_m_s2 == pytest.approx(2.5)
    assert g.position.climb_max_m_s == pytest.approx(3.0)
    assert g.position.descent_max_m_s == pytest.approx(1.2)
    d = controller_gains(ParamStore())
    assert d.position.max_tilt_rad == pytest.approx(math.radians(30.0))
    assert d.position.max_speed_xy_m_s == pytest.approx(5.0)


def test_controller_gains_law_mapping():
    store = ParamStore(overrides={"ABS_C1": 1.0, "ABS_C2": 2.0, "ABS_C3": 3.0, "ABS_C4": 4.0,
                                  "ABS_C5": 5.0, "ABS_C6": 6.0, "ABS_C7": 7.0, "ABS_C8": 8.0,
                                  "ABS_LAM1": 0.5, "ABS_LAM2": 0.25, "ABS_LAM3": 0.125,
                                  "ABS_LAM4": 2.0, "ABS_ALT_LAW": 0, "ABS_ADAPT": 0,
                                  "ABS_EPS_MAX": 7.0, "ABS_ANG_EST_MAX": 9.0,
                                  "ABS_ALT_NORM": 0.0})
    g = controller_gains(store)
    a = g.altitude
    assert (a.c1, a.c2, a.lam, a.variant, a.norm_1_m2, a.adapt, a.est_bound) == \
        (1.0, 2.0, 0.5, "thesis", 0.0, False, 7.0)
    assert (g.yaw.c_a, g.yaw.c_b, g.yaw.lam) == (3.0, 4.0, 0.25)
    assert (g.roll.c_a, g.roll.c_b, g.roll.lam) == (5.0, 6.0, 0.125)
    assert (g.pitch.c_a, g.pitch.c_b, g.pitch.lam) == (7.0, 8.0, 2.0)
    assert all(x.adapt is False and x.est_bound == 9.0 for x in (g.yaw, g.roll, g.pitch))
    assert controller_gains(ParamStore()).altitude.variant == "tuning"


@pytest.mark.parametrize("name, value, stored", [
    ("ABS_ADAPT", 0.5, 0.0), ("ABS_ALT_LAW", 0.999, 1.0), ("FS_GCS_ENABLE", 1.6, 1.0),
    ("FS_GCS_ENABLE", 2.9999, 3.0), ("RTL_ALT", 1234.99, 1235.0), ("ANGLE_MAX", 4500.4, 4500.0),
])
def test_integer_parameters_take_fractions_as_arducopter(name, value, stored):
    # AP_Param::set_float: +0.01 towards the sign, then truncated to the integer type
    store = ParamStore()
    assert store.set(name, value) == stored and store.get(name) == stored
