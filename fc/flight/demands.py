"""What the commander asks of the control laws each tick, and what it is told back.

The types between ``fc.flight.commander`` (and the mission executor ``fc.flight.mission``, which builds
demands too) and ``fc.runtime.flight_controller`` (which flies them): no logic here.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

from fc.status import fast_frozen_init
from vehicle.types import PositionSetpoint


@dataclass(frozen=True, slots=True)
class MotorsOff:
    """Disarmed: rotors stopped."""


@dataclass(frozen=True, slots=True)
class MotorsIdle:
    """Armed on the ground, waiting: rotors at MOT_SPIN_ARM, laws reset."""


@dataclass(frozen=True, slots=True)
class FlyPosition:
    """Fly the position loop; speed_m_s limits horizontal speed, descent_m_s (if set) the descent."""

    setpoint: PositionSetpoint
    speed_m_s: float
    descent_m_s: float | None = None


@dataclass(frozen=True, slots=True)
class FlyAttitude:
    """Lean angles and heading (rad); altitude held at alt_m (up, m) or thrust_frac given
    (STABILIZE: the throttle as a fraction of the mixer's maximum thrust, ``fc.safety.hover``)."""

    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    alt_m: float | None
    thrust_frac: float | None = None


Demand = MotorsOff | MotorsIdle | FlyPosition | FlyAttitude


class ControlFeedback(NamedTuple):
    """What the laws and the mixer did on the previous tick (FlightController -> Commander):
    all the land detector and the hover learner know of the vehicle's thrust."""

    thrust_frac: float = 0.0       # thrust commanded, fraction of the mixer's maximum thrust
    at_lower_limit: bool = False   # the mixer's lower thrust limit was hit (MixerLimits.thrust_low)
    climb_ref_m_s: float = 0.0     # rate of the altitude reference (command filter), up, m/s
    roll_ref_rad: float = 0.0      # the attitude references the laws were given
    pitch_ref_rad: float = 0.0


NO_FEEDBACK = ControlFeedback()
fast_frozen_init(FlyPosition)   # one or two per tick
fast_frozen_init(FlyAttitude)
