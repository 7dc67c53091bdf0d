"""Adaptive estimates of the chapter-4 uncertainties and their projection.

The thesis's derivation gives two estimates for altitude (ε̂ from the first
backstepping step, ε̂2 from the second) and one that is actually adapted for each
angle (ρ̂2, η̂2, μ̂2): in the angle loops the uncertainty enters the acceleration
equation, so the first step has no uncertainty term and the thesis's own first-step
law reduces to dρ̂/dt = 0 (eq. 4-17). The first-step angle estimates are therefore
identically zero and are not carried.

Boundedness: every estimate is kept in [-bound, +bound] by projection (the update
is stopped when it would push the estimate past the bound, eq. ``project``), and
every update is frozen while the mixer reports that the axis is saturated.
"""
from __future__ import annotations

from dataclasses import dataclass

from vehicle.jit import jitable


@dataclass(frozen=True, slots=True)
class AdaptiveEstimates:
    """ε̂ (eps1) and ε̂2 (eps2) in 1/s; ρ̂2 (rho), η̂2 (eta), μ̂2 (mu) in 1/s²."""

    eps1: float = 0.0
    eps2: float = 0.0
    rho: float = 0.0
    eta: float = 0.0
    mu: float = 0.0


@dataclass(frozen=True, slots=True)
class EffectivenessGains:
    """The effectiveness-adaptive extension (docs/control.md, ABS_EFF*): off by default.
    lam, lam_z: inverse adaptation gains of σ̂ for the angles (rad²/s²) and for the thrust
    (m²/s²); ratio_max: σ̂ in [1/ratio_max, ratio_max]; dist_lam, dist_max: the
    constant-disturbance estimates' inverse gain (s) and bound (1/s²)."""

    enabled: bool = False
    lam: float = 20.0
    lam_z: float = 2.0
    ratio_max: float = 2.0
    dist_lam: float = 0.01
    dist_max_rad_s2: float = 50.0


@jitable
def project(estimate, rate, dt_s, bound):
    """One Euler step of an update law, projected onto the box [-bound, bound].

    est_next = clamp(est + rate·dt, -bound, bound): the update stops on the bound
    instead of pushing the estimate past it.
    """
    nxt = estimate + rate * dt_s
    return bound if nxt > bound else (-bound if nxt < -bound else nxt)


@jitable
def project_ratio(ratio, rate, dt_s, bound):
    """One Euler step of a positive ratio's update law (the effectiveness-adaptive
    extension's σ̂), projected onto [1/bound, bound] (bound > 1): σ̂ never reaches 0, so
    dividing by it is always defined."""
    nxt = ratio + rate * dt_s
    lo = 1.0 / bound
    return bound if nxt > bound else (lo if nxt < lo else nxt)
