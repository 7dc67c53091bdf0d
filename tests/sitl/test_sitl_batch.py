"""BatchPlant: N vectorised rigid-body plants match N sitl.Plant instances."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from sitl import Plant
from sitl.batch import BatchPlant
from sitl.models import rigid_body
from vehicle.airframe import THESIS_AIRFRAME as A
from vehicle.geometry import PLUS, X
from vehicle.types import VehicleState

DT = 0.002
W_H = A.hover_omega_rad_s


def random_states(rng, n):
    states = []
    for _ in range(n):
        states.append(VehicleState(
            time_s=0.0,
            pos_ned_m=tuple(rng.uniform(-5.0, 5.0, 2)) + (rng.uniform(-20.0, -5.0),),
            vel_ned_m_s=tuple(rng.uniform(-2.0, 2.0, 3)),
            euler_rad=tuple(rng.uniform(-0.5, 0.5, 2)) + (rng.uniform(-3.0, 3.0),),
            rates_b_rad_s=tuple(rng.uniform(-1.0, 1.0, 3)),
            rotor_omega_rad_s=tuple(rng.uniform(150.0, 250.0, 4)),
        ))
    return states


def plant_x(p: Plant) -> np.ndarray:
    return np.array(p._x)  # the 17-state of sitl.Plant (rigid body)


@pytest.mark.parametrize("airframe,geometry,substeps", [
    (A, PLUS, 1),
    (A, X, 2),
    (replace(A, motor_tau_s=0.0), PLUS, 1),
])
def test_batch_matches_separate_plants(airframe, geometry, substeps):
    rng = np.random.default_rng(42)
    states = random_states(rng, 3)
    # vehicle 3: resting on the ground (tilted yaw), lifts off later; vehicle 4: NaN commands
    states.append(VehicleState(time_s=0.0, euler_rad=(0.0, 0.0, 0.7)))
    states.append(random_states(rng, 1)[0])
    n = len(states)
    batch = BatchPlant.from_states(states, airframe, geometry, substeps)
    plants = [Plant("rigid_body", airframe=airframe, geometry=geometry, substeps=substeps,
                    initial=s) for s in states]
    assert batch.on_ground[3] and plants[3].on_ground
    freq = rng.uniform(0.5, 3.0, (n, 4))
    phase = rng.uniform(0.0, 2 * math.pi, (n, 4))
    worst = 0.0
    saw_ground = saw_lift = False
    for k in range(1000):  # 2 s
        t = k * DT
        cmd = W_H * (1.0 + 0.15 * np.sin(2 * math.pi * freq * t + phase))
        cmd[0, 0] = 1000.0 if k % 7 == 0 else cmd[0, 0]          # above omega_max
        cmd[1, 2] = -50.0 if k % 5 == 0 else cmd[1, 2]           # below omega_min
        cmd[3] = 0.9 * W_H if t < 1.0 else 1.2 * W_H             # ground, then lift-off
        cmd[4, k % 4] = math.nan                                 # NaN commands
        if k % 3 == 0:
            cmd[4, (k + 1) % 4] = math.inf
        out = batch.step(cmd, DT)
        for i, p in enumerate(plants):
            s = p.step(cmd[i].tolist(), DT)
            worst = max(worst, float(np.max(np.abs(plant_x(p) - out[i]))))
            assert batch.on_ground[i] == s.on_ground
        np.testing.assert_array_equal(batch.command_rad_s,
                                      np.array([p.command_rad_s for p in plants]))
        saw_ground |= bool(batch.on_ground[3])
        saw_lift |= bool(saw_ground and not batch.on_ground[3])
    assert worst <= 1e-9
    assert saw_ground and saw_lift
    assert np.all(np.isfinite(batch.state))
    for i, p in enumerate(plants):
        a, b = batch.to_state(i), p.state
        assert a.time_s == pytest.approx(b.time_s, abs=1e-12)
        assert a.on_ground == b.on_ground
        for fa, fb in ((a.pos_ned_m, b.pos_ned_m), (a.vel_ned_m_s, b.vel_ned_m_s),
                       (a.euler_rad, b.euler_rad), (a.rates_b_rad_s, b.rates_b_rad_s),
                       (a.rotor_omega_rad_s, b.rotor_omega_rad_s)):
            assert fa == pytest.approx(fb, abs=1e-9)


def test_ground_contact_never_lets_d_positive():
    rng = np.random.default_rng(7)
    n = 40
    states = random_states(rng, n)
    states = [replace(s, pos_ned_m=(0.0, 0.0, -float(rng.uniform(0.0, 3.0)))) for s in states]
    batch = BatchPlant.from_states(states, substeps=2)
    for k in range(600):
        cmd = rng.uniform(0.0, 1.1 * W_H, (n, 4)) if k < 400 else np.zeros((n, 4))
        x = batch.step(cmd, DT)
        assert x[:, 2].max() <= 0.0
        g = batch.on_ground
        assert np.all(x[g, 2] == 0.0) and np.all(x[g, 3:6] == 0.0) and np.all(x[g, 10:13] == 0.0)
        assert np.allclose(x[g, 7:9], 0.0, atol=1e-15)  # levelled
    assert batch.on_ground.all()  # motors off: all down


def test_hover_stays_put():
    yaw = [0.0, 1.0, -2.5]
    states = [VehicleState(time_s=0.0, pos_ned_m=(i, -i, -10.0 - i), euler_rad=(0.0, 0.0, y),
                           rotor_omega_rad_s=(W_H,) * 4) for i, y in enumerate(yaw)]
    batch = BatchPlant.from_states(states)
    x0 = batch.state.copy()
    cmd = np.full((3, 4), W_H)
    for _ in range(1250):  # 2.5 s
        x = batch.step(cmd, DT)
    assert np.max(np.abs(x[:, 0:3] - x0[:, 0:3])) < 1e-6
    for i, y in enumerate(yaw):
        s = batch.to_state(i)
        assert s.time_s == pytest.approx(2.5)
        assert max(abs(s.euler_rad[0]), abs(s.euler_rad[1])) < 1e-9
        assert s.euler_rad[2] == pytest.approx(y, abs=1e-9)
    assert not batch.on_ground.any()


def test_api_shapes_reset_roundtrip_and_errors():
    b = BatchPlant(4)
    assert b.state.shape == (4, 17) and b.state.dtype == np.float64
    assert b.on_ground.all()  # default: at rest at the origin
    with pytest.raises(ValueError):
        b.state[0, 0] = 1.0  # read-only view
    s = VehicleState(time_s=1.5, pos_ned_m=(1.0, 2.0, -3.0), vel_ned_m_s=(0.1, 0.2, 0.3),
                     euler_rad=(0.1, -0.2, 0.3), rates_b_rad_s=(0.01, 0.02, 0.03),
                     rotor_omega_rad_s=(100.0, 110.0, 120.0, 130.0))
    b2 = BatchPlant.from_states([s, s])
    r = b2.to_state(1)
    assert r.time_s == 1.5 and not r.on_ground
    for fa, fb in ((r.pos_ned_m, s.pos_ned_m), (r.euler_rad, s.euler_rad),
                   (r.rotor_omega_rad_s, s.rotor_omega_rad_s)):
        assert fa == pytest.approx(fb, abs=1e-12)
    x = b2.state.copy()
    x[0, 6:10] *= 3.0  # reset renormalises
    x[1, 2] = 0.5      # and puts d >= 0 on the ground
    b2.reset(x, time_s=[0.0, 2.0])
    assert np.linalg.norm(b2.state[0, 6:10]) == pytest.approx(1.0, abs=1e-15)
    assert b2.on_ground.tolist() == [False, True] and b2.state[1, 2] == 0.0
    assert b2.time_s.tolist() == [0.0, 2.0]
    before = b2.state.copy()
    b2.step(np.full((2, 4), W_H), 0.0)  # dt = 0: nothing moves
    np.testing.assert_array_equal(b2.state, before)
    assert len(b2.to_states()) == 2
    x_list = rigid_body.from_vehicle_state(s)
    assert b2.state.shape[1] == len(x_list)
    with pytest.raises(ValueError):
        b2.step(np.zeros((3, 4)), DT)
    with pytest.raises(ValueError):
        b2.step(np.zeros((2, 4)), math.nan)
    with pytest.raises(ValueError):
        b2.reset(np.zeros((3, 17)))
    with pytest.raises(ValueError):
        BatchPlant(0)
    with pytest.raises(ValueError):
        BatchPlant(2, substeps=0)
