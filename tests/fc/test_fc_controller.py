"""Controller contracts (fc.laws.controller, fc.laws.pid): signature, determinism, hover, finiteness."""
from __future__ import annotations

import dataclasses
import inspect
import math

import pytest
from hypothesis import given, settings, strategies as st

from fc.laws.controller import (CONTROLLERS, backstepping_step, initial_memory,
                           position_control_step)
from fc.laws.estimates import AdaptiveEstimates
from fc.params import ControllerGains, ParamStore, controller_gains
from fc.laws.pid import PidGains, PidMemory, pid_step
from vehicle.airframe import THESIS_AIRFRAME as A
from vehicle.types import (AttitudeAltitudeTarget, MixerLimits, NO_LIMITS, PositionSetpoint,
                           Reference, SensorSample)

fin = lambda lo, hi: st.floats(lo, hi, allow_nan=False, allow_infinity=False)  # noqa: E731
DT = 0.002
LAWS = [(backstepping_step, AdaptiveEstimates(), ControllerGains()),
        (pid_step, PidMemory(), PidGains())]
IDS = ["backstepping", "pid"]


def hover_sample(t=1.25, alt=5.0, yaw=0.7):
    return SensorSample(t, (1.0, -2.0, -alt), (0.0, 0.0, 0.0), (0.0, 0.0, yaw), (0.0, 0.0, 0.0),
                        (0.0, 0.0, -A.gravity_m_s2))


def hover_target(alt=5.0, yaw=0.7):
    return AttitudeAltitudeTarget(Reference(alt), Reference(0.0), Reference(0.0), Reference(yaw))


def test_controllers_table():
    assert set(CONTROLLERS) == {"backstepping", "pid"}
    assert CONTROLLERS["backstepping"][0] is backstepping_step
    assert CONTROLLERS["pid"][0] is pid_step
    assert isinstance(CONTROLLERS["backstepping"][1](), AdaptiveEstimates)
    assert isinstance(CONTROLLERS["pid"][1](), PidMemory)


def test_same_signature():
    a = list(inspect.signature(backstepping_step).parameters)
    b = list(inspect.signature(pid_step).parameters)
    assert len(a) == len(b) == 7
    assert a[0] == b[0] == "sample" and a[1] == b[1] == "target"
    assert a[3:] == b[3:] == ["gains", "model", "limits", "dt_s"]


@pytest.mark.parametrize("law,mem,gains", LAWS, ids=IDS)
@pytest.mark.parametrize("alt,yaw", [(0.0, 0.0), (5.0, 0.7), (-3.0, -3.1)])
def test_hover_gives_weight_and_zero_torque(law, mem, gains, alt, yaw):
    out, new = law(hover_sample(alt=alt, yaw=yaw), hover_target(alt, yaw), mem, gains, A,
                   NO_LIMITS, DT)
    assert out.thrust_n == pytest.approx(A.mass_kg * A.gravity_m_s2, abs=1e-12)
    assert all(abs(t) <= 1e-12 for t in out.torque_b_nm)
    assert out.time_s == 1.25
    assert new == mem  # nothing to adapt or integrate at zero error


@pytest.mark.parametrize("law,mem,gains", LAWS, ids=IDS)
def test_deterministic_and_time_stamped(law, mem, gains):
    s = SensorSample(3.5, (0.3, -0.2, -4.0), (0.5, -0.1, 0.2), (0.1, -0.05, 1.0),
                     (0.2, 0.3, -0.1))
    tgt = AttitudeAltitudeTarget(Reference(5.0, 0.2, 0.1), Reference(0.05, 0.1, 0.0),
                                 Reference(-0.1), Reference(1.2, 0.05, 0.0))
    lim = MixerLimits(roll_pitch=True)
    r1 = law(s, tgt, mem, gains, A, lim, DT)
    r2 = law(s, tgt, mem, gains, A, lim, DT)
    assert r1 == r2
    assert r1[0].time_s == 3.5


