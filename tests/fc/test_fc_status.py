"""fc.status: the FlightStatus snapshot keeps the dataclass contract with its faster __init__."""
import dataclasses

import pytest

from fc.status import FlightStatus, LoopTiming
from vehicle.types import ControlOutput, MixerLimits, SensorSample

SAMPLE = SensorSample(1.0, (0.0, 0.0, -1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
REQUIRED = dict(time_s=1.0, armed=True, mode=4, landed=2, system_status=4, sample=SAMPLE,
                home_ned_m=(0.0, 0.0, 0.0), control=ControlOutput(1.0, 4.0, (0.0, 0.0, 0.0)),
                motor_omega_rad_s=(1.0, 2.0, 3.0, 4.0), limits=MixerLimits(), prearm_ok=False,
                prearm_reason="not landed", plant_link_ok=True)


def test_flight_status_init_applies_every_default_and_factory():
    a = FlightStatus(**REQUIRED)
    for f in dataclasses.fields(FlightStatus):
        if f.name in REQUIRED:
            assert getattr(a, f.name) == REQUIRED[f.name], f.name
        else:
            want = f.default if f.default is not dataclasses.MISSING else f.default_factory()
            assert getattr(a, f.name) == want, f.name


def test_flight_status_positional_replace_eq_hash_frozen():
    a = FlightStatus(**REQUIRED)
    b = FlightStatus(*[getattr(a, f.name) for f in dataclasses.fields(FlightStatus)])
    assert a == b and hash(a) == hash(b)
    c = dataclasses.replace(a, mission_current=3, timing=LoopTiming(ticks=9))
    assert c.mission_current == 3 and c.timing.ticks == 9 and c.sample is SAMPLE and c != a
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.armed = False
    with pytest.raises(TypeError):
        FlightStatus(time_s=1.0)                 # the required fields are still required
    with pytest.raises(TypeError):
        FlightStatus(**REQUIRED, no_such_field=1)
