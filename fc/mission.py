"""AUTO mode: execute a ``Mission`` item by item (ArduCopter's AP_Mission + mode_auto).

A pure executor: no clock, no socket; time is ``sample.time_s``. Each tick the
commander calls ``MissionExecutor.step`` and flies the returned demand.

Command model (ArduPilot's AP_Mission, followed closely)
--------------------------------------------------------
* One NAV command is active at a time (``current_seq``, MISSION_CURRENT). When it
  completes, the search for the next NAV command starts at the item after it and
  follows DO_JUMPs, counting their repeats.
* The non-NAV (DO_/CONDITION_) items found in the gap *before* a NAV command run
  while that NAV command is flown: a DO_CHANGE_SPEED placed after WP2 changes the
  speed of the leg WP2 -> WP3 and later ones (ArduPilot: "do commands run once the
  previous waypoint is reached"). They run in list order; a CONDITION_ item gates
  the items after it until its condition holds (CONDITION_DELAY: param1 s passed;
  CONDITION_YAW: the heading reached within 2 deg). The vehicle does not stop for
  a condition. When the NAV command completes, unfinished DO/CONDITION items of
  its gap are dropped (as in AP_Mission). DO commands that complete at once run in
  the same tick (AP: one per loop); a DO_JUMP met while scanning the gap is
  followed without counting (AP's ``get_next_do_cmd``).
* DO_JUMP: param1 target seq, param2 repeat count (-1 forever). WP1 WP2 JUMP(1, 2)
  WP3 (seqs 1 2 3 4) reaches 1 2 1 2 1 2 4. Counters are per jump item; ``start``
  resets them, ``set_current`` and ``resume`` (re-enter AUTO) keep them. A jump to a missing seq is skipped
  with a text (AP would end the mission there).
* After the last NAV command: ``finished``, demand None (the commander holds).

NAV commands (ArduCopter mode_auto, simplified where noted)
-----------------------------------------------------------
* NAV_WAYPOINT: a straight leg from where the previous leg ended (the vehicle's
  position after start/set_current) to the item. Tracking is a carrot: the point on
  the leg closest to the vehicle plus a lookahead of ``LOOKAHEAD_S`` x speed
  (capped at the end), and a velocity feed-forward along the leg reduced by what
  the position loop's sqrt controller adds for the lookahead, so that the total is
  the leg speed. The leg speed is the horizontal speed, limited by WPNAV_SPEED_UP/DN
  on climbing/descending legs, and (unless the waypoint is "fast") by the stopping
  profile sqrt(2 * WPNAV_ACCEL/2 * remaining). Fast waypoint (ArduCopter): no hold
  time and the next NAV command is a waypoint: keeps up to speed and cuts the
  corner, as it completes on entering the acceptance radius. The feed-forward is
  zero once the vehicle is past the end of the leg. Acceptance radius: param2
  (<= 0 or NaN: 2 m; ArduCopter uses WPNAV_RADIUS for both). A fast waypoint is
  reached on entering the radius; any other (a stop) when inside the radius *and*
  the carrot has reached the point (ArduCopter's ``reached_wp_destination``: the
  path target at the end and the vehicle within the radius; here that is about
  0.6 m short of the point at the default accel). A hold time (param1 s) then
  starts: the target is the point itself and the command completes param1 s later.
  Yaw: param4 deg if given and not 0 (MAVLink NaN / Mission Planner's 0 mean "not
  given"; use 360 for north); else WP_YAW_BEHAVIOR 2-like: face along the leg,
  i.e. towards the next waypoint; legs shorter than 2 m keep the current yaw.
* NAV_LOITER_TIME: as a stopping waypoint with 2 m radius, hold param1 s.
  NAV_LOITER_UNLIM: fly there and hold for ever (the mission does not advance).
* NAV_TAKEOFF: climb vertically at the current xy (the item's xy is ignored, as in
  ArduCopter) to the item's altitude; done within 0.1 m, or at once when already at
  or above it. From the ground this is how AUTO takes off.
* NAV_LAND: fly at the current altitude to the item's xy (the current xy when
  keep_xy or no position) until within 1 m and slower than 0.5 m/s, then
  ``Descend`` there; done when ``landed_on_ground``.
* NAV_RETURN_TO_LAUNCH: climb to max(current altitude, RTL_ALT above home) at the
  current xy (within 0.2 m), fly to home xy (within 0.3 m, slower than 0.3 m/s:
  the commander's RTL thresholds), hold RTL_LOIT_TIME, ``Descend`` at home; done
  when ``landed_on_ground``.
* A NAV command completes -> its seq is in ``reached`` (MISSION_ITEM_REACHED) and
  "Reached command #N" is in ``texts`` for WAYPOINT and LOITER_TIME only (ArduCopter's
  text). A DO/CONDITION command is reported reached when it is verified (DO_CHANGE_SPEED
  at once, CONDITION_DELAY/YAW when their condition holds), as ArduCopter's
  ``ModeAuto::verify_command`` does; DO_JUMP is not (AP_Mission handles it). Every
  command started says "Mission: N <name>" (AP_Mission's names), a jump taken
  "Mission: N Jump i/n".
* State (``state``, MISSION_CURRENT.mission_state): running while in AUTO (``start``,
  ``resume``), stopped when AUTO is left (``stop``), complete after the last item.
  ``reset`` (on disarm, as ArduCopter) drops the current command: MISSION_CURRENT seq 0.

DO/CONDITION commands
---------------------
* DO_CHANGE_SPEED: param1 type (0 air, 1 ground: horizontal; 2/3 climb/descent are
  ignored), param2 speed m/s (<= 0, e.g. -1: no change; > 20 or NaN refused). The
  new speed holds until ``start`` (ArduCopter resets it when AUTO is entered).
* CONDITION_YAW: param1 angle deg, param2 rate deg/s (0: step, the commander's yaw
  filter shapes it), param3 direction (-1 ccw, 1 cw, 0 shortest), param4 1
  relative to the current yaw target / 0 absolute. The heading is kept until the
  next NAV command starts (which sets its own yaw).
* CONDITION_DELAY: param1 s.
* Any item that cannot be flown (non-finite position, unknown command, takeoff
  without altitude) is skipped with a text; the executor never raises in ``step``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from fc.command_filter import sqrt_controller
from fc.demands import FlyPosition
from fc.mission_items import PAYLOAD_CMDS, Mission, MissionCmd, MissionItem, mission_cmd_name
from fc.params import ParamStore
from fc.status import fast_frozen_init
from vehicle.frames import wrap_pi
from vehicle.types import PositionSetpoint, SensorSample, Vec3, ZERO3

DEFAULT_WP_RADIUS_M = 2.0
TAKEOFF_DONE_M = 0.1
LAND_REACHED_M = 1.0
LAND_REACHED_SPEED_M_S = 0.5
RTL_CLIMB_DONE_M = 0.2
RTL_HOME_M = 0.3
RTL_HOME_SPEED_M_S = 0.3
LOOKAHEAD_S = 0.5
SHORT_LEG_M = 2.0
YAW_DONE_RAD = math.radians(2.0)
MAX_SPEED_M_S = 20.0
MAX_ITEMS_PER_STEP = 32  # completed NAV commands / DO commands handled in one tick at most

_WP_LIKE = (MissionCmd.NAV_WAYPOINT, MissionCmd.NAV_LOITER_TIME, MissionCmd.NAV_LOITER_UNLIM)


@dataclass(frozen=True, slots=True)
class Descend:
    """Land here: hold (n_m, e_m) and descend; the commander disarms on touchdown."""

    n_m: float
    e_m: float
    yaw_rad: float | None = None


@dataclass(frozen=True, slots=True)
class MissionStep:
    demand: FlyPosition | Descend | None  # None: mission finished, the commander holds
    speed_m_s: float
    reached: tuple[int, ...] = ()
    texts: tuple[str, ...] = ()
    yaw_rad: float | None = None


fast_frozen_init(Descend)       # one of these per tick in AUTO
fast_frozen_init(MissionStep)


@dataclass(slots=True)
class _Nav:
    idx: int
    item: MissionItem
    phase: str = ""
    origin: Vec3 = ZERO3
    target: Vec3 = ZERO3
    t0: float = 0.0
    radius_m: float = DEFAULT_WP_RADIUS_M
    hold_s: float = 0.0
    fast: bool = False
    corner_speed_m_s: float = 0.0   # speed allowed at the end of a fast leg (turn-angle limited)


@dataclass(slots=True)
class _Do:
    idx: int
    item: MissionItem
    t0: float = 0.0
    value: float = 0.0


@dataclass(slots=True)
class _YawSlew:
    start_rad: float
    delta_rad: float
    rate_rad_s: float
    t0: float

    def at(self, t: float) -> tuple[float, bool]:
        if self.rate_rad_s <= 0.0 or not math.isfinite(self.rate_rad_s):
            return wrap_pi(self.start_rad + self.delta_rad), True
        turned = min(abs(self.delta_rad), self.rate_rad_s * max(0.0, t - self.t0))
        done = turned >= abs(self.delta_rad)
        return wrap_pi(self.start_rad + math.copysign(turned, self.delta_rad)), done


def _finite(*v: float) -> bool:
    return all(math.isfinite(x) for x in v)


def _sub(a: Vec3, b: Vec3) -> Vec3:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _norm(a: Vec3) -> float:
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


def _dist_xy(a: Vec3, b: Vec3) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


class MissionExecutor:
    """Runs a Mission in AUTO. Mutable; call ``step`` once per control tick."""

    def __init__(self, mission: Mission, params: ParamStore) -> None:
        self.mission = mission
        self.params = params
        self.current_seq = 0
        self.finished = False
        self.running = False          # AP_Mission's RUNNING (in AUTO); False: STOPPED
        self._items = mission.items
        self._started = False
        self._search_from = 0        # index where the next NAV search starts
        self._nav: _Nav | None = None
        self._do: _Do | None = None
        self._do_last: int | None = None
        self._do_all_done = True
        self._jump_runs: dict[int, int] = {}
        self._leg_end: Vec3 | None = None
        self._speed: float | None = None
        self._yaw: float | None = None
        self._yaw_fixed = False
        self._slew: _YawSlew | None = None
        self._now = 0.0
        self._texts: list[str] = []
        self._track_version = -1          # ParamStore.version the values below were read at
        self._track_params = (0.0, 0.0, 0.0, 0.0)

    def _track_cfg(self) -> tuple[float, float, float, float]:
        """(WPNAV_ACCEL/2, PSC_POSXY_P, WPNAV_SPEED_UP, WPNAV_SPEED_DN) in m/s², 1/s, m/s, m/s,
        computed as ``track`` computed them per call, re-read only when the store changed."""
        version = self.params.version
        if version != self._track_version:
            g = self.params.get
            self._track_params = (0.5 * g("WPNAV_ACCEL") / 100.0, g("PSC_POSXY_P"),
                                  g("WPNAV_SPEED_UP") / 100.0, g("WPNAV_SPEED_DN") / 100.0)
            self._track_version = version
        return self._track_params

    # ------------------------------------------------------------------ control
    @property
    def state(self) -> int:
        """AP_Mission's state as MISSION_CURRENT.mission_state numbers: 5 COMPLETE after the
        last item, 3 ACTIVE while running (AUTO), 2 NOT_STARTED while stopped."""
        return 5 if self.finished else (3 if self.running else 2)

    def start(self, seq: int = 1) -> None:
        """(Re)start at ``seq`` (invalid: 1). Jump counters and DO_CHANGE_SPEED reset."""
        if not 1 <= seq <= len(self._items):
            seq = 1
        self._jump_runs = {}
        self._speed = None
        self.running = True
        self._restart_at(seq - 1)

    def resume(self) -> None:
        """Restart the current NAV command (jump counters kept); from the first item when the
        mission is complete or has no current command (AP_Mission::resume)."""
        if self.finished or self.current_seq == 0:
            self.start(1)
        else:
            self.running = True
            self._restart_at(self.current_seq - 1)

    def stop(self) -> None:
        """Leaving AUTO (AP_Mission::stop): a running mission is STOPPED, its place kept."""
        self.running = False

    def reset(self) -> None:
        """Disarm (AP_Mission::reset): no current command (MISSION_CURRENT seq 0), jump
        counters cleared; the state (running, stopped, complete) is kept."""
        self.current_seq = 0
        self._jump_runs = {}
        self._started = True          # the next step searches from the first item
        self._search_from = 0
        self._nav = None
        self._clear_do()
        self._leg_end = None

    @property
    def current_command(self) -> int | None:
        """The MAV_CMD of the NAV command being flown (None: none)."""
        return None if self._nav is None else int(self._nav.item.command)

    def first_nav(self) -> MissionItem | None:
        """The NAV command a start from the first item would fly first."""
        i = self._peek_nav(0)
        return None if i is None else self._items[i]

    @property
    def nav_phase(self) -> str | None:
        """The phase of the NAV command being flown (RTL: climb, return, loiter, land;
        LAND: approach, descend; waypoints: fly, hold), None between commands."""
        return None if self._nav is None else self._nav.phase

    def next_nav_item(self) -> MissionItem | None:
        """The NAV command AUTO would fly next: the current one (MIS_RESTART 0 resumes it),
        or the first when the mission is complete or has no current command."""
        idx = 0 if self.finished or self.current_seq == 0 else self.current_seq - 1
        i = self._peek_nav(idx)
        return None if i is None else self._items[i]

    def announce_start(self) -> list[str]:
        """What a (re)started mission says when its first commands start while the vehicle
        is disarmed (ArduCopter's AUTO runs AP_Mission disarmed too): "Mission: N <name>"
        of the first DO/CONDITION command before the NAV command, then of the NAV command,
        which becomes current. Nothing is flown; the next ``step`` starts them for real."""
        nav = self._peek_nav(self._search_from)
        if nav is None:
            return []
        texts = []
        first = self._next_cmd(self._search_from, count_jumps=False)
        if first is not None and first != nav:
            texts.append(f"Mission: {self._items[first].seq} "
                         f"{mission_cmd_name(self._items[first].command)}")
        item = self._items[nav]
        self.current_seq = item.seq
        texts.append(f"Mission: {item.seq} {mission_cmd_name(item.command)}")
        return texts

    def set_current(self, seq: int) -> bool:
        """MISSION_SET_CURRENT: continue at seq (0: the first item). False if seq invalid."""
        if isinstance(seq, bool) or not isinstance(seq, int) or not 0 <= seq <= len(self._items):
            return False
        if not self._items:
            return False
        seq = max(seq, 1)
        self._restart_at(seq - 1)
        nxt = self._peek_nav(seq - 1)
        if nxt is not None:
            self.current_seq = self._items[nxt].seq
        return True

    def _restart_at(self, idx: int) -> None:
        self._started = True
        self.finished = False
        self._search_from = idx
        self._nav = None
        self._clear_do()
        self._leg_end = None
        self._yaw_fixed = False
        self._slew = None

    def _clear_do(self) -> None:
        self._do = None
        self._do_last = None
        self._do_all_done = False

    # ------------------------------------------------------------------ per tick
    def step(self, sample: SensorSample, home_ned_m: Vec3, speed_m_s: float,
             landed_on_ground: bool) -> MissionStep:
        self._now = sample.time_s
        if self._texts:
            self._texts = []
        reached: list[int] = []
        if self._yaw is None:
            self._yaw = wrap_pi(sample.euler_rad[2]) if math.isfinite(sample.euler_rad[2]) else 0.0
        if not self._started:
            self.start(1)
        if self.finished:
            return MissionStep(None, self._eff_speed(speed_m_s), (), (), self._yaw)

        settled = False
        for _ in range(MAX_ITEMS_PER_STEP):
            if self._nav is None and not self._advance_nav(sample, home_ned_m):
                self._complete()
                break
            if not self._verify_nav(self._nav, sample, home_ned_m, landed_on_ground,
                                    self._eff_speed(speed_m_s)):
                settled = True
                break
            if self._nav.phase != "skip":
                reached.append(self._nav.item.seq)
                if self._nav.item.command in (MissionCmd.NAV_WAYPOINT, MissionCmd.NAV_LOITER_TIME):
                    self._texts.append(f"Reached command #{self._nav.item.seq}")
            self._leg_end = self._nav_end(self._nav)
            self._search_from = self._nav.idx + 1
            self._nav = None

        if not self.finished:
            self._update_do(sample, reached)
        self._update_yaw(sample)

        speed = self._eff_speed(speed_m_s)
        if self.finished:
            demand = None
        elif settled and self._nav is not None:
            demand = self._demand(self._nav, sample, speed)
        else:  # too many items completed this tick: hold here, continue next tick
            demand = self._fly(sample.pos_ned_m, ZERO3, speed)
        return MissionStep(demand, speed, tuple(reached), tuple(self._texts), self._yaw)

    def _eff_speed(self, speed_m_s: float) -> float:
        return self._speed if self._speed is not None else speed_m_s

    def _complete(self) -> None:
        self.finished = True
        self._nav = None
        self._do = None

    # ------------------------------------------------------------------ command list
    def _next_cmd(self, idx: int, count_jumps: bool) -> int | None:
        """Index of the next non-jump item from idx, following DO_JUMPs (AP get_next_cmd)."""
        seen: set[int] = set()
        n = len(self._items)
        for _ in range(4 * n + 8):
            if not 0 <= idx < n:
                return None
            item = self._items[idx]
            if item.command != MissionCmd.DO_JUMP:
                return idx
            target = item.param(1, -1.0)
            repeat = item.param(2, 0.0)
            if not (_finite(target) and target == int(target) and 1 <= target <= n):
                if count_jumps:
                    self._texts.append(f"Mission: jump #{item.seq} to missing #{target:g} skipped")
                idx += 1
                continue
            if not count_jumps:
                if idx in seen:
                    return None  # endless loop of jumps without a NAV command
                seen.add(idx)
            runs = self._jump_runs.get(idx, 0)
            if repeat < 0 or runs < int(repeat):
                if count_jumps:
                    self._jump_runs[idx] = runs + 1
                    self._texts.append(f"Mission: {item.seq} Jump {runs + 1}/"
                                       + ("unlimited" if repeat < 0 else f"{int(repeat)}"))
                idx = int(target) - 1
            else:
                idx += 1
        return None

    def _peek_nav(self, idx: int) -> int | None:
        """Index of the NAV command the search from idx would find (counters untouched)."""
        for _ in range(4 * len(self._items) + 8):
            i = self._next_cmd(idx, count_jumps=False)
            if i is None:
                return None
            if self._items[i].is_nav:
                return i
            idx = i + 1
        return None

    def _advance_nav(self, sample: SensorSample, home: Vec3) -> bool:
        self._clear_do()
        idx = self._search_from
        first_do: int | None = None
        for _ in range(4 * len(self._items) + 8):
            i = self._next_cmd(idx, count_jumps=True)
            if i is None:
                return False
            item = self._items[i]
            if item.is_nav:
                nav = _Nav(i, item)
                self.current_seq = item.seq
                self._start_nav(nav, sample, home)
                self._nav = nav
                self._do_all_done = first_do is None
                if first_do is not None:  # AP starts it during the search (its text came
                    self._start_do(first_do, sample, announce=False)  # first); its effect
                return True               # after the NAV here, so CONDITION_YAW outlives it
            if first_do is None:
                first_do = i
                self._texts.append(f"Mission: {item.seq} {mission_cmd_name(item.command)}")
            idx = i + 1
        return False

    # ------------------------------------------------------------------ NAV commands
    def _item_point(self, item: MissionItem, pos: Vec3) -> Vec3 | None:
        p = item.pos_ned_m
        if p is None:
            return pos
        if not _finite(*p):
            return None
        return (pos[0], pos[1], p[2]) if item.keep_xy else p

    def _start_nav(self, nav: _Nav, s: SensorSample, home: Vec3) -> None:
        item, pos, cmd = nav.item, s.pos_ned_m, nav.item.command
        self._texts.append(f"Mission: {item.seq} {mission_cmd_name(cmd)}")
        self._yaw_fixed = False
        self._slew = None
        nav.t0 = self._now
        if cmd in _WP_LIKE:
            target = self._item_point(item, pos)
            if target is None:
                return self._skip(nav, "bad position")
            nav.origin = self._leg_end if self._leg_end is not None else pos
            nav.target = target
            nav.phase = "fly"
            if cmd == MissionCmd.NAV_WAYPOINT:
                r = item.param(2, 0.0)
                nav.radius_m = r if math.isfinite(r) and r > 0.0 else DEFAULT_WP_RADIUS_M
                nav.hold_s = max(0.0, item.param(1, 0.0))
                nxt = self._peek_nav(nav.idx + 1)
                nav.fast = nav.hold_s == 0.0 and nxt is not None and \
                    self._items[nxt].command == MissionCmd.NAV_WAYPOINT
                if nav.fast:
                    nav.corner_speed_m_s = self._corner_speed(nav.origin, target,
                                                              self._item_point(self._items[nxt],
                                                                               target),
                                                              nav.radius_m)
                yaw_deg = item.param(4, 0.0)
                if math.isfinite(yaw_deg) and yaw_deg != 0.0:
                    self._yaw = wrap_pi(math.radians(yaw_deg))
                    self._yaw_fixed = True
            elif cmd == MissionCmd.NAV_LOITER_TIME:
                nav.hold_s = max(0.0, item.param(1, 0.0))
            else:
                nav.hold_s = math.inf
            if not math.isfinite(nav.hold_s) and cmd != MissionCmd.NAV_LOITER_UNLIM:
                nav.hold_s = 0.0
            if not self._yaw_fixed:
                self._face_leg(nav.origin, nav.target)
        elif cmd == MissionCmd.NAV_TAKEOFF:
            p = item.pos_ned_m
            if p is None or not math.isfinite(p[2]):
                return self._skip(nav, "takeoff without altitude")
            if pos[2] <= p[2] + TAKEOFF_DONE_M:  # already at or above: done, stay up here
                nav.target, nav.phase = pos, "done"
            else:
                nav.target, nav.phase = (pos[0], pos[1], p[2]), "climb"
        elif cmd == MissionCmd.NAV_LAND:
            target = self._item_point(item, pos)
            if target is None or item.keep_xy:
                target = pos
            nav.origin = pos
            nav.target = (target[0], target[1], pos[2])
            nav.phase = "approach"
            self._face_leg(nav.origin, nav.target)
        elif cmd == MissionCmd.NAV_RETURN_TO_LAUNCH:
            rtl_d = min(pos[2], home[2] - self.params.get("RTL_ALT") / 100.0)
            nav.target = (pos[0], pos[1], rtl_d)
            nav.phase = "climb"
        else:
            self._skip(nav, "unsupported")

    def _skip(self, nav: _Nav, why: str) -> None:
        self._texts.append(f"Mission: item #{nav.item.seq} skipped ({why})")
        nav.phase = "skip"

    def _face_leg(self, a: Vec3, b: Vec3) -> None:
        if _dist_xy(a, b) >= SHORT_LEG_M:
            self._yaw = math.atan2(b[1] - a[1], b[0] - a[0])

    def _nav_end(self, nav: _Nav) -> Vec3 | None:
        if nav.phase == "skip":
            return self._leg_end
        if nav.item.command in (MissionCmd.NAV_LAND, MissionCmd.NAV_RETURN_TO_LAUNCH):
            return None  # on the ground: the next leg starts where the vehicle is
        return nav.target

    def _verify_nav(self, nav: _Nav, s: SensorSample, home: Vec3, landed: bool,
                    speed: float) -> bool:
        cmd, pos, ph = nav.item.command, s.pos_ned_m, nav.phase
        if ph == "skip":
            return True
        if cmd in _WP_LIKE:
            t = nav.target
            if ph == "fly" and math.sqrt((pos[0] - t[0]) * (pos[0] - t[0])
                                         + (pos[1] - t[1]) * (pos[1] - t[1])
                                         + (pos[2] - t[2]) * (pos[2] - t[2])) <= nav.radius_m \
                    and (nav.fast or self._carrot_at_end(nav, pos, speed)):
                if nav.hold_s <= 0.0:
                    return True
                nav.phase, nav.t0 = "hold", self._now
                return False
            return nav.phase == "hold" and self._now - nav.t0 >= nav.hold_s
        if cmd == MissionCmd.NAV_TAKEOFF:
            return ph == "done" or abs(pos[2] - nav.target[2]) < TAKEOFF_DONE_M
        speed_xy = math.hypot(s.vel_ned_m_s[0], s.vel_ned_m_s[1])
        if cmd == MissionCmd.NAV_LAND:
            if ph == "approach" and _dist_xy(pos, nav.target) <= LAND_REACHED_M and \
                    speed_xy <= LAND_REACHED_SPEED_M_S:
                nav.phase, nav.t0 = "descend", self._now
                return False
            return nav.phase == "descend" and landed and self._now > nav.t0
        if cmd == MissionCmd.NAV_RETURN_TO_LAUNCH:
            if ph == "climb" and abs(pos[2] - nav.target[2]) < RTL_CLIMB_DONE_M:
                nav.origin = nav.target
                nav.target = (home[0], home[1], nav.target[2])
                nav.phase, nav.t0 = "return", self._now
                self._face_leg(nav.origin, nav.target)
            elif ph == "return" and _dist_xy(pos, nav.target) < RTL_HOME_M and \
                    speed_xy < RTL_HOME_SPEED_M_S:
                nav.phase, nav.t0 = "loiter", self._now
            elif ph == "loiter" and \
                    self._now - nav.t0 >= self.params.get("RTL_LOIT_TIME") / 1000.0:
                nav.phase, nav.t0 = "land", self._now
            elif ph == "land":
                return landed and self._now > nav.t0
            return False
        return True

    def _carrot_at_end(self, nav: _Nav, pos: Vec3, speed: float) -> bool:
        """The path target has reached the end of the leg (AC_WPNav's reached_destination)."""
        carrot, _ = self.track(nav.origin, nav.target, pos, speed, nav.fast)
        return _norm(_sub(carrot, nav.target)) < 1e-6

    def _corner_speed(self, a: Vec3, b: Vec3, c: Vec3 | None, radius_m: float) -> float:
        """Speed at corner b so that the turn to leg b->c fits inside the acceptance radius.

        v = sqrt(a_brake·R)·cot(θ/2) for a turn of θ between the legs: no limit for a
        straight continuation, sqrt(a·R) at 90°, a stop for a reversal (ArduCopter's
        planner also slows for corners; this is a simpler closed form).
        """
        if c is None:
            return 0.0
        u, w = _sub(b, a), _sub(c, b)
        nu, nw = _norm(u), _norm(w)
        if nu < 1e-6 or nw < 1e-6:
            return 0.0
        cos_t = max(-1.0, min(1.0, sum(u[i] * w[i] for i in range(3)) / (nu * nw)))
        theta = math.acos(cos_t)
        if theta < 1e-3:
            return math.inf
        accel = 0.5 * self.params.get("WPNAV_ACCEL") / 100.0
        return math.sqrt(accel * radius_m) / math.tan(0.5 * theta)

    def _fly(self, pos: Vec3, vel: Vec3, speed: float, descent: float | None = None):
        return FlyPosition(PositionSetpoint(pos, vel, yaw_rad=self._yaw), speed, descent)

    def _demand(self, nav: _Nav, s: SensorSample, speed: float):
        ph = nav.phase
        if ph in ("fly", "approach", "return"):
            carrot, ff = self.track(nav.origin, nav.target, s.pos_ned_m, speed, nav.fast,
                                    nav.corner_speed_m_s)
            return self._fly(carrot, ff, speed)
        if ph in ("descend", "land"):
            return Descend(nav.target[0], nav.target[1], self._yaw)
        if ph == "skip":
            return self._fly(s.pos_ned_m, ZERO3, speed)
        return self._fly(nav.target, ZERO3, speed)

    def track(self, origin: Vec3, target: Vec3, pos: Vec3, speed: float,
              fast: bool = False, corner_speed_m_s: float = math.inf) -> tuple[Vec3, Vec3]:
        """Carrot position and velocity feed-forward for the leg origin -> target.

        A stopping leg slows to zero at the target (sqrt profile with half of
        WPNAV_ACCEL); a fast leg slows only to corner_speed_m_s.
        """
        # written out for speed (a call per tick in AUTO); the same operations in the same
        # order as the vector helpers, so the results are the same to the bit
        o0, o1, o2 = origin
        d0, d1, d2 = target[0] - o0, target[1] - o1, target[2] - o2
        length = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        isfinite = math.isfinite
        if not (length > 1e-6 and isfinite(length) and isfinite(pos[0]) and isfinite(pos[1])
                and isfinite(pos[2])) or not speed > 0.0:
            return target, ZERO3
        u0, u1, u2 = d0 / length, d1 / length, d2 / length
        along = 0.0 + u0 * (pos[0] - o0) + u1 * (pos[1] - o1) + u2 * (pos[2] - o2)  # = sum()
        # min(x, y) / max(x, y) as conditionals that pick the same argument (ties, NaN)
        s = 0.0 if 0.0 > along else along                      # max(along, 0.0)
        if length < s:                                          # min(., length)
            s = length
        remaining = length - s
        a, kp, speed_up, speed_dn = self._track_cfg()
        uh = math.hypot(u0, u1)
        v = speed / uh if uh > 1e-9 else math.inf
        if u2 < -1e-9:
            lim = speed_up / -u2
            if lim < v:
                v = lim
        elif u2 > 1e-9:
            lim = speed_dn / u2
            if lim < v:
                v = lim
        end_speed = corner_speed_m_s if fast else 0.0
        if end_speed < v:
            lim = math.sqrt(end_speed * end_speed + 2.0 * a * remaining)
            if lim < v:
                v = lim
        look = v * LOOKAHEAD_S
        if not look < remaining:                                # min(remaining, look)
            look = remaining
        sl = s + look
        carrot = (o0 + u0 * sl, o1 + u1 * sl, o2 + u2 * sl)
        ff_mag = v - sqrt_controller(look, kp, a)
        if 0.0 > ff_mag:                                        # max(., 0.0)
            ff_mag = 0.0
        if v < ff_mag:                                          # min(., v)
            ff_mag = v
        if along >= length or not isfinite(ff_mag):
            ff_mag = 0.0  # past the end: only the position loop pulls back
        return carrot, (u0 * ff_mag, u1 * ff_mag, u2 * ff_mag)

    # ------------------------------------------------------------------ DO / CONDITION
    def _update_do(self, s: SensorSample, reached: list[int]) -> None:
        """Start and verify the DO/CONDITION commands before the current NAV command; each
        verified one is reported reached (ArduCopter's ModeAuto::verify_command)."""
        for _ in range(MAX_ITEMS_PER_STEP):
            if self._do is not None:
                if not self._verify_do(self._do, s):
                    return
                reached.append(self._do.item.seq)
                self._do = None
            if self._do_all_done or self._do_last is None:
                return
            i = self._next_cmd(self._do_last + 1, count_jumps=False)
            if i is None or self._items[i].is_nav:
                self._do_all_done = True
                return
            self._start_do(i, s)

    def _start_do(self, idx: int, s: SensorSample, announce: bool = True) -> None:
        item = self._items[idx]
        self._do_last = idx
        self._do = d = _Do(idx, item, self._now)
        cmd = item.command
        if announce:
            self._texts.append(f"Mission: {item.seq} {mission_cmd_name(cmd)}")
        if cmd == MissionCmd.DO_CHANGE_SPEED:
            kind, v = item.param(1, 1.0), item.param(2, -1.0)
            if kind not in (2.0, 3.0) and math.isfinite(v) and 0.0 < v <= MAX_SPEED_M_S:
                self._speed = max(0.1, v)
        elif cmd == MissionCmd.CONDITION_DELAY:
            d.value = max(0.0, item.param(1, 0.0))
            if not math.isfinite(d.value):
                d.value = 0.0
        elif cmd == MissionCmd.CONDITION_YAW:
            self._start_condition_yaw(item)
        elif cmd not in PAYLOAD_CMDS:    # payload commands: done at once, nothing to move
            self._texts.append(f"Mission: item #{item.seq} skipped (unsupported)")

    def _start_condition_yaw(self, item: MissionItem) -> None:
        angle = math.radians(item.param(1, 0.0))
        rate = math.radians(item.param(2, 0.0))
        direction = item.param(3, 0.0)
        relative = item.param(4, 0.0) >= 0.5
        if not _finite(angle, rate, direction):
            self._texts.append(f"Mission: yaw #{item.seq} skipped (not finite)")
            return
        start = self._yaw if self._yaw is not None else 0.0
        if relative:
            delta = -abs(angle) if direction < 0 else abs(angle)
        else:
            delta = wrap_pi(angle - start)
            if direction > 0 and delta < 0:
                delta += 2 * math.pi
            elif direction < 0 and delta > 0:
                delta -= 2 * math.pi
        self._slew = _YawSlew(start, delta, abs(rate), self._now)
        self._yaw_fixed = True

    def _verify_do(self, d: _Do, s: SensorSample) -> bool:
        cmd = d.item.command
        if cmd == MissionCmd.CONDITION_DELAY:
            return self._now - d.t0 >= d.value
        if cmd == MissionCmd.CONDITION_YAW:
            if self._slew is None:
                return True
            yaw, done = self._slew.at(self._now)
            return done and abs(wrap_pi(s.euler_rad[2] - yaw)) <= YAW_DONE_RAD
        return True

    def _update_yaw(self, s: SensorSample) -> None:
        if self._slew is not None:
            self._yaw, _ = self._slew.at(self._now)
