"""ArduCopter's pre-arm and arming checks (AP_Arming, AP_Arming_Copter), a part of the
commander (``fc.flight.commander.Commander`` inherits them).
"""
from __future__ import annotations

import math

from fc.commands import FlightMode
from fc.safety.ekf_check import REQUIRES_GPS, prearm_reason
from fc.safety.failsafe import battery_below, fence_breach_names, fence_text
from fc.status import LandedState
from vehicle.types import SensorSample

from fc.flight.rules import ARMABLE_MODES, MANUAL_THROTTLE_MODES, MAX_PREARM_TILT_RAD, finite


class PrearmChecks:
    """The arming checks of ``Commander`` (they read its state)."""

    def prearm_check(self, sample: SensorSample | None = None) -> tuple[bool, str]:
        """ArduCopter-style pre-arm checks, the ones it runs all the time and reports in
        SYS_STATUS's PREARM_CHECK bit (AP_Arming::pre_arm_checks); returns (ok, first failing
        reason). The reasons are ArduCopter's texts where it has the check. The checks it
        makes only on an attempt to arm (mode, throttle, lean: AP_Arming_Copter::arm_checks)
        are in ``arm_check``."""
        s = sample or self._sample
        if not self.plant_link_ok or s is None:
            return False, "no sensor data (plant link down)"
        values = (*s.pos_ned_m, *s.vel_ned_m_s, *s.euler_rad, *s.gyro_b_rad_s)
        if not finite(*values):
            return False, "state estimate not finite"
        if self.landed != LandedState.ON_GROUND:
            return False, "not landed"
        if self.mode == FlightMode.AUTO and not self.mission.present:
            return False, "Mode requires mission"          # AP_Arming::mission_checks
        fs = self.failsafe
        if fs.batt_low or fs.batt_crit:
            return False, "Battery failsafe"
        arm_v = self._cfg().arm_volt
        if math.isfinite(s.battery_v) and arm_v > 0 and s.battery_v < arm_v:
            return False, "Battery 1 below minimum arming voltage"
        if battery_below(s, self.params, "low"):
            return False, "Battery 1 low voltage failsafe"
        if battery_below(s, self.params, "critical"):
            return False, "Battery 1 critical voltage failsafe"
        names = fence_breach_names(s.pos_ned_m, self.home_ned_m, self.params)
        if names:
            return False, "Vehicle breaching " + fence_text(names, "").rstrip()
        if fs.gcs_lost:
            return False, "GCS failsafe on"
        needs_position = self.mode in REQUIRES_GPS or (
            int(self.params.get("FENCE_ENABLE")) and int(self.params.get("FENCE_TYPE")) & 2)
        reason = prearm_reason(self.nav_status(), self.gps_fix(), self.params, needs_position)
        if reason:
            return False, reason
        return True, ""

    def arm_check(self, sample: SensorSample | None = None) -> tuple[bool, str]:
        """The pre-arm checks, then those ArduCopter makes only on an attempt to arm
        (AP_Arming_Copter::arm_checks: the mode, the lean angle, the throttle)."""
        ok, reason = self.prearm_check(sample)
        if not ok:
            return ok, reason
        s = sample or self._sample
        if self.mode not in ARMABLE_MODES:
            return False, f"{self.mode.name} mode not armable"
        if max(abs(s.euler_rad[0]), abs(s.euler_rad[1])) > MAX_PREARM_TILT_RAD:
            return False, "Leaning"
        if self.mode in MANUAL_THROTTLE_MODES and self._manual is not None and self._manual.z > 0.05:
            return False, "Throttle too high"
        return True, ""

    # ------------------------------------------------------------------ commands
