"""The land detector: has the flying vehicle come to rest on something? (ArduCopter's design)

ArduCopter (``ArduCopter/land_detector.cpp``, ``Copter::update_land_detector``) declares
a landing when, continuously for LAND_DETECTOR_TRIGGER_S:

1. the motors are at the mixer's lower limit (``MixerLimits.thrust_low``: the thrust
   the controller asks for is below what the rotors can give), and
2. the throttle mix is at its minimum: a descent is demanded (or, with a manual
   throttle, the stick is at zero), and
3. no large lean is asked for (target tilt ≤ 15°) and the attitude error is small
   (≤ 30°), and
4. the vehicle is not accelerating: the earth-frame acceleration, low-passed at 1 Hz,
   is at most 1 m/s², and
5. the vertical speed is below 1 m/s,

and, beyond ArduCopter, 6. the body rotates slower than LAND_ROTATION_MAX_RAD_S (PX4's
``LNDMC_ROT_MAX``, 20°/s): the issue asks for "no rotation", and a vehicle tumbling on
the ground is not landed yet.

Nothing here knows the vehicle's mass, thrust constant or inertia. A flying vehicle,
whatever it weighs, needs about its hover thrust: it is at the lower limit only while
something else holds it up (the ground) or while it falls, and a falling vehicle is
not "not accelerating". Thrust is compared with nothing but the mixer's own limit.

The filtered acceleration is computed from the velocity: a first-order low-pass of
the acceleration equals (v - v_f)/τ, with v_f the same low-pass of the velocity
(s/(τs+1)·v), so the detector needs no accelerometer and no rotation.
"""
from __future__ import annotations

import math

LAND_DETECTOR_TRIGGER_S = 1.0          # LAND_DETECTOR_TRIGGER_SEC
LAND_DETECTOR_MAYBE_S = 0.2            # LAND_DETECTOR_MAYBE_TRIGGER_SEC
LAND_ACCEL_TAU_S = 1.0 / (2.0 * math.pi * 1.0)   # LAND_DETECTOR_ACCEL_LPF_CUTOFF 1 Hz
LAND_DETECTOR_ACCEL_MAX = 1.0          # m/s², LAND_DETECTOR_ACCEL_MAX
LAND_DETECTOR_VEL_Z_MAX = 1.0          # m/s, LAND_DETECTOR_VEL_Z_MAX
LAND_CHECK_LARGE_ANGLE_RAD = math.radians(15.0)  # LAND_CHECK_LARGE_ANGLE_CD
LAND_CHECK_ANGLE_ERROR_RAD = math.radians(30.0)  # LAND_CHECK_ANGLE_ERROR_DEG
LAND_ROTATION_MAX_RAD_S = math.radians(20.0)     # PX4 LNDMC_ROT_MAX


def landed_criteria(at_lower_limit: bool, descent_demanded: bool, target_tilt_rad: float,
                    tilt_error_rad: float, accel_lpf_m_s2: float, vd_m_s: float,
                    rate_rad_s: float) -> bool:
    """Criteria 1-6 of the module docstring, for one tick."""
    return (at_lower_limit and descent_demanded
            and target_tilt_rad <= LAND_CHECK_LARGE_ANGLE_RAD
            and tilt_error_rad <= LAND_CHECK_ANGLE_ERROR_RAD
            and accel_lpf_m_s2 <= LAND_DETECTOR_ACCEL_MAX
            and abs(vd_m_s) < LAND_DETECTOR_VEL_Z_MAX
            and rate_rad_s <= LAND_ROTATION_MAX_RAD_S)


class LandDetector:
    """The detector's memory: the 1 Hz low-passed velocity and how long the criteria held.

    Every tick while armed and not on the ground: ``track`` (the velocity filter), then,
    only when the motors are at their lower limit, ``check`` (the other criteria: in
    flight they are never evaluated), else ``clear``. ``reset`` when the vehicle is on
    the ground (or disarmed) again.
    """

    __slots__ = ("vf_n", "vf_e", "vf_d", "held_s", "_fresh")

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.vf_n = self.vf_e = self.vf_d = 0.0
        self._fresh = True          # no velocity seen yet: the filter starts on the first
        self.held_s = 0.0

    @property
    def vel_f(self) -> tuple[float, float, float]:
        return self.vf_n, self.vf_e, self.vf_d

    @property
    def maybe(self) -> bool:
        """ArduCopter's land_complete_maybe: the criteria held for LAND_DETECTOR_MAYBE_S."""
        return self.held_s >= LAND_DETECTOR_MAYBE_S

    def track(self, dt_s: float, vel_ned_m_s) -> None:
        """Advance the velocity low-pass one tick of dt_s."""
        vn, ve, vd = vel_ned_m_s
        if self._fresh:             # first tick in the air: no acceleration known yet
            self.vf_n, self.vf_e, self.vf_d = vn, ve, vd
            self._fresh = False
            return
        k = dt_s / (LAND_ACCEL_TAU_S + dt_s)
        self.vf_n += k * (vn - self.vf_n)
        self.vf_e += k * (ve - self.vf_e)
        self.vf_d += k * (vd - self.vf_d)

    def clear(self) -> None:
        """A tick where the criteria do not hold (the cheap test failed)."""
        self.held_s = 0.0

    def check(self, dt_s: float, vel_ned_m_s, gyro_b_rad_s, descent_demanded: bool,
              target_tilt_rad: float, tilt_error_rad: float) -> bool:
        """A tick with the motors at their lower limit (after ``track``): True once every
        criterion held for LAND_DETECTOR_TRIGGER_S."""
        vn, ve, vd = vel_ned_m_s
        accel = math.sqrt((vn - self.vf_n) ** 2 + (ve - self.vf_e) ** 2
                          + (vd - self.vf_d) ** 2) / LAND_ACCEL_TAU_S
        p, q, r = gyro_b_rad_s
        if landed_criteria(True, descent_demanded, target_tilt_rad, tilt_error_rad, accel, vd,
                           math.sqrt(p * p + q * q + r * r)):
            self.held_s += dt_s
        else:
            self.held_s = 0.0
        return self.held_s >= LAND_DETECTOR_TRIGGER_S - 1e-9

    def update(self, dt_s: float, vel_ned_m_s, gyro_b_rad_s, at_lower_limit: bool,
               descent_demanded: bool, target_tilt_rad: float, tilt_error_rad: float) -> bool:
        """``track``, then ``check`` or ``clear``: one whole tick (for tests and callers
        that have every input at hand)."""
        self.track(dt_s, vel_ned_m_s)
        if not at_lower_limit:
            self.clear()
            return False
        return self.check(dt_s, vel_ned_m_s, gyro_b_rad_s, descent_demanded, target_tilt_rad,
                          tilt_error_rad)
