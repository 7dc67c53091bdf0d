"""Flight modes, arming and the take-off/land/RTL logic: what the controller should do.

The commander decides *what* runs; the laws in ``fc.controller`` decide *how*.
It owns no clock: time is the ``time_s`` of each SensorSample (simulation time).
Behaviour follows ArduCopter's documented modes so that scripts carry over:

- arming: pre-arm checks (plant link, finite state, level, on the ground,
  armable mode, throttle low in manual modes) unless forced; disarming in flight
  needs force; auto-disarm after DISARM_DELAY on the ground;
- STABILIZE (sticks -> lean angles, throttle -> thrust), ALT_HOLD (sticks ->
  lean angles, throttle -> climb rate), LOITER (sticks -> velocity, holds position),
  GUIDED (position/velocity/attitude targets, NAV_TAKEOFF), LAND (descend at
  LAND_SPEED, disarm when landed), RTL (climb to RTL_ALT, return, loiter
  RTL_LOIT_TIME, land), BRAKE (stop and hold), AUTO (flies the stored mission with
  ``fc.mission.MissionExecutor``; leaving AUTO pauses it, re-entering resumes at
  the current item; after the last item it restarts from the first).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from fc.commands import (ACCEPTED, Arm, AttitudeTarget, ChangeSpeed, ClearMission, Command,
                         CommandResult, ConditionYaw, Disarm, FlightMode, GuidedTarget, Land,
                         LoadMission, ManualControl, ResetBattery, Result, ReturnToLaunch,
                         SetCurrentItem, SetHome, SetMode, StartMission, Takeoff)
from fc.failsafe import (FailsafeState, Situation, battery_below, check_battery, check_fence,
                         check_gcs, fence_breach_names, fence_manual_recovery, fence_text)
from fc.hover import HoverLearner, hover_learning_allowed, non_takeoff_throttle, pilot_throttle
from fc.land_detector import LandDetector
from fc.demands import (NO_FEEDBACK, ControlFeedback, Demand, FlyAttitude, FlyPosition,  # noqa: F401
                        MotorsIdle, MotorsOff)
from fc.mission import Descend, MissionExecutor
from fc.mission_items import Mission, MissionCmd
from fc.params import ParamStore
from fc.status import LandedState, Severity, StatusText
from vehicle.frames import wrap_pi
from vehicle.types import PositionSetpoint, SensorSample, Vec3, ZERO3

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


_MOTORS_OFF, _MOTORS_IDLE = MotorsOff(), MotorsIdle()   # fieldless: one instance each

_FLY_METHOD = {mode: "_fly_" + mode.name for mode in FlightMode}  # the per-tick mode handler


def _finite(*values: float) -> bool:
    return all(map(math.isfinite, values))


@dataclass(frozen=True, slots=True)
class _Cfg:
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
    def of(p: ParamStore) -> "_Cfg":
        up = p.get("PILOT_SPEED_UP") / 100.0
        # each value is computed with the same operations as the reads it replaces
        return _Cfg(p.get("DISARM_DELAY"), p.get("LAND_SPEED") / 100.0,
                    0.5 * p.get("WPNAV_ACCEL") / 100.0, up,
                    p.get("PILOT_SPEED_DN") / 100.0 or up,
                    math.radians(p.get("ANGLE_MAX") / 100.0), math.radians(p.get("ACRO_Y_RATE")),
                    p.get("LOIT_SPEED") / 100.0,
                    p.get("BATT_ARM_VOLT"),
                    int(p.get("MOT_HOVER_LEARN")), p.get("MOT_THST_HOVER"))


def _rejected(result: Result, reason: str, say: bool = False) -> CommandResult:
    return CommandResult(result, reason, say)


def _bad_input(reason: str) -> CommandResult:
    """A value ArduCopter would take but this vehicle refuses: DENIED, said as a STATUSTEXT."""
    return CommandResult(Result.DENIED, reason, True)


class Commander:
    """The flight-mode state machine. Mutable, but with no clock, socket or global."""

    def __init__(self, params: ParamStore, home_ned_m: Vec3 = ZERO3) -> None:
        self.params = params
        self.armed = False
        self.auto_armed = False   # ArduCopter's ap.auto_armed: throttle raised or a take-off asked
        self.mode = FlightMode.STABILIZE
        self.landed = LandedState.ON_GROUND
        self.home_ned_m = home_ned_m
        self.plant_link_ok = True
        self.speed_m_s = params.get("WPNAV_SPEED") / 100.0
        self.events: list[StatusText] = []
        self._now = 0.0
        self._sample: SensorSample | None = None
        self._target_pos: Vec3 | None = None
        self._target_vel: Vec3 = ZERO3
        self._target_yaw: float = 0.0
        self._vel_until_s = -math.inf
        self._attitude: AttitudeTarget | None = None
        self._attitude_until_s = -math.inf
        self._alt_hold_m = 0.0
        self._manual: ManualControl | None = None
        self._manual_s = -math.inf
        self._armed_idle_since_s = 0.0
        self._rtl_phase = ""
        self._rtl_phase_since_s = 0.0
        self._yaw_rate = 0.0
        self._tick_dt_s = 0.0
        self._loiter_moving = False
        self.mission = Mission()
        self._executor = None           # fc.mission.MissionExecutor for self.mission
        self._auto_descending = False
        self.reached: list[int] = []
        self.failsafe = FailsafeState()
        self.gcs_age_s: float | None = None   # wall seconds since the last GCS heartbeat
        self._cfg_version = -1                # ParamStore.version self._cfg_cache was made at
        self._cfg_cache: _Cfg | None = None
        self._check_slots = [None, None, None]  # last sim-time slot of the GCS, battery, fence checks
        self._checks_quiet = (math.inf, -math.inf)  # (from, until): sim times with no check due
        self._last_demand: FlyPosition | None = None
        self._fly = {mode: getattr(self, name) for mode, name in _FLY_METHOD.items()}
        self._land = LandDetector()
        self._prev_demand: Demand = _MOTORS_OFF   # what the laws flew on the previous tick
        self.hover = HoverLearner(params)        # MOT_THST_HOVER learnt in flight (fc.hover)

    @property
    def hover_frac(self) -> float:
        """The hover thrust in use, fraction of the mixer's maximum (MOT_THST_HOVER, learnt)."""
        return self.hover.value

    @property
    def on_param_saved(self) -> Callable[[str, float], None] | None:
        """Called with (name, value) when a learnt parameter is saved (MOT_THST_HOVER with
        MOT_HOVER_LEARN 2, on disarm): fc-sim persists it like a PARAM_SET."""
        return self.hover.on_saved

    @on_param_saved.setter
    def on_param_saved(self, fn: Callable[[str, float], None] | None) -> None:
        self.hover.on_saved = fn

    def _cfg(self) -> _Cfg:
        """The per-tick parameters, re-read only when the ParamStore version moved."""
        if self._cfg_version != self.params.version:
            self._cfg_cache = _Cfg.of(self.params)
            self._cfg_version = self.params.version
        return self._cfg_cache

    # ------------------------------------------------------------------ reporting
    def say(self, text: str, severity: Severity = Severity.INFO) -> None:
        self.events.append(StatusText(severity, text))

    def drain_events(self) -> list[StatusText]:
        if not self.events:
            return []
        out, self.events = self.events, []
        return out

    def drain_reached(self) -> list[int]:
        if not self.reached:
            return []
        out, self.reached = self.reached, []
        return out

    @property
    def mission_current(self) -> int:
        return self._executor.current_seq if self._executor is not None else 0

    @property
    def mission_finished(self) -> bool:
        return self._executor is not None and self._executor.finished

    @property
    def mission_state(self) -> int:
        """MISSION_CURRENT.mission_state as ArduCopter reports it: 1 no mission, 2 not
        started / stopped, 3 active (running), 5 complete."""
        ex = self._executor
        return 1 if ex is None else ex.state

    @property
    def target_pos_ned_m(self) -> Vec3 | None:
        return self._target_pos if self.armed and self.landed != LandedState.ON_GROUND else None

    @property
    def target_yaw_rad(self) -> float:
        return self._target_yaw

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
        if not _finite(*values):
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
    def handle(self, cmd: Command) -> CommandResult:
        """Apply one command from a ground station. A refused command changes nothing."""
        handler = getattr(self, "_on_" + type(cmd).__name__, None)
        if handler is None:
            return _rejected(Result.UNSUPPORTED, f"{type(cmd).__name__} not supported")
        return handler(cmd)

    def _on_Arm(self, cmd: Arm) -> CommandResult:
        if self.armed:
            return ACCEPTED
        ok, reason = self.arm_check()
        if not ok and not cmd.force:
            self.say(f"Arm: {reason}", Severity.CRITICAL)   # ArduCopter's prefix on an attempt
            return _rejected(Result.FAILED, reason)
        self.armed = True
        self.auto_armed = False
        self._armed_idle_since_s = self._now
        self._hold_here()
        self.say("Arming motors")               # ArduCopter SITL's text
        return ACCEPTED

    def _on_Disarm(self, cmd: Disarm) -> CommandResult:
        if not self.armed:
            return ACCEPTED
        if self.landed != LandedState.ON_GROUND and not cmd.force:
            return _rejected(Result.FAILED, "in flight (force needed)")   # ArduCopter: silent
        self._disarm()
        return ACCEPTED

    def _on_SetMode(self, cmd: SetMode) -> CommandResult:
        """Copter::set_mode: disarmed, every mode is taken (the arming checks refuse later);
        armed, AUTO needs a mission and, on the ground, one that starts with a take-off."""
        try:
            mode = FlightMode(cmd.mode)
        except ValueError:                       # ArduCopter built without that mode
            self.say(f"No such mode {cmd.mode}", Severity.WARNING)
            return _rejected(Result.FAILED, f"no such mode {cmd.mode}")
        if mode == self.mode:
            return ACCEPTED
        if self.armed and mode == FlightMode.AUTO:
            if not self.mission.present:
                return self._mode_failed(mode, "init failed")
            if self.landed == LandedState.ON_GROUND and not self._starts_with_takeoff():
                self.say("Auto: Missing Takeoff Cmd", Severity.CRITICAL)
                return self._mode_failed(mode, "init failed")
        self._enter(mode)
        return ACCEPTED

    def _mode_failed(self, mode: FlightMode, why: str) -> CommandResult:
        self.say(f"Mode change to {mode.name} failed: {why}", Severity.WARNING)
        return _rejected(Result.FAILED, f"{mode.name}: {why}")

    def _starts_with_takeoff(self) -> bool:
        """AP_Mission::starts_with_takeoff_cmd: the next NAV command (from the current one,
        or the first) is a NAV_TAKEOFF."""
        ex = self._executor
        if ex is None:
            return False
        item = ex.next_nav_item()
        return item is not None and item.command == MissionCmd.NAV_TAKEOFF

    def _on_Takeoff(self, cmd: Takeoff) -> CommandResult:
        if not _finite(cmd.alt_m) or not 0.1 <= cmd.alt_m <= 1000.0:
            return _bad_input(f"takeoff altitude {cmd.alt_m} out of range")
        if self.mode != FlightMode.GUIDED:
            return _rejected(Result.FAILED, "takeoff needs GUIDED")
        if not self.armed:
            return _rejected(Result.FAILED, "not armed")
        if self.landed != LandedState.ON_GROUND:
            return _rejected(Result.FAILED, "already flying")
        s = self._sample
        n, e = (s.pos_ned_m[0], s.pos_ned_m[1]) if s else (0.0, 0.0)
        self._target_pos = (n, e, self.home_ned_m[2] - cmd.alt_m)
        self._target_vel = ZERO3
        self.landed = LandedState.TAKEOFF
        self.auto_armed = True                  # Mode::do_user_takeoff
        return ACCEPTED

    def _on_ResetBattery(self, _cmd: ResetBattery) -> CommandResult:
        self.reset_battery_failsafe()
        return ACCEPTED

    def _on_Land(self, _cmd: Land) -> CommandResult:
        return self._on_SetMode(SetMode(FlightMode.LAND))

    def _on_ReturnToLaunch(self, _cmd: ReturnToLaunch) -> CommandResult:
        return self._on_SetMode(SetMode(FlightMode.RTL))

    def _on_GuidedTarget(self, cmd: GuidedTarget) -> CommandResult:
        parts = [v for v in (cmd.pos_ned_m, cmd.vel_ned_m_s, cmd.acc_ned_m_s2) if v is not None]
        values = [x for v in parts for x in v]
        values += [v for v in (cmd.yaw_rad, cmd.yaw_rate_rad_s) if v is not None]
        if not _finite(*values):
            return _bad_input("non-finite setpoint")
        if cmd.pos_ned_m is not None and max(abs(x) for x in cmd.pos_ned_m) > 1e5:
            return _bad_input("position setpoint out of range")
        if cmd.vel_ned_m_s is not None and max(abs(x) for x in cmd.vel_ned_m_s) > 50.0:
            return _bad_input("velocity setpoint out of range")
        if self.mode != FlightMode.GUIDED:
            return _rejected(Result.TEMPORARILY_REJECTED, "not in GUIDED")
        if not self.armed or self.landed in (LandedState.ON_GROUND,):
            return _rejected(Result.TEMPORARILY_REJECTED, "take off first")
        if cmd.pos_ned_m is not None:
            self._target_pos = cmd.pos_ned_m
            self._target_vel = cmd.vel_ned_m_s or ZERO3
            self._vel_until_s = -math.inf
        elif cmd.vel_ned_m_s is not None:
            self._target_pos = None
            self._target_vel = cmd.vel_ned_m_s
            self._vel_until_s = self._now + self.params.get("GUID_TIMEOUT")
        if cmd.yaw_rad is not None:
            self._target_yaw = wrap_pi(cmd.yaw_rad)
            self._yaw_rate = 0.0
        elif cmd.yaw_rate_rad_s is not None:
            self._yaw_rate = cmd.yaw_rate_rad_s
        self._attitude = None
        if self.landed == LandedState.TAKEOFF:
            self.landed = LandedState.IN_AIR
        return ACCEPTED

    def _on_AttitudeTarget(self, cmd: AttitudeTarget) -> CommandResult:
        values = [cmd.roll_rad, cmd.pitch_rad, cmd.yaw_rate_rad_s, cmd.thrust_frac]
        if cmd.yaw_rad is not None:
            values.append(cmd.yaw_rad)
        if not _finite(*values) or not 0.0 <= cmd.thrust_frac <= 1.0:
            return _bad_input("attitude target not finite or thrust outside 0..1")
        if self.mode != FlightMode.GUIDED:
            return _rejected(Result.TEMPORARILY_REJECTED, "not in GUIDED")
        if not self.armed or self.landed == LandedState.ON_GROUND:
            return _rejected(Result.TEMPORARILY_REJECTED, "take off first")
        self._attitude = cmd
        self._attitude_until_s = self._now + ATTITUDE_TIMEOUT_S
        if self._sample is not None and self._target_pos is not None:
            self._alt_hold_m = -self._sample.pos_ned_m[2]
        self._target_pos = None
        return ACCEPTED

    def _on_ManualControl(self, cmd: ManualControl) -> CommandResult:
        if not _finite(cmd.x, cmd.y, cmd.z, cmd.r) or max(abs(cmd.x), abs(cmd.y), abs(cmd.r)) > 1.0 \
                or not 0.0 <= cmd.z <= 1.0:
            return _bad_input("stick values out of range")
        self._manual = cmd
        self._manual_s = self._now
        return ACCEPTED

    def _on_ChangeSpeed(self, cmd: ChangeSpeed) -> CommandResult:
        if not _finite(cmd.speed_m_s) or cmd.speed_m_s > 20.0:
            return _bad_input(f"speed {cmd.speed_m_s} out of range")
        if cmd.speed_m_s < 0.0:
            return ACCEPTED  # -1: no change (MAVLink)
        if cmd.kind in (0, 1):
            self.speed_m_s = max(0.1, cmd.speed_m_s)
        return ACCEPTED

    def _on_SetHome(self, cmd: SetHome) -> CommandResult:
        if not _finite(*cmd.home_ned_m) or max(abs(x) for x in cmd.home_ned_m) > 1e5:
            return _bad_input("home not finite or too far")
        self.home_ned_m = cmd.home_ned_m
        return ACCEPTED

    def _on_ConditionYaw(self, cmd: ConditionYaw) -> CommandResult:
        if not _finite(cmd.angle_rad, cmd.rate_rad_s) or abs(cmd.angle_rad) > 2 * math.pi + 1e-9:
            return _bad_input("yaw angle out of range")
        if self.mode not in (FlightMode.GUIDED, FlightMode.AUTO):
            return _rejected(Result.TEMPORARILY_REJECTED, "CONDITION_YAW needs GUIDED or AUTO")
        if cmd.relative:
            sign = -1.0 if cmd.direction < 0 else 1.0
            self._target_yaw = wrap_pi(self._target_yaw + sign * cmd.angle_rad)
        else:
            self._target_yaw = wrap_pi(cmd.angle_rad)
        return ACCEPTED

    def _on_LoadMission(self, cmd: LoadMission) -> CommandResult:
        mission = cmd.mission
        if not isinstance(mission, Mission):
            return _rejected(Result.DENIED, "not a mission")
        keep = self._executor.current_seq if self._executor is not None else 0
        self.mission = mission
        self._executor = MissionExecutor(mission, self.params) if len(mission) else None
        if self._executor is not None and self.mode == FlightMode.AUTO:
            self._executor.start(keep if mission.by_seq(keep) else 1)
        elif self.mode == FlightMode.AUTO:
            self._enter(FlightMode.LOITER)
        return ACCEPTED

    def _on_ClearMission(self, _cmd: ClearMission) -> CommandResult:
        if self.mode == FlightMode.AUTO and self.armed:
            return _rejected(Result.DENIED, "mission running in AUTO")
        self.mission = Mission()
        self._executor = None
        return ACCEPTED

    def _on_SetCurrentItem(self, cmd: SetCurrentItem) -> CommandResult:
        if self._executor is None or not self._executor.set_current(cmd.seq):
            return _rejected(Result.DENIED, f"no mission item {cmd.seq}")
        return ACCEPTED

    def _on_StartMission(self, cmd: StartMission) -> CommandResult:
        """MAV_CMD_MISSION_START (GCS_MAVLINK_Copter): AUTO, and the throttle counts as raised
        (auto_armed), so an armed vehicle on the ground takes off into its mission."""
        if cmd.first_seq or cmd.last_seq:
            return _rejected(Result.DENIED, "first/last item not supported")
        res = self._on_SetMode(SetMode(FlightMode.AUTO))
        if not res.ok:
            return res
        self.auto_armed = True
        ex = self._executor
        if ex is not None and not ex.running:
            self._start_or_resume(ex)
        return ACCEPTED

    # ------------------------------------------------------------------ modes
    def _enter(self, mode: FlightMode) -> None:
        if mode == self.mode:
            return
        self.mode = mode
        self._attitude = None
        self._hold_here()
        if mode == FlightMode.RTL:
            self._rtl_phase = "start"
            self._rtl_phase_since_s = self._now
        if mode == FlightMode.LAND and self.landed == LandedState.IN_AIR:
            self.landed = LandedState.LANDING
        self._auto_descending = False
        ex = self._executor
        if ex is not None:
            if mode == FlightMode.AUTO:
                self._start_or_resume(ex)
            else:
                ex.stop()        # leaving AUTO: AP_Mission::stop
        self.failsafe, text = fence_manual_recovery(self.failsafe, self.params, self._now)
        if text:
            self.say(text)

    def _start_or_resume(self, ex: MissionExecutor) -> None:
        """AP_Mission::start_or_resume (MIS_RESTART 0: resume). Disarmed, ArduCopter's AUTO
        still starts the mission's first command (its "Mission: N <name>")."""
        if ex.finished or ex.current_seq == 0:
            ex.start(1)
        else:
            ex.resume()  # stopped in LOITER/GUIDED: continue the item, jumps kept
        if not self.armed:
            self._announce(ex)

    def _announce(self, ex: MissionExecutor) -> None:
        for text in ex.announce_start():
            self.say(text)

    def _stopping_point(self, s: SensorSample) -> Vec3:
        """Where the vehicle stops braking at WPNAV_ACCEL/2 (ArduCopter's stopping point)."""
        a = self._cfg().half_accel_m_s2
        vn, ve = s.vel_ned_m_s[0], s.vel_ned_m_s[1]
        k = math.hypot(vn, ve) / (2.0 * a)
        return (s.pos_ned_m[0] + vn * k, s.pos_ned_m[1] + ve * k, s.pos_ned_m[2])

    def _hold_here(self) -> None:
        s = self._sample
        if s is None:
            return
        self._target_pos = self._stopping_point(s)
        self._target_vel = ZERO3
        self._target_yaw = s.euler_rad[2]
        self._alt_hold_m = -s.pos_ned_m[2]
        self._vel_until_s = -math.inf
        self._yaw_rate = 0.0

    def _disarm(self) -> None:
        self.armed = False
        self.auto_armed = False
        self.landed = LandedState.ON_GROUND
        self._target_pos = None
        self._land.reset()
        self.say(DISARMED)
        ex = self._executor
        if ex is not None:   # ArduCopter's disarm resets the mission (no current command)...
            ex.reset()
            if self.mode == FlightMode.AUTO and ex.running and not ex.finished:
                # ...and AUTO, still running while disarmed (a mission that ended with LAND),
                # starts it over at its first command: "Mission: 1 Takeoff"
                self._announce(ex)
        self.hover.store(self._cfg().hover_learn, save=True)

    def plant_lost(self) -> None:
        """The plant stopped answering: fail safe per FS_PLANT_ACTION."""
        self.plant_link_ok = False
        self.say("Plant link lost", Severity.CRITICAL)
        if self.armed and self.params.get("FS_PLANT_ACTION") < 0.5:
            self._disarm()
        elif self.armed:
            self._enter(FlightMode.LAND)

    # ------------------------------------------------------------------ per tick
    def step(self, sample: SensorSample, fb: ControlFeedback = NO_FEEDBACK) -> Demand:
        """Decide this tick's demand from the current sample (simulation time) and what the
        laws and the mixer did on the previous tick (``fb``)."""
        self._tick_dt_s = max(0.0, sample.time_s - self._now) if self._sample else 0.0
        self._now = sample.time_s
        self._sample = sample
        d = self._prev_demand = self._step(sample, fb)
        return d

    def _step(self, sample: SensorSample, fb: ControlFeedback) -> Demand:
        if not self.armed:
            self._hold_here()
            self._check_failsafes(sample)   # GCS and fence are checked disarmed too
            return _MOTORS_OFF
        if not self.auto_armed and self._manual is not None and self._manual.z > 0.0 \
                and self._now - self._manual_s <= MANUAL_STALE_S:
            self.auto_armed = True             # Copter::update_auto_armed: throttle raised
        self._update_landed(sample, fb)
        self._check_failsafes(sample)
        if not self.armed:
            return _MOTORS_OFF
        if self.landed == LandedState.ON_GROUND:
            delay = self._cfg().disarm_delay_s
            if delay > 0 and self._now - self._armed_idle_since_s > delay:
                self._disarm()                  # DISARM_DELAY
                return _MOTORS_OFF
            if self.mode in MANUAL_THROTTLE_MODES or self.mode == FlightMode.LOITER:
                z = self._sticks().z
                if self.mode == FlightMode.STABILIZE:   # the throttle clears "landed"
                    up = pilot_throttle(z, self.hover_frac) > non_takeoff_throttle(self.hover_frac)
                else:                                    # a climb is asked for
                    up = self._climb_from_throttle(z) > 0.0
                if not up:
                    return _MOTORS_IDLE
                self.landed = LandedState.TAKEOFF  # the pilot takes off
                self._alt_hold_m = -sample.pos_ned_m[2]
            elif self.mode == FlightMode.AUTO:
                demand = self._fly_AUTO(sample)
                if not self.auto_armed:
                    return _MOTORS_IDLE  # ArduCopter: no take-off before the throttle is raised
                sp = getattr(demand, "setpoint", None)
                if sp is None or sp.pos_ned_m is None or sp.pos_ned_m[2] > sample.pos_ned_m[2] - 0.3:
                    return _MOTORS_IDLE  # the mission does not ask to climb (yet)
                self.landed = LandedState.TAKEOFF
                return demand
            else:
                self._hold_here()
                return _MOTORS_IDLE
        return self._fly[self.mode](sample)

    def _check_failsafes(self, s: SensorSample) -> None:
        """GCS, battery and fence failsafes (fc.failsafe) at their ArduCopter rates; each action announced.

        Each check runs on the first tick of every 1/rate slot of simulation time
        (GCS_CHECK_HZ, BATT_CHECK_HZ, FENCE_CHECK_HZ); in a tick where several run,
        they are evaluated in that order against the same state, then acted upon.
        """
        t = s.time_s
        quiet_from, quiet_until = self._checks_quiet
        if quiet_from <= t < quiet_until:
            return                                  # the per-tick case: no slot starts
        slots = self._check_slots
        g_slot, b_slot, f_slot = (int(t * GCS_CHECK_HZ + 1e-9), int(t * BATT_CHECK_HZ + 1e-9),
                                  int(t * FENCE_CHECK_HZ + 1e-9))
        # until 1 µs before the next slot boundary no slot can change (ticks are ms apart)
        self._checks_quiet = (t, min((g_slot + 1) / GCS_CHECK_HZ, (b_slot + 1) / BATT_CHECK_HZ,
                                     (f_slot + 1) / FENCE_CHECK_HZ) - 1e-6)
        if g_slot == slots[0] and b_slot == slots[1] and f_slot == slots[2]:
            return                                  # nothing due this tick
        fs = self.failsafe
        gcs = batt = fence = None
        sit = self._situation()
        if g_slot != slots[0]:
            slots[0] = g_slot
            fs, gcs = check_gcs(fs, self.gcs_age_s, self.params, sit)
        if b_slot != slots[1]:
            slots[1] = b_slot
            fs, batt = check_battery(fs, s, self.params, sit)
        if f_slot != slots[2]:
            slots[2] = f_slot
            fs, fence = check_fence(fs, s.pos_ned_m, self.home_ned_m, self.params, sit)
        self.failsafe = fs
        if gcs is None and batt is None and fence is None:
            return
        for action in (gcs, batt, fence):
            if action is None:
                continue
            if action.text:
                self.say(action.text, action.severity)
            if action.disarm and self.armed:
                self._disarm()
            elif action.mode is not None and self.armed and self.mode != action.mode:
                self._enter(action.mode)
            for text in action.texts_after:
                self.say(text, Severity.WARNING)

    def _situation(self) -> Situation:
        """What the failsafes need of the flight: mode, armed, on the ground, landing."""
        landing = self.mode == FlightMode.LAND or (
            self.mode == FlightMode.RTL and self._rtl_phase == "land") or (
            self.mode == FlightMode.AUTO and self._auto_descending)
        zero = self.mode == FlightMode.STABILIZE and self._sticks().z <= 0.0
        return Situation(self.mode, self.armed, self.landed == LandedState.ON_GROUND, landing, zero,
                         self._now)

    def reset_battery_failsafe(self) -> None:
        """MAV_CMD_BATTERY_RESET: the latched battery failsafe ends (AP_BattMonitor)."""
        fs = self.failsafe
        self.failsafe = FailsafeState(fs.gcs_lost, fence_breached=fs.fence_breached,
                                      fence_backup=fs.fence_backup)

    def _update_landed(self, s: SensorSample, fb: ControlFeedback) -> None:
        """Take-off completion, the land detector (``fc.land_detector``) and the hover
        learner (``fc.hover``); none of them knows the modelled airframe."""
        if self.landed == LandedState.ON_GROUND:
            self._land.reset()
            return
        if self.landed == LandedState.TAKEOFF:
            if self.mode == FlightMode.AUTO:
                if -s.pos_ned_m[2] + self.home_ned_m[2] > 0.5 and abs(s.vel_ned_m_s[2]) < 0.2:
                    self.landed = LandedState.IN_AIR
            elif self._target_pos is not None and \
                    abs(s.pos_ned_m[2] - self._target_pos[2]) < TAKEOFF_DONE_M:
                self.landed = LandedState.IN_AIR
        roll, pitch, _ = s.euler_rad
        cfg = self._cfg()   # MOT_THST_HOVER learnt where the mode controls the throttle
        if self.hover.due(self._now, cfg.hover_param) and self.mode != FlightMode.STABILIZE \
                and hover_learning_allowed(fb.climb_ref_m_s, s.vel_ned_m_s[2], roll, pitch,
                                           fb.thrust_frac):
            self.hover.learn(cfg.hover_learn, fb.thrust_frac)
        land = self._land
        land.track(self._tick_dt_s, s.vel_ned_m_s)
        if not fb.at_lower_limit:              # in flight: the rest is never evaluated
            land.clear()
            return
        rr, pr = fb.roll_ref_rad, fb.pitch_ref_rad
        if not land.check(self._tick_dt_s, s.vel_ned_m_s, s.gyro_b_rad_s,
                          self._descent_demanded(s, fb), math.hypot(rr, pr),
                          math.hypot(roll - rr, pitch - pr)):
            return
        land.reset()
        self.landed = LandedState.ON_GROUND
        self._armed_idle_since_s = self._now
        if self.mode == FlightMode.LAND or (self.mode == FlightMode.RTL and self._rtl_phase == "land") \
                or (self.mode == FlightMode.AUTO and self._auto_descending):
            ex = self._executor
            if self.mode == FlightMode.AUTO and ex is not None and \
                    ex.current_command != MissionCmd.NAV_LAND:
                self._fly_AUTO(s)  # an RTL item sees the touchdown: reached, mission complete
            # (a LAND item is never reported: ArduCopter's verify_land disarms instead)
            self._disarm()

    def _descent_demanded(self, s: SensorSample, fb: ControlFeedback) -> bool:
        """ArduCopter's "throttle mix at minimum" condition of the land detector: the laws
        were asked to go down (a landing descent, a target below the vehicle, a falling
        altitude reference), or, with a manual throttle, the stick is at zero."""
        d = self._prev_demand
        t = type(d)
        if t is FlyPosition:
            if d.descent_m_s is not None or fb.climb_ref_m_s < 0.0:
                return True
            pos = d.setpoint.pos_ned_m
            return pos[2] > s.pos_ned_m[2] if pos is not None else d.setpoint.vel_ned_m_s[2] > 0.0
        if t is FlyAttitude:
            if d.thrust_frac is not None:
                return d.thrust_frac <= 0.0
            return fb.climb_ref_m_s < 0.0 or (d.alt_m is not None and d.alt_m < -s.pos_ned_m[2])
        return False

    def _sticks(self) -> ManualControl:
        if self._manual is None or self._now - self._manual_s > MANUAL_STALE_S:
            return ManualControl(0.0, 0.0, 0.5 if self.mode != FlightMode.STABILIZE else 0.0, 0.0)
        return self._manual

    def _climb_from_throttle(self, z: float) -> float:
        cfg = self._cfg()
        up, dn = cfg.pilot_up_m_s, cfg.pilot_dn_m_s
        dead = 0.1
        if z > 0.5 + dead:
            return up * (z - 0.5 - dead) / (0.5 - dead)
        if z < 0.5 - dead:
            return -dn * (0.5 - dead - z) / (0.5 - dead)
        return 0.0

    def _stick_attitude(self, sticks: ManualControl) -> tuple[float, float]:
        max_tilt = self._cfg().max_tilt_rad
        return sticks.y * max_tilt, -sticks.x * max_tilt

    def _stick_yaw(self, sticks: ManualControl, dt_s: float) -> float:
        rate = sticks.r * self._cfg().stick_yaw_rate_rad_s
        if rate:
            self._target_yaw = wrap_pi(self._target_yaw + rate * dt_s)
        return self._target_yaw

    def _fly_STABILIZE(self, s: SensorSample) -> Demand:
        sticks = self._sticks()
        roll, pitch = self._stick_attitude(sticks)
        yaw = self._stick_yaw(sticks, self._dt(s))
        # the stick through ArduCopter's throttle curve: mid-stick is the learnt hover thrust
        return FlyAttitude(roll, pitch, yaw, None, thrust_frac=pilot_throttle(sticks.z,
                                                                           self.hover_frac))

    def _fly_ALT_HOLD(self, s: SensorSample) -> Demand:
        sticks = self._sticks()
        roll, pitch = self._stick_attitude(sticks)
        yaw = self._stick_yaw(sticks, self._dt(s))
        self._alt_hold_m += self._climb_from_throttle(sticks.z) * self._dt(s)
        if self.landed == LandedState.TAKEOFF and -s.pos_ned_m[2] > 0.5:
            self.landed = LandedState.IN_AIR
        return FlyAttitude(roll, pitch, yaw, self._alt_hold_m)

    def _fly_LOITER(self, s: SensorSample) -> Demand:
        sticks = self._sticks()
        dt = self._dt(s)
        yaw = self._stick_yaw(sticks, dt)
        vmax = self._cfg().loit_speed_m_s
        fwd, right = sticks.x * vmax, sticks.y * vmax
        vn = math.cos(yaw) * fwd - math.sin(yaw) * right
        ve = math.sin(yaw) * fwd + math.cos(yaw) * right
        self._alt_hold_m += self._climb_from_throttle(sticks.z) * dt
        if self._target_pos is None:
            self._hold_here()
        n, e, _ = self._target_pos
        if fwd or right:  # sticks fly a velocity; the target leads the vehicle
            n, e = s.pos_ned_m[0] + vn * 0.5, s.pos_ned_m[1] + ve * 0.5
            self._loiter_moving = True
        elif self._loiter_moving:  # released: stop where braking at WPNAV_ACCEL/2 ends
            self._loiter_moving = False
            n, e, _ = self._stopping_point(s)
        self._target_pos = (n, e, -self._alt_hold_m)
        if self.landed == LandedState.TAKEOFF and -s.pos_ned_m[2] > 0.5:
            self.landed = LandedState.IN_AIR
        return FlyPosition(PositionSetpoint(self._target_pos, (vn, ve, 0.0), yaw_rad=yaw), vmax)

    def _fly_GUIDED(self, s: SensorSample) -> Demand:
        if self._attitude is not None:
            if self._now > self._attitude_until_s:
                self._attitude = None
                self._hold_here()
            else:
                a = self._attitude
                self._alt_hold_m += self._climb_from_throttle(a.thrust_frac) * self._dt(s)
                if a.yaw_rad is not None:
                    self._target_yaw = wrap_pi(a.yaw_rad)
                else:
                    self._target_yaw = wrap_pi(self._target_yaw + a.yaw_rate_rad_s * self._dt(s))
                return FlyAttitude(a.roll_rad, a.pitch_rad, self._target_yaw, self._alt_hold_m)
        if self._target_pos is None and self._now > self._vel_until_s:
            self._hold_here()  # velocity target timed out: stop (GUID_TIMEOUT)
        if self._yaw_rate:
            self._target_yaw = wrap_pi(self._target_yaw + self._yaw_rate * self._dt(s))
        return self._fly_to(self._target_pos, self._target_vel if self._target_pos is None
                            else ZERO3, self._target_yaw)

    def _fly_to(self, pos: Vec3 | None, vel: Vec3, yaw: float) -> FlyPosition:
        """FlyPosition(PositionSetpoint(pos, vel, yaw_rad=yaw), speed_m_s), reusing the last one
        when nothing changed (a hover asks the same every tick)."""
        d = self._last_demand
        if d is not None:
            sp = d.setpoint
            if sp.pos_ned_m is pos and sp.vel_ned_m_s is vel and sp.yaw_rad == yaw \
                    and d.speed_m_s == self.speed_m_s:
                return d
        d = FlyPosition(PositionSetpoint(pos, vel, yaw_rad=yaw), self.speed_m_s)
        self._last_demand = d
        return d

    def _fly_AUTO(self, s: SensorSample) -> Demand:
        ex = self._executor
        if ex is None:
            self._enter(FlightMode.LOITER)
            return self._fly_LOITER(s)
        step = ex.step(s, self.home_ned_m, self.speed_m_s,
                       self.landed == LandedState.ON_GROUND)
        self.speed_m_s = step.speed_m_s
        if step.reached:
            self.reached.extend(step.reached)
        for text in step.texts:
            self.say(text)
        if step.yaw_rad is not None:
            self._target_yaw = step.yaw_rad
        d = step.demand
        if d is not None and type(d) is not FlyPosition and isinstance(d, Descend):
            self._auto_descending = True
            if self.landed == LandedState.IN_AIR:
                self.landed = LandedState.LANDING
            self._target_pos = (d.n_m, d.e_m, s.pos_ned_m[2])
            return self._descend(s)
        self._auto_descending = False
        if d is None:  # mission finished: hold where we are (ArduCopter loiters in AUTO)
            if self._target_pos is None:
                self._hold_here()
            return self._fly_to(self._target_pos, ZERO3, self._target_yaw)
        sp = d.setpoint
        self._target_pos = sp.pos_ned_m if sp.pos_ned_m is not None else self._target_pos
        return d

    def _fly_BRAKE(self, s: SensorSample) -> Demand:
        return self._fly_to(self._target_pos, ZERO3, self._target_yaw)

    def _descend(self, s: SensorSample) -> Demand:
        """Hold the horizontal position and descend at LAND_SPEED until the ground stops us."""
        n, e = (self._target_pos[0], self._target_pos[1]) if self._target_pos else s.pos_ned_m[:2]
        self._target_pos = (n, e, s.pos_ned_m[2])
        below = (n, e, s.pos_ned_m[2] + 50.0)  # far below: the descent limit sets the rate
        return FlyPosition(PositionSetpoint(below, yaw_rad=self._target_yaw), self.speed_m_s,
                           descent_m_s=self._cfg().land_speed_m_s)

    def _fly_LAND(self, s: SensorSample) -> Demand:
        if self.landed == LandedState.IN_AIR:
            self.landed = LandedState.LANDING
        return self._descend(s)

    def _fly_RTL(self, s: SensorSample) -> Demand:
        home = self.home_ned_m
        rtl_alt = self.params.get("RTL_ALT") / 100.0
        phase = self._rtl_phase
        if phase == "start":  # climb to RTL_ALT above home where we are; never descend
            if int(self.params.get("FENCE_ENABLE")) and int(self.params.get("FENCE_TYPE")) & 1:
                # like ArduCopter: never climb into the altitude fence
                rtl_alt = min(rtl_alt, self.params.get("FENCE_ALT_MAX") - self.params.get("FENCE_MARGIN"))
            cruise_d = min(s.pos_ned_m[2], home[2] - rtl_alt)
            self._target_pos = (s.pos_ned_m[0], s.pos_ned_m[1], cruise_d)
            self._rtl_phase = phase = "climb"
        if phase == "climb":
            if abs(s.pos_ned_m[2] - self._target_pos[2]) < 0.2:
                self._rtl_next("return")
        elif phase == "return":
            self._target_pos = (home[0], home[1], self._target_pos[2])
            if math.hypot(s.pos_ned_m[0] - home[0], s.pos_ned_m[1] - home[1]) < 0.3 and \
                    math.hypot(s.vel_ned_m_s[0], s.vel_ned_m_s[1]) < 0.3:
                self._rtl_next("loiter")
        elif phase == "loiter":
            if self._now - self._rtl_phase_since_s >= self.params.get("RTL_LOIT_TIME") / 1000.0:
                self._rtl_next("land")
        else:  # land
            self.landed = LandedState.LANDING
            return self._descend(s)
        return self._fly_to(self._target_pos, ZERO3, self._target_yaw)

    def _rtl_next(self, phase: str) -> None:
        self._rtl_phase = phase
        self._rtl_phase_since_s = self._now

    def _dt(self, _s: SensorSample) -> float:
        return self._tick_dt_s
