"""One tick of the whole flight controller: commander -> control laws -> mixer.

``FlightController.tick(sample)`` is deterministic: given the same samples and
the same commands at the same simulation times it returns the same motor
commands, bit for bit. It owns no clock and no socket; ``fc.loop`` paces it and
moves its inputs and outputs.

Two backends (``fc.backend``), bit-identical: ``"python"`` (default, the reference:
``fc.controller`` and ``mixer``) and ``"numba"`` (``fc.laws_jit``: the laws and the
mixer in one compiled call per tick; the memory of the laws then lives
in a float64 array and ``memory`` is built from it only when read).
"""
from __future__ import annotations

import math
from dataclasses import replace
from typing import Callable

from fc.backend import load_kernel, resolve_backend
from fc.commander import (NO_FEEDBACK, Commander, ControlFeedback, Demand, FlyAttitude,
                          FlyPosition, MotorsIdle, MotorsOff)
from fc.command_filter import FilterState
from fc.controller import (FlightMemory, ReferenceFilters, backstepping_step, initial_memory,
                           position_control_step, shape_references)
from fc.estimates import AdaptiveEstimates
from fc.position import PositionMemory
from fc.params import ControllerGains, ParamStore, controller_gains
from fc.status import FlightStatus, LoopTiming, SystemStatus
from mixer import Mixer
from vehicle.airframe import Airframe
from vehicle.geometry import PLUS, FrameGeometry
from vehicle.types import (ControlOutput, MotorCommand, NO_LIMITS, PositionSetpoint, SensorSample,
                           Vec4, ZERO3)


# where the numba backend's memory of the laws is (FlightController._mem_src)
_MEM_NONE, _MEM_IDLE, _MEM_OBJECT, _MEM_ARRAYS = 0, 1, 2, 3


def memory_from_state(state) -> FlightMemory:
    """The FlightMemory held in a ``fc.laws_jit`` state array (S[:N_MEMORY])."""
    e1, e2, rho, eta, mu, a0, a1, a2, r0, r1, r2, p0, p1, p2, y0, y1, y2, vi_n, vi_e = \
        state[:19].tolist()
    return FlightMemory(AdaptiveEstimates(e1, e2, rho, eta, mu),
                        ReferenceFilters(FilterState(a0, a1, a2), FilterState(r0, r1, r2),
                                         FilterState(p0, p1, p2), FilterState(y0, y1, y2)),
                        PositionMemory(vi_n, vi_e))


def memory_to_state(mem: FlightMemory, state) -> None:
    """Write a FlightMemory into a ``fc.laws_jit`` state array."""
    e, f, p = mem.estimates, mem.filters, mem.position
    state[:19] = (e.eps1, e.eps2, e.rho, e.eta, e.mu,
                  f.alt.value, f.alt.rate, f.alt.accel, f.roll.value, f.roll.rate, f.roll.accel,
                  f.pitch.value, f.pitch.rate, f.pitch.accel, f.yaw.value, f.yaw.rate, f.yaw.accel,
                  p.vel_int_n_m_s2, p.vel_int_e_m_s2)


def _entry_point(kernel, args: tuple):
    """The compiled entry of numba ``kernel`` for the argument types of ``args`` (a call
    the warm-up made): the same machine code the dispatcher calls for them, without its
    per-call type resolution of every argument (about 1 µs for the ~28 of a flying
    tick). Later arguments are converted to those types (float64, bool, int64) as they
    are passed. Falls back to the dispatcher if numba does not expose the entry."""
    try:
        from numba import typeof
        entry = kernel.overloads[tuple(typeof(a) for a in args)].entry_point
    except (ImportError, AttributeError, KeyError, TypeError, ValueError):
        return kernel
    return entry if callable(entry) else kernel


_isfinite = math.isfinite
_tuple_new = tuple.__new__   # ControlFeedback from a tuple, without NamedTuple's __new__ (per tick)


