"""ArduCopter's EKF check and GPS-glitch watch as pure functions (ArduCopter/ekf_check.cpp,
events.cpp gpsglitch_check), run by the commander at 10 Hz of simulation time on the
estimator's status (``fc.estimation.estimator.EstimatorStatus``).

* Over threshold (``ekf_over_threshold``): two of the compass, velocity and horizontal
  position ratios at or above FS_EKF_THRESH, or the velocity's at twice it, or the
  position's with any other one.
* The check (``check_ekf``): passes when not over threshold and the filter has a position
  (relative or absolute); it counts only once it has ever passed. Failing 10 times in a
  row (one second) sets the bad-variance state: "EKF variance" (at most every 30 s) and the
  EKF failsafe; passing again counts down and at zero clears it ("EKF Failsafe Cleared").
* The EKF failsafe (``failsafe_ekf_event``): nothing while disarmed; FS_EKF_ACTION 0, or a
  mode that does not need a position (unless 3), or already landing with a position: only
  "EKF Failsafe"; else LAND (1, 3; the landing then flies without the horizontal position,
  as ArduCopter's do_not_use_GPS) or ALT_HOLD (2): "EKF Failsafe: changed to LAND Mode".
* GPS glitch: the estimator rejecting its GPS position: "GPS Glitch or Compass error" when it
  starts, "Glitch cleared" when it ends.
* Barometer: no reading for 0.5 s: "Baro 1: not healthy, height from GPS", and "Baro 1:
  healthy" when readings return (fc-sim's texts: ArduCopter says nothing in flight; its
  SYS_STATUS bit, which fc-sim clears too, is what ground stations show).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

from fc.commands import FlightMode
from fc.estimation.estimator import ATTITUDE
from fc.status import Severity

EKF_CHECK_HZ = 10.0
ITERATIONS_MAX = 10               # EKF_CHECK_ITERATIONS_MAX: 1 s of bad variances at 10 Hz
WARNING_TIME_S = 30.0             # EKF_CHECK_WARNING_TIME
ACTION_REPORT_ONLY, ACTION_LAND, ACTION_ALTHOLD, ACTION_LAND_EVEN_STABILIZE = 0, 1, 2, 3
# ArduCopter's Mode::requires_GPS() of the modes this vehicle has
REQUIRES_GPS = frozenset({FlightMode.AUTO, FlightMode.GUIDED, FlightMode.LOITER,
                          FlightMode.RTL, FlightMode.BRAKE})
CRITICAL = Severity.CRITICAL


@dataclass(frozen=True, slots=True)
class EkfCheckState:
    fail_count: int = 0
    bad_variance: bool = False
    has_ever_passed: bool = False
    failsafe: bool = False            # Copter's failsafe.ekf
    notified: bool = False            # AP_Notify failsafe_ekf: set when it acted armed
    last_warn_s: float = -math.inf
    gps_glitching: bool = False
    baro_bad: bool = False


@dataclass(frozen=True, slots=True)
class EkfAction:
    """Announce ``texts`` (CRITICAL, as ArduCopter), then switch to ``mode`` (None: stay);
    ``land_without_gps``: the LAND that follows flies without the horizontal position."""

    texts: tuple[str, ...] = ()
    mode: FlightMode | None = None
    land_without_gps: bool = False


NO_ACTION = EkfAction()


def over_threshold(status, thresh: float) -> bool:
    """Copter::ekf_over_threshold on the estimator's ratios."""
    if thresh <= 0.0:
        return False
    count = 1 if status.compass_ratio >= thresh else 0
    if status.velocity_ratio >= 2.0 * thresh:
        count += 2
    elif status.velocity_ratio >= thresh:
        count += 1
    return (status.pos_horiz_ratio >= thresh and count >= 1) or count >= 2


