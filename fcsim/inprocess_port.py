"""A PlantPort over an in-process ``sitl.Plant``: the same lockstep contract, no sockets (for tests).

Each exchange steps the plant with ``Plant.advance`` and builds the (state, sample)
pair from the plant's observation (``Plant.observation``: the 35 values of a STATE
datagram), the sample through ``sitl.sensors.add_noise`` when there is noise: the
same objects, bit for bit, as ``plant.state`` and ``sitl.sensors.sense``. Without
noise the pair is cached until the plant's observation changes (a retransmission or
``hello`` returns the same objects); with noise every call draws afresh, as ``sense``
did.
"""
from __future__ import annotations

import random

from sitl import Plant, SensorNoise
from sitl.sensors import NO_NOISE, add_noise
from vehicle.plant_link import exact_sample_from_values, sample_from_values
from vehicle.types import SensorSample, Vec4, VehicleState


class InProcessPlantPort:
    """Implements fc.plant_port.PlantPort: each exchange steps the plant exactly once."""

    def __init__(self, plant: Plant, noise: SensorNoise = SensorNoise(), seed: int = 0) -> None:
        self.plant = plant
        self.noise = noise
        self.rng = random.Random(seed)
        self.frame = 0
        self.retransmissions = 0
        self._pair: tuple[VehicleState, SensorSample] | None = None
        self._pair_of: tuple | None = None  # the observation self._pair was built from

    @property
    def noise(self) -> SensorNoise:
        return self._noise

    @noise.setter
    def noise(self, value: SensorNoise) -> None:
        self._noise = value
        self._noisy = value != NO_NOISE

    def _sample(self) -> tuple[VehicleState, SensorSample]:
        p = self.plant
        v = p.observation()  # a new tuple after every step or reset of the plant
        if self._noisy:
            return p.state, sample_from_values(add_noise(v, self.noise, self.rng), p.on_ground)
        if v is not self._pair_of:
            st = p.state
            self._pair = (st, exact_sample_from_values(v, st))
            self._pair_of = v
        return self._pair

    def hello(self) -> tuple[int, VehicleState, SensorSample]:
        return (self.frame, *self._sample())

    def exchange(self, frame: int, dt_s: float, omega: Vec4) -> tuple[VehicleState, SensorSample]:
        if frame != self.frame:  # a retransmission (same frame) does not step again
            self.plant.advance(omega, dt_s)
            self.frame = frame
        return self._sample()

    def set_world(self, values) -> None:
        """The world's SIM_* parameters, straight into the plant (``Plant.set_world``)."""
        self.plant.set_world(values)

    def bye(self) -> None:
        pass

    def close(self) -> None:
        pass
