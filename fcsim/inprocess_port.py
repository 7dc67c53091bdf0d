"""A PlantPort over an in-process ``sitl.Plant``: the same lockstep contract, no sockets (for tests)."""
from __future__ import annotations

import random

from sitl import Plant, SensorNoise, sense
from vehicle.types import SensorSample, Vec4, VehicleState


class InProcessPlantPort:
    """Implements fc.plant_port.PlantPort: each exchange steps the plant exactly once."""

    def __init__(self, plant: Plant, noise: SensorNoise = SensorNoise(), seed: int = 0) -> None:
        self.plant = plant
        self.noise = noise
        self.rng = random.Random(seed)
        self.frame = 0
        self.retransmissions = 0

    def _sample(self) -> tuple[VehicleState, SensorSample]:
        st = self.plant.state
        p = self.plant
        return st, sense(st, p.airframe, self.noise, self.rng, p.accel_ned_m_s2, p.battery_reading)

    def hello(self) -> tuple[int, VehicleState, SensorSample]:
        return (self.frame, *self._sample())

    def exchange(self, frame: int, dt_s: float, omega: Vec4) -> tuple[VehicleState, SensorSample]:
        if frame != self.frame:  # a retransmission (same frame) does not step again
            self.plant.step(omega, dt_s)
            self.frame = frame
        return self._sample()

    def bye(self) -> None:
        pass

    def close(self) -> None:
        pass
