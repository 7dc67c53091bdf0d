"""Fixed-step classical Runge-Kutta (RK4) on plain Python lists.

Fixed step so that runs are reproducible bit for bit whatever the dynamics do;
checked against ``scipy.integrate.solve_ivp`` (DOP853) in ``tests/sitl``.
"""
from __future__ import annotations

from typing import Callable, Sequence

Derivative = Callable[[float, Sequence[float]], Sequence[float]]


def rk4_step(f: Derivative, t: float, x: Sequence[float], dt: float,
             post: Callable[[list[float]], list[float]] | None = None) -> list[float]:
    """One RK4 step of ẋ = f(t, x) from (t, x) over dt; returns the new state (a new list).

    f: the derivative; the caller closes over the input (held constant over the
       step, or a function of t: f sees t, t + dt/2 and t + dt).
    post: optional hook applied to the result, e.g. quaternion renormalisation
       (``sitl.models.rigid_body.normalize_quaternion``).
    """
    h2 = 0.5 * dt
    k1 = f(t, x)
    k2 = f(t + h2, [xi + h2 * ki for xi, ki in zip(x, k1)])
    k3 = f(t + h2, [xi + h2 * ki for xi, ki in zip(x, k2)])
    k4 = f(t + dt, [xi + dt * ki for xi, ki in zip(x, k3)])
    h6 = dt / 6.0
    out = [xi + h6 * (a + 2.0 * (b + c) + d) for xi, a, b, c, d in zip(x, k1, k2, k3, k4)]
    return post(out) if post is not None else out
