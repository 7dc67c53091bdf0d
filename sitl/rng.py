"""The world's random generators, written once (``vehicle.jit``): a 32-bit xorshift whose
state lives in a float of a work array, so a flight's noise is reproducible from its seed
on both backends (``sitl.wind``'s turbulence, ``sitl.sensor_models``' sensor errors; each
has its own state, so turning one on does not change the other's draws)."""
from __future__ import annotations

import math

from vehicle.jit import jitable

TWO_PI = 2.0 * math.pi


def seed_state(seed: int) -> float:
    """The generator's first state for ``seed`` (any integer; never the fixed point 0)."""
    s = (int(seed) * 2654435761 + 0x9E3779B9) & 0xFFFFFFFF
    return float(s if s != 0 else 0x6A09E667)


@jitable(inline=True)
def _xorshift32(s):
    s ^= (s << 13) & 0xFFFFFFFF
    s ^= s >> 17
    s ^= (s << 5) & 0xFFFFFFFF
    return s


@jitable
def normal(w, k):
    """A standard normal from the generator whose state is w[k] (advanced in place)."""
    s = _xorshift32(int(w[k]))
    u1 = (s + 0.5) / 4294967296.0          # (0, 1): log is finite
    s = _xorshift32(s)
    u2 = s / 4294967296.0
    w[k] = float(s)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(TWO_PI * u2)


@jitable
def uniform(w, k):
    """A draw uniform in [-1, 1) from the generator whose state is w[k] (advanced in
    place), as ArduPilot SITL's ``rand_float``: ((random() % 2000000) - 1e6) / 1e6."""
    s = _xorshift32(int(w[k]))
    w[k] = float(s)
    return ((s % 2000000) - 1000000.0) / 1000000.0
