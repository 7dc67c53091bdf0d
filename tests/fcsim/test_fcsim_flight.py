"""Closed-loop flights of the rigid-body plant through the full position loop (no sockets)."""
import math

import numpy as np
import pytest

from fc.params import ParamStore, controller_gains
from fcsim.closed_loop import SimConfig, position_tick, simulate
from fcsim.scenarios import setpoint_at, takeoff_step_hover
from sitl import SensorNoise
from vehicle.airframe import THESIS_AIRFRAME
from vehicle.geometry import X
from vehicle.types import PositionSetpoint

GAINS = controller_gains(ParamStore())


def _fly(setpoint, duration_s, cfg=SimConfig(), gains=GAINS):
    return simulate(cfg, position_tick(cfg, gains, setpoint), duration_s)


def _at(log, t_s):
    i = int(round(t_s * 500)) - 1
    return np.array([log["n"][i], log["e"][i], log["d"][i]]), log["yaw"][i]


def test_takeoff_step_turn_hover():
    legs = takeoff_step_hover(alt_m=2.0, step_north_m=5.0, yaw_rad=0.5)
    log = _fly(lambda t: setpoint_at(legs, t), 20.0)
    pos, _ = _at(log, 5.9)
    assert np.linalg.norm(pos - [0, 0, -2]) < 0.05
    pos, _ = _at(log, 13.9)
    assert np.linalg.norm(pos - [5, 0, -2]) < 0.15
    pos, yaw = _at(log, 20.0)
    assert np.linalg.norm(pos - [5, 0, -2]) < 0.05 and abs(yaw - 0.5) < 0.01
    omega = np.stack([log[f"w{i}"] for i in range(1, 5)])
    assert omega.max() <= THESIS_AIRFRAME.omega_max_rad_s and omega.min() >= 0.0
    # never below the ground, no tilt beyond ANGLE_MAX (30 deg) + margin
    assert log["d"].max() <= 1e-9
    assert np.abs(log["roll"]).max() < math.radians(35) and np.abs(log["pitch"]).max() < math.radians(35)


def test_starts_on_ground_and_stays_there_without_climb_command():
    log = _fly(lambda t: PositionSetpoint((0.0, 0.0, 0.0), yaw_rad=0.0), 3.0)
    assert np.all(log["d"] >= -1e-6) and np.all(log["d"] <= 1e-9)


def test_velocity_setpoint_holds_speed():
    sp = PositionSetpoint(None, vel_ned_m_s=(1.0, 0.0, 0.0), yaw_rad=0.0)
    def setpoint(t):
        return PositionSetpoint((0, 0, -3.0), yaw_rad=0.0) if t < 5 else sp
    log = _fly(setpoint, 12.0)
    i = slice(int(10 * 500), int(12 * 500))
    assert abs(np.mean(log["vn"][i]) - 1.0) < 0.05
    assert abs(np.mean(log["ve"][i])) < 0.05
    assert abs(np.mean(log["d"][i]) + 3.0) < 0.1


def test_x_frame_and_noisy_sensors_still_fly():
    cfg = SimConfig(geometry=X, noise=SensorNoise(pos_m=0.01, vel_m_s=0.02, attitude_rad=0.002,
                                                  gyro_rad_s=0.01), seed=3)
    log = _fly(lambda t: PositionSetpoint((2.0, -1.0, -3.0), yaw_rad=-0.3), 15.0, cfg)
    pos, yaw = _at(log, 15.0)
    assert np.linalg.norm(pos - [2, -1, -3]) < 0.2 and abs(yaw + 0.3) < 0.05


def test_thesis_plant_flies_position_loop():
    cfg = SimConfig(plant_model="thesis")
    log = _fly(lambda t: PositionSetpoint((1.0, 1.0, -1.0), yaw_rad=0.2), 12.0, cfg)
    pos, yaw = _at(log, 12.0)
    assert np.linalg.norm(pos - [1, 1, -1]) < 0.1 and abs(yaw - 0.2) < 0.01


def test_deterministic():
    sp = lambda t: PositionSetpoint((1.0, 0.0, -1.0), yaw_rad=0.1)
    a = _fly(sp, 3.0)
    b = _fly(sp, 3.0)
    for k in ("n", "e", "d", "roll", "pitch", "yaw", "w1"):
        assert np.array_equal(a[k], b[k])


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_setpoint_brakes_and_holds(bad):
    """A non-finite setpoint never reaches the laws: the vehicle brakes and holds where it is."""
    log = _fly(lambda t: PositionSetpoint((bad, 0.0, -1.0), yaw_rad=0.0) if t > 4 else
               PositionSetpoint((0, 0, -1.0), yaw_rad=0.0), 8.0)
    omega = np.stack([log[f"w{i}"] for i in range(1, 5)])
    assert np.all(np.isfinite(omega))
    pos, yaw = _at(log, 8.0)
    assert np.linalg.norm(pos - [0, 0, -1]) < 0.05 and abs(yaw) < 0.01
