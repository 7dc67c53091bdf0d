"""What each flight mode flies on a tick (``Commander._fly_<MODE>``) and the pilot's
sticks; ``fc.flight.commander.Commander`` inherits them.
"""
from __future__ import annotations

import math

from fc.commands import FlightMode, ManualControl
from fc.safety.hover import pilot_throttle
from fc.flight.demands import Demand, FlyAttitude, FlyPosition
from fc.flight.mission_types import Descend
from fc.status import LandedState
from vehicle.frames import wrap_pi
from vehicle.types import PositionSetpoint, SensorSample, Vec3, ZERO3

from fc.flight.rules import MANUAL_STALE_S


class ModeHandlers:
    """One ``_fly_<MODE>`` per FlightMode, returning the tick's Demand."""

    def _sticks(self) -> ManualControl:
        if self._manual is None or self._now - self._manual_s > MANUAL_STALE_S:
            return ManualControl(0.0, 0.0, 0.5 if self.mode != FlightMode.STABILIZE else 0.0, 0.0)
        return self._manual

    def _climb_from_throttle(self, z: float) -> float:
        cfg = self._cfg()
        up, dn = cfg.pilot_up_m_s, cfg.pilot_dn_m_s
        dead = 0.1
        if z > 0.5 + dead:
            return up * (z - 0.5 - dead) / (0.5 - dead)
        if z < 0.5 - dead:
            return -dn * (0.5 - dead - z) / (0.5 - dead)
        return 0.0

    def _stick_attitude(self, sticks: ManualControl) -> tuple[float, float]:
        max_tilt = self._cfg().max_tilt_rad
        return sticks.y * max_tilt, -sticks.x * max_tilt

    def _stick_yaw(self, sticks: ManualControl, dt_s: float) -> float:
        rate = sticks.r * self._cfg().stick_yaw_rate_rad_s
        if rate:
            self._target_yaw = wrap_pi(self._target_yaw + rate * dt_s)
        return self._target_yaw

    def _fly_STABILIZE(self, s: SensorSample) -> Demand:
        sticks = self._sticks()
        roll, pitch = self._stick_attitude(sticks)
        yaw = self._stick_yaw(sticks, self._dt(s))
        # the stick through ArduCopter's throttle curve: mid-stick is the learnt hover thrust
        return FlyAttitude(roll, pitch, yaw, None, thrust_frac=pilot_throttle(sticks.z,
                                                                           self.hover_frac))

    def _fly_ALT_HOLD(self, s: SensorSample) -> Demand:
        sticks = self._sticks()
        roll, pitch = self._stick_attitude(sticks)
        yaw = self._stick_yaw(sticks, self._dt(s))
        self._alt_hold_m += self._climb_from_throttle(sticks.z) * self._dt(s)
        if self.landed == LandedState.TAKEOFF and -s.pos_ned_m[2] > 0.5:
            self.landed = LandedState.IN_AIR
        return FlyAttitude(roll, pitch, yaw, self._alt_hold_m)

    def _fly_LOITER(self, s: SensorSample) -> Demand:
        sticks = self._sticks()
        dt = self._dt(s)
        yaw = self._stick_yaw(sticks, dt)
        vmax = self._cfg().loit_speed_m_s
        fwd, right = sticks.x * vmax, sticks.y * vmax
        vn = math.cos(yaw) * fwd - math.sin(yaw) * right
        ve = math.sin(yaw) * fwd + math.cos(yaw) * right
        self._alt_hold_m += self._climb_from_throttle(sticks.z) * dt
        if self._target_pos is None:
            self._hold_here()
        n, e, _ = self._target_pos
        if fwd or right:  # sticks fly a velocity; the target leads the vehicle
            n, e = s.pos_ned_m[0] + vn * 0.5, s.pos_ned_m[1] + ve * 0.5
            self._loiter_moving = True
        elif self._loiter_moving:  # released: stop where braking at WPNAV_ACCEL/2 ends
            self._loiter_moving = False
            n, e, _ = self._stopping_point(s)
        self._target_pos = (n, e, -self._alt_hold_m)
        if self.landed == LandedState.TAKEOFF and -s.pos_ned_m[2] > 0.5:
            self.landed = LandedState.IN_AIR
        return FlyPosition(PositionSetpoint(self._target_pos, (vn, ve, 0.0), yaw_rad=yaw), vmax)

    def _fly_GUIDED(self, s: SensorSample) -> Demand:
        if self._attitude is not None:
            if self._now > self._attitude_until_s:
                self._attitude = None
                self._hold_here()
            else:
                a = self._attitude
                self._alt_hold_m += self._climb_from_throttle(a.thrust_frac) * self._dt(s)
                if a.yaw_rad is not None:
                    self._target_yaw = wrap_pi(a.yaw_rad)
                else:
                    self._target_yaw = wrap_pi(self._target_yaw + a.yaw_rate_rad_s * self._dt(s))
                return FlyAttitude(a.roll_rad, a.pitch_rad, self._target_yaw, self._alt_hold_m)
        if self._target_pos is None and self._now > self._vel_until_s:
            self._hold_here()  # velocity target timed out: stop (GUID_TIMEOUT)
        if self._yaw_rate:
            self._target_yaw = wrap_pi(self._target_yaw + self._yaw_rate * self._dt(s))
        elif self._yaw_slew is not None:   # CONDITION_YAW (ArduCopter's AutoYaw FIXED)
            self._target_yaw, done = self._yaw_slew.at(self._now)
            if done:
                self._yaw_slew = None
        return self._fly_to(self._target_pos, self._target_vel if self._target_pos is None
                            else ZERO3, self._target_yaw)

    def _fly_to(self, pos: Vec3 | None, vel: Vec3, yaw: float) -> FlyPosition:
        """FlyPosition(PositionSetpoint(pos, vel, yaw_rad=yaw), speed_m_s), reusing the last one
        when nothing changed (a hover asks the same every tick)."""
        d = self._last_demand
        if d is not None:
            sp = d.setpoint
            if sp.pos_ned_m is pos and sp.vel_ned_m_s is vel and sp.yaw_rad == yaw \
                    and d.speed_m_s == self.speed_m_s:
                return d
        d = FlyPosition(PositionSetpoint(pos, vel, yaw_rad=yaw), self.speed_m_s)
        self._last_demand = d
        return d

    def _fly_AUTO(self, s: SensorSample) -> Demand:
        ex = self._executor
        if ex is None:
            self._enter(FlightMode.LOITER)
            return self._fly_LOITER(s)
        step = ex.step(s, self.home_ned_m, self.speed_m_s,
                       self.landed == LandedState.ON_GROUND)
        self.speed_m_s = step.speed_m_s
        if step.reached:
            self.reached.extend(step.reached)
        for text in step.texts:
            self.say(text)
        if step.yaw_rad is not None:
            self._target_yaw = step.yaw_rad
        d = step.demand
        if d is not None and type(d) is not FlyPosition and isinstance(d, Descend):
            self._auto_descending = True
            if self.landed == LandedState.IN_AIR:
                self.landed = LandedState.LANDING
            self._target_pos = (d.n_m, d.e_m, s.pos_ned_m[2])
            return self._descend(s)
        self._auto_descending = False
        if d is None:  # mission finished: hold where we are (ArduCopter loiters in AUTO)
            if self._target_pos is None:
                self._hold_here()
            return self._fly_to(self._target_pos, ZERO3, self._target_yaw)
        sp = d.setpoint
        self._target_pos = sp.pos_ned_m if sp.pos_ned_m is not None else self._target_pos
        return d

    def _fly_BRAKE(self, s: SensorSample) -> Demand:
        return self._fly_to(self._target_pos, ZERO3, self._target_yaw)

    def _descend(self, s: SensorSample) -> Demand:
        """Hold the horizontal position and descend at LAND_SPEED until the ground stops us.
        Without a position (the EKF failsafe's LAND, ArduCopter's do_not_use_GPS): level,
        the heading held, the altitude target sinking at LAND_SPEED (never more than 2 m
        below the vehicle)."""
        if self._land_no_gps:
            alt = -s.pos_ned_m[2]
            self._alt_hold_m = max(min(self._alt_hold_m, alt) - self._cfg().land_speed_m_s
                                   * self._dt(s), alt - 2.0)
            return FlyAttitude(0.0, 0.0, self._target_yaw, self._alt_hold_m)
        n, e = (self._target_pos[0], self._target_pos[1]) if self._target_pos else s.pos_ned_m[:2]
        self._target_pos = (n, e, s.pos_ned_m[2])
        below = (n, e, s.pos_ned_m[2] + 50.0)  # far below: the descent limit sets the rate
        return FlyPosition(PositionSetpoint(below, yaw_rad=self._target_yaw), self.speed_m_s,
                           descent_m_s=self._cfg().land_speed_m_s)

    def _fly_LAND(self, s: SensorSample) -> Demand:
        if self.landed == LandedState.IN_AIR:
            self.landed = LandedState.LANDING
        return self._descend(s)

    def _fly_RTL(self, s: SensorSample) -> Demand:
        home = self.home_ned_m
        rtl_alt = self.params.get("RTL_ALT") / 100.0
        phase = self._rtl_phase
        if phase == "start":  # climb to RTL_ALT above home where we are; never descend
            if int(self.params.get("FENCE_ENABLE")) and int(self.params.get("FENCE_TYPE")) & 1:
                # like ArduCopter: never climb into the altitude fence
                rtl_alt = min(rtl_alt, self.params.get("FENCE_ALT_MAX") - self.params.get("FENCE_MARGIN"))
            cruise_d = min(s.pos_ned_m[2], home[2] - rtl_alt)
            self._target_pos = (s.pos_ned_m[0], s.pos_ned_m[1], cruise_d)
            self._rtl_phase = phase = "climb"
        if phase == "climb":
            if abs(s.pos_ned_m[2] - self._target_pos[2]) < 0.2:
                self._rtl_next("return")
        elif phase == "return":
            self._target_pos = (home[0], home[1], self._target_pos[2])
            if math.hypot(s.pos_ned_m[0] - home[0], s.pos_ned_m[1] - home[1]) < 0.3 and \
                    math.hypot(s.vel_ned_m_s[0], s.vel_ned_m_s[1]) < 0.3:
                self._rtl_next("loiter")
        elif phase == "loiter":
            if self._now - self._rtl_phase_since_s >= self.params.get("RTL_LOIT_TIME") / 1000.0:
                self._rtl_next("land")
        else:  # land
            self.landed = LandedState.LANDING
            return self._descend(s)
        return self._fly_to(self._target_pos, ZERO3, self._target_yaw)

    def _rtl_next(self, phase: str) -> None:
        self._rtl_phase = phase
        self._rtl_phase_since_s = self._now

    def _dt(self, _s: SensorSample) -> float:
        return self._tick_dt_s
