"""Mission geometry for tools/mission.py: expected order (DO_JUMPs unrolled), planned
polyline, cross-track."""
from __future__ import annotations

import numpy as np
import pymap3d

import mission_files as mf

ml = mf.ml
MAV_CMD_NAV_LAST = 95          # MAV_CMD ids below this are NAV commands (MAVLink convention)


def is_nav(it: mf.Item) -> bool:
    return it.command < MAV_CMD_NAV_LAST


def flown_sequence(items: list[mf.Item], max_steps: int = 10000) -> list[int]:
    """Seqs of the items (NAV and DO, not the DO_JUMPs) in the order the vehicle runs them
    (ArduPilot DO_JUMP semantics: param1 = target seq, param2 = number of jumps; -1 =
    forever, here cut at max_steps)."""
    left: dict[int, int] = {}
    out: list[int] = []
    seq, steps = 1, 0
    while 1 <= seq < len(items) and steps < max_steps:
        steps += 1
        it = items[seq]
        if it.command == ml.MAV_CMD_DO_JUMP:
            n = left.setdefault(seq, int(it.param2))
            if n != 0 and 1 <= int(it.param1) < len(items):
                if n > 0:
                    left[seq] = n - 1
                seq = int(it.param1)
                continue
        else:
            out.append(seq)
        seq += 1
    return out


def expected_sequence(items: list[mf.Item], max_steps: int = 10000) -> list[int]:
    """Seqs of the NAV items in the order the vehicle flies them (DO_JUMPs unrolled)."""
    return [s for s in flown_sequence(items, max_steps) if is_nav(items[s])]


def ne_of(lat: float, lon: float, origin) -> tuple[float, float]:
    n, e, _ = pymap3d.geodetic2ned(lat, lon, origin[2], origin[0], origin[1], origin[2])
    return float(n), float(e)


def planned_points(items, order, origin, start_ne=(0.0, 0.0)) -> list[tuple[int, float, float]]:
    """(seq, north, east) of the planned path; items without a position stay where they are,
    RTL returns to home (the origin)."""
    pts = [(0, *start_ne)]
    for seq in order:
        it = items[seq]
        if it.command == ml.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            pts.append((seq, 0.0, 0.0))
        elif it.has_position:
            pts.append((seq, *ne_of(it.lat, it.lon, origin)))
        else:
            pts.append((seq, pts[-1][1], pts[-1][2]))
    return pts


def cross_track(track_ne: np.ndarray, poly_ne: np.ndarray) -> np.ndarray:
    """Horizontal distance (m) of every point to the nearest segment of the polyline."""
    if len(track_ne) == 0:
        return np.zeros(0)
    if len(poly_ne) == 1:
        return np.hypot(*(track_ne - poly_ne[0]).T)
    a, b = poly_ne[:-1], poly_ne[1:]
    ab = b - a
    L2 = np.maximum((ab ** 2).sum(axis=1), 1e-12)
    p = track_ne[:, None, :]
    t = np.clip(((p - a) * ab).sum(axis=2) / L2, 0.0, 1.0)
    closest = a + t[..., None] * ab
    return np.sqrt(((p - closest) ** 2).sum(axis=2)).min(axis=1)
