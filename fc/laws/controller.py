"""One tick of the flight controller's control laws, as pure functions.

Pipeline of a tick (no clock, socket or global here; the runner owns time):

    SensorSample + PositionSetpoint
      -> position loop (fc.laws.position)          -> a_cmd (NED)
      -> tilt (fc.laws.position.tilt_from_accel)   -> raw φ_r, θ_r
      -> command filters (fc.laws.command_filter)  -> AttitudeAltitudeTarget (value, rate, accel)
      -> a controller from CONTROLLERS        -> ControlOutput (U1 N, torques N·m)

Controllers plug in through ``CONTROLLERS``: every entry has the signature

    law(sample, target, memory, gains, model, limits, dt_s) -> (ControlOutput, memory)

``limits`` is the MixerLimits of the previous tick's motor command: adaptation of
a saturated axis is frozen.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from fc.laws.command_filter import FilterState
from fc.laws.estimates import AdaptiveEstimates
from fc.laws.layout import N_STATE, S_EPS1, S_TGT
from fc.laws.pid import PidMemory, pid_step
from fc.laws.position import PositionMemory
from fc.laws.tick import backstepping, pack_params, position_laws, setpoint_args, shape
from fc.params import ControllerGains
from mixer.mix import limits_code
from vehicle.airframe import Airframe
from vehicle.types import (AttitudeAltitudeTarget, ControlOutput, MixerLimits, NO_LIMITS,
                           PositionSetpoint, Reference, SensorSample)


def backstepping_step(sample: SensorSample, target: AttitudeAltitudeTarget,
                      est: AdaptiveEstimates, gains: ControllerGains, model: Airframe,
                      limits: MixerLimits, dt_s: float) -> tuple[ControlOutput, AdaptiveEstimates]:
    """The four adaptive backstepping laws (thesis eqs. 4-10, 4-20, 4-21, 4-26, corrected):
    ``fc.laws.tick.backstepping`` on dataclasses.

    sample: measured state (NED/FRD). target: altitude (up, m) and Euler references.
    est: adaptive estimates. model: the airframe the controller believes in
    (mass, inertias, g). Returns U1..U4 as (thrust N, body torques N·m) and the
    new estimates.
    """
    S = [0.0] * N_STATE
    S[S_EPS1:S_EPS1 + 5] = (est.eps1, est.eps2, est.rho, est.eta, est.mu)
    for j, ref in enumerate((target.alt, target.roll, target.pitch, target.yaw)):
        S[S_TGT + 3 * j:S_TGT + 3 * j + 3] = (ref.value, ref.rate, ref.accel)
    P = pack_params(gains, model, math.inf, dt_s).tolist()
    roll, pitch, yaw = sample.euler_rad
    gp, gq, gr = sample.gyro_b_rad_s
    thrust, tx, ty, tz, e1, e2, rho, eta, mu = backstepping(
        S, P, sample.pos_ned_m[2], sample.vel_ned_m_s[2], roll, pitch, yaw, gp, gq, gr,
        limits_code(limits), dt_s)[:9]        # (the extension's estimates: not on this edge)
    return ControlOutput(sample.time_s, thrust, (tx, ty, tz)), AdaptiveEstimates(e1, e2, rho, eta, mu)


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
    """Pass raw references through the command filters (yaw wrap-aware):
    ``fc.laws.tick.shape`` on dataclasses.

    alt_rate_limits: (climb, descent) m/s limits on the altitude reference, or None.
    """
    S = [0.0] * N_STATE
    memory_to_state(FlightMemory(AdaptiveEstimates(), f), S)
    P = pack_params(gains, None, math.inf, dt_s).tolist()
    climb, descent = (math.inf, math.inf) if alt_rate_limits is None else alt_rate_limits
    shape(S, P, raw_alt_m, raw_roll, raw_pitch, raw_yaw, dt_s, climb, descent)
    filters = memory_from_state(S).filters
    return (AttitudeAltitudeTarget(*(Reference(*S[S_TGT + 3 * j:S_TGT + 3 * j + 3])
                                     for j in range(4))), filters)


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
    """Full tick: position setpoint (NED) -> U1..U4, through the backstepping laws
    (``fc.laws.tick.position_laws`` on dataclasses).

    Returns the control output, the new memory and the shaped attitude/altitude
    target (for logging).
    """
    S = [0.0] * N_STATE
    memory_to_state(mem, S)
    P = pack_params(gains, model, math.inf, dt_s).tolist()
    pn, pe, pd = sample.pos_ned_m
    vn, ve, vd = sample.vel_ned_m_s
    roll, pitch, yaw = sample.euler_rad
    gp, gq, gr = sample.gyro_b_rad_s
    pg = gains.position
    thrust, tx, ty, tz = position_laws(
        S, P, pn, pe, pd, vn, ve, vd, roll, pitch, yaw, gp, gq, gr, *setpoint_args(sp),
        pg.max_speed_xy_m_s, pg.descent_max_m_s, limits_code(limits))
    target = AttitudeAltitudeTarget(*(Reference(*S[S_TGT + 3 * j:S_TGT + 3 * j + 3])
                                      for j in range(4)))
    return ControlOutput(sample.time_s, thrust, (tx, ty, tz)), memory_from_state(S), target


def memory_from_state(state) -> FlightMemory:
    """The FlightMemory held in a laws' state array (S[:N_MEMORY], fc/laws/layout.py)."""
    e1, e2, rho, eta, mu, a0, a1, a2, r0, r1, r2, p0, p1, p2, y0, y1, y2, vi_n, vi_e = \
        [float(x) for x in state[:19]]
    return FlightMemory(AdaptiveEstimates(e1, e2, rho, eta, mu),
                        ReferenceFilters(FilterState(a0, a1, a2), FilterState(r0, r1, r2),
                                         FilterState(p0, p1, p2), FilterState(y0, y1, y2)),
                        PositionMemory(vi_n, vi_e))


def memory_to_state(mem: FlightMemory, state) -> None:
    """Write a FlightMemory into a laws' state array."""
    e, f, p = mem.estimates, mem.filters, mem.position
    state[:19] = (e.eps1, e.eps2, e.rho, e.eta, e.mu,
                  f.alt.value, f.alt.rate, f.alt.accel, f.roll.value, f.roll.rate, f.roll.accel,
                  f.pitch.value, f.pitch.rate, f.pitch.accel, f.yaw.value, f.yaw.rate, f.yaw.accel,
                  p.vel_int_n_m_s2, p.vel_int_e_m_s2)


# name -> (law, initial-memory factory); one signature for every law (module docstring)
CONTROLLERS = {
    "backstepping": (backstepping_step, AdaptiveEstimates),
    "pid": (pid_step, PidMemory),
}
