"""The commander's safety watch, ticked with it: the failsafes at ArduCopter's rates and
the land detector (``fc.flight.commander.Commander`` inherits them; docs/safety.md).
"""
from __future__ import annotations

import math

from fc.commands import FlightMode
from fc.safety.ekf_check import EKF_CHECK_HZ, check_ekf
from fc.safety.failsafe import FailsafeState, Situation, check_battery, check_fence, check_gcs
from fc.safety.hover import hover_learning_allowed
from fc.flight.demands import ControlFeedback, FlyAttitude, FlyPosition
from fc.flight.mission_items import MissionCmd
from fc.status import LandedState, Severity
from vehicle.types import SensorSample

from fc.flight.rules import BATT_CHECK_HZ, FENCE_CHECK_HZ, GCS_CHECK_HZ, TAKEOFF_DONE_M


class SafetyMonitor:
    """Failsafe checks and land detection of ``Commander`` (they read and set its state)."""

    def _check_failsafes(self, s: SensorSample) -> None:
        """GCS, battery and fence failsafes (fc.safety.failsafe) at their ArduCopter rates; each action announced.

        Each check runs on the first tick of every 1/rate slot of simulation time
        (GCS_CHECK_HZ, BATT_CHECK_HZ, FENCE_CHECK_HZ); in a tick where several run,
        they are evaluated in that order against the same state, then acted upon.
        """
        t = s.time_s
        quiet_from, quiet_until = self._checks_quiet
        if quiet_from <= t < quiet_until:
            return                                  # the per-tick case: no slot starts
        slots = self._check_slots
        g_slot, b_slot, f_slot = (int(t * GCS_CHECK_HZ + 1e-9), int(t * BATT_CHECK_HZ + 1e-9),
                                  int(t * FENCE_CHECK_HZ + 1e-9))
        e_slot = int(t * EKF_CHECK_HZ + 1e-9)
        # until 1 µs before the next slot boundary no slot can change (ticks are ms apart)
        self._checks_quiet = (t, min((g_slot + 1) / GCS_CHECK_HZ, (b_slot + 1) / BATT_CHECK_HZ,
                                     (f_slot + 1) / FENCE_CHECK_HZ,
                                     (e_slot + 1) / EKF_CHECK_HZ) - 1e-6)
        if e_slot != slots[3]:
            slots[3] = e_slot
            self._check_ekf(t)
        if g_slot == slots[0] and b_slot == slots[1] and f_slot == slots[2]:
            return                                  # nothing due this tick
        fs = self.failsafe
        gcs = batt = fence = None
        sit = self._situation()
        if g_slot != slots[0]:
            slots[0] = g_slot
            fs, gcs = check_gcs(fs, self.gcs_age_s, self.params, sit)
        if b_slot != slots[1]:
            slots[1] = b_slot
            fs, batt = check_battery(fs, s, self.params, sit)
        if f_slot != slots[2]:
            slots[2] = f_slot
            fs, fence = check_fence(fs, s.pos_ned_m, self.home_ned_m, self.params, sit)
        self.failsafe = fs
        if gcs is None and batt is None and fence is None:
            return
        for action in (gcs, batt, fence):
            if action is None:
                continue
            if action.text:
                self.say(action.text, action.severity)
            if action.disarm and self.armed:
                self._disarm()
            elif action.mode is not None and self.armed and self.mode != action.mode:
                self._enter(action.mode)
            for text in action.texts_after:
                self.say(text, Severity.WARNING)

    def _check_ekf(self, t: float) -> None:
        """The EKF check and the GPS-glitch watch (fc.safety.ekf_check), 10 Hz."""
        sit = self._situation()
        self.ekf_check, action = check_ekf(self.ekf_check, self.nav_status(), self.params,
                                           self.mode, self.armed, sit.landing, t)
        for text in action.texts:
            self.say(text, Severity.CRITICAL)
        if action.mode is not None and self.armed and self.mode != action.mode:
            self._enter(action.mode)            # (clears the LAND's no-GPS flag)
        if action.land_without_gps and not self._land_no_gps:
            self._land_no_gps = True
            s = self._sample
            self._alt_hold_m = -s.pos_ned_m[2] if s is not None else 0.0

    def _situation(self) -> Situation:
        """What the failsafes need of the flight: mode, armed, on the ground, landing."""
        landing = self.mode == FlightMode.LAND or (
            self.mode == FlightMode.RTL and self._rtl_phase == "land") or (
            self.mode == FlightMode.AUTO and self._auto_descending)
        zero = self.mode == FlightMode.STABILIZE and self._sticks().z <= 0.0
        return Situation(self.mode, self.armed, self.landed == LandedState.ON_GROUND, landing, zero,
                         self._now)

    def reset_battery_failsafe(self) -> None:
        """MAV_CMD_BATTERY_RESET: the latched battery failsafe ends (AP_BattMonitor)."""
        fs = self.failsafe
        self.failsafe = FailsafeState(fs.gcs_lost, fence_breached=fs.fence_breached,
                                      fence_backup=fs.fence_backup)

    def _update_landed(self, s: SensorSample, fb: ControlFeedback) -> None:
        """Take-off completion, the land detector (``fc.safety.land_detector``) and the hover
        learner (``fc.safety.hover``); none of them knows the modelled airframe."""
        if self.landed == LandedState.ON_GROUND:
            self._land.reset()
            return
        if self.landed == LandedState.TAKEOFF:
            if self.mode == FlightMode.AUTO:
                if -s.pos_ned_m[2] + self.home_ned_m[2] > 0.5 and abs(s.vel_ned_m_s[2]) < 0.2:
                    self.landed = LandedState.IN_AIR
            elif self._target_pos is not None and \
                    abs(s.pos_ned_m[2] - self._target_pos[2]) < TAKEOFF_DONE_M:
                self.landed = LandedState.IN_AIR
        roll, pitch, _ = s.euler_rad
        cfg = self._cfg()   # MOT_THST_HOVER learnt where the mode controls the throttle
        if self.hover.due(self._now, cfg.hover_param) and self.mode != FlightMode.STABILIZE \
                and hover_learning_allowed(fb.climb_ref_m_s, s.vel_ned_m_s[2], roll, pitch,
                                           fb.thrust_frac):
            self.hover.learn(cfg.hover_learn, fb.thrust_frac)
        land = self._land
        land.track(self._tick_dt_s, s.vel_ned_m_s)
        if not fb.at_lower_limit:              # in flight: the rest is never evaluated
            land.clear()
            return
        rr, pr = fb.roll_ref_rad, fb.pitch_ref_rad
        if not land.check(self._tick_dt_s, s.vel_ned_m_s, s.gyro_b_rad_s,
                          self._descent_demanded(s, fb), math.hypot(rr, pr),
                          math.hypot(roll - rr, pitch - pr)):
            return
        land.reset()
        self.landed = LandedState.ON_GROUND
        self._armed_idle_since_s = self._now
        if self.mode == FlightMode.LAND or (self.mode == FlightMode.RTL and self._rtl_phase == "land") \
                or (self.mode == FlightMode.AUTO and self._auto_descending):
            ex = self._executor
            if self.mode == FlightMode.AUTO and ex is not None and \
                    ex.current_command != MissionCmd.NAV_LAND:
                self._fly_AUTO(s)  # an RTL item sees the touchdown: reached, mission complete
            # (a LAND item is never reported: ArduCopter's verify_land disarms instead)
            self._disarm()

    def _descent_demanded(self, s: SensorSample, fb: ControlFeedback) -> bool:
        """ArduCopter's "throttle mix at minimum" condition of the land detector: the laws
        were asked to go down (a landing descent, a target below the vehicle, a falling
        altitude reference), or, with a manual throttle, the stick is at zero."""
        d = self._prev_demand
        t = type(d)
        if t is FlyPosition:
            if d.descent_m_s is not None or fb.climb_ref_m_s < 0.0:
                return True
            pos = d.setpoint.pos_ned_m
            return pos[2] > s.pos_ned_m[2] if pos is not None else d.setpoint.vel_ned_m_s[2] > 0.0
        if t is FlyAttitude:
            if d.thrust_frac is not None:
                return d.thrust_frac <= 0.0
            return fb.climb_ref_m_s < 0.0 or (d.alt_m is not None and d.alt_m < -s.pos_ned_m[2])
        return False
