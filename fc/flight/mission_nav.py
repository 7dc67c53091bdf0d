"""The NAV commands of a mission: start, verify, and the track between waypoints
(``MissionExecutor`` inherits them; fc.flight.mission says what each command does)."""
from __future__ import annotations

import math

from fc.laws.command_filter import sqrt_controller
from fc.flight.demands import FlyPosition
from fc.flight.mission_items import MissionCmd, MissionItem, mission_cmd_name
from vehicle.frames import wrap_pi
from vehicle.types import PositionSetpoint, SensorSample, Vec3, ZERO3

from fc.flight.mission_types import (DEFAULT_WP_RADIUS_M, LAND_REACHED_M, LAND_REACHED_SPEED_M_S,
                                     LOOKAHEAD_S, RTL_CLIMB_DONE_M, RTL_HOME_M, RTL_HOME_SPEED_M_S,
                                     SHORT_LEG_M, TAKEOFF_DONE_M, WP_LIKE, Descend, NavState,
                                     dist_xy, finite, vnorm, vsub)


class NavCommands:
    """Starting, flying and verifying the current NAV command of ``MissionExecutor``."""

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
                nav = NavState(i, item)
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
        if not finite(*p):
            return None
        return (pos[0], pos[1], p[2]) if item.keep_xy else p

    def _start_nav(self, nav: NavState, s: SensorSample, home: Vec3) -> None:
        item, pos, cmd = nav.item, s.pos_ned_m, nav.item.command
        self._texts.append(f"Mission: {item.seq} {mission_cmd_name(cmd)}")
        self._yaw_fixed = False
        self._slew = None
        nav.t0 = self._now
        if cmd in WP_LIKE:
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

    def _skip(self, nav: NavState, why: str) -> None:
        self._texts.append(f"Mission: item #{nav.item.seq} skipped ({why})")
        nav.phase = "skip"

    def _face_leg(self, a: Vec3, b: Vec3) -> None:
        if dist_xy(a, b) >= SHORT_LEG_M:
            self._yaw = math.atan2(b[1] - a[1], b[0] - a[0])

    def _nav_end(self, nav: NavState) -> Vec3 | None:
        if nav.phase == "skip":
            return self._leg_end
        if nav.item.command in (MissionCmd.NAV_LAND, MissionCmd.NAV_RETURN_TO_LAUNCH):
            return None  # on the ground: the next leg starts where the vehicle is
        return nav.target

    def _verify_nav(self, nav: NavState, s: SensorSample, home: Vec3, landed: bool,
                    speed: float) -> bool:
        cmd, pos, ph = nav.item.command, s.pos_ned_m, nav.phase
        if ph == "skip":
            return True
        if cmd in WP_LIKE:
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
            if ph == "approach" and dist_xy(pos, nav.target) <= LAND_REACHED_M and \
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
            elif ph == "return" and dist_xy(pos, nav.target) < RTL_HOME_M and \
                    speed_xy < RTL_HOME_SPEED_M_S:
                nav.phase, nav.t0 = "loiter", self._now
            elif ph == "loiter" and \
                    self._now - nav.t0 >= self.params.get("RTL_LOIT_TIME") / 1000.0:
                nav.phase, nav.t0 = "land", self._now
            elif ph == "land":
                return landed and self._now > nav.t0
            return False
        return True

    def _carrot_at_end(self, nav: NavState, pos: Vec3, speed: float) -> bool:
        """The path target has reached the end of the leg (AC_WPNav's reached_destination)."""
        carrot, _ = self.track(nav.origin, nav.target, pos, speed, nav.fast)
        return vnorm(vsub(carrot, nav.target)) < 1e-6

    def _corner_speed(self, a: Vec3, b: Vec3, c: Vec3 | None, radius_m: float) -> float:
        """Speed at corner b so that the turn to leg b->c fits inside the acceptance radius.

        v = sqrt(a_brake·R)·cot(θ/2) for a turn of θ between the legs: no limit for a
        straight continuation, sqrt(a·R) at 90°, a stop for a reversal (ArduCopter's
        planner also slows for corners; this is a simpler closed form).
        """
        if c is None:
            return 0.0
        u, w = vsub(b, a), vsub(c, b)
        nu, nw = vnorm(u), vnorm(w)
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

    def _demand(self, nav: NavState, s: SensorSample, speed: float):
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
