"""The plant: quadrotor dynamics, integrator, ground contact and sensors.

Imports only ``vehicle`` (and the standard library); knows nothing of ``mixer`` or ``fc``.
"""
from sitl.plant import Plant
from sitl.sensors import SensorNoise, sense
from sitl.uncertainty import Uncertainty

__all__ = ["Plant", "SensorNoise", "Uncertainty", "sense"]
