"""What one parameter is (name, default, range, unit, ArduPilot's type): the flight
controller's table (``fc.params``) and the simulated world's SIM_* parameters
(``vehicle.world``) are both made of these."""
from __future__ import annotations

from dataclasses import dataclass

I8, I16, I32 = 8, 16, 32


@dataclass(frozen=True, slots=True)
class ParamSpec:
    """One parameter. ``int_bits`` 8/16/32: an integer parameter of ArduCopter's type
    (AP_Int8/16/32, MAV_PARAM_TYPE_INT8/16/32 on the wire); 0: a float (REAL32)."""

    name: str
    default: float
    minimum: float
    maximum: float
    unit: str
    description: str
    int_bits: int = 0
    read_only: bool = False     # set by the vehicle only (MIS_TOTAL)

    @property
    def integer(self) -> bool:
        return self.int_bits != 0
