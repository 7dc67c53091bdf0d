"""Linear stability margins at hover (fcsim.campaign.margins): the linearised tick against
the law's own algebra, and python-control's margins against the closed loop's poles."""
from __future__ import annotations

import numpy as np
import pytest

control = pytest.importorskip("control")

from fcsim.campaign import margins as mg  # noqa: E402
from vehicle.airframe import THESIS_AIRFRAME  # noqa: E402


def test_the_linearised_roll_law_is_its_own_algebra():
    # τ = Ix·(−za − cb·zb − ca·xb) with zb = xb + ca·za: ∂τ/∂φ = −Ix(1 + ca·cb),
    # ∂τ/∂p = −Ix(ca + cb) (ABS_C5 10, ABS_C6 30)
    _, _, _, Dc, u0 = mg.controller_ss({"ABS_ADAPT": 0}, "roll")
    ix = THESIS_AIRFRAME.ix_kg_m2
    assert Dc[0] == pytest.approx([-ix * 301.0, -ix * 40.0], rel=1e-6) and u0 == 0.0
    # the altitude law's thrust at hover is the weight
    *_, u0 = mg.controller_ss({}, "altitude")
    assert u0 == pytest.approx(THESIS_AIRFRAME.weight_n, rel=1e-9)


@pytest.mark.parametrize("overrides, axis", [({}, "roll"), ({"ABS_ENABLE": 0}, "pitch"),
                                             ({"ABS_EFF": 1}, "altitude")])
def test_the_gain_margin_is_where_the_closed_loop_reaches_the_unit_circle(overrides, axis):
    m = mg.margins(overrides, axis)
    assert m.stable and 10.0 < m.gain_up_db < 40.0 and 20.0 < m.phase_deg < 90.0
    k = 10 ** (m.gain_up_db / 20.0)

    def radius(scale):
        L = mg.loop(overrides, axis, plant_gain=scale)
        return np.max(np.abs(control.poles(control.feedback(L, 1))))
    assert radius(0.98 * k) < 1.0 < radius(1.02 * k)
    assert radius(k) == pytest.approx(1.0, abs=2e-3)


def test_integral_action_gives_a_lower_gain_margin_too():
    fixed, ext = mg.margins({"ABS_ADAPT": 0}, "roll"), mg.margins({"ABS_EFF": 1}, "roll")
    assert fixed.gain_down_db == -np.inf          # a proportional law: no lower limit
    assert -40.0 < ext.gain_down_db < -10.0       # δ̂ integrates zb
    k = 10 ** (ext.gain_down_db / 20.0)
    L = mg.loop({"ABS_EFF": 1}, "roll", plant_gain=0.9 * k)
    assert np.max(np.abs(control.poles(control.feedback(L, 1)))) > 1.0
