"""The simulated vehicle: a model, an RK4 integrator, the motor limits and the ground.

``Plant`` owns the plant clock and state. It is deterministic: the same commands
and steps give the same states bit for bit. Two models (``sitl.models``):

* ``"rigid_body"``: full Newton-Euler model with quaternion attitude, first-order
  motor lag and a ground contact;
* ``"thesis"``: the thesis's state-space model (eqs. 3-14..3-25 corrected), with
  optional chapter-4 uncertainties and the full-model terms; no ground, no lag.

Ground contact (rigid body only) is a simple kinematic model, like ArduPilot SITL's:
the ground is the plane d = 0. After every sub-step, if d >= 0 and the vehicle is
moving down or the vertical component of the rotor thrust does not exceed its
weight, it is put on the ground: d = 0, velocity and body rates zeroed, roll and
pitch levelled (yaw kept), ``on_ground = True``. It lifts off as soon as the thrust
exceeds the weight. No bounce, no friction, no tipping over.

Battery (``sitl.battery``, both models, on by default): after every ``step`` the
pack is discharged by one Euler step at the rotor speeds the step ended with;
``battery_reading`` is what a voltage/current monitor reads. It never limits the
thrust.

The rigid body's step is written once, as the kernels of ``sitl.plant_kernel``
(commands, RK4 sub-steps of ``sitl.models.rigid_body``, ground contact, battery,
observation) on a per-plant work array. Backend (rigid body only):
``backend="python"`` runs them as they stand on Python lists (numba is not imported);
``"numba"`` runs the same source compiled (``vehicle.jit.compiled(plant_tick)``, one
call per step); ``"auto"`` uses numba if it is importable, else Python. Both give the
same states bit for bit (``docs/plant.md``, "Compiled backend"). The thesis model is
always Python (``sitl.integrator.rk4_step``).

Fast path (``docs/plant.md``, "Fast paths"): ``advance`` steps without building any
object; the readers (``sitl.plant_readout``): ``state``, ``accel_ned_m_s2``, ``battery_reading`` and ``observation`` (the
35 values of a plant-link STATE datagram: true state and noise-free sensor sample)
are computed or built on first access after a step and cached until the next one;
``state_datagram(frame)`` is the noise-free STATE datagram itself. With numba the
whole step (commands, sub-steps, ground, battery, observation) is one compiled call
writing the datagram's values in place.
"""
from __future__ import annotations

# numba: ahead-of-time signatures (vehicle.aot: an edit of this file builds them afresh)

import math
from typing import Sequence

import numpy as np

from vehicle import aot
from vehicle.airframe import THESIS_AIRFRAME, Airframe
from vehicle.geometry import PLUS, FrameGeometry
from vehicle.jit import background_loader, compiled, entry_point, numba_importable
from vehicle.plant_link import (STATE_FLAGS_OFFSET, STATE_VALUE_COUNT, STATE_VALUES_OFFSET,
                                state_template)
from vehicle.types import VehicleState
from vehicle.world import WORLD_DEFAULTS

from sitl import plant_kernel as K
from sitl.battery import DEFAULT_BATTERY, Battery, BatteryParams, raise_battery_error
from sitl.integrator import rk4_step
from sitl.models import rigid_body, thesis
from sitl.plant_readout import PlantReadout
from sitl.world_inputs import WorldInputs
from sitl.uncertainty import Uncertainty

#: the compiled kernel the numba plant steps on (numba's cache index name), and how a
#: deferred load compiles it on a cold cache: ``load_kernel`` in a child interpreter
#: (vehicle.jit.background_loader)
KERNEL_ENTRIES = ("plant_kernel.plant_tick",)
AOT_MODULE = "plant_kernel"       # the same kernel built ahead of time (vehicle.aot)
COMPILE_IN_CHILD = "from sitl.plant import load_kernel; load_kernel()"
MODELS = ("rigid_body", "thesis")
BACKENDS = ("auto", "python", "numba")


def resolve_backend(backend: str, owner: str = "Plant") -> str:
    """"auto" | "python" | "numba" -> "python" or "numba" (without importing numba);
    ImportError for "numba" without numba."""
    if backend == "python":
        return "python"
    if numba_importable():
        return "numba"
    if backend == "numba":
        raise ImportError(f"{owner}(backend='numba') needs numba: pip install numba "
                          "(or the 'fast' extra)")
    return "python"


