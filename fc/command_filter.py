"""Second-order command filter: smooth references and their first two derivatives.

The backstepping laws need ż_r and z̈_r (ERRATA, chapter 4). Differentiating a
reference that comes from the position loop or from a ground station would
amplify noise and produce impulses at steps; instead the reference passes
through a critically damped second-order filter whose states *are* the value,
rate and acceleration handed to the law (the "command filter" of command-filtered
backstepping, Farrell et al. 2009).

    rate_cmd = clamp(ωn/(2ζ)·(target - value), ±rate_limit)
    accel    = 2ζωn·(rate_cmd - rate)                     # = ωn²(target-value) - 2ζωn·rate unlimited

Discretised by semi-implicit Euler (stable for ωn·dt < 1).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from vehicle.types import Reference


@dataclass(frozen=True, slots=True)
class FilterState:
    value: float
    rate: float = 0.0
    accel: float = 0.0

    def as_reference(self) -> Reference:
        return Reference(self.value, self.rate, self.accel)


def command_filter_step(state: FilterState, target: float, omega_n_rad_s: float, dt_s: float,
                        rate_limit: float = math.inf, zeta: float = 1.0) -> FilterState:
    """Advance the filter one step of dt_s towards ``target``.

    omega_n_rad_s: natural frequency, rad/s; rate_limit: largest |rate| (units of value/s).
    """
    rate_cmd = omega_n_rad_s / (2.0 * zeta) * (target - state.value)
    if rate_cmd > rate_limit:
        rate_cmd = rate_limit
    elif rate_cmd < -rate_limit:
        rate_cmd = -rate_limit
    accel = 2.0 * zeta * omega_n_rad_s * (rate_cmd - state.rate)
    rate = state.rate + accel * dt_s
    value = state.value + rate * dt_s
    return FilterState(value, rate, accel)
