"""The conformance scenarios: what a ground station sees a vehicle do, as data.

Each scenario is a function ``(probe, ctx) -> dict`` that talks MAVLink to a vehicle
that is on the ground and disarmed, leaves it so, and returns its observations: the
results of commands, the modes and texts that followed, what a mission download gave
back. Observations are discrete facts (no times, no positions beyond what the protocol
defines), so two runs against the same vehicle give the same dictionary, and a
recording of ArduCopter can be compared with fc-sim key by key (tools/conformance.py).

The scenarios run in this order in one vehicle session; mission scenarios are in
tools/conformance_missions.py's terms (item tuples, ``upload``/``download``).
"""
from __future__ import annotations

import time

import conformance_missions as cm
from conformance_missions import Ctx, do_item, home_item, offset, takeoff_item, wp
from conformance_probe import Probe, ProbeError, ml, result_name

MODES = ("STABILIZE", "ALT_HOLD", "LOITER", "GUIDED", "AUTO", "RTL", "LAND", "BRAKE",
         "POSHOLD", "CIRCLE", "SMART_RTL", "ACRO")


SCENARIOS: list = []


def scenario(fn):
    SCENARIOS.append(fn)
    return fn


# ---------------------------------------------------------------------------- helpers
def wait_disarmed(p: Probe, timeout: float) -> bool:
    try:
        p.until(lambda: not p.armed, "disarmed", timeout)
        return True
    except ProbeError:
        return False


def goto(p: Probe, home, north_m: float, east_m: float, alt_m: float) -> None:
    x, y = offset(home, north_m, east_m)
    p.send("set_position_target_global_int", 0, p.sysid, p.compid,
           ml.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 0b0000111111111000, x, y, alt_m,
           0, 0, 0, 0, 0, 0, 0, 0)


def land_now(p: Probe, ctx: Ctx) -> bool:
    """LAND and wait for the disarm; forced disarm after the flight timeout."""
    if not p.armed:
        return True
    p.set_mode("LAND")
    if wait_disarmed(p, ctx.flight_timeout_s):
        return True
    p.disarm(force=True)
    return False


def take_off_guided(p: Probe, alt_m: float) -> None:
    p.set_mode("GUIDED")
    p.arm_when_ready()
    p.takeoff(alt_m)


def dedup(seq: list) -> list:
    out = []
    for v in seq:
        if not out or out[-1] != v:
            out.append(v)
    return out


def modes_since(p: Probe, t0: float) -> list[str]:
    return dedup([m for t, m in p.modes if t >= t0])


