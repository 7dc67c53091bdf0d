"""Model uncertainties of thesis chapter 4, as plant parameters.

The thesis designs its adaptive laws against four unknown linear terms added to
the state-space model of chapter 3: thesis eqs. 4-1 and 4-12. The thesis never
prints the roll and pitch plant equations; their terms are implied by the laws
4-21..4-25 and 4-26..4-30, which estimate η and μ as the yaw law estimates ρ.
The plant injects them so the adaptive estimates have something to estimate.
Written in this project's NED/FRD frame (``vehicle.types``):

* altitude kinematics, thesis ``ẋ5 = x6 + ε·x5`` with x5 = altitude up. With
  ``d = -x5`` and ``v_d = -x6`` this is ``ḋ = v_d + ε·d`` (the same ε);
* yaw    ``ψ̈ += ρ·ψ``;
* roll   ``φ̈ += η·φ`` (implied by eqs. 4-21..4-25);
* pitch  ``θ̈ += μ·θ`` (implied by eqs. 4-26..4-30).

The angular terms are linear in the angle, so the z-up -> NED sign changes of
pitch and yaw cancel and the coefficients keep the thesis's values.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Uncertainty:
    """Coefficients of the chapter-4 uncertainty terms (all 0: the nominal model).

    eps_1_s:  ε, 1/s, altitude kinematics ``ḋ = v_d + ε·d`` (thesis eq. 4-1).
    rho_1_s2: ρ, 1/s², yaw ``ψ̈ += ρ·ψ`` (thesis eq. 4-12).
    eta_1_s2: η, 1/s², roll ``φ̈ += η·φ`` (implied by thesis eqs. 4-21..4-25).
    mu_1_s2:  μ, 1/s², pitch ``θ̈ += μ·θ`` (implied by thesis eqs. 4-26..4-30).
    """

    eps_1_s: float = 0.0
    rho_1_s2: float = 0.0
    eta_1_s2: float = 0.0
    mu_1_s2: float = 0.0

    @property
    def is_zero(self) -> bool:
        return not (self.eps_1_s or self.rho_1_s2 or self.eta_1_s2 or self.mu_1_s2)
