"""Failsafe decisions as pure functions: GCS heartbeat, battery, geofence (ArduCopter's rules).

Each check takes what it needs (SI, simulation time) and the parameter table and returns
the new latched state and, on a transition, a ``FailsafeAction`` for the commander (which
owns the modes). The rules, texts and severities are ArduCopter 4.7's
(ArduCopter/events.cpp, fence.cpp, AP_BattMonitor; docs/safety.md):

* GCS (``check_gcs``, FS_GCS_ENABLE, FS_GCS_TIMEOUT, FS_OPTIONS): only after a first GCS
  heartbeat; evaluated armed *and* disarmed. On loss: disarmed "GCS Failsafe" only; on the
  ground "GCS Failsafe - Disarming"; landing with FS_OPTIONS bit 8 "... - Continuing
  Landing"; AUTO with bit 2 "... - Continuing Auto Mode"; a pilot-controlled mode with bit
  16 (the default) "... - Continuing Pilot Control"; else "GCS Failsafe" and the action of
  FS_GCS_ENABLE. Cleared ("GCS Failsafe Cleared") as soon as heartbeats return, armed or
  not. FS_GCS_ENABLE 0 stops the check where it is (a failsafe already on stays on).
* Battery (``check_battery``): evaluated only while armed; a voltage below BATT_CRT_VOLT /
  BATT_LOW_VOLT for BATT_LOW_TIMER s (0: the voltage checks are off), or remaining capacity
  below BATT_CRT_MAH / BATT_LOW_MAH at once: "Battery 1 is low 10.00V used 0 mAh", then on
  the ground "Battery Failsafe - Disarming" (whatever the action), landing with FS_OPTIONS
  bit 8 "... - Continuing Landing", else "Battery Failsafe" and the action. It latches until
  the process ends or MAV_CMD_BATTERY_RESET; critical escalates over low.
* Fence (``check_fence``): maximum altitude and the circle around home, checked disarmed too
  (a breach is recorded, nothing is said or done); armed: "Max Alt fence breached" (unless
  on the ground), disarm on the ground, LAND more than 100 m outside, else FENCE_ACTION.
  A breach clears when the vehicle is back inside ("Fence breach cleared"); 20 m further
  out a backup fence breaches again.

The functions do not know how often they are called: the commander calls them at
ArduCopter's scheduler rates in simulation time (battery 10 Hz, fence 25 Hz, GCS 3 Hz).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

from fc.commands import FlightMode
from fc.params import ParamStore
from fc.status import Severity
from vehicle.types import SensorSample, Vec3

WARNING, NOTICE = Severity.WARNING, Severity.NOTICE
# FailsafeAction numbers of FS_GCS_ENABLE-converted and BATT_FS_*_ACT (Copter.h)
ACT_NONE, ACT_LAND, ACT_RTL, ACT_SMARTRTL, ACT_SMARTRTL_LAND, ACT_TERMINATE = 0, 1, 2, 3, 4, 5
ACT_AUTO_DO_LAND_START, ACT_BRAKE_LAND = 6, 7
_GCS_ACTION = {0: ACT_NONE, 1: ACT_RTL, 2: ACT_RTL, 3: ACT_SMARTRTL, 4: ACT_SMARTRTL_LAND,
               5: ACT_LAND, 6: ACT_AUTO_DO_LAND_START, 7: ACT_BRAKE_LAND}
OPT_CONTINUE_AUTO_GCS, OPT_CONTINUE_LANDING, OPT_CONTINUE_PILOT_GCS = 2, 8, 16   # FS_OPTIONS
AUTOPILOT_MODES = frozenset({FlightMode.AUTO, FlightMode.GUIDED, FlightMode.LAND,
                             FlightMode.RTL})      # ArduCopter's Mode::is_autopilot()
FENCE_RECOVERY_S = 10.0     # AC_FENCE_MANUAL_RECOVERY_TIME_MIN
FENCE_BACKUP_M = 20.0           # AC_FENCE_ALT_MAX_BACKUP_DISTANCE / the circle's
FENCE_GIVE_UP_M = 100.0         # AC_FENCE_GIVE_UP_DISTANCE


@dataclass(frozen=True, slots=True)
class FailsafeAction:
    """What the commander does: announce ``texts`` (WARNING unless said), then disarm, or
    switch to ``mode`` (None: stay)."""

    mode: FlightMode | None
    text: str
    severity: Severity = WARNING
    disarm: bool = False
    texts_after: tuple[str, ...] = ()


@dataclass(frozen=True, slots=True)
class FailsafeState:
    gcs_lost: bool = False
    batt_low: bool = False
    batt_crit: bool = False
    batt_low_since_s: float | None = None
    batt_crit_since_s: float | None = None
    fence_breached: bool = False
    fence_backup: float = math.inf      # breach distance at which the backup fence trips
    fence_recovery_until_s: float = -math.inf   # manual recovery: new breaches ignored until

    @property
    def any(self) -> bool:
        return self.gcs_lost or self.batt_low or self.batt_crit or self.fence_breached


@dataclass(frozen=True, slots=True)
class Situation:
    """What the failsafes need to know of the flight (the commander's view)."""

    mode: FlightMode
    armed: bool
    on_ground: bool          # ArduCopter's land_complete
    landing: bool            # LAND, RTL's or AUTO's final descent (Mode::is_landing)
    throttle_zero: bool = False   # STABILIZE with the stick at zero
    time_s: float = 0.0           # simulation time of the check


def _should_disarm(sit: Situation) -> bool:
    """Copter::should_disarm_on_failsafe: landed (STABILIZE also with the throttle at zero)."""
    return sit.on_ground or (sit.mode == FlightMode.STABILIZE and sit.throttle_zero)


def _do_action(action: int, text: str, after_texts: tuple[str, ...] = ()) -> FailsafeAction:
    """do_failsafe_action: the mode of an action (this vehicle has no SmartRTL, no AUTO_RTL
    with a DO_LAND_START: their fall-backs, with ArduCopter's texts)."""
    if action == ACT_LAND:
        return FailsafeAction(FlightMode.LAND, text, texts_after=after_texts)
    if action == ACT_RTL:
        return FailsafeAction(FlightMode.RTL, text, texts_after=after_texts)
    if action == ACT_SMARTRTL:
        return FailsafeAction(FlightMode.RTL, text, texts_after=after_texts + (
            "SmartRTL Unavailable, Trying RTL Mode",))
    if action == ACT_SMARTRTL_LAND:
        return FailsafeAction(FlightMode.LAND, text, texts_after=after_texts + (
            "SmartRTL Unavailable, Using Land Mode",))
    if action == ACT_AUTO_DO_LAND_START:
        return FailsafeAction(FlightMode.RTL, text, texts_after=after_texts + ("Trying RTL Mode",))
    if action == ACT_BRAKE_LAND:
        return FailsafeAction(FlightMode.BRAKE, text, texts_after=after_texts)
    if action == ACT_TERMINATE:
        return FailsafeAction(None, text, disarm=True, texts_after=after_texts)
    return FailsafeAction(None, text, texts_after=after_texts)


def check_gcs(state: FailsafeState, gcs_age_s: float | None, params: ParamStore,
              sit: Situation) -> tuple[FailsafeState, FailsafeAction | None]:
    """GCS heartbeat failsafe (Copter::failsafe_gcs_check). gcs_age_s None: never heard one."""
    enable = int(params.get("FS_GCS_ENABLE"))
    if enable == 0 or gcs_age_s is None:
        return state, None
    lost = gcs_age_s > params.get("FS_GCS_TIMEOUT")
    if lost == state.gcs_lost:
        return state, None
    new = replace(state, gcs_lost=lost)
    if not lost:
        return new, FailsafeAction(None, "GCS Failsafe Cleared")
    options = int(params.get("FS_OPTIONS"))
    if not sit.armed:
        return new, FailsafeAction(None, "GCS Failsafe")
    if _should_disarm(sit):
        return new, FailsafeAction(None, "", disarm=True, texts_after=("GCS Failsafe - Disarming",))
    if sit.landing and (state.batt_low or state.batt_crit):
        return new, FailsafeAction(FlightMode.LAND, "GCS + Battery Failsafe - Continuing Landing")
    if sit.landing and options & OPT_CONTINUE_LANDING:
        return new, FailsafeAction(FlightMode.LAND, "GCS Failsafe - Continuing Landing")
    if sit.mode == FlightMode.AUTO and options & OPT_CONTINUE_AUTO_GCS:
        return new, FailsafeAction(None, "GCS Failsafe - Continuing Auto Mode")
    if options & OPT_CONTINUE_PILOT_GCS and sit.mode not in AUTOPILOT_MODES:
        return new, FailsafeAction(None, "GCS Failsafe - Continuing Pilot Control")
    return new, _do_action(_GCS_ACTION.get(enable, ACT_RTL), "GCS Failsafe")


# (level, latched field, timer field, voltage param, mAh param, action param), critical first
_BATT_LEVELS = (
    ("critical", "batt_crit", "batt_crit_since_s", "BATT_CRT_VOLT", "BATT_CRT_MAH", "BATT_FS_CRT_ACT"),
    ("low", "batt_low", "batt_low_since_s", "BATT_LOW_VOLT", "BATT_LOW_MAH", "BATT_FS_LOW_ACT"),
)


def battery_below(sample: SensorSample, params: ParamStore, level: str) -> bool:
    """The live reading is below the level's voltage or remaining-capacity threshold."""
    _, _, _, volt_p, mah_p, _ = _BATT_LEVELS[0 if level == "critical" else 1]
    v, used = sample.battery_v, sample.battery_used_mah
    if not math.isfinite(v):
        return False
    capacity = params.get("BATT_CAPACITY")
    remaining = capacity - used if capacity > 0 and math.isfinite(used) else math.inf
    volt, mah = params.get(volt_p), params.get(mah_p)
    return (volt > 0 and v < volt) or (mah > 0 and remaining < mah)


def check_battery(state: FailsafeState, sample: SensorSample, params: ParamStore,
                  sit: Situation) -> tuple[FailsafeState, FailsafeAction | None]:
    """Low and critical battery (AP_BattMonitor::check_failsafes, Copter::handle_battery_failsafe)."""
    if not sit.armed or not math.isfinite(sample.battery_v):
        return state, None
    capacity = params.get("BATT_CAPACITY")
    used = sample.battery_used_mah
    remaining = capacity - used if capacity > 0 and math.isfinite(used) else math.inf
    t, v = sample.time_s, sample.battery_v
    timer = params.get("BATT_LOW_TIMER")
    for level, latched_name, since_name, volt_p, mah_p, act_p in _BATT_LEVELS:
        if getattr(state, latched_name):
            break                                   # latched at this level or above
        mah = params.get(mah_p)
        by_mah = mah > 0 and remaining < mah        # capacity: at once
        volt = params.get(volt_p)
        by_volt = timer > 0 and volt > 0 and v < volt
        since = getattr(state, since_name)
        if not by_volt:
            since = None
        elif since is None:
            since = t
        state = replace(state, **{since_name: since})
        if not (by_mah or (by_volt and t - since >= timer)):
            continue
        state = replace(state, **{latched_name: True})
        if level == "critical":
            state = replace(state, batt_low=True)
        said = f"Battery 1 is {level} {v:.2f}V used {used if math.isfinite(used) else 0:.0f} mAh"
        act = int(params.get(act_p))
        if _should_disarm(sit):
            return state, FailsafeAction(None, said, disarm=True,
                                         texts_after=("Battery Failsafe - Disarming",))
        if sit.landing and int(params.get("FS_OPTIONS")) & OPT_CONTINUE_LANDING \
                and act != ACT_NONE:
            return state, FailsafeAction(FlightMode.LAND, said,
                                         texts_after=("Battery Failsafe - Continuing Landing",))
        return state, _do_action(act, said, ("Battery Failsafe",))
    return state, None


def _fence_breaches(pos_ned_m: Vec3, home_ned_m: Vec3, params: ParamStore) -> tuple[str, float]:
    """(names of the breached fences, how far beyond the farthest, m); ("", -inf) inside."""
    kinds = int(params.get("FENCE_TYPE"))
    alt = home_ned_m[2] - pos_ned_m[2]
    dist = math.hypot(pos_ned_m[0] - home_ned_m[0], pos_ned_m[1] - home_ned_m[1])
    names, beyond = [], -math.inf
    if kinds & 1 and alt >= params.get("FENCE_ALT_MAX"):
        names.append("Max Alt")
        beyond = max(beyond, alt - params.get("FENCE_ALT_MAX"))
    if kinds & 2 and dist >= params.get("FENCE_RADIUS"):
        names.append("Circle")
        beyond = max(beyond, dist - params.get("FENCE_RADIUS"))
    return " and ".join(names), beyond


def fence_text(names: str, what: str) -> str:
    """AC_Fence::print_fence_message: "Max Alt fence breached", "Max Alt and Circle fences ..."."""
    return f"{names} fence{'s' if ' and ' in names else ''} {what}"


def check_fence(state: FailsafeState, pos_ned_m: Vec3, home_ned_m: Vec3, params: ParamStore,
                sit: Situation) -> tuple[FailsafeState, FailsafeAction | None]:
    """Maximum altitude and circle around home (FENCE_ENABLE, FENCE_TYPE, FENCE_ACTION)."""
    if int(params.get("FENCE_ENABLE")) == 0:
        return (FailsafeState(state.gcs_lost, state.batt_low, state.batt_crit,
                              state.batt_low_since_s, state.batt_crit_since_s)
                if state.fence_breached else state), None
    names, beyond = _fence_breaches(pos_ned_m, home_ned_m, params)
    if not names:
        if not state.fence_breached:
            return state, None
        new = replace(state, fence_breached=False, fence_backup=math.inf)
        return new, (FailsafeAction(None, "Fence breach cleared", NOTICE)
                     if sit.armed and not sit.on_ground else None)
    if state.fence_breached and beyond < state.fence_backup:
        return state, None                          # an old breach
    new = replace(state, fence_breached=True, fence_backup=beyond + FENCE_BACKUP_M)
    if not sit.armed or sit.time_s < state.fence_recovery_until_s:
        return new, None                            # recorded only (disarmed, or recovering)
    text = "" if sit.on_ground else fence_text(names, "breached")
    act = int(params.get("FENCE_ACTION"))
    if act == 0:
        return new, FailsafeAction(None, text, NOTICE) if text else None
    if sit.on_ground or (sit.mode == FlightMode.STABILIZE and sit.throttle_zero
                         and "Max Alt" not in names):
        return new, FailsafeAction(None, text, NOTICE, disarm=True)
    if beyond > FENCE_GIVE_UP_M or act in (2, 5):
        return new, FailsafeAction(FlightMode.LAND, text, NOTICE)
    return new, FailsafeAction(FlightMode.BRAKE if act == 4 else FlightMode.RTL, text, NOTICE)


def fence_manual_recovery(state: FailsafeState, params: ParamStore,
                          now_s: float) -> tuple[FailsafeState, str | None]:
    """A mode change while a fence is breached (AC_Fence::manual_recovery_start, called by
    every successful Copter::set_mode unless FENCE_ACTION is 0, the fence's own RTL too):
    new breaches are ignored for FENCE_RECOVERY_S. Returns the new state and the text."""
    if not state.fence_breached or int(params.get("FENCE_ACTION")) == 0:
        return state, None
    return (replace(state, fence_recovery_until_s=now_s + FENCE_RECOVERY_S),
            "Manual recovery started")


def fence_breach_names(pos_ned_m: Vec3, home_ned_m: Vec3, params: ParamStore) -> str:
    """The enabled fences the position breaches ("" none): the pre-arm check's
    "Vehicle breaching Max Alt fence"."""
    if int(params.get("FENCE_ENABLE")) == 0:
        return ""
    return _fence_breaches(pos_ned_m, home_ned_m, params)[0]
