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
from vehicle.jit import jitable
from vehicle.frames import rotation_nb, wrap_pi
from vehicle.sensor_layout import N_SENSORS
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
    """v plus one draw of N(0, std²) per component, drawn in component order."""
    if std == 0.0:
        return tuple(v)
    if hasattr(rng, "gauss"):  # random.Random
        g = rng.gauss
        if len(v) == 3:  # written out: the same draws in the same order, no generator
            return (v[0] + g(0.0, std), v[1] + g(0.0, std), v[2] + g(0.0, std))
        return tuple(a + g(0.0, std) for a in v)
    return tuple(a + float(rng.normal(0.0, std)) for a in v)  # numpy Generator


def specific_force_b(state: VehicleState, airframe: Airframe, accel_ned: Vec3) -> Vec3:
    """Accelerometer reading without noise: R_nbᵀ·(a_ned - g·e_z), FRD, m/s²."""
    roll, pitch, yaw = state.euler_rad
    return specific_force(roll, pitch, yaw, accel_ned[0], accel_ned[1], accel_ned[2],
                          airframe.gravity_m_s2)


@jitable
def specific_force(roll, pitch, yaw, a_n, a_e, a_d, g):
    """R_nbᵀ·(a - g·e_z) for the attitude (rad) and the NED acceleration (m/s²): the
    accelerometer's noise-free reading, FRD, m/s² (one source: the plant kernel's too)."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rotation_nb(roll, pitch, yaw)
    s0, s1, s2 = a_n, a_e, a_d - g
    return (r00 * s0 + r10 * s1 + r20 * s2,
            r01 * s0 + r11 * s1 + r21 * s2,
            r02 * s0 + r12 * s1 + r22 * s2)


def sense(state: VehicleState, airframe: Airframe, noise: SensorNoise, rng: Any,
          accel_ned: Vec3, battery: Any = None, sensors: tuple = ()) -> SensorSample:
    """Sample the sensors for the true state.

    state: true plant state. airframe: for g. noise: std devs (``NO_NOISE``: exact).
    rng: ``random.Random`` or numpy ``Generator`` seeded by the caller (may be None
    when all noise is zero). accel_ned: true acceleration of the centre of mass in
    NED, m/s² (``Plant.accel_ned_m_s2``); the accelerometer reads the specific force
    in FRD, (0, 0, -g) at rest and level. battery: the battery monitor's reading
    (``Plant.battery_reading``, a ``sitl.battery.BatteryReading``), copied without
    noise; None (default): no monitor, the battery fields are NaN. sensors: the raw
    sensor block to attach (``sitl.sensor_models``' readings, e.g. from
    ``Plant.observation``), as it is; () (default): none.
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
        sensors=sensors,
    )


# ------------------------------------------------------------- array-level sampling
# The plant's fast paths (``Plant.observation``, ``sitl.server.Lockstep``,
# ``fcsim.inprocess_port``) carry a state and its sample as the 56 values of a STATE
# datagram (``vehicle.plant_link``, wire order): time, pos, vel, euler, rates, rotors,
# then the sample's pos, vel, euler, gyro, accel, battery V, A, mAh, raw sensors. These give the
# same values as ``sense`` bit for bit.

_NAN3 = (math.nan, math.nan, math.nan)
_NO_SENSORS = (math.nan,) * N_SENSORS     # a plant without sensor models (the thesis model)


def observation(state: VehicleState, airframe: Airframe, accel_ned: Vec3,
                battery: Any = None) -> tuple:
    """The 56 STATE values of ``state`` and its noise-free sample (``sense`` with
    ``NO_NOISE``), without raw sensors (NaN: the plant models none)."""
    s = state
    bat = _NAN3 if battery is None else (battery.voltage_v, battery.current_a, battery.used_mah)
    return (s.time_s, *s.pos_ned_m, *s.vel_ned_m_s, *s.euler_rad, *s.rates_b_rad_s,
            *s.rotor_omega_rad_s, *s.pos_ned_m, *s.vel_ned_m_s, *s.euler_rad, *s.rates_b_rad_s,
            *specific_force_b(state, airframe, accel_ned), *bat, *_NO_SENSORS)


def add_noise(values: tuple, noise: SensorNoise, rng: Any) -> tuple:
    """The STATE values with ``noise`` added to the sample part, drawing from ``rng`` in
    ``sense``'s order (attitude, position, velocity, gyro, accelerometer; yaw wrapped when
    the attitude is noisy), so the same stream gives the same sample bit for bit."""
    v = values
    euler = _noisy(v[23:26], noise.attitude_rad, rng)
    pos = _noisy(v[17:20], noise.pos_m, rng)
    vel = _noisy(v[20:23], noise.vel_m_s, rng)
    if noise.attitude_rad:
        euler = (euler[0], euler[1], wrap_pi(euler[2]))
    gyro = _noisy(v[26:29], noise.gyro_rad_s, rng)
    accel = _noisy(v[29:32], noise.accel_m_s2, rng)
    return (*v[:17], *pos, *vel, *euler, *gyro, *accel, *v[32:])
