"""The commander's constants, the parameters it reads every tick and its result helpers
(fc.flight.commander and its parts).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from fc.commands import CommandResult, FlightMode, Result
from fc.flight.demands import MotorsIdle, MotorsOff
from fc.params import ParamStore


ARMABLE_MODES = {FlightMode.STABILIZE, FlightMode.ALT_HOLD, FlightMode.GUIDED, FlightMode.LOITER}
DISARMED = "Disarming motors"   # ArduCopter SITL's text for every disarm (AP_Arming_Copter)
MANUAL_THROTTLE_MODES = {FlightMode.STABILIZE, FlightMode.ALT_HOLD}
MAX_PREARM_TILT_RAD = math.radians(25.0)
TAKEOFF_DONE_M = 0.1
MANUAL_STALE_S = 0.5
ATTITUDE_TIMEOUT_S = 1.0

# ArduCopter evaluates these failsafes in scheduler tasks, not in its fast loop
# (ArduCopter/Copter.cpp: update_batt_compass at 10 Hz reads the battery monitor,
# which runs the battery failsafe; fence_check at 25 Hz; three_hz_loop ->
# failsafe_gcs_check at 3 Hz). The commander runs them at the same rates in
# simulation time: a check runs on the first tick of each 1/rate slot of sim time
# (docs/safety.md), so a flight stays independent of the wall clock.
BATT_CHECK_HZ = 10.0
FENCE_CHECK_HZ = 25.0
GCS_CHECK_HZ = 3.0


MOTORS_OFF, MOTORS_IDLE = MotorsOff(), MotorsIdle()   # fieldless: one instance each

FLY_METHOD = {mode: "_fly_" + mode.name for mode in FlightMode}  # the per-tick mode handler


def finite(*values: float) -> bool:
    return all(map(math.isfinite, values))


@dataclass(frozen=True, slots=True)
class CommanderConfig:
    """The parameters the commander reads every tick, in the units it uses (one ParamStore version)."""

    disarm_delay_s: float
    land_speed_m_s: float
    half_accel_m_s2: float      # WPNAV_ACCEL / 2: the stopping point's deceleration
    pilot_up_m_s: float
    pilot_dn_m_s: float
    max_tilt_rad: float
    stick_yaw_rate_rad_s: float
    loit_speed_m_s: float
    arm_volt: float
    hover_learn: int
    hover_param: float

    @staticmethod
    def of(p: ParamStore) -> "CommanderConfig":
        up = p.get("PILOT_SPEED_UP") / 100.0
        # each value is computed with the same operations as the reads it replaces
        return CommanderConfig(p.get("DISARM_DELAY"), p.get("LAND_SPEED") / 100.0,
                    0.5 * p.get("WPNAV_ACCEL") / 100.0, up,
                    p.get("PILOT_SPEED_DN") / 100.0 or up,
                    math.radians(p.get("ANGLE_MAX") / 100.0), math.radians(p.get("ACRO_Y_RATE")),
                    p.get("LOIT_SPEED") / 100.0,
                    p.get("BATT_ARM_VOLT"),
                    int(p.get("MOT_HOVER_LEARN")), p.get("MOT_THST_HOVER"))


def rejected(result: Result, reason: str, say: bool = False) -> CommandResult:
    return CommandResult(result, reason, say)


def bad_input(reason: str) -> CommandResult:
    """A value ArduCopter would take but this vehicle refuses: DENIED, said as a STATUSTEXT."""
    return CommandResult(Result.DENIED, reason, True)
