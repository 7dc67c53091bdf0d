"""Every MAVLink unit conversion of the project (SI inside, MAVLink units on the wire).

Integers are rounded to nearest and clamped to the field's range, so an extreme
value saturates instead of raising ``struct.error`` while packing.

Geodetic: ``home_lla`` = (lat deg, lon deg, alt m AMSL) is the origin of the local
NED frame. pymap3d's ``ned2geodetic``/``geodetic2ned`` work with ellipsoidal
heights; we pass the AMSL altitude as the height, i.e. we take the geoid
undulation as constant over the flight area (an error far below a metre over tens
of km), which keeps the round trip exact.
"""
from __future__ import annotations

import math

import pymap3d

from vehicle.types import Vec3

LatLonAlt = tuple[float, float, float]    # deg, deg, m AMSL

INT16_MAX = 32767
UINT16_MAX = 65535
INT32_MAX = 2**31 - 1
UINT32_MAX = 2**32 - 1


def clamp_int(value: float, lo: int, hi: int) -> int:
    """Round to the nearest integer and clamp to [lo, hi] (non-finite -> lo or hi or 0)."""
    if math.isnan(value):
        return 0 if lo <= 0 <= hi else lo
    if math.isinf(value):
        return hi if value > 0 else lo
    return max(lo, min(hi, int(round(value))))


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


def omega_to_pwm(omega_rad_s: float, omega_min: float, omega_max: float, armed: bool) -> int:
    """Rotor speed -> PWM µs: 1000 + 1000·(ω - ω_min)/(ω_max - ω_min), 1000 when disarmed."""
    if not armed or not math.isfinite(omega_rad_s) or omega_max <= omega_min:
        return 1000
    frac = (omega_rad_s - omega_min) / (omega_max - omega_min)
    return clamp_int(1000.0 + 1000.0 * frac, 1000, 2000)


def pwm_fraction(pwm_us: int) -> float:
    """PWM µs -> 0..1 (1000 -> 0, 2000 -> 1)."""
    return min(1.0, max(0.0, (pwm_us - 1000) / 1000.0))


def ned_to_lla(pos_ned_m: Vec3, home_lla: LatLonAlt) -> LatLonAlt:
    """Local NED (m, origin home_lla) -> (lat deg, lon deg, alt m AMSL)."""
    n, e, d = pos_ned_m
    lat, lon, alt = pymap3d.ned2geodetic(n, e, d, home_lla[0], home_lla[1], home_lla[2])
    return float(lat), float(lon), float(alt)


def lla_to_ned(lat_deg: float, lon_deg: float, alt_m: float, home_lla: LatLonAlt) -> Vec3:
    """(lat deg, lon deg, alt m AMSL) -> local NED (m, origin home_lla)."""
    n, e, d = pymap3d.geodetic2ned(lat_deg, lon_deg, alt_m, home_lla[0], home_lla[1], home_lla[2])
    return float(n), float(e), float(d)