@pytest.mark.parametrize("law,mem,gains", LAWS, ids=IDS)
@settings(max_examples=60, deadline=None)
@given(pos=st.tuples(fin(-100, 100), fin(-100, 100), fin(-100, 10)),
       vel=st.tuples(fin(-20, 20), fin(-20, 20), fin(-20, 20)),
       euler=st.tuples(fin(-1.5, 1.5), fin(-1.5, 1.5), fin(-math.pi, math.pi)),
       gyro=st.tuples(fin(-10, 10), fin(-10, 10), fin(-10, 10)),
       refs=st.lists(fin(-10, 10), min_size=12, max_size=12),
       limits=st.tuples(st.booleans(), st.booleans(), st.booleans(), st.booleans()))
def test_finite_outputs_for_finite_inputs(law, mem, gains, pos, vel, euler, gyro, refs, limits):
    s = SensorSample(0.5, pos, vel, euler, gyro)
    r = [Reference(*refs[i:i + 3]) for i in range(0, 12, 3)]
    out, new = law(s, AttitudeAltitudeTarget(*r), mem, gains, A, MixerLimits(*limits), DT)
    assert math.isfinite(out.thrust_n) and all(math.isfinite(t) for t in out.torque_b_nm)
    assert all(math.isfinite(x) for x in dataclasses.astuple(new))


def test_backstepping_freezes_estimates_on_saturation():
    s = SensorSample(0.0, (0.0, 0.0, -4.0), (0.0, 0.0, 0.5), (0.2, -0.1, 0.3), (0.1, 0.2, 0.3))
    tgt = AttitudeAltitudeTarget(Reference(5.0), Reference(0.0), Reference(0.0), Reference(0.0))
    est = AdaptiveEstimates(0.1, 0.1, 0.2, 0.3, 0.4)
    _, free = backstepping_step(s, tgt, est, ControllerGains(), A, NO_LIMITS, DT)
    assert free != est
    _, held = backstepping_step(s, tgt, est, ControllerGains(), A,
                                MixerLimits(thrust_high=True), DT)
    assert held == est


def test_position_control_finite_and_hover():
    gains = controller_gains(ParamStore())
    s = hover_sample(t=0.0, alt=5.0, yaw=0.7)
    mem = initial_memory(s)
    sp = PositionSetpoint(s.pos_ned_m, yaw_rad=0.7)
    for _ in range(50):
        out, mem, tgt = position_control_step(s, sp, mem, gains, A, NO_LIMITS, DT)
        assert out.thrust_n == pytest.approx(A.mass_kg * A.gravity_m_s2, rel=1e-9, abs=1e-9)
        assert all(abs(t) <= 1e-9 for t in out.torque_b_nm)
    assert tgt.alt.value == pytest.approx(5.0)


@settings(max_examples=60, deadline=None)
@given(pos=st.tuples(fin(-50, 50), fin(-50, 50), fin(-50, 0)),
       vel=st.tuples(fin(-10, 10), fin(-10, 10), fin(-5, 5)),
       euler=st.tuples(fin(-0.8, 0.8), fin(-0.8, 0.8), fin(-math.pi, math.pi)),
       sp=st.tuples(fin(-50, 50), fin(-50, 50), fin(-50, 0)),
       yaw_sp=st.one_of(st.none(), fin(-math.pi, math.pi)), vel_only=st.booleans())
def test_position_control_finite(pos, vel, euler, sp, yaw_sp, vel_only):
    gains = controller_gains(ParamStore())
    s = SensorSample(0.0, pos, vel, euler, (0.1, -0.1, 0.05))
    mem = initial_memory(s)
    setpoint = PositionSetpoint(None if vel_only else sp, vel_ned_m_s=(1.0, -0.5, 0.3),
                                yaw_rad=yaw_sp)
    for _ in range(3):
        out, mem, tgt = position_control_step(s, setpoint, mem, gains, A, NO_LIMITS, DT)
        assert math.isfinite(out.thrust_n) and all(math.isfinite(t) for t in out.torque_b_nm)
        for r in (tgt.alt, tgt.roll, tgt.pitch, tgt.yaw):
            assert all(math.isfinite(x) for x in (r.value, r.rate, r.accel))
        assert abs(tgt.roll.value) <= math.pi / 2 and abs(tgt.pitch.value) <= math.pi / 2