# ---------------------------------------------------------------------------- scenarios
@scenario
def identity(p: Probe, ctx: Ctx) -> dict:
    hb = p.recv("HEARTBEAT", 5.0, lambda h: h.get_srcComponent() == p.compid)
    ack = p.command(ml.MAV_CMD_REQUEST_MESSAGE, ml.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    av = p.last.get("AUTOPILOT_VERSION") or p.recv("AUTOPILOT_VERSION", 3.0)
    caps = [] if av is None else sorted(
        e.name.removeprefix("MAV_PROTOCOL_CAPABILITY_")
        for v, e in ml.enums["MAV_PROTOCOL_CAPABILITY"].items()
        if v and v & av.capabilities == v and e.name != "MAV_PROTOCOL_CAPABILITY_ENUM_END")
    return {"type": hb.type, "autopilot": hb.autopilot, "mode": p.mode,
            "custom_mode_flag": bool(hb.base_mode & ml.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
            "request_autopilot_version": ack, "capabilities": caps}


@scenario
def parameters(p: Probe, ctx: Ctx) -> dict:
    out = {}
    v = p.param("WPNAV_SPEED")
    out["read"] = None if v is None else [v.param_id, round(v.param_value, 3), v.param_type]
    v = p.param("FS_GCS_ENABLE")
    out["read_int_type"] = None if v is None else v.param_type
    out["read_unknown_answered"] = p.param("NO_SUCH_PARAM", 1.0) is not None
    t0 = time.monotonic()
    out["set_unknown_answered"] = p.set_param("NO_SUCH_PARAM", 1.0, 1.0) is not None
    v = p.set_param("WPNAV_SPEED", 500.0)
    out["set"] = None if v is None else round(v.param_value, 3)
    v = p.set_param("WPNAV_SPEED", float("nan"), 1.0)
    out["set_nan"] = None if v is None else cm.f4(v.param_value)
    v = p.set_param("FS_GCS_ENABLE", 1.6, 1.0)
    out["set_int_fraction"] = None if v is None else round(v.param_value, 3)
    p.set_param("FS_GCS_ENABLE", 0.0)
    v = p.set_param("WPNAV_SPEED", 1e9, 1.0)
    out["set_out_of_range"] = None if v is None else round(v.param_value, 3)
    p.set_param("WPNAV_SPEED", 1000.0)
    out["texts"] = cm.texts_of_interest(p.texts_since(t0))
    out["list_complete"] = param_list_complete(p)
    return out


def param_list_complete(p: Probe, timeout: float = 60.0) -> bool:
    p.send("param_request_list", p.sysid, p.compid)
    seen, count = set(), None
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and (count is None or len(seen) < count):
        m = p.recv("PARAM_VALUE", 2.0)
        if m is None:
            break
        count = m.param_count
        if m.param_index < 65535:
            seen.add(m.param_index)
    return count is not None and seen == set(range(count))


@scenario
def modes_disarmed(p: Probe, ctx: Ctx) -> dict:
    out = {}
    for name in MODES:
        res = p.set_mode(name)
        p.pump(0.3)
        out[name] = [res, p.mode]
    p.set_mode("STABILIZE")
    return out


@scenario
def arming(p: Probe, ctx: Ctx) -> dict:
    p.wait_ready()
    out = {}
    cm.clear(p)
    for mode in ("AUTO", "RTL", "LAND", "BRAKE"):
        t0 = time.monotonic()
        p.set_mode(mode)
        p.pump(0.3)
        res = p.arm()
        p.pump(0.5)
        out[mode] = [res, cm.texts_of_interest(p.texts_since(t0))]
        if p.armed:
            p.disarm(force=True)
    p.set_mode("GUIDED")
    out["GUIDED"] = p.arm()
    p.pump(0.3)
    out["disarm"] = p.disarm()
    p.set_mode("STABILIZE")
    t0 = time.monotonic()
    out["STABILIZE"] = p.arm()
    out["auto_disarm_on_ground"] = wait_disarmed(p, 60.0)
    out["auto_disarm_texts"] = cm.texts_of_interest(p.texts_since(t0))
    return out


def fly_mission(p: Probe, ctx: Ctx, items: list) -> dict:
    """Upload, GUIDED, arm, take off to 3 m, AUTO; observe until the vehicle disarms.
    (ArduCopter starts an AUTO mission on the ground only once the throttle has been
    raised; a GUIDED take-off is how scripts without a radio do it.)"""
    up = cm.upload(p, items)
    take_off_guided(p, 3.0)
    t0 = time.monotonic()
    res = p.set_mode("AUTO")
    landed = wait_disarmed(p, ctx.flight_timeout_s)
    p.pump(1.0)
    out = {"upload_acks": up["acks"], "auto": res, "disarmed": landed,
           "modes": modes_since(p, t0),
           "reached": [s for t, s in p.reached if t >= t0],
           "current_seqs": dedup([c[0] for t, c in p.current if t >= t0]),
           "texts": cm.texts_of_interest(p.texts_since(t0)),
           "after": cm.mission_state(p)}
    if not landed:
        land_now(p, ctx)
    return out


@scenario
def auto_mission_land(p: Probe, ctx: Ctx) -> dict:
    h = ctx.home
    items = [home_item(h), takeoff_item(10.0), wp(h, 20, 0, 10.0),
             do_item(ml.MAV_CMD_DO_CHANGE_SPEED, 1, 4.0, -1, 0),
             wp(h, 20, 20, 10.0), wp(h, 0, 20, 10.0, ml.MAV_CMD_NAV_LOITER_TIME, 2.0),
             do_item(ml.MAV_CMD_CONDITION_DELAY, 1.0),
             wp(h, 0, 0, 0.0, ml.MAV_CMD_NAV_LAND)]
    return fly_mission(p, ctx, items)


@scenario
def auto_mission_rtl(p: Probe, ctx: Ctx) -> dict:
    h = ctx.home
    items = [home_item(h), takeoff_item(8.0), wp(h, 15, 0, 8.0),
             do_item(ml.MAV_CMD_NAV_RETURN_TO_LAUNCH)]
    out = fly_mission(p, ctx, items)
    p.set_mode("STABILIZE")
    return out


@scenario
def auto_mission_jump(p: Probe, ctx: Ctx) -> dict:
    h = ctx.home
    items = [home_item(h), takeoff_item(6.0), wp(h, 10, 0, 6.0), wp(h, 10, 10, 6.0),
             do_item(ml.MAV_CMD_DO_JUMP, 2, 1), wp(h, 0, 0, 6.0, ml.MAV_CMD_NAV_LAND)]
    out = fly_mission(p, ctx, items)
    p.set_mode("STABILIZE")
    return out


@scenario
def auto_on_the_ground(p: Probe, ctx: Ctx) -> dict:
    """Armed in GUIDED, AUTO without a take-off and with the throttle never raised."""
    cm.upload(p, [home_item(ctx.home), takeoff_item(5.0), wp(ctx.home, 0, 0, 0.0,
                                                              ml.MAV_CMD_NAV_LAND)])
    p.set_mode("GUIDED")
    p.arm_when_ready()
    t0 = time.monotonic()
    res = p.set_mode("AUTO")
    disarmed = wait_disarmed(p, 60.0)
    out = {"auto": res, "disarmed_on_the_ground": disarmed,
           "climbed": p.max_alt_since(t0) > 1.0,
           "texts": cm.texts_of_interest(p.texts_since(t0))}
    if not disarmed:
        land_now(p, ctx)
    p.set_mode("STABILIZE")
    return out


@scenario
def guided_commands(p: Probe, ctx: Ctx) -> dict:
    out = {}
    p.set_mode("GUIDED")
    out["takeoff_disarmed"] = p.command(ml.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5.0)
    p.arm_when_ready()
    t0 = time.monotonic()
    p.takeoff(5.0)
    out["takeoff_again"] = p.command(ml.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 8.0)
    out["rtl"] = p.command(ml.MAV_CMD_NAV_RETURN_TO_LAUNCH)
    p.pump(0.5)
    out["mode_after_rtl"] = p.mode
    out["land"] = p.command(ml.MAV_CMD_NAV_LAND)
    p.pump(0.5)
    out["mode_after_land"] = p.mode
    out["landed"] = wait_disarmed(p, ctx.flight_timeout_s)
    p.pump(1.0)
    out["texts"] = cm.texts_of_interest(p.texts_since(t0))
    if not out["landed"]:
        land_now(p, ctx)
    p.set_mode("STABILIZE")
    return out


@scenario
def gcs_failsafe(p: Probe, ctx: Ctx) -> dict:
    out = {}
    p.configure(FS_GCS_ENABLE=1.0)
    p.configure(FS_GCS_TIMEOUT=5.0)
    t0 = time.monotonic()
    p.beating.clear()
    _wait_text(p, t0, "GCS Failsafe", 20.0)
    p.pump(1.0)
    out["disarmed_lost_texts"] = cm.texts_of_interest(p.texts_since(t0))
    t1 = time.monotonic()
    p.beating.set()
    _wait_text(p, t1, "GCS Failsafe Cleared", 5.0)
    p.pump(1.0)
    out["disarmed_back_texts"] = cm.texts_of_interest(p.texts_since(t1))
    take_off_guided(p, 5.0)
    t0 = time.monotonic()
    p.beating.clear()
    try:
        p.until(lambda: p.mode != "GUIDED", "failsafe mode change", 30.0)
    except ProbeError:
        pass
    out["armed_mode"] = p.mode
    p.beating.set()
    p.pump(2.0)
    out["mode_after_back"] = p.mode
    out["landed"] = wait_disarmed(p, ctx.flight_timeout_s)
    p.pump(1.0)
    out["armed_texts"] = cm.texts_of_interest(p.texts_since(t0))
    if not out["landed"]:
        land_now(p, ctx)
    p.configure(FS_GCS_ENABLE=0.0)
    p.set_mode("STABILIZE")
    return out


def _wait_text(p: Probe, t0: float, text: str, timeout: float) -> None:
    try:
        p.until(lambda: text in p.texts_since(t0), repr(text), timeout)
    except ProbeError:
        pass


@scenario
def battery_failsafe(p: Probe, ctx: Ctx) -> dict:
    """The vehicle's pack is a 3S at ~12.6 V: a 13 V low threshold makes it 'low'."""
    out = {}
    p.configure(BATT_FS_LOW_ACT=2.0)     # RTL
    p.configure(BATT_LOW_VOLT=13.0)
    p.set_mode("GUIDED")
    t0 = time.monotonic()
    out["arm_low"] = p.arm()
    p.pump(0.5)
    out["arm_low_texts"] = cm.texts_of_interest(p.texts_since(t0))
    p.configure(BATT_LOW_VOLT=0.0)
    p.pump(1.0)
    take_off_guided(p, 5.0)
    t0 = time.monotonic()
    p.configure(BATT_LOW_VOLT=13.0)
    try:
        p.until(lambda: p.mode != "GUIDED", "battery failsafe", 60.0)
    except ProbeError:
        pass
    out["mode"] = p.mode
    out["landed"] = wait_disarmed(p, ctx.flight_timeout_s)
    p.pump(1.0)
    out["texts"] = [_digits(x) for x in cm.texts_of_interest(p.texts_since(t0))]
    if not out["landed"]:
        land_now(p, ctx)
    p.configure(BATT_LOW_VOLT=0.0)
    p.configure(BATT_FS_LOW_ACT=0.0)
    t0 = time.monotonic()
    out["reset"] = p.command(ml.MAV_CMD_BATTERY_RESET, 0xFF, 100)
    try:
        p.wait_ready(60.0)
        out["ready_after_reset"] = True
    except ProbeError:
        out["ready_after_reset"] = False
    p.set_mode("GUIDED")
    out["arm_after_reset"] = p.arm()
    p.pump(0.5)
    out["reset_texts"] = cm.texts_of_interest(p.texts_since(t0))
    p.pump(0.3)
    p.disarm(force=True)
    p.set_mode("STABILIZE")
    return out


def _digits(text: str) -> str:
    """Numbers (voltages, mAh) replaced by '#': packs differ."""
    import re
    return re.sub(r"-?\d+(\.\d+)?", "#", text)


@scenario
def altitude_fence(p: Probe, ctx: Ctx) -> dict:
    """Up to 12 m, then an altitude fence at 10 m is switched on: breached at once."""
    out = {}
    take_off_guided(p, 12.0)
    t0 = time.monotonic()
    p.configure(FENCE_TYPE=1.0, FENCE_ALT_MAX=10.0, FENCE_ACTION=1.0, FENCE_ENABLE=1.0)
    try:
        p.until(lambda: p.mode != "GUIDED", "fence breach", 30.0)
    except ProbeError:
        pass
    out["mode"] = p.mode
    out["landed"] = wait_disarmed(p, ctx.flight_timeout_s)
    p.pump(1.0)
    out["texts"] = cm.texts_of_interest(p.texts_since(t0))
    if not out["landed"]:
        land_now(p, ctx)
    p.configure(FENCE_ENABLE=0.0)
    p.set_mode("STABILIZE")
    return out


def ordered() -> list:
    """Identity, parameters and modes first, then the mission protocol, then flights; the
    battery failsafe last (ArduCopter may disarm a vehicle at once for a while after
    MAV_CMD_BATTERY_RESET, which would disturb what follows)."""
    flights = [fn for fn in SCENARIOS[3:] if fn is not battery_failsafe] + [battery_failsafe]
    return SCENARIOS[:3] + cm.MISSION_SCENARIOS + flights


def run(p: Probe, ctx: Ctx, names=None, log=print) -> dict:
    """Every scenario (or those named), in order; a scenario that raises records the
    error and the vehicle is brought down before the next."""
    out = {}
    for fn in ordered():
        if names and fn.__name__ not in names:
            continue
        t0 = time.monotonic()
        try:
            out[fn.__name__] = fn(p, ctx)
        except ProbeError as e:
            out[fn.__name__] = {"error": str(e)}
            land_now(p, ctx)
            p.set_mode("STABILIZE")
        log(f"  {fn.__name__}: {time.monotonic() - t0:.1f} s")
    return out


__all__ = ["Ctx", "SCENARIOS", "ordered", "run", "scenario", "result_name"]
