"""Built-in flight scenarios for the in-process loop (the ``fc-sim`` default flight)."""
from __future__ import annotations

from dataclasses import dataclass

from vehicle.types import PositionSetpoint


@dataclass(frozen=True)
class Leg:
    start_s: float
    setpoint: PositionSetpoint
    label: str


def takeoff_step_hover(alt_m: float = 2.0, step_north_m: float = 5.0, yaw_rad: float = 0.5
                       ) -> tuple[Leg, ...]:
    """Take off from the ground to alt_m, step north by step_north_m, turn, hover."""
    return (
        Leg(0.0, PositionSetpoint((0.0, 0.0, -alt_m), yaw_rad=0.0), f"take off to {alt_m:g} m"),
        Leg(6.0, PositionSetpoint((step_north_m, 0.0, -alt_m), yaw_rad=0.0),
            f"step {step_north_m:g} m north"),
        Leg(14.0, PositionSetpoint((step_north_m, 0.0, -alt_m), yaw_rad=yaw_rad),
            f"turn to yaw {yaw_rad:g} rad and hover"),
    )


def setpoint_at(legs: tuple[Leg, ...], t_s: float) -> PositionSetpoint:
    current = legs[0].setpoint
    for leg in legs:
        if t_s >= leg.start_s:
            current = leg.setpoint
    return current
