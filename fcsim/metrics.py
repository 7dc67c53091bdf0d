"""Step-response figures: settling time, overshoot, steady-state error.

Settling time uses a 2 % band of the step size (the thesis does not say which
band it used; see docs/results/thesis_reproduction.md), or an absolute band for a
zero-size step.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class StepFigures:
    settling_s: float        # last time outside the band (from the step at t = 0)
    overshoot_pct: float     # % of the step size beyond the set point, ≥ 0
    sse: float               # |mean error| over the last 0.5 s, units of the signal
    settled: bool            # inside the band at the end


def step_figures(t: np.ndarray, y: np.ndarray, setpoint: float, initial: float,
                 band_frac: float = 0.02, abs_band: float = 1e-3) -> StepFigures:
    step = setpoint - initial
    band = abs(step) * band_frac if step != 0 else abs_band
    err = y - setpoint
    outside = np.nonzero(np.abs(err) > band)[0]
    settling = float(t[outside[-1] + 1] - t[0]) if outside.size and outside[-1] + 1 < t.size else (
        float(t[-1] - t[0]) if outside.size else 0.0)
    if step > 0:
        over = max(0.0, float(np.max(y) - setpoint)) / step * 100.0
    elif step < 0:
        over = max(0.0, float(setpoint - np.min(y))) / -step * 100.0
    else:
        over = 0.0
    tail = t >= t[-1] - 0.5
    sse = float(abs(np.mean(err[tail])))
    return StepFigures(settling, over, sse, bool(abs(err[-1]) <= band))
