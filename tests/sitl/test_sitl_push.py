"""SIM_SHOVE_* and SIM_TWIST_* (ArduPilot's add_shove_forces / add_twist_forces): a body-frame
acceleration or rotational acceleration for SIM_*_TIME ms from the WORLD that set it."""
from __future__ import annotations

import pytest

from sitl import Plant
from vehicle.airframe import THESIS_AIRFRAME
from vehicle.types import VehicleState
from vehicle.world import WORLD_DEFAULTS, WORLD_PARAMS

W = THESIS_AIRFRAME.hover_omega_rad_s
DT = 0.002


def world(**kw):
    v = dict(zip(WORLD_PARAMS, WORLD_DEFAULTS))
    v.update(kw)
    return [float(v[n]) for n in WORLD_PARAMS]


def hovering(backend="python"):
    return Plant("rigid_body", THESIS_AIRFRAME, backend=backend,
                 initial=VehicleState(time_s=0.0, pos_ned_m=(0.0, 0.0, -30.0),
                                      rotor_omega_rad_s=(W,) * 4))


def fly(plant, seconds):
    out = []
    for _ in range(int(round(seconds / DT))):
        plant.advance((W,) * 4, DT)
        out.append(plant.state)
    return out


def test_shove_accelerates_along_the_body_axis_for_its_time_only():
    plant = hovering()
    plant.set_world(world(SIM_SHOVE_X=5.0, SIM_SHOVE_TIME=1000))
    states = fly(plant, 2.0)
    v_1s, v_2s = states[499].vel_ned_m_s[0], states[-1].vel_ned_m_s[0]
    assert v_1s == pytest.approx(5.0, rel=2e-3)              # 5 m/s² for 1 s (Kft drag)
    assert v_2s == pytest.approx(v_1s, rel=2e-3)             # and no more after it
    assert abs(states[-1].vel_ned_m_s[1]) < 1e-9
    again = fly(plant, 1.0)                                   # the same world again: nothing
    assert again[-1].vel_ned_m_s[0] <= v_2s
    plant.set_world(world(SIM_SHOVE_X=5.0, SIM_SHOVE_TIME=500))   # a new time: a new shove
    assert fly(plant, 1.0)[-1].vel_ned_m_s[0] == pytest.approx(v_2s + 2.5, rel=3e-3)


def test_twist_spins_the_body_for_its_time():
    plant = hovering()
    plant.set_world(world(SIM_TWIST_Z=2.0, SIM_TWIST_TIME=500))
    states = fly(plant, 1.0)
    assert states[249].rates_b_rad_s[2] == pytest.approx(1.0, rel=0.1)   # 2 rad/s² × 0.5 s
    assert states[-1].rates_b_rad_s[2] < states[249].rates_b_rad_s[2]    # friction, no twist


def test_a_push_is_the_same_compiled_and_interpreted():
    pytest.importorskip("numba")
    runs = []
    for backend in ("python", "numba"):
        plant = hovering(backend)
        plant.set_world(world(SIM_SHOVE_Y=-3.0, SIM_SHOVE_TIME=300, SIM_TWIST_X=1.0,
                              SIM_TWIST_TIME=200))
        runs.append(fly(plant, 1.0))
    assert runs[0] == runs[1]
