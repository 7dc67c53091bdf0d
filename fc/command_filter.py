"""Second-order command filter: smooth references and their first two derivatives.

The backstepping laws need ż_r and z̈_r (ERRATA, chapter 4). Differentiating a
reference that comes from the position loop or from a ground station would
amplify noise and produce impulses at steps; instead the reference passes
through a critically damped second-order filter whose states *are* the value,
rate and acceleration handed to the law (the "command filter" of command-filtered
backstepping, Farrell et al. 2009). Unlimited, it is

    ẍ_f = ωn²·(target - x_f) - 2ζωn·ẋ_f

written as a rate command followed by a rate loop:

    rate_cmd = sqrt_controller(target - value, k = ωn/(2ζ), accel_limit)  (|rate_cmd| ≤ rate_limit)
    accel    = 2ζωn·(rate_cmd - rate)                                     (|accel| ≤ accel_limit)

``sqrt_controller`` is ArduPilot's (AC_PosControl): linear k·e near the target and
sqrt(2·a·|e|) far from it. Its braking curve is built with half the acceleration
limit, so that the rate stage (clipped at the full limit) can follow it and an
acceleration-limited reference stops on the target without overshoot. With no
limits it is exactly the linear filter.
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


def sqrt_controller(error: float, k: float, accel_limit: float) -> float:
    """Rate command for a position-like error: k·e, or sqrt-shaped beyond a/k² (ArduPilot)."""
    if not math.isfinite(accel_limit) or accel_limit <= 0.0 or k <= 0.0:
        return k * error
    linear = accel_limit / (k * k)
    if abs(error) <= linear:
        return k * error
    return math.copysign(math.sqrt(2.0 * accel_limit * (abs(error) - 0.5 * linear)), error)


def command_filter_step(state: FilterState, target: float, omega_n_rad_s: float, dt_s: float,
                        rate_limit: float = math.inf, zeta: float = 1.0,
                        accel_limit: float = math.inf) -> FilterState:
    """Advance the filter one step of dt_s towards ``target``.

    omega_n_rad_s: natural frequency, rad/s; rate_limit, accel_limit: largest |rate|
    and |accel| of the reference (units of value/s, value/s²).
    """
    # the braking curve uses half the limit so the rate loop, itself clipped at the
    # full limit, can keep up with it and the value stops without overshoot
    rate_cmd = sqrt_controller(target - state.value, omega_n_rad_s / (2.0 * zeta),
                               0.5 * accel_limit)
    if rate_cmd > rate_limit:
        rate_cmd = rate_limit
    elif rate_cmd < -rate_limit:
        rate_cmd = -rate_limit
    accel = 2.0 * zeta * omega_n_rad_s * (rate_cmd - state.rate)
    if accel > accel_limit:
        accel = accel_limit
    elif accel < -accel_limit:
        accel = -accel_limit
    rate = state.rate + accel * dt_s
    value = state.value + rate * dt_s
    return FilterState(value, rate, accel)
