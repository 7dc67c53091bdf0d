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

Backend (rigid body only): ``backend="python"`` runs the plain-Python model above;
``"numba"`` runs the same sub-step loop (RK4, renormalisation, ground contact)
compiled (``sitl.models.rigid_body_jit``, needs the ``fast`` extra); ``"auto"``
(default) uses numba if it is importable, else Python. Both give the same states
bit for bit (``docs/plant.md``, "Compiled backend"). The thesis model is always Python.

Fast path (``docs/plant.md``, "Fast paths"): ``advance`` steps without building any
object; ``state``, ``accel_ned_m_s2``, ``battery_reading`` and ``observation`` (the
35 values of a plant-link STATE datagram: true state and noise-free sensor sample)
are computed or built on first access after a step and cached until the next one;
``state_datagram(frame)`` is the noise-free STATE datagram itself. With numba the
whole step (commands, sub-steps, ground, battery, observation) is one compiled call
writing the datagram's values in place.
"""
from __future__ import annotations

import math
from typing import Sequence

from vehicle.airframe import THESIS_AIRFRAME, Airframe
from vehicle.frames import euler_to_quat, quat_to_euler
from vehicle.geometry import PLUS, FrameGeometry
from vehicle.plant_link import (STATE_FLAGS_OFFSET, STATE_VALUE_COUNT, STATE_VALUES_OFFSET,
                                encode_state_values, set_frame, state_from_values,
                                state_template)
from vehicle.types import Vec3, VehicleState

from sitl.battery import DEFAULT_BATTERY, Battery, BatteryParams, BatteryReading
from sitl.sensors import observation as _observation
from sitl.integrator import rk4_step
from sitl.models import rigid_body, thesis
from sitl.uncertainty import Uncertainty

MODELS = ("rigid_body", "thesis")
BACKENDS = ("auto", "python", "numba")


def _load_jit(required: bool):
    """The compiled kernel module, or None if numba is missing and not required."""
    try:
        from sitl.models import rigid_body_jit
    except ImportError as exc:
        if required:
            raise ImportError("Plant(backend='numba') needs numba: pip install numba "
                              f"(or the 'fast' extra) [{exc}]") from exc
        return None
    return rigid_body_jit


class Plant:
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
    backend: ``"python"``, ``"numba"`` (compiled rigid-body steps; ImportError
        without numba; ValueError for the thesis model) or ``"auto"`` (numba for the
        rigid body if importable, else Python). ``self.backend`` is the one in use.
        Default "python": numba's import and cache load cost ~0.5-1 s per process
        (``docs/plant.md``, "Fast paths").
    """

    def __init__(self, model: str = "rigid_body", airframe: Airframe = THESIS_AIRFRAME,
                 geometry: FrameGeometry = PLUS, uncertainty: Uncertainty = Uncertainty(),
                 full_terms: bool = False, ideal_actuator: bool = False, substeps: int = 1,
                 initial: VehicleState | None = None,
                 battery: BatteryParams | None = DEFAULT_BATTERY, backend: str = "python") -> None:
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
        self.airframe = airframe
        self.geometry = geometry
        self.ideal_actuator = bool(ideal_actuator)
        self.substeps = substeps
        self._lo, self._hi = airframe.omega_min_rad_s, airframe.omega_max_rad_s
        self._rigid = model == "rigid_body"
        self._jit = None
        if self._rigid:
            if not uncertainty.is_zero:
                raise ValueError("uncertainty terms belong to the thesis model, not the rigid body")
            self.params = rigid_body.RigidBodyParams(airframe, geometry, motor_lag=not ideal_actuator)
            self._deriv = rigid_body.state_derivative
            self._post = rigid_body.normalize_quaternion
            jit = _load_jit(required=backend == "numba") if backend != "python" else None
            if jit is not None:
                self._jit = jit
                self._tick = jit.plant_tick
                self._jit_params = jit.pack_params(self.params, ground=True,
                                                   ideal_actuator=self.ideal_actuator,
                                                   substeps=substeps, battery=battery)
                self._w = jit.np.zeros(jit.W_SIZE)
                self._wire = state_template()
                self._obs = jit.np.frombuffer(self._wire, jit.np.float64, STATE_VALUE_COUNT,
                                              STATE_VALUES_OFFSET)
            self.backend = "numba" if jit is not None else "python"
        else:
            self.backend = "python"
            self.params = thesis.ThesisParams(airframe, geometry, uncertainty, full_terms)
            self._deriv = thesis.state_derivative
            self._post = None
        self._battery = (Battery(battery, airframe.kd_nm_s2_rad2, airframe.rotor_kd_scale)
                         if battery is not None else None)
        self.reset(initial if initial is not None else VehicleState(time_s=0.0))

    # ------------------------------------------------------------------ state
    def reset(self, state: VehicleState) -> None:
        """Set the plant state and clock (state.time_s); the battery restarts at its initial charge."""
        self._t = float(state.time_s)
        self._cmd = [float(w) for w in state.rotor_omega_rad_s]
        self._on_ground = False
        if self._rigid:
            self._x = rigid_body.from_vehicle_state(state)
            rigid_body.normalize_quaternion(self._x)
            if self._x[2] >= 0.0:
                self._put_on_ground()
        else:
            self._x = thesis.from_vehicle_state(state)
        self._invalidate()
        if self._battery is not None:
            self._battery.reset(self._rotors())
        if self._jit is not None:
            jit, w = self._jit, self._w
            w[jit.W_X:jit.W_X + 17] = self._x
            w[jit.W_CMD:jit.W_CMD + 4] = self._cmd
            w[jit.W_T] = self._t
            w[jit.W_GROUND] = 1.0 if self._on_ground else 0.0
            b = self._battery
            if b is not None:
                w[jit.W_USED], w[jit.W_VOLT], w[jit.W_AMP] = b.used_mah, b.voltage_v, b.current_a
            self._x = w[jit.W_X:jit.W_X + 17]        # the kernel's state, a view
            self._tick(w, self._obs, self._jit_params, -1.0, 0.0, 0.0, 0.0, 0.0)
            self._wire[STATE_FLAGS_OFFSET] = 1 if self._on_ground else 0

    def _invalidate(self) -> None:
        """Forget what was derived from the previous state (built again on demand)."""
        self._state = self._accel = self._values = self._reading = None

    def _rotors(self) -> tuple[float, float, float, float]:
        """The rotor speeds of ``state``, rad/s (the thesis model's are the command)."""
        x = self._x
        if self._rigid:
            return (x[13], x[14], x[15], x[16])
        return tuple(self._cmd)

    @property
    def time_s(self) -> float:
        return self._t

    @property
    def on_ground(self) -> bool:
        return self._on_ground

    @property
    def command_rad_s(self) -> tuple[float, float, float, float]:
        """The last command as applied (after clipping and NaN handling), rad/s."""
        if self._jit is not None:
            c = self._jit.W_CMD
            return tuple(self._w[c:c + 4].tolist())
        return tuple(self._cmd)

    @property
    def state(self) -> VehicleState:
        """True vehicle state now (built on first access after a step, then the same object)."""
        st = self._state
        if st is None:
            if self._jit is not None:
                st = state_from_values(self.observation(), self._on_ground)
            elif self._rigid:
                st = rigid_body.to_vehicle_state(self._x, self._t, self._on_ground)
            else:
                st = thesis.to_vehicle_state(self._x, self._cmd, self._t)
            self._state = st
        return st

    @property
    def battery(self) -> Battery | None:
        """The pack (None: no battery). With numba its charge lives in the kernel's work
        array and is copied into this object when it is read: read it, do not modify it."""
        b = self._battery
        if b is not None and self._jit is not None:
            jit, w = self._jit, self._w
            b.used_mah, b.voltage_v, b.current_a = (float(w[jit.W_USED]), float(w[jit.W_VOLT]),
                                                    float(w[jit.W_AMP]))
            b._reading = self.battery_reading
        return b

    @property
    def battery_reading(self) -> BatteryReading | None:
        """The battery monitor's reading after the last step (None: no battery)."""
        if self._battery is None:
            return None
        if self._jit is None:
            return self._battery.reading
        r = self._reading
        if r is None:
            jit, w = self._jit, self._w
            r = self._reading = BatteryReading(float(w[jit.W_VOLT]), float(w[jit.W_AMP]),
                                               float(w[jit.W_USED]))
        return r

    @property
    def accel_ned_m_s2(self) -> Vec3:
        """Acceleration of the centre of mass in NED now (for the accelerometer), m/s²."""
        a = self._accel
        if a is None:
            if self._jit is not None:
                i = self._jit.W_ACC
                a = tuple(self._w[i:i + 3].tolist())
            elif self._on_ground:
                a = (0.0, 0.0, 0.0)
            else:
                dx = self._deriv(self._x, self._cmd, self.params)
                a = (dx[3], dx[4], dx[5]) if self._rigid else (dx[1], dx[3], dx[5])
            self._accel = a
        return a

    def observation(self) -> tuple:
        """The 35 values of a plant-link STATE datagram now (``vehicle.plant_link``): the
        true state, then the noise-free sensor sample with the battery reading (NaN: no
        battery); equal bit for bit to ``sitl.sensors.observation`` of ``state``,
        ``accel_ned_m_s2`` and ``battery_reading``. Cached until the next step."""
        v = self._values
        if v is None:
            if self._jit is not None:
                v = tuple(self._obs.tolist())
            else:
                v = _observation(self.state, self.airframe, self.accel_ned_m_s2,
                                 self.battery_reading)
            self._values = v
        return v

    def state_datagram(self, frame: int) -> bytes:
        """The STATE datagram answering SERVO ``frame`` with noise-free sensors: the bytes of
        ``vehicle.plant_link.encode_state(frame, state, sense(state, ..., NO_NOISE, ...))``.
        With numba the kernel has already written the values into a reusable buffer."""
        if self._jit is not None:
            wire = self._wire
            set_frame(wire, frame)
            return bytes(wire)
        return encode_state_values(frame, self.observation(), self._on_ground)

    # ------------------------------------------------------------------- step
    def _sanitize(self, omega_cmd: Sequence[float]) -> list[float]:
        """Clip to the motor range (unless ideal); a non-finite command becomes omega_min."""
        if len(omega_cmd) != 4:
            raise ValueError(f"need 4 rotor speed commands, got {len(omega_cmd)}")
        lo, hi, ideal = self._lo, self._hi, self.ideal_actuator
        out = []
        for w in omega_cmd:
            w = float(w)
            if not _isfinite(w):
                w = lo
            elif not ideal:  # min(max(w, lo), hi), written out (same result, -0.0 included)
                w = lo if lo > w else w
                w = hi if hi < w else w
            out.append(w)
        return out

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
        if self._jit is not None:
            if len(omega_cmd_rad_s) != 4:
                raise ValueError(f"need 4 rotor speed commands, got {len(omega_cmd_rad_s)}")
            c1, c2, c3, c4 = omega_cmd_rad_s
            self.advance_values(float(c1), float(c2), float(c3), float(c4), dt_s)
            return
        cmd = self._sanitize(omega_cmd_rad_s)
        self._cmd = cmd
        self._state = self._accel = self._values = None
        battery = self._battery
        if dt_s == 0.0:
            if battery is not None:  # the thesis model's rotor speed is the command
                battery.step(*self._rotors(), 0.0)
            return
        h = dt_s / self.substeps
        deriv, params, post = self._deriv, self.params, self._post

        def f(_t: float, x: Sequence[float]) -> list[float]:
            return deriv(x, cmd, params)

        rigid = self._rigid
        lagged = rigid and params.has_lag
        t0 = self._t
        for i in range(self.substeps):
            if rigid and not lagged:
                self._x[13:17] = cmd  # no lag: the rotor speed is the command
            self._x = rk4_step(f, t0 + i * h, self._x, h, post)
            if rigid:
                self._ground_contact()
        self._t = t0 + dt_s
        if battery is not None:
            battery.step(*self._rotors(), dt_s)

    def advance_values(self, w1: float, w2: float, w3: float, w4: float, dt_s: float) -> None:
        """``advance((w1, w2, w3, w4), dt_s)`` for five Python floats (the lockstep server's
        call: the values come from ``struct``), without the sequence and type handling."""
        if self._jit is None:
            self.advance((w1, w2, w3, w4), dt_s)
            return
        if not (dt_s >= 0.0 and dt_s - dt_s == 0.0):  # finite and >= 0
            raise ValueError(f"dt_s must be finite and >= 0, got {dt_s}")
        status = self._tick(self._w, self._obs, self._jit_params, dt_s, w1, w2, w3, w4)
        if dt_s != 0.0:
            self._t = self._t + dt_s
        self._on_ground = g = status & 1 == 1
        self._wire[STATE_FLAGS_OFFSET] = 1 if g else 0
        self._state = self._accel = self._values = self._reading = None
        if status > 1:
            self._raise_battery_error(status)

    def _raise_battery_error(self, status: int) -> None:
        """The exception the Python battery update raises where the kernel flagged it."""
        if status & self._jit.ST_OVERFLOW:
            raise OverflowError(34, "Numerical result out of range")  # float ** int overflow
        raise ZeroDivisionError("float division by zero")

    # ----------------------------------------------------------------- ground
    def _ground_contact(self) -> None:
        x = self._x
        if x[2] < 0.0:
            self._on_ground = False
            return
        lift = rigid_body.vertical_thrust_n(x, self.params)
        if x[5] > 0.0 or lift <= self.airframe.weight_n:
            self._put_on_ground()
        else:  # at the ground plane, climbing with thrust > weight: lifting off
            x[2] = 0.0
            self._on_ground = False

    def _put_on_ground(self) -> None:
        x = self._x
        yaw = quat_to_euler(x[6], x[7], x[8], x[9])[2]
        x[2] = 0.0
        x[3] = x[4] = x[5] = 0.0
        x[6:10] = euler_to_quat(0.0, 0.0, yaw)
        x[10] = x[11] = x[12] = 0.0
        self._on_ground = True


_isfinite = math.isfinite
