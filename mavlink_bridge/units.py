"""Every MAVLink unit conversion of the project (SI inside, MAVLink units on the wire).

Integers are rounded to nearest and clamped to the field's range, so an extreme
value saturates instead of raising ``struct.error`` while packing.

Geodetic: ``home_lla`` = (lat deg, lon deg, alt m AMSL) is the origin of the local
NED frame. pymap3d's ``ned2geodetic``/``geodetic2ned`` work with ellipsoidal
heights; we pass the AMSL altitude as the height, i.e. we take the geoid
undulation as constant over the flight area (an error far below a metre over tens
of km), which keeps the round trip exact.

``ned_to_lla``/``lla_to_ned`` (``vehicle.geodesy``, shared with the flight log) and
``clamp_int``/``omega_to_pwm`` (``vehicle.units``) are re-exported here.
"""
from __future__ import annotations

import math

# shared with the flight log (dataflash/): written once, in vehicle/
from vehicle.geodesy import LatLonAlt, lla_to_ned, ned_to_lla  # noqa: F401 (re-exported)
from vehicle.units import clamp_int, omega_to_pwm  # noqa: F401 (re-exported)

INT16_MAX = 32767
UINT16_MAX = 65535
INT32_MAX = 2**31 - 1
UINT32_MAX = 2**32 - 1


def deg_to_e7(deg: float) -> int:
    """Degrees -> degE7 (int32)."""
    return clamp_int(deg * 1e7, -INT32_MAX - 1, INT32_MAX)


def e7_to_deg(value: int) -> float:
    """degE7 -> degrees."""
    return value * 1e-7


def m_to_mm(m: float) -> int:
    """Metres -> millimetres (int32)."""
    return clamp_int(m * 1000.0, -INT32_MAX - 1, INT32_MAX)


def m_s_to_cm_s(v: float) -> int:
    """m/s -> cm/s (int16, as in GLOBAL_POSITION_INT)."""
    return clamp_int(v * 100.0, -INT16_MAX - 1, INT16_MAX)


def m_s_to_cm_s_u16(v: float) -> int:
    """m/s -> cm/s (uint16, as GPS_RAW_INT.vel)."""
    return clamp_int(v * 100.0, 0, UINT16_MAX - 1)


def rad_to_cdeg(rad: float) -> int:
    """rad -> centidegrees (int32)."""
    return clamp_int(math.degrees(rad) * 100.0, -INT32_MAX - 1, INT32_MAX)


def heading_cdeg(yaw_rad: float) -> int:
    """Heading as MAVLink sends it: centidegrees in 0..35999 (0 = north, clockwise)."""
    if not math.isfinite(yaw_rad):
        return UINT16_MAX                      # "unknown" in GLOBAL_POSITION_INT.hdg
    return int(round(math.degrees(yaw_rad) * 100.0)) % 36000


def heading_deg(yaw_rad: float) -> int:
    """Heading in whole degrees 0..359 (VFR_HUD.heading)."""
    return int(round(math.degrees(yaw_rad))) % 360 if math.isfinite(yaw_rad) else 0


def s_to_ms_u32(t_s: float) -> int:
    """Seconds -> milliseconds, wrapped to uint32 (time_boot_ms)."""
    return int(t_s * 1000.0) % (UINT32_MAX + 1) if math.isfinite(t_s) and t_s >= 0 else 0


def s_to_us(t_s: float) -> int:
    """Seconds -> microseconds (uint64 time_usec)."""
    return int(t_s * 1e6) if math.isfinite(t_s) and t_s >= 0 else 0


def s_to_us_u32(t_s: float) -> int:
    """Seconds -> microseconds wrapped to uint32 (SERVO_OUTPUT_RAW.time_usec)."""
    return s_to_us(t_s) % (UINT32_MAX + 1)


def pwm_fraction(pwm_us: int) -> float:
    """PWM µs -> 0..1 (1000 -> 0, 2000 -> 1)."""
    return min(1.0, max(0.0, (pwm_us - 1000) / 1000.0))


