"""Sensors: what the FC sees of the true plant state, with optional Gaussian noise.

Kept apart from the dynamics so the same plant can feed ideal or noisy sensors.
The caller owns and seeds the random generator (``random.Random`` or a numpy
``Generator``), so noisy runs are reproducible.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from vehicle.airframe import Airframe
from vehicle.frames import rotation_nb, wrap_pi
from vehicle.types import SensorSample, Vec3, VehicleState


@dataclass(frozen=True, slots=True)
class SensorNoise:
    """Standard deviations of white Gaussian noise added to each measurement (0: exact).

    pos_m: position, m, per NED axis.       vel_m_s: velocity, m/s, per NED axis.
    attitude_rad: Euler angles, rad.        gyro_rad_s: body rates, rad/s.
    accel_m_s2: specific force, m/s², per FRD axis.
    """

    pos_m: float = 0.0
    vel_m_s: float = 0.0
    attitude_rad: float = 0.0
    gyro_rad_s: float = 0.0
    accel_m_s2: float = 0.0


NO_NOISE = SensorNoise()


def _noisy(v: Vec3, std: float, rng: Any) -> Vec3:
    if std == 0.0:
        return tuple(v)
    if hasattr(rng, "gauss"):  # random.Random
        return tuple(a + rng.gauss(0.0, std) for a in v)
    return tuple(a + float(rng.normal(0.0, std)) for a in v)  # numpy Generator


def specific_force_b(state: VehicleState, airframe: Airframe, accel_ned: Vec3) -> Vec3:
    """Accelerometer reading without noise: R_nbᵀ·(a_ned - g·e_z), FRD, m/s²."""
    rows = rotation_nb(*state.euler_rad)
    s = (accel_ned[0], accel_ned[1], accel_ned[2] - airframe.gravity_m_s2)
    return tuple(rows[0][j] * s[0] + rows[1][j] * s[1] + rows[2][j] * s[2] for j in range(3))


def sense(state: VehicleState, airframe: Airframe, noise: SensorNoise, rng: Any,
          accel_ned: Vec3, battery: Any = None) -> SensorSample:
    """Sample the sensors for the true state.

    state: true plant state. airframe: for g. noise: std devs (``NO_NOISE``: exact).
    rng: ``random.Random`` or numpy ``Generator`` seeded by the caller (may be None
    when all noise is zero). accel_ned: true acceleration of the centre of mass in
    NED, m/s² (``Plant.accel_ned_m_s2``); the accelerometer reads the specific force
    in FRD, (0, 0, -g) at rest and level. battery: the battery monitor's reading
    (``Plant.battery_reading``, a ``sitl.battery.BatteryReading``), copied without
    noise; None (default): no monitor, the battery fields are NaN.
    """
    euler = _noisy(state.euler_rad, noise.attitude_rad, rng)
    return SensorSample(
        time_s=state.time_s,
        pos_ned_m=_noisy(state.pos_ned_m, noise.pos_m, rng),
        vel_ned_m_s=_noisy(state.vel_ned_m_s, noise.vel_m_s, rng),
        euler_rad=(euler[0], euler[1], wrap_pi(euler[2])) if noise.attitude_rad else euler,
        gyro_b_rad_s=_noisy(state.rates_b_rad_s, noise.gyro_rad_s, rng),
        accel_b_m_s2=_noisy(specific_force_b(state, airframe, accel_ned), noise.accel_m_s2, rng),
        rotor_omega_rad_s=tuple(state.rotor_omega_rad_s),
        on_ground=state.on_ground,
        battery_v=battery.voltage_v if battery is not None else math.nan,
        battery_a=battery.current_a if battery is not None else math.nan,
        battery_used_mah=battery.used_mah if battery is not None else math.nan,
    )