class FlightController:
    """Commander, control laws and mixer wired for one tick.

    backend: ``"python"`` (default), ``"numba"`` (ImportError without numba) or
    ``"auto"`` (``fc.backend.resolve_backend``); ``self.backend`` is the one in use.
    """

    def __init__(self, params: ParamStore, model: Airframe, geometry: FrameGeometry = PLUS,
                 rate_hz: float = 500.0, backend: str = "python") -> None:
        self.params = params
        self.model = model
        self.dt_s = 1.0 / rate_hz
        self.mixer = Mixer.from_airframe(model, geometry)
        self._max_thrust_n = self.mixer.max_thrust_n
        self.commander = Commander(params)
        self._law_model = model    # the model with the mass the vehicle has shown (_hover_mass)
        self._law_hover = None     # the hover thrust fraction _law_model was made for
        self._gains_cache: dict[tuple[float, float | None], ControllerGains] = {}
        self._base_gains = controller_gains(params)
        self._memory: FlightMemory | None = None
        self.backend = resolve_backend(backend)
        self._jit = load_kernel() if self.backend == "numba" else None
        if self._jit is not None:
            self._state = self._jit.new_state()
            jit = self._jit
            self._fb_idx = (jit.S_ALT + 1, jit.S_ROLL, jit.S_PITCH)  # reference rate, angles
            self._jit_params = self._jit.pack_params(self._base_gains, model, self.mixer,
                                                     self.dt_s)
            self._mem_src = _MEM_NONE
            self._mem_cache: FlightMemory | None = None
            self._idle_sample: SensorSample | None = None
            self._warm_up()
        self.last_cmd = MotorCommand(0.0, (0.0, 0.0, 0.0, 0.0), NO_LIMITS,
                                     ControlOutput(0.0, 0.0, ZERO3))
        self.last_sample: SensorSample | None = None
        self.last_demand: Demand = MotorsOff()
        self.bad_samples = 0          # non-finite samples refused by tick()
        self._idle_version = -1       # ParamStore.version the cached idle speed was made at
        self._idle_w = 0.0

    def _warm_up(self) -> None:
        """Load the compiled kernels now, not at the first flying tick.

        numba loads a cached kernel at its first call (0.5-1 s; a first compile after
        install takes ~10 s): without this, a script's take-off would carry that pause.
        Flies both kernels once on a scratch copy of the memory and puts it back.
        Then takes the kernels' compiled entries for the argument types of those calls
        (``_entry_point``): the flying ticks call them without numba's dispatch.
        """
        saved = self._state.copy(), self._mem_src, self._mem_cache
        jit = self._jit
        calls: dict[str, tuple] = {}

        def recording(kernel):
            def call(*args):
                calls[kernel.__name__] = args
                return kernel(*args)
            return call
        self._fly_position = recording(jit.fly_position)
        self._fly_attitude_k = recording(jit.fly_attitude)
        s = SensorSample(0.0, (0.0, 0.0, -1.0), ZERO3, ZERO3, ZERO3)
        self._fly_jit(s, FlyPosition(PositionSetpoint((0.0, 0.0, -1.0)), 5.0), NO_LIMITS)
        self._fly_jit(s, FlyAttitude(0.0, 0.0, 0.0, None, 0.5), NO_LIMITS)
        self._state[:] = saved[0]
        self._mem_src, self._mem_cache = saved[1], saved[2]
        self._fly_position = _entry_point(jit.fly_position, calls["fly_position"])
        self._fly_attitude_k = _entry_point(jit.fly_attitude, calls["fly_attitude"])

    def params_changed(self) -> None:
        """Rebuild the gains after a parameter set (takes effect at the next tick)."""
        self._base_gains = controller_gains(self.params)
        self._gains_cache.clear()
        if self._jit is not None:
            self._jit_params = self._jit.pack_params(self._base_gains, self.model, self.mixer,
                                                     self.dt_s)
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
        mass = hover * self._max_thrust_n / self.model.gravity_m_s2
        self._law_model = replace(self.model, mass_kg=mass)
        if self._jit is not None:
            self._jit_params[self._jit.P_MASS] = mass

    @property
    def memory(self) -> FlightMemory | None:
        """Everything the laws remember (None before the first flying tick)."""
        if self._jit is not None:
            src = self._mem_src
            if src == _MEM_ARRAYS:
                m = self._mem_cache
                if m is None:
                    m = self._mem_cache = memory_from_state(self._state)
                return m
            if src == _MEM_IDLE:
                self._memory = initial_memory(self._idle_sample)
                self._mem_src = _MEM_OBJECT
        return self._memory

    @memory.setter
    def memory(self, mem: FlightMemory | None) -> None:
        self._memory = mem
        if self._jit is not None:
            self._mem_src = _MEM_NONE if mem is None else _MEM_OBJECT

    def _estimates(self) -> AdaptiveEstimates:
        """memory.estimates without building the whole memory (status, every few ticks)."""
        if self._jit is not None and self._mem_src == _MEM_ARRAYS:
            return AdaptiveEstimates(*self._state[:5].tolist())
        mem = self.memory
        return mem.estimates if mem is not None else AdaptiveEstimates()

    def _gains(self, speed_m_s: float, descent_m_s: float | None) -> ControllerGains:
        key = (speed_m_s, descent_m_s)
        g = self._gains_cache.get(key)
        if g is None:
            pos = replace(self._base_gains.position, max_speed_xy_m_s=speed_m_s)
            if descent_m_s is not None:
                pos = replace(pos, descent_max_m_s=descent_m_s)
            g = replace(self._base_gains, position=pos)
            if len(self._gains_cache) > 64:
                self._gains_cache.clear()
            self._gains_cache[key] = g
        return g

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
        self.last_sample = sample
        last_cmd = self.last_cmd
        demand = self.commander.step(sample, self._feedback(last_cmd))
        self.last_demand = demand
        limits = last_cmd.limits
        if isinstance(demand, (MotorsOff, MotorsIdle)):
            if self._jit is None:
                self._memory = initial_memory(sample)
            else:  # initial_memory(sample), built only if someone reads it
                self._idle_sample = sample
                self._mem_src = _MEM_IDLE
            w = 0.0 if isinstance(demand, MotorsOff) else self._idle_speed()
            omega = (w, w, w, w)
            if publish is not None:
                publish(omega)
            forces = self.mixer.speeds_to_forces(omega)
            cmd = MotorCommand(sample.time_s, omega, NO_LIMITS,
                               self.mixer.forces_to_control(forces, sample.time_s))
        elif self._jit is not None:
            if self.commander.hover_frac != self._law_hover:
                self._hover_mass()
            cmd = self._fly_jit(sample, demand, limits, publish)
        else:
            if self.commander.hover_frac != self._law_hover:
                self._hover_mass()
            if self._memory is None:
                self._memory = initial_memory(sample)
            if isinstance(demand, FlyPosition):
                gains = self._gains(demand.speed_m_s, demand.descent_m_s)
                u, self._memory, _ = position_control_step(sample, demand.setpoint, self._memory,
                                                           gains, self._law_model, limits,
                                                           self.dt_s)
            else:
                u = self._fly_attitude(sample, demand, limits)
            cmd = self.mixer.mix(u)
            if publish is not None:
                publish(cmd.omega_rad_s)
        self.last_cmd = cmd
        return cmd

    def _feedback(self, cmd: MotorCommand) -> ControlFeedback:
        """What the last tick's laws and mixer did, for the commander's land detector and
        hover learner: thrust as a fraction of the mixer's maximum, the lower-limit flag,
        the altitude reference's rate and the attitude references. Nothing of the model."""
        if self.last_demand.__class__ in (MotorsOff, MotorsIdle) or cmd.achieved is None:
            return NO_FEEDBACK
        frac = cmd.achieved.thrust_n / self._max_thrust_n
        mem = self._memory
        if self._jit is not None:
            if self._mem_src == _MEM_ARRAYS:
                item, (a, r, p) = self._state.item, self._fb_idx
                return _tuple_new(ControlFeedback,
                                  (frac, cmd.limits.thrust_low, item(a), item(r), item(p)))
            if self._mem_src != _MEM_OBJECT:   # (the Python backend's memory is that object)
                mem = None
        if mem is None:
            return _tuple_new(ControlFeedback, (frac, cmd.limits.thrust_low, 0.0, 0.0, 0.0))
        f = mem.filters
        return _tuple_new(ControlFeedback, (frac, cmd.limits.thrust_low, f.alt.rate,
                                            f.roll.value, f.pitch.value))

    def _fly_jit(self, sample: SensorSample, demand: FlyPosition | FlyAttitude,
                 limits, publish=None) -> MotorCommand:
        """The numba backend's flying tick: the same laws and mixer as the Python branch
        (position_control_step / _fly_attitude, then Mixer.mix) in one compiled call."""
        jit, state = self._jit, self._state
        src = self._mem_src
        if src != _MEM_ARRAYS:        # engage: the memory the Python path would hold now
            if src == _MEM_OBJECT:
                memory_to_state(self._memory, state)
            else:
                s = sample if src == _MEM_NONE else self._idle_sample
                _, _, pd0 = s.pos_ned_m
                r0, p0, y0 = s.euler_rad
                jit.init_state(state, pd0, r0, p0, y0)
            self._mem_src = _MEM_ARRAYS
        self._mem_cache = None
        pn, pe, pd = sample.pos_ned_m
        vn, ve, vd = sample.vel_ned_m_s
        roll, pitch, yaw = sample.euler_rad
        gp, gq, gr = sample.gyro_b_rad_s
        lim = 0 if limits is NO_LIMITS else jit.limits_code(limits)
        if isinstance(demand, FlyPosition):
            sp = demand.setpoint
            pos = sp.pos_ned_m
            if pos is None:
                spn = spe = spd = 0.0
            else:
                spn, spe, spd = pos
            svn, sve, svd = sp.vel_ned_m_s
            san, sae, sad = sp.acc_ned_m_s2
            sy = sp.yaw_rad
            descent = demand.descent_m_s
            if descent is None:
                descent = self._base_gains.position.descent_max_m_s
            r = self._fly_position(state, self._jit_params, pn, pe, pd, vn, ve, vd, roll, pitch,
                                 yaw, gp, gq, gr, pos is not None, spn, spe, spd, svn, sve, svd,
                                 san, sae, sad, sy is not None, 0.0 if sy is None else sy,
                                 demand.speed_m_s, descent, lim)
        else:
            alt, tf = demand.alt_m, demand.thrust_frac
            r = self._fly_attitude_k(state, self._jit_params, pn, pe, pd, vn, ve, vd, roll, pitch,
                                 yaw, gp, gq, gr, demand.roll_rad, demand.pitch_rad,
                                 demand.yaw_rad, alt is not None, 0.0 if alt is None else alt,
                                 tf is not None, 0.0 if tf is None else tf, lim)
        t = sample.time_s
        if r[0]:  # non-finite, huge or ideal: not the kernel's case, the Python mixer
            cmd = self.mixer.mix(ControlOutput(t, r[9], (r[10], r[11], r[12])))
            if publish is not None:
                publish(cmd.omega_rad_s)
            return cmd
        if publish is not None:
            publish((r[1], r[2], r[3], r[4]))
        return jit.motor_command(r, t)

    def _fly_attitude(self, sample: SensorSample, d: FlyAttitude, limits) -> ControlOutput:
        gains = self._base_gains
        mem = self._memory
        alt = d.alt_m if d.alt_m is not None else -sample.pos_ned_m[2]
        filters = mem.filters
        if d.alt_m is None:  # thrust given directly: keep the altitude filter on the vehicle
            filters = ReferenceFilters(FilterState(alt, -sample.vel_ned_m_s[2], 0.0),
                                       filters.roll, filters.pitch, filters.yaw)
        pg = gains.position
        target, filters = shape_references(alt, d.roll_rad, d.pitch_rad, d.yaw_rad, filters, gains,
                                           self.dt_s, (pg.climb_max_m_s, pg.descent_max_m_s))
        u, est = backstepping_step(sample, target, mem.estimates, gains, self._law_model, limits,
                                   self.dt_s)
        if d.thrust_frac is not None:  # STABILIZE: throttle (fraction of the maximum thrust),
            tilt = max(math.cos(sample.euler_rad[0]) * math.cos(sample.euler_rad[1]), 0.5)
            u = ControlOutput(u.time_s, d.thrust_frac * self._max_thrust_n / tilt,  # boosted
                              u.torque_b_nm)
            est = AdaptiveEstimates(mem.estimates.eps1, mem.estimates.eps2, est.rho, est.eta,
                                    est.mu)
        self._memory = FlightMemory(est, filters, mem.position)
        return u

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
            estimates=self._estimates(),
            timing=timing, speed_m_s=c.speed_m_s, mission_count=len(c.mission),
            mission_current=c.mission_current,
            battery_remaining_pct=self._battery_remaining(s),
            fence_enabled=bool(self.params.get("FENCE_ENABLE")),
            mission_finished=c.mission_finished, mission_state=c.mission_state,
            failsafe=",".join(name for name, on in (("gcs", c.failsafe.gcs_lost),
                                                     ("battery", c.failsafe.batt_low),
                                                     ("fence", c.failsafe.fence_breached)) if on))
