"""The commander's answers to ground-station commands (``Commander.handle``), as
ArduCopter answers them; ``fc.flight.commander.Commander`` inherits them.
"""
from __future__ import annotations

import math

from fc.commands import (ACCEPTED, Arm, AttitudeTarget, ChangeSpeed, ClearMission, Command,
                         CommandResult, ConditionYaw, Disarm, FlightMode, GuidedTarget, Land,
                         LoadMission, ManualControl, ResetBattery, Result, ReturnToLaunch,
                         SetCurrentItem, SetHome, SetMode, StartMission, Takeoff)
from fc.flight.mission import MissionExecutor
from fc.flight.mission_types import YawSlew, condition_yaw_turn, yaw_slew_rate_rad_s
from fc.flight.mission_items import Mission, MissionCmd
from fc.status import LandedState, Severity
from vehicle.frames import wrap_pi
from vehicle.types import ZERO3

from fc.flight.rules import ATTITUDE_TIMEOUT_S, bad_input, finite, rejected


class CommandHandlers:
    """``handle`` and one ``_on_<Command>`` per command type of ``fc.commands``."""

    def handle(self, cmd: Command) -> CommandResult:
        """Apply one command from a ground station. A refused command changes nothing."""
        handler = getattr(self, "_on_" + type(cmd).__name__, None)
        if handler is None:
            return rejected(Result.UNSUPPORTED, f"{type(cmd).__name__} not supported")
        return handler(cmd)

    def _on_Arm(self, cmd: Arm) -> CommandResult:
        if self.armed:
            return ACCEPTED
        ok, reason = self.arm_check()
        if not ok and not cmd.force:
            self.say(f"Arm: {reason}", Severity.CRITICAL)   # ArduCopter's prefix on an attempt
            return rejected(Result.FAILED, reason)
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
            return rejected(Result.FAILED, "in flight (force needed)")   # ArduCopter: silent
        self._disarm()
        return ACCEPTED

    def _on_SetMode(self, cmd: SetMode) -> CommandResult:
        """Copter::set_mode: disarmed, every mode is taken (the arming checks refuse later);
        armed, AUTO needs a mission and, on the ground, one that starts with a take-off."""
        try:
            mode = FlightMode(cmd.mode)
        except ValueError:                       # ArduCopter built without that mode
            self.say(f"No such mode {cmd.mode}", Severity.WARNING)
            return rejected(Result.FAILED, f"no such mode {cmd.mode}")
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
        return rejected(Result.FAILED, f"{mode.name}: {why}")

    def _starts_with_takeoff(self) -> bool:
        """AP_Mission::starts_with_takeoff_cmd: the next NAV command (from the current one,
        or the first) is a NAV_TAKEOFF."""
        ex = self._executor
        if ex is None:
            return False
        item = ex.next_nav_item()
        return item is not None and item.command == MissionCmd.NAV_TAKEOFF

    def _on_Takeoff(self, cmd: Takeoff) -> CommandResult:
        if not finite(cmd.alt_m) or not 0.1 <= cmd.alt_m <= 1000.0:
            return bad_input(f"takeoff altitude {cmd.alt_m} out of range")
        if self.mode != FlightMode.GUIDED:
            return rejected(Result.FAILED, "takeoff needs GUIDED")
        if not self.armed:
            return rejected(Result.FAILED, "not armed")
        if self.landed != LandedState.ON_GROUND:
            return rejected(Result.FAILED, "already flying")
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
        if not finite(*values):
            return bad_input("non-finite setpoint")
        if cmd.pos_ned_m is not None and max(abs(x) for x in cmd.pos_ned_m) > 1e5:
            return bad_input("position setpoint out of range")
        if cmd.vel_ned_m_s is not None and max(abs(x) for x in cmd.vel_ned_m_s) > 50.0:
            return bad_input("velocity setpoint out of range")
        if self.mode != FlightMode.GUIDED:
            return rejected(Result.TEMPORARILY_REJECTED, "not in GUIDED")
        if not self.armed or self.landed in (LandedState.ON_GROUND,):
            return rejected(Result.TEMPORARILY_REJECTED, "take off first")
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
            self._yaw_slew = None
        elif cmd.yaw_rate_rad_s is not None:
            self._yaw_rate = cmd.yaw_rate_rad_s
            self._yaw_slew = None
        self._attitude = None
        if self.landed == LandedState.TAKEOFF:
            self.landed = LandedState.IN_AIR
        return ACCEPTED

    def _on_AttitudeTarget(self, cmd: AttitudeTarget) -> CommandResult:
        values = [cmd.roll_rad, cmd.pitch_rad, cmd.yaw_rate_rad_s, cmd.thrust_frac]
        if cmd.yaw_rad is not None:
            values.append(cmd.yaw_rad)
        if not finite(*values) or not 0.0 <= cmd.thrust_frac <= 1.0:
            return bad_input("attitude target not finite or thrust outside 0..1")
        if self.mode != FlightMode.GUIDED:
            return rejected(Result.TEMPORARILY_REJECTED, "not in GUIDED")
        if not self.armed or self.landed == LandedState.ON_GROUND:
            return rejected(Result.TEMPORARILY_REJECTED, "take off first")
        self._attitude = cmd
        self._attitude_until_s = self._now + ATTITUDE_TIMEOUT_S
        self._yaw_slew = None
        if self._sample is not None and self._target_pos is not None:
            self._alt_hold_m = -self._sample.pos_ned_m[2]
        self._target_pos = None
        return ACCEPTED

    def _on_ManualControl(self, cmd: ManualControl) -> CommandResult:
        if not finite(cmd.x, cmd.y, cmd.z, cmd.r) or max(abs(cmd.x), abs(cmd.y), abs(cmd.r)) > 1.0 \
                or not 0.0 <= cmd.z <= 1.0:
            return bad_input("stick values out of range")
        self._manual = cmd
        self._manual_s = self._now
        return ACCEPTED

    def _on_ChangeSpeed(self, cmd: ChangeSpeed) -> CommandResult:
        if not finite(cmd.speed_m_s) or cmd.speed_m_s > 20.0:
            return bad_input(f"speed {cmd.speed_m_s} out of range")
        if cmd.speed_m_s < 0.0:
            return ACCEPTED  # -1: no change (MAVLink)
        if cmd.kind in (0, 1):
            self.speed_m_s = max(0.1, cmd.speed_m_s)
        return ACCEPTED

    def _on_SetHome(self, cmd: SetHome) -> CommandResult:
        if not finite(*cmd.home_ned_m) or max(abs(x) for x in cmd.home_ned_m) > 1e5:
            return bad_input("home not finite or too far")
        self.home_ned_m = cmd.home_ned_m
        return ACCEPTED

    def _on_ConditionYaw(self, cmd: ConditionYaw) -> CommandResult:
        if not finite(cmd.angle_rad, cmd.rate_rad_s) or abs(cmd.angle_rad) > 2 * math.pi + 1e-9:
            return bad_input("yaw angle out of range")
        if self.mode not in (FlightMode.GUIDED, FlightMode.AUTO):
            return rejected(Result.TEMPORARILY_REJECTED, "CONDITION_YAW needs GUIDED or AUTO")
        turn = condition_yaw_turn(self._target_yaw, cmd.angle_rad, cmd.direction, cmd.relative)
        if self.mode == FlightMode.GUIDED:   # the target turns at ATC_SLEW_YAW (ArduCopter)
            self._yaw_slew = YawSlew(self._target_yaw, turn, yaw_slew_rate_rad_s(
                abs(cmd.rate_rad_s), self.params.get("ATC_SLEW_YAW")), self._now)
            self._yaw_rate = 0.0
        else:   # AUTO: the heading at once, until the mission sets its own
            self._target_yaw = wrap_pi(self._target_yaw + turn)
        return ACCEPTED

    def _on_LoadMission(self, cmd: LoadMission) -> CommandResult:
        mission = cmd.mission
        if not isinstance(mission, Mission):
            return rejected(Result.DENIED, "not a mission")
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
            return rejected(Result.DENIED, "mission running in AUTO")
        self.mission = Mission()
        self._executor = None
        return ACCEPTED

    def _on_SetCurrentItem(self, cmd: SetCurrentItem) -> CommandResult:
        if self._executor is None or not self._executor.set_current(cmd.seq):
            return rejected(Result.DENIED, f"no mission item {cmd.seq}")
        return ACCEPTED

    def _on_StartMission(self, cmd: StartMission) -> CommandResult:
        """MAV_CMD_MISSION_START (GCS_MAVLINK_Copter): AUTO, and the throttle counts as raised
        (auto_armed), so an armed vehicle on the ground takes off into its mission."""
        if cmd.first_seq or cmd.last_seq:
            return rejected(Result.DENIED, "first/last item not supported")
        res = self._on_SetMode(SetMode(FlightMode.AUTO))
        if not res.ok:
            return res
        self.auto_armed = True
        ex = self._executor
        if ex is not None and not ex.running:
            self._start_or_resume(ex)
        return ACCEPTED

    # ------------------------------------------------------------------ modes
