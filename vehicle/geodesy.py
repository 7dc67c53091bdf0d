"""Local NED <-> geodetic around home, shared by the MAVLink bridge and the flight log.

``home_lla`` = (lat deg, lon deg, alt m AMSL) is the origin of the local NED frame.
pymap3d's ``ned2geodetic``/``geodetic2ned`` work with ellipsoidal heights; we pass the
AMSL altitude as the height, i.e. we take the geoid undulation as constant over the flight
area (an error far below a metre over tens of km), which keeps the round trip exact.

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
import sys
from functools import lru_cache

from vehicle.types import Vec3


def _import_pymap3d():
    """pymap3d, imported without python-dateutil when nothing has loaded it yet: its
    ``timeconv`` imports ``dateutil.parser`` (if installed) only for ``str2dt`` on
    strings, which no conversion here uses, and that import was two thirds of
    pymap3d's (about 20 of 30 ms of every fc-sim start, measured 2026-12-25). The block
    is lifted at once, so a later ``import dateutil`` works as ever."""
    if "dateutil" in sys.modules:
        import pymap3d
        return pymap3d
    sys.modules["dateutil"] = None      # an ImportError for pymap3d's optional import
    try:
        import pymap3d
    finally:
        if sys.modules.get("dateutil", 0) is None:
            del sys.modules["dateutil"]
    return pymap3d


pymap3d = _import_pymap3d()
from pymap3d.ellipsoid import Ellipsoid  # noqa: E402  (after the import above)

LatLonAlt = tuple[float, float, float]    # deg, deg, m AMSL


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
