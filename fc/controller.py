"""One tick of the flight controller's control laws, as pure functions.

Pipeline of a tick (no clock, socket or global here; the runner owns time):

    SensorSample + PositionSetpoint
      -> position loop (fc.position)          -> a_cmd (NED)
      -> tilt (fc.position.tilt_from_accel)   -> raw φ_r, θ_r
      -> command filters (fc.command_filter)  -> AttitudeAltitudeTarget (value, rate, accel)
      -> a controller from CONTROLLERS        -> ControlOutput (U1 N, torques N·m)

Controllers plug in through ``CONTROLLERS``: every entry has the signature

    law(sample, target, memory, gains, model, limits, dt_s) -> (ControlOutput, memory)

``limits`` is the MixerLimits of the previous tick's motor command: adaptation of
a saturated axis is frozen.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from fc.altitude import altitude_law
from fc.attitude import angle_law
from fc.command_filter import FilterState, command_filter_step
from fc.estimates import AdaptiveEstimates
from fc.params import ControllerGains
from fc.pid import PidMemory, pid_step
from fc.position import PositionMemory, horizontal_accel, tilt_from_accel
from vehicle.airframe import Airframe
from vehicle.frames import body_rates_to_euler_rates, wrap_pi
from vehicle.types import (AttitudeAltitudeTarget, ControlOutput, MixerLimits, NO_LIMITS,
                           PositionSetpoint, Reference, SensorSample)


def backstepping_step(sample: SensorSample, target: AttitudeAltitudeTarget,
                      est: AdaptiveEstimates, gains: ControllerGains, model: Airframe,
                      limits: MixerLimits, dt_s: float) -> tuple[ControlOutput, AdaptiveEstimates]:
    """The four adaptive backstepping laws (thesis eqs. 4-10, 4-20, 4-21, 4-26, corrected).

    sample: measured state (NED/FRD). target: altitude (up, m) and Euler references.
    est: adaptive estimates. model: the airframe the controller believes in
    (mass, inertias, g). Returns U1..U4 as (thrust N, body torques N·m) and the
    new estimates.
    """
    roll, pitch, yaw = sample.euler_rad
    droll, dpitch, dyaw = body_rates_to_euler_rates(sample.euler_rad, sample.gyro_b_rad_s)
    ix, iy, iz = model.ix_kg_m2, model.iy_kg_m2, model.iz_kg_m2
    thrust_frozen = limits.thrust_high or limits.thrust_low
    tilt_frozen = limits.roll_pitch or thrust_frozen
    thrust, eps1, eps2 = altitude_law(
        -sample.pos_ned_m[2], -sample.vel_ned_m_s[2], roll, pitch, target.alt,
        est.eps1, est.eps2, gains.altitude, model.mass_kg, model.gravity_m_s2, dt_s,
        freeze=thrust_frozen)
    # roll: φ̈ = (θ̇ψ̇(Iy-Iz) + τx)/Ix + η·φ                                  (4-21)
    tau_x, eta = angle_law(roll - target.roll.value, roll, droll, target.roll, est.eta,
                           gains.roll, ix, dpitch * dyaw * (iy - iz), dt_s,
                           freeze=tilt_frozen)
    # pitch: θ̈ = (φ̇ψ̇(Iz-Ix) + τy)/Iy + μ·θ                                 (4-26)
    tau_y, mu = angle_law(pitch - target.pitch.value, pitch, dpitch, target.pitch, est.mu,
                          gains.pitch, iy, droll * dyaw * (iz - ix), dt_s,
                          freeze=tilt_frozen)
    # yaw: ψ̈ = (φ̇θ̇(Ix-Iy) + τz)/Iz + ρ·ψ                                   (4-20)
    tau_z, rho = angle_law(wrap_pi(yaw - target.yaw.value), yaw, dyaw, target.yaw, est.rho,
                           gains.yaw, iz, droll * dpitch * (ix - iy), dt_s,
                           freeze=limits.yaw or tilt_frozen)
    out = ControlOutput(sample.time_s, thrust, (tau_x, tau_y, tau_z))
    return out, AdaptiveEstimates(eps1, eps2, rho, eta, mu)


@dataclass(frozen=True, slots=True)
class ReferenceFilters:
    """Command-filter states that turn raw references into (value, rate, accel)."""

    alt: FilterState
    roll: FilterState
    pitch: FilterState
    yaw: FilterState


def filters_at(sample: SensorSample) -> ReferenceFilters:
    """Filters initialised on the current state (no step at engagement)."""
    roll, pitch, yaw = sample.euler_rad
    return ReferenceFilters(FilterState(-sample.pos_ned_m[2]), FilterState(roll),
                            FilterState(pitch), FilterState(yaw))


def shape_references(raw_alt_m: float, raw_roll: float, raw_pitch: float, raw_yaw: float,
                     f: ReferenceFilters, gains: ControllerGains, dt_s: float,
                     alt_rate_limits: tuple[float, float] | None = None
                     ) -> tuple[AttitudeAltitudeTarget, ReferenceFilters]:
    """Pass raw references through the command filters (yaw wrap-aware).

    alt_rate_limits: (climb, descent) m/s limits on the altitude reference, or None.
    """
    rate_lim = math.inf
    if alt_rate_limits is not None:
        climb, descent = alt_rate_limits
        rate_lim = climb if raw_alt_m >= f.alt.value else descent
    alt = command_filter_step(f.alt, raw_alt_m, gains.alt_filter_wn_rad_s, dt_s, rate_lim,
                              accel_limit=gains.alt_accel_limit_m_s2)
    att_wn, att_acc = gains.att_filter_wn_rad_s, gains.att_accel_limit_rad_s2
    roll = command_filter_step(f.roll, raw_roll, att_wn, dt_s, accel_limit=att_acc)
    pitch = command_filter_step(f.pitch, raw_pitch, att_wn, dt_s, accel_limit=att_acc)
    yaw_target = f.yaw.value + wrap_pi(raw_yaw - f.yaw.value)
    yaw = command_filter_step(f.yaw, yaw_target, gains.yaw_filter_wn_rad_s, dt_s,
                              accel_limit=gains.yaw_accel_limit_rad_s2)
    if abs(yaw.value) > 4.0:  # keep the filter state near (-π, π] without a jump in the output
        yaw = FilterState(wrap_pi(yaw.value), yaw.rate, yaw.accel)
    # Reference(value, rate, accel) of each filter (FilterState.as_reference, inlined)
    target = AttitudeAltitudeTarget(Reference(alt.value, alt.rate, alt.accel),
                                    Reference(roll.value, roll.rate, roll.accel),
                                    Reference(pitch.value, pitch.rate, pitch.accel),
                                    Reference(yaw.value, yaw.rate, yaw.accel))
    return target, ReferenceFilters(alt, roll, pitch, yaw)


BRAKE_AND_HOLD = PositionSetpoint(None)  # zero velocity, hold altitude and heading


def setpoint_is_finite(sp: PositionSetpoint) -> bool:
    """True if every number in the setpoint is finite (None fields are allowed)."""
    isfinite = math.isfinite
    vn, ve, vd = sp.vel_ned_m_s
    an, ae, ad = sp.acc_ned_m_s2
    if not (isfinite(vn) and isfinite(ve) and isfinite(vd)
            and isfinite(an) and isfinite(ae) and isfinite(ad)):
        return False
    if sp.pos_ned_m is not None:
        pn, pe, pd = sp.pos_ned_m
        if not (isfinite(pn) and isfinite(pe) and isfinite(pd)):
            return False
    return sp.yaw_rad is None or isfinite(sp.yaw_rad)


@dataclass(frozen=True, slots=True)
class FlightMemory:
    """Everything the controller remembers between ticks."""

    estimates: AdaptiveEstimates
    filters: ReferenceFilters
    position: PositionMemory = PositionMemory()


def initial_memory(sample: SensorSample) -> FlightMemory:
    return FlightMemory(AdaptiveEstimates(), filters_at(sample))


def position_control_step(sample: SensorSample, sp: PositionSetpoint, mem: FlightMemory,
                          gains: ControllerGains, model: Airframe,
                          limits: MixerLimits = NO_LIMITS, dt_s: float = 0.002
                          ) -> tuple[ControlOutput, FlightMemory, AttitudeAltitudeTarget]:
    """Full tick: position setpoint (NED) -> U1..U4, through the backstepping laws.

    Returns the control output, the new memory and the shaped attitude/altitude
    target (for logging).
    """
    pg = gains.position
    if not setpoint_is_finite(sp):  # defence in depth: the command layer refuses these first
        sp = BRAKE_AND_HOLD
    an, ae, pos_mem = horizontal_accel(sample, sp, mem.position, pg, dt_s,
                                       freeze=limits.any)
    yaw_sp = sample.euler_rad[2] if sp.yaw_rad is None else sp.yaw_rad
    if sp.pos_ned_m is not None:
        alt_sp = -sp.pos_ned_m[2]
    else:  # velocity-only: a target whose filter rate command (ωn/2)·(target - value) is -v_d
        alt_sp = mem.filters.alt.value - sp.vel_ned_m_s[2] * 2.0 / gains.alt_filter_wn_rad_s
    roll_r, pitch_r = tilt_from_accel(an, ae, -mem.filters.alt.accel, mem.filters.yaw.value,
                                      model.gravity_m_s2, pg.max_tilt_rad)
    target, filters = shape_references(alt_sp, roll_r, pitch_r, yaw_sp, mem.filters, gains, dt_s,
                                       (pg.climb_max_m_s, pg.descent_max_m_s))
    out, est = backstepping_step(sample, target, mem.estimates, gains, model, limits, dt_s)
    return out, FlightMemory(est, filters, pos_mem), target



# name -> (law, initial-memory factory); one signature for every law (module docstring)
CONTROLLERS = {
    "backstepping": (backstepping_step, AdaptiveEstimates),
    "pid": (pid_step, PidMemory),
}
