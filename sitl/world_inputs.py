"""The world's SIM_* parameters as a ``sitl.Plant`` takes them (``Plant`` inherits this).

``set_world`` writes the wind's block of the packed parameters (``sitl.wind`` reads it in
the kernel) and rebuilds the model block when SIM_ENGINE_FAIL/SIM_ENGINE_MUL change the
rotors' thrust; ``wind_ned_m_s`` reads back the air the last step flew in.
"""
from __future__ import annotations

import math
from dataclasses import replace

from vehicle.types import Vec3
from vehicle.world import N_WORLD, PUSHES, WP_ENGINE_FAIL, WP_ENGINE_MUL, engine_scale

from sitl import plant_kernel as K
from sitl.models import rigid_body
from sitl.wind import WS_AIR


class WorldInputs:
    """``set_world`` and ``wind_ned_m_s`` of ``sitl.Plant`` (its ``_rigid``, ``airframe``,
    ``geometry``, ``params``, ``_jit_params`` and ``_floats``)."""

    def set_world(self, values) -> None:
        """Set the world's SIM_* parameters (``vehicle.world.WORLD_PARAMS`` order, finite,
        SIM_ENGINE_MUL in [0, 1]; ValueError otherwise, nothing changed): they act from the
        next step. The wind (``sitl.wind``); SIM_ENGINE_FAIL/SIM_ENGINE_MUL scale the
        thrust (Kp) of the masked motors on top of the airframe's rotor_kp_scale, as
        ArduPilot's parameter description says (its SITL scales the motor's PWM above
        idle, which its motor model turns into about that thrust). The thesis model has
        no air and keeps its motors: it flies as before."""
        values = [float(v) for v in values]
        if len(values) != N_WORLD or not all(math.isfinite(v) for v in values) \
                or not 0.0 <= values[WP_ENGINE_MUL] <= 1.0 or values[WP_ENGINE_FAIL] < 0:
            raise ValueError(f"need {N_WORLD} finite world parameters, got {values!r}")
        old = self.world
        self.world = tuple(values)
        if self._rigid:
            p = self._jit_params
            p[K.P_WORLD:K.P_WORLD + N_WORLD] = values
            for k, (name, x) in enumerate(PUSHES):   # a new SIM_*_TIME > 0 starts a push
                t = x + 3
                if values[t] != old[t]:
                    self._w[K.W_PUSH + k] = K.PUSH_ARMED if values[t] > 0.0 else K.PUSH_IDLE
            scale = engine_scale(values, self.airframe.rotor_kp_scale)
            if scale != tuple(p[K.P_AKP:K.P_AKP + 4]):   # a motor failed or recovered
                model = rigid_body.RigidBodyParams(replace(self.airframe, rotor_kp_scale=scale),
                                                   self.geometry, self.params.motor_lag)
                wind = list(p[K.P_WIND:K.P_WIND + 3])     # the air of this step stays
                p[:K.N_MODEL] = model.packed
                p[K.P_WIND:K.P_WIND + 3] = wind

    @property
    def wind_ned_m_s(self) -> Vec3:
        """The air's velocity the vehicle flew in over the last step (NED, m/s): the
        steady wind with its profile and the turbulence (zero for the thesis model)."""
        if not self._rigid:
            return (0.0, 0.0, 0.0)
        return self._floats(K.W_WIND + WS_AIR, 3)
