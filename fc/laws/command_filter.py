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

from vehicle.jit import jitable

from vehicle.types import Reference


@dataclass(frozen=True, slots=True)
class FilterState:
    value: float
    rate: float = 0.0
    accel: float = 0.0

    def as_reference(self) -> Reference:
        return Reference(self.value, self.rate, self.accel)


@jitable
def sqrt_controller(error, k, accel_limit):
    """Rate command for a position-like error: k·e, or sqrt-shaped beyond a/k² (ArduPilot)."""
    if not math.isfinite(accel_limit) or accel_limit <= 0.0 or k <= 0.0:
        return k * error
    linear = accel_limit / (k * k)
    if abs(error) <= linear:
        return k * error
    return math.copysign(math.sqrt(2.0 * accel_limit * (abs(error) - 0.5 * linear)), error)


@jitable
def filter_step(S, i, target, omega_n, dt, rate_limit, accel_limit, zeta):
    """One step of the filter whose (value, rate, accel) is S[i:i+3], in place: the one
    source of the filter (``command_filter_step`` is it on a FilterState)."""
    value = S[i]
    rate = S[i + 1]
    rate_cmd = sqrt_controller(target - value, omega_n / (2.0 * zeta), 0.5 * accel_limit)
    if rate_cmd > rate_limit:
        rate_cmd = rate_limit
    elif rate_cmd < -rate_limit:
        rate_cmd = -rate_limit
    accel = 2.0 * zeta * omega_n * (rate_cmd - rate)
    if accel > accel_limit:
        accel = accel_limit
    elif accel < -accel_limit:
        accel = -accel_limit
    rate = rate + accel * dt
    value = value + rate * dt
    S[i] = value
    S[i + 1] = rate
    S[i + 2] = accel


def command_filter_step(state: FilterState, target: float, omega_n_rad_s: float, dt_s: float,
                        rate_limit: float = math.inf, zeta: float = 1.0,
                        accel_limit: float = math.inf) -> FilterState:
    """Advance the filter one step of dt_s towards ``target``.

    omega_n_rad_s: natural frequency, rad/s; rate_limit, accel_limit: largest |rate|
    and |accel| of the reference (units of value/s, value/s²).
    """
    s = [state.value, state.rate, state.accel]
    filter_step(s, 0, target, omega_n_rad_s, dt_s, rate_limit, accel_limit, zeta)
    return FilterState(s[0], s[1], s[2])
