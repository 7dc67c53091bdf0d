"""One tick of the whole flight controller: commander -> control laws -> mixer.

``FlightController.tick(sample)`` is deterministic: given the same samples and
the same commands at the same simulation times it returns the same motor
commands, bit for bit. It owns no clock and no socket; ``fc.loop`` paces it and
moves its inputs and outputs.
"""
from __future__ import annotations

import math
from dataclasses import replace

from fc.commander import Commander, Demand, FlyAttitude, FlyPosition, MotorsIdle, MotorsOff
from fc.command_filter import FilterState
from fc.controller import (FlightMemory, ReferenceFilters, backstepping_step, initial_memory,
                           position_control_step, shape_references)
from fc.estimates import AdaptiveEstimates
from fc.params import ControllerGains, ParamStore, controller_gains
from fc.status import FlightStatus, LoopTiming, SystemStatus
from mixer import Mixer
from vehicle.airframe import Airframe
from vehicle.geometry import PLUS, FrameGeometry
from vehicle.types import ControlOutput, MotorCommand, NO_LIMITS, SensorSample, ZERO3


class FlightController:
    """Commander, control laws and mixer wired for one tick."""

    def __init__(self, params: ParamStore, model: Airframe, geometry: FrameGeometry = PLUS,
                 rate_hz: float = 500.0) -> None:
        self.params = params
        self.model = model
        self.dt_s = 1.0 / rate_hz
        self.mixer = Mixer.from_airframe(model, geometry)
        self.commander = Commander(params)
        self._gains_cache: dict[tuple[float, float | None], ControllerGains] = {}
        self._base_gains = controller_gains(params)
        self.memory: FlightMemory | None = None
        self.last_cmd = MotorCommand(0.0, (0.0, 0.0, 0.0, 0.0), NO_LIMITS,
                                     ControlOutput(0.0, 0.0, ZERO3))
        self.last_sample: SensorSample | None = None
        self.last_demand: Demand = MotorsOff()
        self._idle_version = -1       # ParamStore.version the cached idle speed was made at
        self._idle_w = 0.0

    def params_changed(self) -> None:
        """Rebuild the gains after a parameter set (takes effect at the next tick)."""
        self._base_gains = controller_gains(self.params)
        self._gains_cache.clear()

    def _gains(self, speed_m_s: float, descent_m_s: float | None) -> ControllerGains:
        key = (speed_m_s, descent_m_s)
        g = self._gains_cache.get(key)
        if g is None:
            pos = replace(self._base_gains.position, max_speed_xy_m_s=speed_m_s)
            if descent_m_s is not None:
                pos = replace(pos, descent_max_m_s=descent_m_s)
            g = replace(self._base_gains, position=pos)
            if len(self._gains_cache) > 64:
                self._gains_cache.clear()
            self._gains_cache[key] = g
        return g

    def _idle_speed(self) -> float:
        """Armed idle rotor speed (MOT_SPIN_ARM), recomputed only when the store changed."""
        version = self.params.version
        if self._idle_version != version:
            lo, hi = self.model.omega_min_rad_s, self.model.omega_max_rad_s
            self._idle_w = lo + self.params.get("MOT_SPIN_ARM") * (hi - lo)
            self._idle_version = version
        return self._idle_w

    def tick(self, sample: SensorSample) -> MotorCommand:
        """Compute this tick's rotor commands from the sample (NED/FRD, SI)."""
        self.last_sample = sample
        last_cmd = self.last_cmd
        thrust = last_cmd.achieved.thrust_n if last_cmd.achieved else 0.0
        demand = self.commander.step(sample, thrust, self.model.weight_n)
        self.last_demand = demand
        limits = last_cmd.limits
        if isinstance(demand, (MotorsOff, MotorsIdle)):
            self.memory = initial_memory(sample)
            w = 0.0 if isinstance(demand, MotorsOff) else self._idle_speed()
            omega = (w, w, w, w)
            forces = self.mixer.speeds_to_forces(omega)
            cmd = MotorCommand(sample.time_s, omega, NO_LIMITS,
                               self.mixer.forces_to_control(forces, sample.time_s))
        else:
            if self.memory is None:
                self.memory = initial_memory(sample)
            if isinstance(demand, FlyPosition):
                gains = self._gains(demand.speed_m_s, demand.descent_m_s)
                u, self.memory, _ = position_control_step(sample, demand.setpoint, self.memory,
                                                          gains, self.model, limits, self.dt_s)
            else:
                u = self._fly_attitude(sample, demand, limits)
            cmd = self.mixer.mix(u)
        self.last_cmd = cmd
        return cmd

    def _fly_attitude(self, sample: SensorSample, d: FlyAttitude, limits) -> ControlOutput:
        gains = self._base_gains
        mem = self.memory
        alt = d.alt_m if d.alt_m is not None else -sample.pos_ned_m[2]
        filters = mem.filters
        if d.alt_m is None:  # thrust given directly: keep the altitude filter on the vehicle
            filters = ReferenceFilters(FilterState(alt, -sample.vel_ned_m_s[2], 0.0),
                                       filters.roll, filters.pitch, filters.yaw)
        pg = gains.position
        target, filters = shape_references(alt, d.roll_rad, d.pitch_rad, d.yaw_rad, filters, gains,
                                           self.dt_s, (pg.climb_max_m_s, pg.descent_max_m_s))
        u, est = backstepping_step(sample, target, mem.estimates, gains, self.model, limits,
                                   self.dt_s)
        if d.thrust_frac is not None:  # STABILIZE: throttle sets thrust (0.5 = hover), tilt-boosted
            tilt = max(math.cos(sample.euler_rad[0]) * math.cos(sample.euler_rad[1]), 0.5)
            u = ControlOutput(u.time_s, 2.0 * d.thrust_frac * self.model.weight_n / tilt,
                              u.torque_b_nm)
            est = AdaptiveEstimates(mem.estimates.eps1, mem.estimates.eps2, est.rho, est.eta,
                                    est.mu)
        self.memory = FlightMemory(est, filters, mem.position)
        return u

    def _battery_remaining(self, s: SensorSample) -> int:
        capacity = self.params.get("BATT_CAPACITY")
        if capacity <= 0 or not math.isfinite(s.battery_used_mah):
            return -1
        return int(round(max(0.0, min(100.0, 100.0 * (1.0 - s.battery_used_mah / capacity)))))

    def status(self, timing: LoopTiming = LoopTiming(), plant_link_ok: bool = True) -> FlightStatus:
        """The telemetry snapshot of the last tick."""
        c = self.commander
        s = self.last_sample
        if s is None:
            s = SensorSample(0.0, ZERO3, ZERO3, ZERO3, ZERO3)
        ok, reason = c.prearm_check(s)
        if not plant_link_ok or c.failsafe.any:
            sys_status = SystemStatus.CRITICAL
        else:
            sys_status = SystemStatus.ACTIVE if c.armed else SystemStatus.STANDBY
        cmd = self.last_cmd
        return FlightStatus(
            time_s=s.time_s, armed=c.armed, mode=c.mode, landed=c.landed,
            system_status=sys_status, sample=s, home_ned_m=c.home_ned_m,
            control=cmd.achieved or ControlOutput(s.time_s, 0.0, ZERO3),
            motor_omega_rad_s=cmd.omega_rad_s, limits=cmd.limits, prearm_ok=ok,
            prearm_reason=reason, plant_link_ok=plant_link_ok,
            target_pos_ned_m=c.target_pos_ned_m, target_yaw_rad=c.target_yaw_rad,
            estimates=self.memory.estimates if self.memory else AdaptiveEstimates(),
            timing=timing, speed_m_s=c.speed_m_s, mission_count=len(c.mission),
            mission_current=c.mission_current,
            battery_remaining_pct=self._battery_remaining(s),
            fence_enabled=bool(self.params.get("FENCE_ENABLE")),
            mission_finished=c.mission_finished,
            failsafe=",".join(name for name, on in (("gcs", c.failsafe.gcs_lost),
                                                     ("battery", c.failsafe.batt_low),
                                                     ("fence", c.failsafe.fence_breached)) if on))
