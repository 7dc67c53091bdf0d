"""tools/adaptation_flights.py's finding, pinned: with motor 1 at 80 % thrust the thesis's
adaptive laws keep the same steady attitude error as the laws without adaptation (the
uncertainties are coefficients of the state, a weak motor is a constant torque), and the
position loop holds the vehicle in place either way; the extension beyond the thesis
(ABS_EFF 1) removes that error. Closed loop, in process, compiled."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
import adaptation_flights as af  # noqa: E402


def test_settling_time_of_a_step_and_of_nothing():
    t = np.linspace(0.0, 10.0, 1001)
    x = np.where(t < 3.0, 0.0, 1.0)
    assert af.settling_s(t, x, 0.0) == pytest.approx(2.99, abs=0.02)
    assert np.isnan(af.settling_s(t, np.zeros_like(t), 0.0))


def test_a_weak_motor_leaves_the_same_attitude_error_with_and_without_adaptation():
    pytest.importorskip("numba")
    on, off = af.flight("hover", {"ABS_ADAPT": 1}), af.flight("hover", {"ABS_ADAPT": 0})
    assert np.abs(on["final"]).max() > 1e-4 and np.abs(off["final"]).max() == 0.0
    assert on["err_ss_deg"][0] < -2.0                        # a steady roll error remains
    assert abs(on["err_ss_deg"][0] - off["err_ss_deg"][0]) < 0.05
    assert abs(on["err_ss_deg"][1]) < 0.1                    # pitch: motor 1 is on roll
    assert on["tilt_ss_deg"] < 0.5                           # yet it hovers level
    assert float(on["pos"].split(" m RMS")[0]) < 0.3         # and in place


def test_the_extension_takes_the_weak_motor_out_of_the_attitude_loop():
    pytest.importorskip("numba")
    ext = af.flight("hover", {"ABS_EFF": 1})
    assert abs(ext["err_ss_deg"][0]) < 0.1                   # the steady roll error is gone
    assert ext["ext"][4] > 5.0                               # δ̂ of roll carries the torque
    assert float(ext["pos"].split(" m RMS")[0]) < 0.05
