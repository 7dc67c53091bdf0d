"""Mixer: ControlOutput (U1 N, body torques N·m) -> rotor speeds, with desaturation.

``allocation`` builds the effectiveness / allocation matrices from the rotor table
(``vehicle.geometry``); ``mix`` holds the ``Mixer`` used by the flight controller.
See ``docs/mixer.md``.
"""
from .allocation import allocation_matrix, effectiveness_matrix
from .mix import Mixer

__all__ = ["Mixer", "effectiveness_matrix", "allocation_matrix"]
