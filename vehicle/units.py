"""Integer conventions shared by the MAVLink bridge and the flight log: rounding and
clamping to a field's range, and rotor speed as a PWM pulse width."""
from __future__ import annotations

import math


def clamp_int(value: float, lo: int, hi: int) -> int:
    """Round to the nearest integer and clamp to [lo, hi] (non-finite -> lo or hi or 0)."""
    if math.isnan(value):
        return 0 if lo <= 0 <= hi else lo
    if math.isinf(value):
        return hi if value > 0 else lo
    return max(lo, min(hi, int(round(value))))


def omega_to_pwm(omega_rad_s: float, omega_min: float, omega_max: float, armed: bool) -> int:
    """Rotor speed -> PWM µs: 1000 + 1000·(ω - ω_min)/(ω_max - ω_min), 1000 when disarmed."""
    if not armed or not math.isfinite(omega_rad_s) or omega_max <= omega_min:
        return 1000
    frac = (omega_rad_s - omega_min) / (omega_max - omega_min)
    return clamp_int(1000.0 + 1000.0 * frac, 1000, 2000)
