"""One tick of the whole flight controller: commander -> control laws -> mixer.

``FlightController.tick(sample)`` is deterministic: given the same samples and
the same commands at the same simulation times it returns the same motor
commands, bit for bit. It owns no clock and no socket; ``fc.runtime.loop`` paces it and
moves its inputs and outputs.

The laws and the mixer of a flying tick are one call of ``fc.laws.tick.fly_position``
or ``fly_attitude`` on the arrays of fc/laws/layout.py. Two backends (``fc.backend``):
``"python"`` calls those functions as they are (on lists of floats), ``"numba"`` calls
the same functions compiled (vehicle/jit.py), so both give the same bits by
construction. ``memory`` (a FlightMemory) is built from the state array when read.
"""
from __future__ import annotations

import math
import time
from typing import Callable

import numpy as np

from fc.backend import resolve_backend
from fc.estimation.estimator import Estimator, gps_fix
from fc.flight.commander import Commander
from fc.flight.demands import (NO_FEEDBACK, ControlFeedback, Demand, FlyAttitude, FlyPosition,
                               MotorsIdle, MotorsOff)
from fc.laws import tick as laws
from fc.laws.controller import FlightMemory
from fc.laws.layout import P_MASS, S_ALT, S_PITCH, S_ROLL
from fc.params import ParamStore, controller_gains
from fc.runtime.kernels import AOT_MODULE, COMPILE_IN_CHILD, KERNEL_ENTRIES, compiled_laws
from fc.runtime.law_readout import MEM_ARRAYS, MEM_IDLE, MEM_NONE, LawReadout
from fc.status import FlightStatus, LoopTiming, SystemStatus
from mixer import Mixer
from mixer.kernel import M_F_MIN, M_L, M_W_MIN
from mixer.mix import limits_code
from vehicle.airframe import Airframe
from vehicle.geometry import PLUS, FrameGeometry
from vehicle import aot
from vehicle.jit import background_loader
from vehicle.types import ControlOutput, MotorCommand, NO_LIMITS, SensorSample, Vec4, ZERO3

_isfinite = math.isfinite
_tuple_new = tuple.__new__   # ControlFeedback from a tuple, without NamedTuple's __new__ (per tick)


