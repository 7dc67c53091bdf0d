"""Flight modes, arming and the take-off/land/RTL logic: what the controller should do.

The commander decides *what* runs; the laws in ``fc.laws.controller`` decide *how*.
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
  ``fc.flight.mission.MissionExecutor``; leaving AUTO pauses it, re-entering resumes at
  the current item; after the last item it restarts from the first).
"""
from __future__ import annotations

import math
from typing import Callable

from fc.commands import AttitudeTarget, FlightMode, ManualControl
from fc.safety.ekf_check import EkfCheckState
from fc.safety.failsafe import FailsafeState, fence_manual_recovery
from fc.safety.hover import HoverLearner, non_takeoff_throttle, pilot_throttle
from fc.safety.land_detector import LandDetector
from fc.flight.demands import NO_FEEDBACK, ControlFeedback, Demand, FlyPosition
from fc.flight.mission import MissionExecutor
from fc.flight.mission_items import Mission
from fc.flight.mission_types import YawSlew
from fc.params import ParamStore
from fc.status import LandedState, Severity, StatusText
from vehicle.types import SensorSample, Vec3, ZERO3

from fc.flight.command_handlers import CommandHandlers
from fc.flight.mode_handlers import ModeHandlers
from fc.safety.monitor import SafetyMonitor
from fc.safety.prearm import PrearmChecks
from fc.flight.rules import (DISARMED, FLY_METHOD, MANUAL_STALE_S, MANUAL_THROTTLE_MODES,
                             MOTORS_IDLE, MOTORS_OFF, CommanderConfig)


class Commander(CommandHandlers, ModeHandlers, PrearmChecks, SafetyMonitor):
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
        self._yaw_slew: YawSlew | None = None   # GUIDED's CONDITION_YAW turning the target
        self._tick_dt_s = 0.0
        self._loiter_moving = False
        self.mission = Mission()
        self._executor = None           # fc.mission.MissionExecutor for self.mission
        self._auto_descending = False
        self.reached: list[int] = []
        self.failsafe = FailsafeState()
        self.gcs_age_s: float | None = None   # wall seconds since the last GCS heartbeat
        self._cfg_version = -1                # ParamStore.version self._cfg_cache was made at
        self._cfg_cache: CommanderConfig | None = None
        self._check_slots = [None, None, None, None]  # last sim-time slot of the GCS, battery,
        # fence and EKF checks
        self._checks_quiet = (math.inf, -math.inf)  # (from, until): sim times with no check due
        self._last_demand: FlyPosition | None = None
        self._fly = {mode: getattr(self, name) for mode, name in FLY_METHOD.items()}
        self._land = LandDetector()
        self._prev_demand: Demand = MOTORS_OFF   # what the laws flew on the previous tick
        self.hover = HoverLearner(params)        # MOT_THST_HOVER learnt in flight (fc.safety.hover)
        # the estimator's status (fc.estimation.estimator.EstimatorStatus) when the laws fly
        # on it, else None: set by the flight controller; read by the EKF check and pre-arm
        self.nav_status: Callable[[], object] = lambda: None
        self.gps_fix: Callable[[], tuple[int, int]] = lambda: (0, 0)
        self.ekf_check = EkfCheckState()
        self._land_no_gps = False     # LAND without the horizontal position (EKF failsafe)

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

    def _cfg(self) -> CommanderConfig:
        """The per-tick parameters, re-read only when the ParamStore version moved."""
        if self._cfg_version != self.params.version:
            self._cfg_cache = CommanderConfig.of(self.params)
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

    def _enter(self, mode: FlightMode) -> None:
        if mode == self.mode:
            return
        self.mode = mode
        self._attitude = None
        self._land_no_gps = False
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
        self._yaw_slew = None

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
            return MOTORS_OFF
        if not self.auto_armed and self._manual is not None and self._manual.z > 0.0 \
                and self._now - self._manual_s <= MANUAL_STALE_S:
            self.auto_armed = True             # Copter::update_auto_armed: throttle raised
        self._update_landed(sample, fb)
        self._check_failsafes(sample)
        if not self.armed:
            return MOTORS_OFF
        if self.landed == LandedState.ON_GROUND:
            delay = self._cfg().disarm_delay_s
            if delay > 0 and self._now - self._armed_idle_since_s > delay:
                self._disarm()                  # DISARM_DELAY
                return MOTORS_OFF
            if self.mode in MANUAL_THROTTLE_MODES or self.mode == FlightMode.LOITER:
                z = self._sticks().z
                if self.mode == FlightMode.STABILIZE:   # the throttle clears "landed"
                    up = pilot_throttle(z, self.hover_frac) > non_takeoff_throttle(self.hover_frac)
                else:                                    # a climb is asked for
                    up = self._climb_from_throttle(z) > 0.0
                if not up:
                    return MOTORS_IDLE
                self.landed = LandedState.TAKEOFF  # the pilot takes off
                self._alt_hold_m = -sample.pos_ned_m[2]
            elif self.mode == FlightMode.AUTO:
                demand = self._fly_AUTO(sample)
                if not self.auto_armed:
                    return MOTORS_IDLE  # ArduCopter: no take-off before the throttle is raised
                sp = getattr(demand, "setpoint", None)
                if sp is None or sp.pos_ned_m is None or sp.pos_ned_m[2] > sample.pos_ned_m[2] - 0.3:
                    return MOTORS_IDLE  # the mission does not ask to climb (yet)
                self.landed = LandedState.TAKEOFF
                return demand
            else:
                self._hold_here()
                return MOTORS_IDLE
        return self._fly[self.mode](sample)
