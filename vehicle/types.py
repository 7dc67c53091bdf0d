"""The frozen dataclasses that cross the seams between packages.

Frame convention (the only one used inside the project)
-------------------------------------------------------
* World frame: local **NED** (x north, y east, z down), origin at home.
* Body frame: **FRD** (x forward, y right, z down), origin at the centre of mass.
* Attitude: ZYX Euler angles ``(roll, pitch, yaw)`` in rad, ``R_nb = Rz(yaw)
  Ry(pitch) Rx(roll)`` maps body vectors to NED (thesis eq. 3-6, which is the same
  matrix). Positive roll = right side down, positive pitch = nose up, positive yaw =
  clockwise seen from above (towards east from north).
* Altitude, where a law needs it (thesis x5), is ``alt_m = -z_ned_m`` (up positive).
  That sign change happens in ``fc.laws.altitude`` and nowhere else.
* Control output: ``U1`` total thrust in N along -z_b, ``U2..U4`` torques in N·m
  about the body x, y, z axes. (The thesis's U2..U4 are force differences; the
  conversion to torques lives in the mixer's allocation matrix.)

All quantities are SI; a suffix gives the unit where it is not obvious.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

Vec3 = tuple[float, float, float]
Vec4 = tuple[float, float, float, float]

ZERO3: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class VehicleState:
    """True (plant) or estimated (FC) vehicle state.

    pos_ned_m: position of the centre of mass in NED, m.
    vel_ned_m_s: velocity in NED, m/s.
    euler_rad: (roll, pitch, yaw), rad, ZYX.
    rates_b_rad_s: body angular rates (p, q, r) in FRD, rad/s.
    rotor_omega_rad_s: actual rotor speeds (after motor lag), rad/s.
    on_ground: True while resting on the ground (contact model).
    """

    time_s: float
    pos_ned_m: Vec3 = ZERO3
    vel_ned_m_s: Vec3 = ZERO3
    euler_rad: Vec3 = ZERO3
    rates_b_rad_s: Vec3 = ZERO3
    rotor_omega_rad_s: Vec4 = (0.0, 0.0, 0.0, 0.0)
    on_ground: bool = False


@dataclass(frozen=True, slots=True)
class SensorSample:
    """What the FC sees of the plant in one tick.

    pos, vel, euler, gyro, accel: the ideal sample (the true state, or with the plant's
    optional white noise): what an ideal AHRS would report (ArduPilot's AHRS_EKF_TYPE
    10, "SITL"). accel_b_m_s2 is specific force in FRD (reads (0, 0, -g) at rest, level).
    sensors: the raw readings the onboard estimator works from (``fc.estimation``).
    """

    time_s: float
    pos_ned_m: Vec3
    vel_ned_m_s: Vec3
    euler_rad: Vec3
    gyro_b_rad_s: Vec3
    accel_b_m_s2: Vec3 = ZERO3
    rotor_omega_rad_s: Vec4 = (0.0, 0.0, 0.0, 0.0)
    on_ground: bool = False
    battery_v: float = math.nan        # battery voltage, V (NaN: no battery monitor)
    battery_a: float = math.nan        # current drawn, A
    battery_used_mah: float = math.nan  # charge used since start, mAh
    # the raw sensors (vehicle.sensor_layout, S_* order: IMU, baro, GPS, compass, each
    # with its reading's time) for the onboard estimator; () when the plant has none
    sensors: tuple = ()


@dataclass(frozen=True, slots=True)
class Reference:
    """A scalar reference and its first two time derivatives (units of value/s, /s^2)."""

    value: float
    rate: float = 0.0
    accel: float = 0.0


@dataclass(frozen=True, slots=True)
class AttitudeAltitudeTarget:
    """Input of the four backstepping laws: altitude (up, m) and Euler-angle references (rad)."""

    alt: Reference
    roll: Reference
    pitch: Reference
    yaw: Reference


@dataclass(frozen=True, slots=True)
class PositionSetpoint:
    """Input of the outer position loop.

    pos_ned_m: target position in NED, m (None: hold velocity only).
    vel_ned_m_s: velocity feed-forward (or target, if pos is None), m/s.
    acc_ned_m_s2: acceleration feed-forward, m/s^2.
    yaw_rad: heading target, rad (None: keep current yaw).
    """

    pos_ned_m: Vec3 | None
    vel_ned_m_s: Vec3 = ZERO3
    acc_ned_m_s2: Vec3 = ZERO3
    yaw_rad: float | None = None


@dataclass(frozen=True, slots=True)
class ControlOutput:
    """U1..U4 of the thesis as physical quantities.

    thrust_n: U1, total rotor thrust along -z_b, N.
    torque_b_nm: (U2, U3, U4) body torques about x, y, z (FRD), N·m.
    time_s: sample time of the state this output was computed from.
    """

    time_s: float
    thrust_n: float
    torque_b_nm: Vec3


@dataclass(frozen=True, slots=True)
class MixerLimits:
    """Which limits the mixer hit while realising a ControlOutput.

    The controller freezes the adaptation (and any integrator) of an axis whose
    command was not realised.
    """

    thrust_high: bool = False
    thrust_low: bool = False
    roll_pitch: bool = False
    yaw: bool = False

    @property
    def any(self) -> bool:
        return self.thrust_high or self.thrust_low or self.roll_pitch or self.yaw


NO_LIMITS = MixerLimits()


@dataclass(frozen=True, slots=True)
class MotorCommand:
    """Rotor speed commands, rad/s, in motor order 1..4, and the limits hit.

    achieved: the ControlOutput the commanded speeds actually produce.
    """

    time_s: float
    omega_rad_s: Vec4
    limits: MixerLimits = field(default_factory=MixerLimits)
    achieved: ControlOutput | None = None
