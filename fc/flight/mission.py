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
* CONDITION_YAW: param1 angle deg, param2 rate deg/s (0: ATC_SLEW_YAW, 60 deg/s by
  default; a faster rate is capped by it, as ArduCopter's ``AutoYaw::set_fixed_yaw``),
  param3 direction (-1 ccw, 1 cw, 0 shortest), param4 1 relative to the current yaw
  target / 0 absolute. The heading is kept until the
  next NAV command starts (which sets its own yaw).
* CONDITION_DELAY: param1 s.
* Any item that cannot be flown (non-finite position, unknown command, takeoff
  without altitude) is skipped with a text; the executor never raises in ``step``.
"""
from __future__ import annotations

import math

from fc.flight.mission_items import Mission, MissionCmd, MissionItem, mission_cmd_name
from fc.params import ParamStore
from vehicle.frames import wrap_pi
from vehicle.types import SensorSample, Vec3, ZERO3

from fc.flight.mission_do import DoCommands
from fc.flight.mission_nav import NavCommands
from fc.flight.mission_types import (MAX_ITEMS_PER_STEP, DoState, MissionStep, NavState, YawSlew,
                                     finite)


class MissionExecutor(NavCommands, DoCommands):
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
        self._nav: NavState | None = None
        self._do: DoState | None = None
        self._do_last: int | None = None
        self._do_all_done = True
        self._jump_runs: dict[int, int] = {}
        self._leg_end: Vec3 | None = None
        self._speed: float | None = None
        self._yaw: float | None = None
        self._yaw_fixed = False
        self._slew: YawSlew | None = None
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
            if not (finite(target) and target == int(target) and 1 <= target <= n):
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