class Plant(PlantReadout, WorldInputs):
    """A quadrotor plant advanced by fixed RK4 steps under a zero-order-held command.

    model: ``"rigid_body"`` or ``"thesis"``.
    airframe, geometry: parameters and rotor table (``vehicle``).
    uncertainty: chapter-4 uncertainty terms (thesis model only).
    full_terms: thesis model only: add drag, aerodynamic friction and gyroscopic
        terms (the rigid body always has them all).
    ideal_actuator: rotor speeds are signed and unbounded and act at once (no lag);
        thrust is then Kp·ω|ω|. Otherwise commands are clipped to
        [omega_min_rad_s, omega_max_rad_s] and (rigid body) lagged by motor_tau_s.
    substeps: RK4 sub-steps per ``step`` call.
    initial: starting state (default: at rest at the origin, rotors stopped; the
        rigid body then rests on the ground). A rigid-body start with d >= 0 is put
        on the ground.
    battery: ``sitl.battery.BatteryParams`` of the pack (default 3S 2200 mAh), or
        None for no battery (``battery_reading`` is then None).
    backend: ``"python"``, ``"numba"`` (the rigid body's kernels compiled; ImportError
        without numba; ValueError for the thesis model) or ``"auto"`` (numba for the
        rigid body if importable, else Python). ``self.backend`` is the one in use.
        Default "python": numba's import and cache load cost ~0.5-1 s per process
        (``docs/plant.md``, "Fast paths").
    defer_compile (numba): step on the python path (the same kernels) while a thread loads
        the compiled one, and switch to it between two steps once it is loaded: the
        states are the same bit for bit (the plant server starts so, to answer at once).

    Rigid body: ``_w`` is the kernels' work array (``sitl.plant_kernel.W_*``), ``_obs``
    the observation and ``_jit_params`` the packed parameters (float64 arrays with
    numba, which ``fcsim.closed_loop_jit`` hands to ``plant_tick``; lists in Python).
    """

    def __init__(self, model: str = "rigid_body", airframe: Airframe = THESIS_AIRFRAME,
                 geometry: FrameGeometry = PLUS, uncertainty: Uncertainty = Uncertainty(),
                 full_terms: bool = False, ideal_actuator: bool = False, substeps: int = 1,
                 initial: VehicleState | None = None,
                 battery: BatteryParams | None = DEFAULT_BATTERY, backend: str = "python",
                 defer_compile: bool = False, seed: int = 0, sensors: bool = True) -> None:
        if model not in MODELS:
            raise ValueError(f"unknown plant model {model!r}; known: {MODELS}")
        if backend not in BACKENDS:
            raise ValueError(f"unknown plant backend {backend!r}; known: {BACKENDS}")
        if backend == "numba" and model != "rigid_body":
            raise ValueError("the numba backend covers the rigid-body model only")
        if not isinstance(substeps, int) or substeps < 1:
            raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
        airframe.validate()
        self.model = model
        self.seed = int(seed)       # the wind's turbulence generator (sitl.wind)
        self.world = WORLD_DEFAULTS  # the SIM_* parameters (set_world)
        self.airframe = airframe
        self.geometry = geometry
        self.ideal_actuator = bool(ideal_actuator)
        self.substeps = substeps
        self._lo, self._hi = airframe.omega_min_rad_s, airframe.omega_max_rad_s
        self._rigid = model == "rigid_body"
        self._numba = False
        self.kernel = "python"     # what it steps on: "python", or numba's "jit" or "aot"
        if self._rigid:
            if not uncertainty.is_zero:
                raise ValueError("uncertainty terms belong to the thesis model, not the rigid body")
            self.params = rigid_body.RigidBodyParams(airframe, geometry, motor_lag=not ideal_actuator)
            packed = K.pack_params(self.params, ground=True, ideal_actuator=self.ideal_actuator,
                                   substeps=substeps, battery=battery, sensors=sensors)
            self.backend = resolve_backend(backend)
            aot_tick = None
            if self.backend == "numba":   # built ahead of time: loaded at once, no deferral
                module = aot.load(AOT_MODULE)
                aot_tick = module.plant_tick if module is not None else None
            self.kernel = "python" if self.backend == "python" else (
                "aot" if aot_tick is not None else "jit")
            self._numba = self.backend == "numba" and (not defer_compile or aot_tick is not None)
            if self.backend == "numba" and defer_compile and aot_tick is None:
                # Python until the kernel is loaded
                self._loader = background_loader(lambda: self._load_compiled(packed),
                                                 "plant-kernel", COMPILE_IN_CHILD,
                                                 KERNEL_ENTRIES)
            if self._numba:
                self._tick = aot_tick if aot_tick is not None else compiled(K.plant_tick)
                self._jit_params = packed
                self._w = np.zeros(K.W_SIZE)
                self._wire = state_template()
                self._obs = np.frombuffer(self._wire, np.float64, STATE_VALUE_COUNT,
                                          STATE_VALUES_OFFSET)
            else:
                self._jit_params = packed.tolist()
                self._w = [0.0] * K.W_SIZE
                self._obs = [0.0] * K.O_COUNT
        else:
            self.backend = "python"
            self.params = thesis.ThesisParams(airframe, geometry, uncertainty, full_terms)
        self._observed = False      # Python backend: _obs is up to date
        self._pending_tick = None   # defer_compile: the loaded kernel, not yet stepping
        self._battery = (Battery(battery, airframe.kd_nm_s2_rad2, airframe.rotor_kd_scale)
                         if battery is not None else None)
        self.reset(initial if initial is not None else VehicleState(time_s=0.0))
        if self._numba and aot_tick is None:   # reset's call loaded the JIT kernel: its
            self._tick = self._entry(self._tick)  # entry, without dispatch
        if getattr(self, "_loader", None) is not None:
            self._loader.start()

    def _entry(self, tick):
        """The compiled entry of ``tick`` for this plant's arrays and float arguments
        (``vehicle.jit.entry_point``: ~0.3 µs of the ~2.5 µs call, the dispatcher's type
        resolution of its eight arguments; the dispatcher itself if numba has no such
        entry)."""
        return entry_point(tick, (self._w, self._obs, self._jit_params, 0.0, 0.0, 0.0, 0.0,
                                  0.0))

    def _load_compiled(self, packed) -> None:
        """defer_compile: load (or compile) ``plant_tick`` and call it once on scratch
        arrays; the plant switches to it at the next step (``_use_compiled``)."""
        tick = compiled(K.plant_tick)
        w = np.zeros(K.W_SIZE)
        tick(w, np.zeros(K.O_COUNT), packed.copy(), -1.0, 0.0, 0.0, 0.0, 0.0)
        self._pending_tick = tick

    def _use_compiled(self) -> None:
        """Step on the compiled kernel from now on: the same work, observation and
        parameters as float64 arrays (the same values: the flight does not change)."""
        self._observe()
        obs = list(self._obs)
        self._tick, self._pending_tick = self._pending_tick, None
        self._w = np.array(self._w, dtype=np.float64)
        self._jit_params = np.array(self._jit_params, dtype=np.float64)
        self._wire = state_template()
        self._obs = np.frombuffer(self._wire, np.float64, STATE_VALUE_COUNT, STATE_VALUES_OFFSET)
        self._obs[:] = obs
        self._wire[STATE_FLAGS_OFFSET] = 1 if self._on_ground else 0
        self._tick = self._entry(self._tick)
        self._numba = True
        self._observed = True

    def compiled_ready(self) -> bool:
        """True once the plant steps on the compiled kernel (numba backend)."""
        return self._numba

    # ------------------------------------------------------------------ state
    def reset(self, state: VehicleState) -> None:
        """Set the plant state and clock (state.time_s); the battery restarts at its initial charge."""
        self._t = float(state.time_s)
        self._on_ground = False
        rotors = [float(w) for w in state.rotor_omega_rad_s]
        if self._rigid:
            w = self._w
            w[K.W_X:K.W_X + 17] = rigid_body.from_vehicle_state(state)
            rigid_body.normalize(w, K.W_X)
            if w[K.W_X + 2] >= 0.0:
                K.put_on_ground(w, K.W_X)
                self._on_ground = True
            w[K.W_CMD:K.W_CMD + 4] = rotors
            w[K.W_T] = self._t
            w[K.W_GROUND] = 1.0 if self._on_ground else 0.0
            K.init_world(w, self.seed)    # calm air, no sensor reading yet, seeded
            p = self._jit_params
            p[K.P_WIND] = p[K.P_WIND + 1] = p[K.P_WIND + 2] = 0.0
        else:
            self._cmd = rotors
            self._xs = thesis.from_vehicle_state(state)
        self._invalidate()
        b = self._battery
        if b is not None:
            b.reset(self._rotors())
            if self._rigid:
                w[K.W_USED], w[K.W_VOLT], w[K.W_AMP] = b.used_mah, b.voltage_v, b.current_a
        if self._numba:
            self._tick(w, self._obs, self._jit_params, -1.0, 0.0, 0.0, 0.0, 0.0)
            self._wire[STATE_FLAGS_OFFSET] = 1 if self._on_ground else 0

    def _invalidate(self) -> None:
        """Forget what was derived from the previous state (built again on demand)."""
        self._state = self._accel = self._values = self._reading = None
        self._observed = self._numba

    # ------------------------------------------------------------------- step
    def step(self, omega_cmd_rad_s: Sequence[float], dt_s: float) -> VehicleState:
        """Advance dt_s seconds holding the rotor speed commands (rad/s, motors 1..4).

        The interval is split into ``substeps`` RK4 steps; the ground contact is
        applied after each. Then the battery is discharged by dt_s at the rotor
        speeds of the new state. Returns the new state.
        """
        self.advance(omega_cmd_rad_s, dt_s)
        return self.state

    def advance(self, omega_cmd_rad_s: Sequence[float], dt_s: float) -> None:
        """``step`` without building the returned state (the fast path): the same state,
        clock, battery and errors. Read ``state``, ``observation()`` etc. afterwards."""
        dt_s = float(dt_s)
        if not _isfinite(dt_s) or dt_s < 0.0:
            raise ValueError(f"dt_s must be finite and >= 0, got {dt_s}")
        if len(omega_cmd_rad_s) != 4:
            raise ValueError(f"need 4 rotor speed commands, got {len(omega_cmd_rad_s)}")
        c1, c2, c3, c4 = omega_cmd_rad_s
        if self._rigid:
            self.advance_values(float(c1), float(c2), float(c3), float(c4), dt_s)
        else:
            self._advance_thesis((c1, c2, c3, c4), dt_s)

    def _advance_thesis(self, omega_cmd: tuple, dt_s: float) -> None:
        """``advance`` of the thesis model: ``sitl.integrator.rk4_step`` on ``sitl.models.thesis``."""
        lo, hi, ideal, sanitize = self._lo, self._hi, self.ideal_actuator, K.sanitize
        cmd = [sanitize(float(c), lo, hi, ideal) for c in omega_cmd]
        self._cmd = cmd
        self._invalidate()
        battery = self._battery
        if dt_s != 0.0:
            h = dt_s / self.substeps
            deriv, params = thesis.state_derivative, self.params

            def f(_t: float, x: Sequence[float]) -> list[float]:
                return deriv(x, cmd, params)

            t0 = self._t
            for i in range(self.substeps):
                self._xs = rk4_step(f, t0 + i * h, self._xs, h)
            self._t = t0 + dt_s
        if battery is not None:  # the thesis model's rotor speed is the command
            battery.step(*cmd, dt_s)

    def advance_values(self, w1: float, w2: float, w3: float, w4: float, dt_s: float) -> None:
        """``advance((w1, w2, w3, w4), dt_s)`` for five Python floats (the lockstep server's
        call: the values come from ``struct``), without the sequence and type handling."""
        if not self._rigid:
            self.advance((w1, w2, w3, w4), dt_s)
            return
        if not (dt_s >= 0.0 and dt_s - dt_s == 0.0):  # finite and >= 0
            raise ValueError(f"dt_s must be finite and >= 0, got {dt_s}")
        if self._pending_tick is not None:
            self._use_compiled()
        if self._numba:
            status = self._tick(self._w, self._obs, self._jit_params, dt_s, w1, w2, w3, w4)
            self._wire[488] = status & 1           # STATE_FLAGS_OFFSET <- ST_ON_GROUND
        else:
            status = _plant_step(self._w, self._jit_params, dt_s, w1, w2, w3, w4)
            self._observed = False
        if dt_s != 0.0:
            self._t = self._t + dt_s
        self._on_ground = status & 1 == 1          # ST_ON_GROUND
        self._state = self._accel = self._values = self._reading = None
        if status > 1:                             # a battery error bit
            raise_battery_error(status)


