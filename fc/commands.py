"""What a ground station can ask of the flight controller, as plain types.

The MAVLink bridge translates messages into these (all unit conversions happen
there); ``fc.flight.commander.Commander.handle`` answers each with a ``CommandResult``.
Frames: local NED relative to the EKF origin (the plant's origin), SI units.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass

from vehicle.types import Vec3


class FlightMode(enum.IntEnum):
    """ArduCopter's custom_mode numbers (so tools' mode maps work unchanged)."""

    STABILIZE = 0
    ALT_HOLD = 2
    AUTO = 3
    GUIDED = 4
    LOITER = 5
    RTL = 6
    LAND = 9
    BRAKE = 17


class Result(enum.IntEnum):
    """Same numbers as MAV_RESULT."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4
    IN_PROGRESS = 5


@dataclass(frozen=True, slots=True)
class CommandResult:
    """A command's answer. ``reason`` is logged by fc-sim; it goes to the ground station as a
    STATUSTEXT only when ``say`` is set: input this vehicle refuses although ArduCopter would
    take it (a non-finite or out-of-range value). Refusals ArduCopter makes silently (take-off
    when flying, a setpoint outside GUIDED) stay silent on MAVLink too."""

    result: Result
    reason: str = ""
    say: bool = False

    @property
    def ok(self) -> bool:
        return self.result == Result.ACCEPTED


ACCEPTED = CommandResult(Result.ACCEPTED)


@dataclass(frozen=True, slots=True)
class Arm:
    force: bool = False          # skip pre-arm checks (MAVLink magic 21196)


@dataclass(frozen=True, slots=True)
class Disarm:
    force: bool = False          # disarm even in flight (MAVLink magic 21196)


@dataclass(frozen=True, slots=True)
class SetMode:
    mode: int                    # ArduCopter custom_mode number


@dataclass(frozen=True, slots=True)
class Takeoff:
    alt_m: float                 # altitude above home to climb to, m (up positive)


@dataclass(frozen=True, slots=True)
class Land:
    pass


@dataclass(frozen=True, slots=True)
class ReturnToLaunch:
    pass


@dataclass(frozen=True, slots=True)
class GuidedTarget:
    """SET_POSITION_TARGET_* after the type mask: None = field ignored."""

    pos_ned_m: Vec3 | None = None
    vel_ned_m_s: Vec3 | None = None
    acc_ned_m_s2: Vec3 | None = None
    yaw_rad: float | None = None
    yaw_rate_rad_s: float | None = None


@dataclass(frozen=True, slots=True)
class AttitudeTarget:
    """SET_ATTITUDE_TARGET in GUIDED: Euler angles (rad) and thrust as a fraction 0..1 (0.5 = hover).

    yaw_rate_rad_s is used when yaw_rad is None.
    """

    roll_rad: float
    pitch_rad: float
    yaw_rad: float | None
    yaw_rate_rad_s: float = 0.0
    thrust_frac: float = 0.5


@dataclass(frozen=True, slots=True)
class ManualControl:
    """MANUAL_CONTROL normalised: x pitch-forward, y roll-right, r yaw-right in [-1, 1]; z throttle in [0, 1]."""

    x: float
    y: float
    z: float
    r: float


@dataclass(frozen=True, slots=True)
class ChangeSpeed:
    speed_m_s: float             # horizontal speed for GUIDED/AUTO/RTL legs
    kind: int = 1                # MAVLink SPEED_TYPE: 0 airspeed, 1 ground speed, 2 climb, 3 descent


@dataclass(frozen=True, slots=True)
class SetHome:
    home_ned_m: Vec3             # new home (RTL target) in local NED, m


@dataclass(frozen=True, slots=True)
class ConditionYaw:
    angle_rad: float             # target heading (absolute) or offset (relative)
    rate_rad_s: float = 0.0      # 0: default rate
    direction: int = 0           # -1 ccw, 1 cw, 0 shortest
    relative: bool = False


@dataclass(frozen=True, slots=True)
class LoadMission:
    """A complete, validated mission replaces the stored one (fc.flight.mission_items.Mission)."""

    mission: object  # fc.flight.mission_items.Mission (kept untyped here to avoid an import cycle)


@dataclass(frozen=True, slots=True)
class ClearMission:
    pass


@dataclass(frozen=True, slots=True)
class SetCurrentItem:
    seq: int                     # MAVLink seq to continue from (1..N)


@dataclass(frozen=True, slots=True)
class StartMission:
    """MAV_CMD_MISSION_START: switch to AUTO (first_seq/last_seq 0 = whole mission)."""

    first_seq: int = 0
    last_seq: int = 0


Command = (Arm | Disarm | SetMode | Takeoff | Land | ReturnToLaunch | GuidedTarget
           | AttitudeTarget | ManualControl | ChangeSpeed | SetHome | ConditionYaw
           | LoadMission | ClearMission | SetCurrentItem | StartMission)


@dataclass(frozen=True, slots=True)
class ResetBattery:
    """MAV_CMD_BATTERY_RESET: end a latched battery failsafe (ArduCopter keeps it until then)."""
