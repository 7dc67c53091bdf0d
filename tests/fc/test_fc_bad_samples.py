"""A non-finite sample changes nothing in the flight controller, on both backends."""
from __future__ import annotations

import math
from dataclasses import replace

import pytest

from fc.backend import numba_available
from fc.commands import Arm, SetMode, FlightMode, Takeoff
from fc.flight_controller import FlightController
from fc.loop import FlightLoop
from fc.params import ParamStore
from fcsim.inprocess_port import InProcessPlantPort
from sitl import Plant
from vehicle.airframe import THESIS_AIRFRAME

BACKENDS = ["python"] + (["numba"] if numba_available() else [])


def _flying(backend: str) -> tuple[FlightController, InProcessPlantPort]:
    fc = FlightController(ParamStore(), THESIS_AIRFRAME, backend=backend)
    port = InProcessPlantPort(Plant("rigid_body"))
    loop = FlightLoop(fc, port, [], speedup=0)
    loop.run(0.2)                                        # sensor data first, then arm
    for cmd in (SetMode(FlightMode.GUIDED), Arm(), Takeoff(3.0)):
        assert fc.commander.handle(cmd).ok
    loop.run(2.0)
    return fc, port


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("field,index", [("time_s", None), ("pos_ned_m", 2), ("vel_ned_m_s", 0),
                                         ("euler_rad", 1), ("gyro_b_rad_s", 2)])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_sample_holds_the_last_command(backend, field, index, bad):
    fc, port = _flying(backend)
    ref, _ = _flying(backend)
    good = fc.last_sample
    before = fc.last_cmd
    if index is None:
        broken = replace(good, **{field: bad})
    else:
        vec = list(getattr(good, field))
        vec[index] = bad
        broken = replace(good, **{field: tuple(vec)})
    assert fc.tick(broken) is before                 # held, no exception
    assert fc.bad_samples == 1 and fc.last_sample is good
    # and the flight goes on exactly as if the bad sample had never come
    _, sample = port.exchange(port.frame + 1, fc.dt_s, before.omega_rad_s)
    a = fc.tick(sample)
    b = ref.tick(sample)
    assert a.omega_rad_s == b.omega_rad_s and a.limits == b.limits
    assert fc.memory == ref.memory
