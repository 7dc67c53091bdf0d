"""Failsafe decisions as pure functions: GCS heartbeat, battery, geofence.

Each check takes what it needs (SI, simulation time) and the parameter table and
returns the new latched state and, on a transition, an action for the commander
(which owns the modes). The plant-link failsafe lives in ``Commander.plant_lost``
because it is an I/O event, not a condition evaluated every tick.

GCS heartbeat: the age is measured on the wall clock (heartbeats come at 1 Hz of
wall time whatever the --speedup), so FS_GCS_TIMEOUT means the same at every
speedup; it only arms after a first GCS heartbeat, as ArduCopter's does.
Battery: a threshold (voltage or remaining mAh) must be crossed continuously for
BATT_LOW_TIMER seconds of simulation time; low and critical latch until disarm.
Geofence: maximum altitude above home and a circle around home (FENCE_TYPE bits
1 and 2); a breach latches until the vehicle is FENCE_MARGIN back inside.

The functions do not know how often they are called. The commander calls them at
ArduCopter's scheduler rates in simulation time (``fc.commander``: battery 10 Hz,
fence 25 Hz, GCS 3 Hz; docs/safety.md).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

from fc.commands import FlightMode
from fc.params import ParamStore
from fc.status import Severity
from vehicle.types import SensorSample, Vec3

ACT_NONE, ACT_LAND, ACT_RTL = 0, 1, 2


@dataclass(frozen=True, slots=True)
class FailsafeAction:
    mode: FlightMode | None     # mode to switch to, None: report only
    text: str
    severity: Severity


@dataclass(frozen=True, slots=True)
class FailsafeState:
    gcs_lost: bool = False
    batt_low: bool = False
    batt_crit: bool = False
    batt_low_since_s: float | None = None
    batt_crit_since_s: float | None = None
    fence_breached: bool = False

    @property
    def any(self) -> bool:
        return self.gcs_lost or self.batt_low or self.batt_crit or self.fence_breached


# (level, latched field, timer field, voltage param, mAh param, action param), critical first
_BATT_LEVELS = (
    ("crit", "batt_crit", "batt_crit_since_s", "BATT_CRT_VOLT", "BATT_CRT_MAH", "BATT_FS_CRT_ACT"),
    ("low", "batt_low", "batt_low_since_s", "BATT_LOW_VOLT", "BATT_LOW_MAH", "BATT_FS_LOW_ACT"),
)


def _mode_for(action: int) -> FlightMode | None:
    return {ACT_LAND: FlightMode.LAND, ACT_RTL: FlightMode.RTL}.get(action)


def check_gcs(state: FailsafeState, gcs_age_s: float | None, params: ParamStore,
              mode: FlightMode, armed: bool) -> tuple[FailsafeState, FailsafeAction | None]:
    """GCS heartbeat failsafe (FS_GCS_ENABLE, FS_GCS_TIMEOUT). gcs_age_s None: never heard one."""
    enable = int(params.get("FS_GCS_ENABLE"))
    if gcs_age_s is None or enable == 0:
        return (replace(state, gcs_lost=False), None) if state.gcs_lost else (state, None)
    lost = gcs_age_s > params.get("FS_GCS_TIMEOUT")
    if lost == state.gcs_lost:
        return state, None
    new = replace(state, gcs_lost=lost)
    if not lost:
        return new, FailsafeAction(None, "GCS Failsafe Cleared", Severity.NOTICE)
    if not armed:
        return new, FailsafeAction(None, "GCS Failsafe (disarmed)", Severity.WARNING)
    if enable == 2 and mode == FlightMode.AUTO:
        return new, FailsafeAction(None, "GCS Failsafe: continuing mission", Severity.CRITICAL)
    target = FlightMode.LAND if enable in (4, 5) else FlightMode.RTL
    return new, FailsafeAction(target, f"GCS Failsafe: {target.name}", Severity.CRITICAL)


def check_battery(state: FailsafeState, sample: SensorSample, params: ParamStore,
                  armed: bool) -> tuple[FailsafeState, FailsafeAction | None]:
    """Low and critical battery (voltage or remaining capacity, held for BATT_LOW_TIMER)."""
    if not armed:
        return (FailsafeState(gcs_lost=state.gcs_lost, fence_breached=state.fence_breached)
                if state.batt_low or state.batt_crit else state), None
    v, used = sample.battery_v, sample.battery_used_mah
    if not math.isfinite(v):
        return state, None
    capacity = params.get("BATT_CAPACITY")
    remaining = capacity - used if capacity > 0 and math.isfinite(used) else math.inf

    def below(volt_param: str, mah_param: str) -> bool:
        volt, mah = params.get(volt_param), params.get(mah_param)
        return (volt > 0 and v < volt) or (mah > 0 and remaining < mah)

    t = sample.time_s
    timer = params.get("BATT_LOW_TIMER")
    action = None
    for level, latched_name, since_name, volt_p, mah_p, act_p in _BATT_LEVELS:
        if getattr(state, latched_name):
            continue
        since = getattr(state, since_name)
        if not below(volt_p, mah_p):
            if since is not None:
                state = replace(state, **{since_name: None})
            continue
        if since is None:
            state = replace(state, **{since_name: t})
            since = t
        if t - since >= timer:
            state = replace(state, **{latched_name: True})
            if level == "crit":
                state = replace(state, batt_low=True)
            act = int(params.get(act_p))
            name = "critical" if level == "crit" else "low"
            mode = _mode_for(act)
            action = FailsafeAction(mode, f"Battery {name}: {v:.2f} V, {used:.0f} mAh used"
                                    + (f": {mode.name}" if mode else ""), Severity.CRITICAL)
            break
    return state, action


def check_fence(state: FailsafeState, pos_ned_m: Vec3, home_ned_m: Vec3, params: ParamStore,
                armed: bool) -> tuple[FailsafeState, FailsafeAction | None]:
    """Maximum altitude and circle around home (FENCE_ENABLE, FENCE_TYPE, FENCE_ACTION)."""
    if int(params.get("FENCE_ENABLE")) == 0 or not armed:
        return (replace(state, fence_breached=False), None) if state.fence_breached else (state, None)
    kinds = int(params.get("FENCE_TYPE"))
    margin = params.get("FENCE_MARGIN")
    alt = home_ned_m[2] - pos_ned_m[2]
    dist = math.hypot(pos_ned_m[0] - home_ned_m[0], pos_ned_m[1] - home_ned_m[1])
    alt_max, radius = params.get("FENCE_ALT_MAX"), params.get("FENCE_RADIUS")
    outside = (kinds & 1 and alt > alt_max) or (kinds & 2 and dist > radius)
    inside_margin = not ((kinds & 1 and alt > alt_max - margin) or
                         (kinds & 2 and dist > radius - margin))
    if not state.fence_breached and outside:
        what = "altitude" if kinds & 1 and alt > alt_max else "radius"
        act = int(params.get("FENCE_ACTION"))
        mode = _mode_for({1: ACT_RTL, 2: ACT_LAND}.get(act, ACT_NONE))
        return replace(state, fence_breached=True), FailsafeAction(
            mode, f"Fence breach: {what}" + (f": {mode.name}" if mode else ""), Severity.CRITICAL)
    if state.fence_breached and inside_margin:
        return replace(state, fence_breached=False), FailsafeAction(None, "Fence breach cleared",
                                                                    Severity.NOTICE)
    return state, None


def fence_ok_to_arm(pos_ned_m: Vec3, home_ned_m: Vec3, params: ParamStore) -> bool:
    """False if an enabled fence would count the position as a breach (``check_fence``'s test)."""
    if int(params.get("FENCE_ENABLE")) == 0:
        return True
    kinds = int(params.get("FENCE_TYPE"))
    if kinds & 1 and home_ned_m[2] - pos_ned_m[2] > params.get("FENCE_ALT_MAX"):
        return False
    return not (kinds & 2 and math.hypot(pos_ned_m[0] - home_ned_m[0], pos_ned_m[1] - home_ned_m[1])
                > params.get("FENCE_RADIUS"))