def load_kernel() -> None:
    """Compile, or load from numba's cache, the kernel a numba Plant steps on
    (KERNEL_ENTRIES): what fcsim.kernels.warm_up and a first run's child compile do (the
    JIT path: not the module built ahead of time, ``vehicle.aot``)."""
    with aot.jit_only():
        Plant("rigid_body", backend="numba").advance((0.0, 0.0, 0.0, 0.0), 0.002)


def aot_exports() -> list[tuple[str, object, tuple]]:
    """The ahead-of-time module AOT_MODULE (``vehicle.aot.build``): ``plant_tick`` with the
    argument types the JIT path flies (the observation a view into the STATE frame)."""
    wire = state_template()
    obs = np.frombuffer(wire, np.float64, STATE_VALUE_COUNT, STATE_VALUES_OFFSET)
    packed = K.pack_params(rigid_body.RigidBodyParams(THESIS_AIRFRAME, PLUS), ground=True)
    return [("plant_tick", K.plant_tick, (np.zeros(K.W_SIZE), obs, packed, -1.0, 0.0, 0.0,
                                          0.0, 0.0))]


_isfinite = math.isfinite
_plant_step = K.plant_step
assert K.ST_ON_GROUND == 1 and STATE_FLAGS_OFFSET == 488   # the literals of advance_values
