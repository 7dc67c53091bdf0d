"""Every MAVLink unit conversion of the project (SI inside, MAVLink units on the wire).

Integers are rounded to nearest and clamped to the field's range, so an extreme
value saturates instead of raising ``struct.error`` while packing.

Geodetic: ``home_lla`` = (lat deg, lon deg, alt m AMSL) is the origin of the local
NED frame. pymap3d's ``ned2geodetic``/``geodetic2ned`` work with ellipsoidal
heights; we pass the AMSL altitude as the height, i.e. we take the geoid
undulation as constant over the flight area (an error far below a metre over tens
of km), which keeps the round trip exact.

``ned_to_lla`` runs for every position message (GLOBAL_POSITION_INT, GPS_RAW_INT,
VFR_HUD), so it is pymap3d's own algorithm (``enu2ecef`` + ``ecef2geodetic``, You
2000) written for Python floats with the origin's ECEF position and trigonometry
computed once per home: pymap3d's numpy path costs about 100 µs a call, this about
3 µs. It agrees with pymap3d to far below the wire's resolution (degE7, mm;
``tests/mavlink_bridge/test_bridge_codec.py``) and falls back to pymap3d at the
degenerate points (the poles, the Earth's centre).
"""
from __future__ import annotations

import math
from functools import lru_cache

import pymap3d
from pymap3d.ellipsoid import Ellipsoid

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


_WGS84 = Ellipsoid.from_name("wgs84")
_A = float(_WGS84.semimajor_axis)
_B = float(_WGS84.semiminor_axis)
_E = math.sqrt(_A**2 - _B**2)       # linear eccentricity, as pymap3d.ecef2geodetic computes it


@lru_cache(maxsize=8)
def _origin(lat0_deg: float, lon0_deg: float, h0_m: float) -> tuple[float, ...]:
    """ECEF position of the origin and its sines and cosines (pymap3d.geodetic2ecef, enu2uvw)."""
    lat, lon = math.radians(lat0_deg), math.radians(lon0_deg)
    n = _A**2 / math.hypot(_A * math.cos(lat), _B * math.sin(lat))
    x0 = (n + h0_m) * math.cos(lat) * math.cos(lon)
    y0 = (n + h0_m) * math.cos(lat) * math.sin(lon)
    z0 = (n * (_B / _A) ** 2 + h0_m) * math.sin(lat)
    return x0, y0, z0, math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)


def ned_to_lla(pos_ned_m: Vec3, home_lla: LatLonAlt) -> LatLonAlt:
    """Local NED (m, origin home_lla) -> (lat deg, lon deg, alt m AMSL)."""
    n, e, d = pos_ned_m
    x0, y0, z0, slat, clat, slon, clon = _origin(home_lla[0], home_lla[1], home_lla[2])
    up = -d
    t = clat * up - slat * n                    # enu2uvw
    w = slat * up + clat * n
    x = x0 + (clon * t - slon * e)
    y = y0 + (slon * t + clon * e)
    z = z0 + w
    # ecef2geodetic (You 2000), the non-degenerate branch
    r2 = x**2 + y**2 + z**2
    u = math.sqrt(0.5 * (r2 - _E**2) + 0.5 * math.hypot(r2 - _E**2, 2 * _E * z))
    hxy = math.hypot(x, y)
    if not (abs(u) > 1e-8 and abs(hxy) > 1e-8) or not math.isfinite(r2):
        lat, lon, alt = pymap3d.ned2geodetic(n, e, d, home_lla[0], home_lla[1], home_lla[2])
        return float(lat), float(lon), float(alt)
    hue = math.hypot(u, _E)
    beta = math.atan(hue / u * z / hxy)
    beta += ((_B * u - _A * hue + _E**2) * math.sin(beta)) / (
        _A * hue * 1 / math.cos(beta) - _E**2 * math.cos(beta))
    lat = math.atan(_A / _B * math.tan(beta))
    lon = math.atan2(y, x)
    alt = math.hypot(z - _B * math.sin(beta), hxy - _A * math.cos(beta))
    if x**2 / _A**2 + y**2 / _A**2 + z**2 / _B**2 < 1:
        alt = -alt                              # inside the ellipsoid
    return math.degrees(lat), math.degrees(lon), alt


def lla_to_ned(lat_deg: float, lon_deg: float, alt_m: float, home_lla: LatLonAlt) -> Vec3:
    """(lat deg, lon deg, alt m AMSL) -> local NED (m, origin home_lla)."""
    n, e, d = pymap3d.geodetic2ned(lat_deg, lon_deg, alt_m, home_lla[0], home_lla[1], home_lla[2])
    return float(n), float(e), float(d)
