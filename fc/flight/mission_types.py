"""The mission executor's constants and small types (fc.flight.mission and its parts)."""
from __future__ import annotations

import math
from dataclasses import dataclass

from fc.flight.demands import FlyPosition
from fc.flight.mission_items import MissionCmd, MissionItem
from fc.status import fast_frozen_init
from vehicle.frames import wrap_pi
from vehicle.types import Vec3, ZERO3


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

WP_LIKE = (MissionCmd.NAV_WAYPOINT, MissionCmd.NAV_LOITER_TIME, MissionCmd.NAV_LOITER_UNLIM)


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
class NavState:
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
class DoState:
    idx: int
    item: MissionItem
    t0: float = 0.0
    value: float = 0.0


@dataclass(slots=True)
class YawSlew:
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


def condition_yaw_turn(start_rad: float, angle_rad: float, direction: float,
                       relative: bool) -> float:
    """The turn (rad, + clockwise) of a CONDITION_YAW from the yaw target ``start_rad``, as
    ArduCopter's ``Mode::AutoYaw::set_fixed_yaw``: relative, ``angle_rad`` clockwise, or
    counter-clockwise for direction -1; absolute, the shortest way to ``angle_rad``, the long
    way round when ``direction`` (+1 cw, -1 ccw) asks for the other sense."""
    if relative:
        return -abs(angle_rad) if direction < 0 else abs(angle_rad)
    turn = wrap_pi(angle_rad - start_rad)
    if direction > 0 and turn < 0:
        turn += 2 * math.pi
    elif direction < 0 and turn > 0:
        turn -= 2 * math.pi
    return turn


def yaw_slew_rate_rad_s(rate_rad_s: float, slew_cdeg_s: float) -> float:
    """The rate a CONDITION_YAW turns its yaw target at: ATC_SLEW_YAW (``slew_cdeg_s``), or
    the command's rate when it is positive and slower (ArduCopter's ``set_fixed_yaw``:
    ``get_slew_yaw_max_degs``, the command's param2 0 = the default)."""
    slew = math.radians(slew_cdeg_s / 100.0)
    return min(slew, rate_rad_s) if rate_rad_s > 0.0 else slew


def finite(*v: float) -> bool:
    return all(math.isfinite(x) for x in v)


def vsub(a: Vec3, b: Vec3) -> Vec3:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def vnorm(a: Vec3) -> float:
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


def dist_xy(a: Vec3, b: Vec3) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])
