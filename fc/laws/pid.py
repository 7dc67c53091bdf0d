"""PID baseline: the comparison controller of thesis §5.6 / Table 5-1 (ref. [25]).

Per axis (altitude, roll, pitch, yaw) a PID on the error with derivative on the
measurement, scaled by the model's mass or inertia so the gains are in
(rad/s)² terms, with gravity and tilt compensation on thrust:

    U1 = m·(g + kp·e + ki·∫e - kd·ḣ) / (cosφ cosθ)
    τ  = I·(kp·e + ki·∫e - kd·ẋ_b)            (e = reference - measurement)

It has no knowledge of the uncertainties; its integrator is what rejects them.
Integrators are frozen while the mixer saturates (conditional integration).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from vehicle.airframe import Airframe
from vehicle.frames import body_rates_to_euler_rates, wrap_pi
from vehicle.types import AttitudeAltitudeTarget, ControlOutput, MixerLimits, SensorSample


@dataclass(frozen=True, slots=True)
class PidAxisGains:
    kp: float  # 1/s²
    ki: float  # 1/s³
    kd: float  # 1/s


@dataclass(frozen=True, slots=True)
class PidGains:
    """Defaults: ωn = 20 rad/s, ζ = 0.6 per axis and a small integral, a PD-dominated design
    tuned so that its nominal step response (0.30 s 2 % settling, 10 % overshoot on the
    ideal actuator) is what Table 5-1 quotes for the PID of ref. [25] (0.3 s, 10 %)."""

    alt: PidAxisGains = PidAxisGains(400.0, 40.0, 24.0)
    roll: PidAxisGains = PidAxisGains(400.0, 40.0, 24.0)
    pitch: PidAxisGains = PidAxisGains(400.0, 40.0, 24.0)
    yaw: PidAxisGains = PidAxisGains(400.0, 40.0, 24.0)
    integrator_limit: float = 50.0  # |∫e| limit, units of the error·s


@dataclass(frozen=True, slots=True)
class PidMemory:
    int_alt: float = 0.0
    int_roll: float = 0.0
    int_pitch: float = 0.0
    int_yaw: float = 0.0


def _axis(err: float, rate: float, ref_rate: float, integ: float, g: PidAxisGains,
          dt_s: float, freeze: bool, limit: float) -> tuple[float, float]:
    accel = g.kp * err + g.ki * integ + g.kd * (ref_rate - rate)
    if not freeze:
        integ = max(-limit, min(limit, integ + err * dt_s))
    return accel, integ


def pid_step(sample: SensorSample, target: AttitudeAltitudeTarget, mem: PidMemory,
             gains: PidGains, model: Airframe, limits: MixerLimits,
             dt_s: float) -> tuple[ControlOutput, PidMemory]:
    """One tick of the PID baseline; same signature as fc.laws.controller.backstepping_step."""
    roll, pitch, yaw = sample.euler_rad
    droll, dpitch, dyaw = body_rates_to_euler_rates(sample.euler_rad, sample.gyro_b_rad_s)
    lim = gains.integrator_limit
    thrust_frozen = limits.thrust_high or limits.thrust_low
    a_z, i_alt = _axis(target.alt.value + sample.pos_ned_m[2], -sample.vel_ned_m_s[2],
                       target.alt.rate, mem.int_alt, gains.alt, dt_s, thrust_frozen, lim)
    a_r, i_roll = _axis(target.roll.value - roll, droll, target.roll.rate, mem.int_roll,
                        gains.roll, dt_s, limits.roll_pitch, lim)
    a_p, i_pitch = _axis(target.pitch.value - pitch, dpitch, target.pitch.rate, mem.int_pitch,
                         gains.pitch, dt_s, limits.roll_pitch, lim)
    a_y, i_yaw = _axis(wrap_pi(target.yaw.value - yaw), dyaw, target.yaw.rate, mem.int_yaw,
                       gains.yaw, dt_s, limits.yaw, lim)
    tilt_cos = max(math.cos(roll) * math.cos(pitch), 0.2)
    thrust = model.mass_kg * (model.gravity_m_s2 + a_z + target.alt.accel) / tilt_cos
    torque = (model.ix_kg_m2 * (a_r + target.roll.accel),
              model.iy_kg_m2 * (a_p + target.pitch.accel),
              model.iz_kg_m2 * (a_y + target.yaw.accel))
    return ControlOutput(sample.time_s, thrust, torque), PidMemory(i_alt, i_roll, i_pitch, i_yaw)