class FlightController(LawReadout):
    """Commander, control laws and mixer wired for one tick.

    backend: ``"python"`` (default), ``"numba"`` (ImportError without numba) or
    ``"auto"`` (``fc.backend.resolve_backend``); ``self.backend`` is the one in use.
    defer_compile (numba): fly on the python path (the same functions) while a thread
    loads the compiled kernels (about a second from numba's cache, tens of seconds for a
    first compile), and switch to them between two ticks once they are ready: the
    flight is the same bit for bit, only faster from then on (``fc-sim`` starts so).
    ``compiled_ready()`` tells whether the switch has happened; ``on_compiled(seconds)``
    is called from the loading thread when the kernels are loaded.
    """

    def __init__(self, params: ParamStore, model: Airframe, geometry: FrameGeometry = PLUS,
                 rate_hz: float = 500.0, backend: str = "python",
                 defer_compile: bool = False,
                 on_compiled: Callable[[float], None] | None = None) -> None:
        self.params = params
        self.model = model
        self.dt_s = 1.0 / rate_hz
        self.mixer = Mixer.from_airframe(model, geometry)
        self._max_thrust_n = self.mixer.max_thrust_n
        self.commander = Commander(params)
        # the onboard estimator (fc.estimation): the laws fly on it when AHRS_EKF_TYPE is 3
        # and the plant sends sensors; the commander reads its status (pre-arm, EKF check)
        self.estimator = Estimator(params, model.gravity_m_s2)
        self.on_estimate = False          # the last tick flew on the estimate
        # AHRS_EKF_TYPE is read once, at start, as ArduPilot's (a change needs a reboot)
        self._use_ekf = self.estimator.wanted()
        self.last_truth: SensorSample | None = None   # the plant's ideal sample (SIMSTATE)
        self.commander.nav_status = self._nav_status
        self.commander.gps_fix = lambda: gps_fix(self.last_truth)
        self._law_hover = None     # the hover thrust fraction P_MASS was set for (_hover_mass)
        self._base_gains = controller_gains(params)
        self.backend = resolve_backend(backend)
        self._state = laws.new_state()
        self._geometry = geometry
        self._params_arr = laws.pack_params(self._base_gains, model, self._max_thrust_n,
                                            self.dt_s, geometry)
        self._mixer_arr = np.array(self.mixer._m)
        self._mem_src = MEM_NONE
        self._mem_cache: FlightMemory | None = None
        self._idle_sample: SensorSample | None = None
        self._fb_idx = (S_ALT + 1, S_ROLL, S_PITCH)  # reference rate, angles
        # the python path: the same functions on lists of floats (Python floats throughout)
        self._state = self._state.tolist()
        self._params_arr = self._params_arr.tolist()
        self._mixer_arr = self.mixer._m
        self._spin_min_floor()
        self._fly_position = laws.fly_position
        self._fly_attitude_k = laws.fly_attitude
        self._compiled = None          # (fly_position, fly_attitude) loaded, not yet flying
        self.compiled_after_s: float | None = None   # seconds the deferred load took
        self._on_compiled = on_compiled
        self.kernels = "python"        # what the ticks fly on: "python", "jit" or "aot"
        if self.backend == "numba":
            self._load_t0 = time.perf_counter()     # compiled_after_s counts a child's compile
            aot_module = aot.load(AOT_MODULE)
            if aot_module is not None:   # built ahead of time: loaded in a millisecond
                self._compiled = (aot_module.fly_position, aot_module.fly_attitude)
                self.estimator.load_compiled(aot_module.ekf_tick)
                self.kernels, self.compiled_after_s = "aot", time.perf_counter() - self._load_t0
                self._use_compiled()
            elif defer_compile:
                self._loader = background_loader(self._load_compiled, "fc-kernels",
                                                 COMPILE_IN_CHILD, KERNEL_ENTRIES)
                self._loader.start()
            else:
                self._load_compiled()
                self._use_compiled()
        self.last_cmd = MotorCommand(0.0, (0.0, 0.0, 0.0, 0.0), NO_LIMITS,
                                     ControlOutput(0.0, 0.0, ZERO3))
        self.last_sample: SensorSample | None = None
        self.last_demand: Demand = MotorsOff()
        self.bad_samples = 0          # non-finite samples refused by tick()
        self.last_laws = (0.0, 0.0, 0.0, 0.0)   # the laws' U1..U4 of the last flying tick
        self._idle_version = -1       # ParamStore.version the cached idle speed was made at
        self._idle_w = 0.0

    def _load_compiled(self) -> None:
        """Compile the laws' two entry points and the filter's, or load them from numba's
        cache (``fc.runtime.kernels``); the switch to them happens
        between two ticks (``_use_compiled``)."""
        t0 = self._load_t0
        entries = compiled_laws(self._params_arr, self._mixer_arr)
        self.estimator.load_compiled()
        self._compiled = entries
        self.kernels = "jit"
        self.compiled_after_s = time.perf_counter() - t0
        if self._on_compiled is not None:
            self._on_compiled(self.compiled_after_s)

    def _use_compiled(self) -> None:
        """Switch to the compiled entry points (between two ticks): the arrays become
        float64 arrays holding the same values."""
        self._fly_position, self._fly_attitude_k = self._compiled
        self._compiled = None
        self.estimator.use_compiled()
        self._state = np.array(self._state, dtype=np.float64)
        self._params_arr = np.array(self._params_arr, dtype=np.float64)
        self._mixer_arr = np.array(self._mixer_arr, dtype=np.float64)

    def compiled_ready(self) -> bool:
        """True once the ticks run on the compiled kernels (numba backend)."""
        return isinstance(self._state, np.ndarray)

    def wait_compiled(self, timeout_s: float | None = None) -> bool:
        """Wait for a deferred load (tests, benchmarks); the switch happens at the next
        tick. True if the compiled kernels are loaded or flying."""
        loader = getattr(self, "_loader", None)
        if loader is not None:
            loader.join(timeout_s)
        return self.compiled_ready() or self._compiled is not None

    def _spin_min_floor(self) -> None:
        """The flying mixer's lower limit: MOT_SPIN_MIN of the speed range, not the motors'
        stop (ArduCopter's motors never go below spin-min while flying; on the ground,
        armed, they idle at MOT_SPIN_ARM, the MotorsIdle demand)."""
        lo, hi = self.model.omega_min_rad_s, self.model.omega_max_rad_s
        w = lo + self.params.get("MOT_SPIN_MIN") * (hi - lo)
        m = self._mixer_arr
        if self.mixer.ideal or m[M_W_MIN] == w:
            return
        f = self.mixer.kp_n_s2_rad2 * w * w
        m[M_W_MIN], m[M_F_MIN] = w, f
        for i in range(4):
            m[M_L + i] = f / self.mixer._c0[i]

    def params_changed(self) -> None:
        """Rebuild the gains after a parameter set (takes effect at the next tick)."""
        self._spin_min_floor()
        self._base_gains = controller_gains(self.params)
        p = laws.pack_params(self._base_gains, self.model, self._max_thrust_n, self.dt_s,
                             self._geometry)
        self._params_arr[:] = p if isinstance(self._params_arr, np.ndarray) else p.tolist()
        self._law_hover = None   # the new array has the model's mass: set it again

    def _hover_mass(self) -> None:
        """The altitude law's m (eq. 4-10) is the mass the vehicle has shown it has: the
        learnt hover thrust (``Commander.hover_frac`` x the mixer's maximum thrust) / g, not
        the model's; ArduCopter's altitude controller likewise feeds MOT_THST_HOVER
        forward. Equal to the model's mass while MOT_THST_HOVER is the model's prior."""
        hover = self.commander.hover_frac
        if hover == self._law_hover:
            return
        self._law_hover = hover
        self._params_arr[P_MASS] = hover * self._max_thrust_n / self.model.gravity_m_s2

    def _idle_speed(self) -> float:
        """Armed idle rotor speed (MOT_SPIN_ARM), recomputed only when the store changed."""
        version = self.params.version
        if self._idle_version != version:
            lo, hi = self.model.omega_min_rad_s, self.model.omega_max_rad_s
            self._idle_w = lo + self.params.get("MOT_SPIN_ARM") * (hi - lo)
            self._idle_version = version
        return self._idle_w

    def tick(self, sample: SensorSample, publish: Callable[[Vec4], None] | None = None,
             finite: bool = False) -> MotorCommand:
        """Compute this tick's rotor commands from the sample (NED/FRD, SI).

        A sample with a non-finite time, position, velocity, attitude or rate changes
        nothing: the last command is held and ``bad_samples`` counted (the plant link
        already refuses such a STATE, so the plant-lost failsafe follows there).

        publish: called with the rotor speeds (a 4-tuple, rad/s) as soon as they are
        known, before the MotorCommand is built (the lockstep loop sends its SERVO from
        there, so the plant steps while the rest of the tick is done); not called for a
        refused sample. finite: the caller has already checked the sample's values
        (the plant link's decoder does), so the check here is skipped.
        """
        p, v, a, g = sample.pos_ned_m, sample.vel_ned_m_s, sample.euler_rad, sample.gyro_b_rad_s
        if not finite and not _isfinite(
                sample.time_s + p[0] + p[1] + p[2] + v[0] + v[1] + v[2] + a[0] + a[1] + a[2]
                + g[0] + g[1] + g[2]) and not all(
                map(_isfinite, (sample.time_s, *p, *v, *a, *g))):  # (exact if the sum overflowed)
            self.bad_samples += 1
            return self.last_cmd
        if self._compiled is not None:
            self._use_compiled()
        self.last_truth = sample
        if self._use_ekf and sample.sensors:   # AHRS_EKF_TYPE 3 (at start) and a plant with sensors
            sample = self.estimator.update(sample)
            self.on_estimate = True
        self.last_sample = sample
        last_cmd = self.last_cmd
        demand = self.commander.step(sample, self._feedback(last_cmd))
        self.last_demand = demand
        limits = last_cmd.limits
        if isinstance(demand, (MotorsOff, MotorsIdle)):
            self._idle_sample = sample       # initial_memory(sample), built only if read
            self._mem_src = MEM_IDLE
            w = 0.0 if isinstance(demand, MotorsOff) else self._idle_speed()
            omega = (w, w, w, w)
            if publish is not None:
                publish(omega)
            forces = self.mixer.speeds_to_forces(omega)
            cmd = MotorCommand(sample.time_s, omega, NO_LIMITS,
                               self.mixer.forces_to_control(forces, sample.time_s))
        else:
            if self.commander.hover_frac != self._law_hover:
                self._hover_mass()
            cmd = self._fly(sample, demand, limits, publish)
        self.last_cmd = cmd
        return cmd

    def _nav_status(self):
        """The estimator's status when the laws fly on it, else None (no EKF checks)."""
        return self.estimator.status() if self.on_estimate else None

    def _feedback(self, cmd: MotorCommand) -> ControlFeedback:
        """What the last tick's laws and mixer did, for the commander's land detector and
        hover learner: thrust as a fraction of the mixer's maximum, the lower-limit flag,
        the altitude reference's rate and the attitude references. Nothing of the model."""
        if self.last_demand.__class__ in (MotorsOff, MotorsIdle) or cmd.achieved is None:
            return NO_FEEDBACK
        frac = cmd.achieved.thrust_n / self._max_thrust_n
        if self._mem_src == MEM_ARRAYS:
            st, (a, r, p) = self._state, self._fb_idx
            return _tuple_new(ControlFeedback, (frac, cmd.limits.thrust_low, float(st[a]),
                                                float(st[r]), float(st[p])))
        return _tuple_new(ControlFeedback, (frac, cmd.limits.thrust_low, 0.0, 0.0, 0.0))

    def _fly(self, sample: SensorSample, demand: FlyPosition | FlyAttitude,
             limits, publish=None) -> MotorCommand:
        """A flying tick: the laws and the mixer in one call of the backend's
        ``fly_position`` / ``fly_attitude`` (fc.laws.tick)."""
        state = self._state
        src = self._mem_src
        if src != MEM_ARRAYS:        # engage: filters on the state, estimates zero
            s = sample if src == MEM_NONE else self._idle_sample
            _, _, pd0 = s.pos_ned_m
            r0, p0, y0 = s.euler_rad
            laws.init_state(state, pd0, r0, p0, y0)
            self._mem_src = MEM_ARRAYS
        self._mem_cache = None
        pn, pe, pd = sample.pos_ned_m
        vn, ve, vd = sample.vel_ned_m_s
        roll, pitch, yaw = sample.euler_rad
        gp, gq, gr = sample.gyro_b_rad_s
        lim = 0 if limits is NO_LIMITS else limits_code(limits)
        if isinstance(demand, FlyPosition):
            descent = demand.descent_m_s
            if descent is None:
                descent = self._base_gains.position.descent_max_m_s
            r = self._fly_position(state, self._params_arr, self._mixer_arr, pn, pe, pd, vn, ve,
                                   vd, roll, pitch, yaw, gp, gq, gr,
                                   *laws.setpoint_args(demand.setpoint), demand.speed_m_s,
                                   descent, lim)
        else:
            alt, tf = demand.alt_m, demand.thrust_frac
            r = self._fly_attitude_k(state, self._params_arr, self._mixer_arr, pn, pe, pd, vn, ve,
                                     vd, roll, pitch, yaw, gp, gq, gr, demand.roll_rad,
                                     demand.pitch_rad, demand.yaw_rad, alt is not None,
                                     0.0 if alt is None else alt, tf is not None,
                                     0.0 if tf is None else tf, lim)
        t = sample.time_s
        self.last_laws = (r[9], r[10], r[11], r[12])
        if r[0]:  # the ideal actuator: not the kernel's case, the Python mixer
            cmd = self.mixer.mix(ControlOutput(t, r[9], (r[10], r[11], r[12])))
            if publish is not None:
                publish(cmd.omega_rad_s)
            return cmd
        if publish is not None:
            publish((r[1], r[2], r[3], r[4]))
        return laws.motor_command(r, t)

    def _battery_remaining(self, s: SensorSample) -> int:
        capacity = self.params.get("BATT_CAPACITY")
        if capacity <= 0 or not math.isfinite(s.battery_used_mah):
            return -1
        return int(round(max(0.0, min(100.0, 100.0 * (1.0 - s.battery_used_mah / capacity)))))

    def status(self, timing: LoopTiming = LoopTiming(), plant_link_ok: bool = True) -> FlightStatus:
        """The telemetry snapshot of the last tick."""
        c = self.commander
        s = self.last_sample
        if s is None:
            s = SensorSample(0.0, ZERO3, ZERO3, ZERO3, ZERO3)
        ok, reason = c.prearm_check(s)
        if not plant_link_ok or c.failsafe.any:
            sys_status = SystemStatus.CRITICAL
        else:
            sys_status = SystemStatus.ACTIVE if c.armed else SystemStatus.STANDBY
        cmd = self.last_cmd
        return FlightStatus(
            time_s=s.time_s, armed=c.armed, mode=c.mode, landed=c.landed,
            system_status=sys_status, sample=s, home_ned_m=c.home_ned_m,
            control=cmd.achieved or ControlOutput(s.time_s, 0.0, ZERO3),
            motor_omega_rad_s=cmd.omega_rad_s, limits=cmd.limits, prearm_ok=ok,
            prearm_reason=reason, plant_link_ok=plant_link_ok,
            target_pos_ned_m=c.target_pos_ned_m, target_yaw_rad=c.target_yaw_rad,
            estimates=self.estimates(),
            timing=timing, speed_m_s=c.speed_m_s, mission_count=len(c.mission),
            mission_current=c.mission_current,
            battery_remaining_pct=self._battery_remaining(s),
            fence_enabled=bool(self.params.get("FENCE_ENABLE")),
            mission_finished=c.mission_finished, mission_state=c.mission_state,
            truth=self.last_truth, nav=self._nav_status(), wind_ned_m_s=self.estimator.wind_ned_m_s,
            failsafe=",".join(name for name, on in (("gcs", c.failsafe.gcs_lost),
                                                     ("battery", c.failsafe.batt_low),
                                                     ("fence", c.failsafe.fence_breached)) if on))
