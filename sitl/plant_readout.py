"""What a ``sitl.Plant`` reads back after a step (``Plant`` inherits this).

The true state, the rotor speeds and command, the battery and its monitor's reading,
the acceleration, the 35 values of a plant-link STATE observation and the STATE
datagram itself. Each is built on first access after a step and cached until the next
one (``Plant.advance_values`` and ``Plant._invalidate`` clear the caches); with numba the
step's compiled call has already written the observation into the datagram's buffer.
"""
from __future__ import annotations

from vehicle.plant_link import encode_state_values, set_frame, state_from_values
from vehicle.types import Vec3, VehicleState

from sitl import plant_kernel as K
from sitl.battery import Battery, BatteryReading
from sitl.models import rigid_body, thesis
from sitl.sensors import observation as _observation


class PlantReadout:
    """The readers of ``sitl.Plant`` (its ``_w``, ``_obs``, ``_wire``, ``_numba``,
    ``_rigid``, ``_observed``, the caches ``_state``, ``_accel``, ``_values``,
    ``_reading``, and the thesis model's ``_xs`` and ``_cmd``)."""

    def _floats(self, i: int, n: int) -> tuple:
        """The n values of the work array from index i, as a tuple of floats."""
        v = self._w[i:i + n]
        return tuple(v.tolist() if self._numba else v)

    @property
    def _x(self):
        """The model state (rigid body: a view of the work array with numba, a copy in Python)."""
        return self._w[K.W_X:K.W_X + 17] if self._rigid else self._xs

    def _rotors(self) -> tuple[float, float, float, float]:
        """The rotor speeds of ``state``, rad/s (the thesis model's are the command)."""
        if self._rigid:
            return self._floats(K.W_X + 13, 4)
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
        if self._rigid:
            return self._floats(K.W_CMD, 4)
        return tuple(self._cmd)

    @property
    def state(self) -> VehicleState:
        """True vehicle state now (built on first access after a step, then the same object)."""
        st = self._state
        if st is None:
            if self._observed:   # numba, or the observation was asked for already
                st = state_from_values(self.observation(), self._on_ground)
            elif self._rigid:    # Python, not observed yet: the same values, cheaper
                st = rigid_body.to_vehicle_state(self._w[K.W_X:K.W_X + 17], self._t,
                                                 self._on_ground)
            else:
                st = thesis.to_vehicle_state(self._xs, self._cmd, self._t)
            self._state = st
        return st

    @property
    def battery(self) -> Battery | None:
        """The pack (None: no battery). For the rigid body its charge lives in the kernels'
        work array and is copied into this object when it is read: read it, do not modify it."""
        b = self._battery
        if b is not None and self._rigid:
            w = self._w
            b.used_mah, b.voltage_v, b.current_a = (float(w[K.W_USED]), float(w[K.W_VOLT]),
                                                    float(w[K.W_AMP]))
            b._reading = self.battery_reading
        return b

    @property
    def battery_reading(self) -> BatteryReading | None:
        """The battery monitor's reading after the last step (None: no battery)."""
        if self._battery is None:
            return None
        if not self._rigid:
            return self._battery.reading
        r = self._reading
        if r is None:
            w = self._w
            r = self._reading = BatteryReading(float(w[K.W_VOLT]), float(w[K.W_AMP]),
                                               float(w[K.W_USED]))
        return r

    @property
    def accel_ned_m_s2(self) -> Vec3:
        """Acceleration of the centre of mass in NED now (for the accelerometer), m/s²."""
        a = self._accel
        if a is None:
            if self._rigid:
                self._observe()
                a = self._floats(K.W_ACC, 3)
            else:
                dx = thesis.state_derivative(self._xs, self._cmd, self.params)
                a = (dx[1], dx[3], dx[5])
            self._accel = a
        return a

    def _observe(self) -> None:
        """Python backend: bring ``_obs`` (and the acceleration) up to date."""
        if not self._observed:
            K.observe(self._w, self._obs, self._jit_params)
            self._observed = True

    def observation(self) -> tuple:
        """The 35 values of a plant-link STATE datagram now (``vehicle.plant_link``): the
        true state, then the noise-free sensor sample with the battery reading (NaN: no
        battery); equal bit for bit to ``sitl.sensors.observation`` of ``state``,
        ``accel_ned_m_s2`` and ``battery_reading``. Cached until the next step."""
        v = self._values
        if v is None:
            if self._numba:
                v = tuple(self._obs.tolist())
            elif self._rigid:
                self._observe()
                v = tuple(self._obs)
            else:
                v = _observation(self.state, self.airframe, self.accel_ned_m_s2,
                                 self.battery_reading)
            self._values = v
        return v

    def state_datagram(self, frame: int) -> bytes:
        """The STATE datagram answering SERVO ``frame`` with noise-free sensors: the bytes of
        ``vehicle.plant_link.encode_state(frame, state, sense(state, ..., NO_NOISE, ...))``.
        With numba the kernel has already written the values into a reusable buffer."""
        if self._numba:
            wire = self._wire
            set_frame(wire, frame)
            return bytes(wire)
        return encode_state_values(frame, self.observation(), self._on_ground)