def _failsafe_event(state: EkfCheckState, params, mode: FlightMode, armed: bool,
                    landing: bool) -> tuple[EkfCheckState, EkfAction]:
    """Copter::failsafe_ekf_event."""
    state = replace(state, failsafe=True)
    if not armed:
        return state, NO_ACTION
    state = replace(state, notified=True)
    action = int(params.get("FS_EKF_ACTION"))
    landing_with_position = mode == FlightMode.LAND
    report_only = action == ACTION_REPORT_ONLY
    no_action_here = mode not in REQUIRES_GPS and action != ACTION_LAND_EVEN_STABILIZE
    if report_only or landing_with_position or no_action_here:
        return state, EkfAction(("EKF Failsafe",), land_without_gps=landing_with_position
                                and not report_only)
    if action == ACTION_ALTHOLD:
        return state, EkfAction(("EKF Failsafe: changed to ALT_HOLD Mode",), FlightMode.ALT_HOLD)
    return state, EkfAction(("EKF Failsafe: changed to LAND Mode",), FlightMode.LAND,
                            land_without_gps=True)


def check_ekf(state: EkfCheckState, status, params, mode: FlightMode, armed: bool,
              landing: bool, now_s: float) -> tuple[EkfCheckState, EkfAction]:
    """One run of Copter::ekf_check and gpsglitch_check (10 Hz). ``status``: the
    estimator's EstimatorStatus, or None when the laws do not fly on it (no check)."""
    if status is None:
        return state, NO_ACTION
    texts: tuple[str, ...] = ()
    if status.gps_glitching != state.gps_glitching:
        state = replace(state, gps_glitching=status.gps_glitching)
        texts = ("GPS Glitch or Compass error" if status.gps_glitching else "Glitch cleared",)
    if status.baro_healthy == state.baro_bad:     # fc-sim's own texts (ArduCopter has none)
        state = replace(state, baro_bad=not status.baro_healthy)
        texts = texts + ("Baro 1: not healthy, height from GPS" if state.baro_bad
                         else "Baro 1: healthy",)
    thresh = params.get("FS_EKF_THRESH")
    if thresh <= 0.0:
        cleared = state.failsafe and state.notified
        state = EkfCheckState(has_ever_passed=state.has_ever_passed,
                              last_warn_s=state.last_warn_s, gps_glitching=state.gps_glitching,
                              baro_bad=state.baro_bad)
        return state, EkfAction(texts + (("EKF Failsafe Cleared",) if cleared else ()))
    over = over_threshold(status, thresh)
    passed = not over and status.has_position
    if passed and not state.has_ever_passed:
        state = replace(state, has_ever_passed=True)
    if not state.has_ever_passed:
        return state, EkfAction(texts)
    action = NO_ACTION
    if not passed:
        if not state.bad_variance:
            count = min(state.fail_count + 1, ITERATIONS_MAX)
            state = replace(state, fail_count=count)
            if count >= ITERATIONS_MAX:
                state = replace(state, bad_variance=True)
                if now_s - state.last_warn_s > WARNING_TIME_S:
                    texts = texts + ("EKF variance",)
                    state = replace(state, last_warn_s=now_s)
                state, action = _failsafe_event(state, params, mode, armed, landing)
    elif state.fail_count > 0:
        state = replace(state, fail_count=state.fail_count - 1)
        if state.bad_variance and state.fail_count == 0:
            notified = state.notified
            state = replace(state, bad_variance=False, failsafe=False, notified=False)
            if notified:
                texts = texts + ("EKF Failsafe Cleared",)
    return state, EkfAction(texts + action.texts, action.mode, action.land_without_gps)


def prearm_reason(status, gps_fix: tuple[int, int], params, needs_position: bool) -> str:
    """The estimator's part of ArduCopter's pre-arm checks ("" when they pass): AHRS
    initialised (AP_AHRS::pre_arm_check), then where a position is needed (a mode that
    requires GPS, or a circle fence) the GPS fix (AP_Arming::gps_checks), the position
    estimate, no glitch and the variances (AP_Arming_Copter::mandatory_gps_checks)."""
    if status is None:
        return ""
    if not status.flags & ATTITUDE:
        return "AHRS: EKF3 still initialising"
    if not needs_position:
        return ""
    if gps_fix[0] < 3:
        return "GPS 1: Bad fix"
    if not status.ready or not status.has_position:
        return "Need Position Estimate"
    if status.gps_glitching:
        return "GPS glitching"
    thresh = params.get("FS_EKF_THRESH")
    if thresh > 0.0:
        for name, value in (("compass", status.compass_ratio), ("position",
                            status.pos_horiz_ratio), ("velocity", status.velocity_ratio),
                            ("height", status.pos_vert_ratio)):
            if value >= thresh:
                return f"EKF {name} variance"
    return ""
