"""The plant: quadrotor dynamics, integrator, ground contact and sensors.

Imports only ``vehicle`` (and the standard library); knows nothing of ``mixer`` or ``fc``.
``Plant``, ``SensorNoise``, ``sense`` and ``Uncertainty`` are loaded at their first use
(PEP 562), so ``sitl.process`` (starting the plant process) costs fc-sim no numpy.
"""
from __future__ import annotations

import importlib

_EXPORTS = {"Plant": "sitl.plant", "SensorNoise": "sitl.sensors", "sense": "sitl.sensors",
            "Uncertainty": "sitl.uncertainty"}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'sitl' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value
