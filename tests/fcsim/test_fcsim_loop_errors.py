"""What the closed loop can put between the plant and the laws (fcsim.closed_loop's
feedback errors and latency, sitl.feedback_errors) and a centre of mass off the frame's
centre (vehicle.airframe, sitl.models.rotors): the same bits compiled and in Python, and
what each does to a flight."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy import stats

from fc.params import ParamStore, controller_gains
from fcsim.closed_loop import SimConfig, _Between, position_tick, simulate
from mixer import Mixer
from sitl import Plant
from sitl.feedback_errors import N_ERRORS, errors_array, noise_state, perturb
from vehicle.airframe import THESIS_AIRFRAME, load_airframe
from vehicle.types import PositionSetpoint

HOVER = PositionSetpoint((0.0, 0.0, -5.0), yaw_rad=0.0)
NORTH = PositionSetpoint((5.0, 0.0, -5.0), yaw_rad=0.0)
GAINS = controller_gains(ParamStore())


def _fly(duration_s=14.0, backend="numba", **kw):
    cfg = SimConfig(fc_backend=backend, plant_backend=backend, **kw)
    return simulate(cfg, position_tick(cfg, GAINS, lambda t: HOVER if t < 6.0 else NORTH),
                    duration_s).columns


def test_perturb_adds_the_biases_exactly_and_noise_of_the_given_deviation():
    x0 = [0.1 * i for i in range(12)]
    x = list(x0)
    w = noise_state(5)
    perturb(x, [0.0] * N_ERRORS, w)
    assert x == x0 and w == noise_state(5)               # nothing: exact, no draws
    e = errors_array({"roll": 0.03, "r": -0.01})
    perturb(x, e, w)
    assert x[6] == x0[6] + 0.03 and x[11] == x0[11] - 0.01 and x[0] == x0[0]
    assert w == noise_state(5)
    e = errors_array(std={"n": 0.5})
    draws = []
    for _ in range(20000):
        y = [0.0] * 12
        perturb(y, e, w)
        assert y[1:] == [0.0] * 11
        draws.append(y[0])
    assert np.std(draws) == pytest.approx(0.5, rel=0.03) and abs(np.mean(draws)) < 0.02
    assert stats.kstest(np.array(draws) / 0.5, "norm").pvalue > 1e-3
    with pytest.raises(KeyError, match="unknown feedback channel 'x'"):
        errors_array({"x": 1.0})


@pytest.mark.parametrize("kw, match", [
    ({"latency_ticks": -1}, "latency_ticks must be an integer"),
    ({"latency_ticks": 1.0}, "latency_ticks must be an integer"),
    ({"feedback_errors": (0.0,) * 5}, "feedback_errors must be 24"),
    ({"feedback_errors": (0.0,) * 23 + (-1.0,)}, "deviations >= 0"),
    ({"feedback_errors": (math.nan,) * 24}, "finite"),
])
def test_a_loop_that_cannot_be_flown_is_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        SimConfig(**kw)


def test_errors_and_latency_give_the_same_bits_compiled_and_in_python():
    pytest.importorskip("numba")
    e = tuple(errors_array({"roll": 0.02, "q": 0.01}, {"n": 0.02, "roll": 0.002, "p": 0.01}))
    kw = dict(feedback_errors=e, feedback_seed=3, latency_ticks=2)
    py, nb = _fly(8.0, "python", **kw), _fly(8.0, "numba", **kw)
    assert all(np.array_equal(py[k], nb[k]) for k in py)
    assert not np.array_equal(nb["n"], _fly(8.0, "numba", **dict(kw, feedback_seed=4))["n"])
    assert not np.array_equal(nb["n"], _fly(8.0, "numba", **dict(kw, latency_ticks=1))["n"])


def test_latency_delays_the_command_and_enough_of_it_loses_the_vehicle():
    plant = Plant("rigid_body", sensors=False)
    b = _Between(SimConfig(latency_ticks=2), plant)
    out = [b.command((float(k),) * 4) for k in range(5)]
    assert out == [(0.0,) * 4, (0.0,) * 4, (0.0,) * 4, (1.0,) * 4, (2.0,) * 4]
    ok = _fly(latency_ticks=10)                  # 20 ms: flies, the step still settles
    assert abs(ok["n"][-1] - 5.0) < 0.1
    lost = _fly(latency_ticks=25)                # 50 ms: the attitude loop goes unstable
    assert np.max(np.abs(lost["roll"])) > 1.0 or np.max(np.abs(lost["pitch"])) > 1.0


def test_a_level_bias_tilts_what_the_laws_see_not_the_hover():
    bias = math.radians(2.0)
    log = _fly(feedback_errors=tuple(errors_array({"roll": bias, "pitch": -bias})))
    late = log["t"] > 12.0
    # the position loop holds the position, so the true attitude is level again
    assert abs(log["n"][-1] - 5.0) < 0.05 and abs(log["e"][-1]) < 0.05
    assert abs(np.mean(log["roll"][late])) < math.radians(0.05)
    assert np.max(np.abs(log["roll"])) > math.radians(1.0)    # on the way there, it tilted


def test_a_centre_of_mass_forward_pitches_the_nose_down_at_equal_thrust():
    fwd = replace(THESIS_AIRFRAME, cg_x_m=0.02).validate()
    speeds = (THESIS_AIRFRAME.hover_omega_rad_s * 1.2,) * 4
    pitch_rate = {}
    for name, af in (("level", THESIS_AIRFRAME), ("forward", fwd)):
        for backend in ("python", "numba"):
            p = Plant("rigid_body", af, initial=None, backend=backend, sensors=False)
            p.step(speeds, 0.002)    # spin up first: the motors lag
            for _ in range(50):
                p.step(speeds, 0.002)
            pitch_rate[name, backend] = p.state.rates_b_rad_s[1]
    assert pitch_rate["level", "python"] == pytest.approx(0.0, abs=1e-9)
    assert pitch_rate["forward", "python"] < -0.1                     # nose down (FRD)
    assert pitch_rate["forward", "numba"] == pitch_rate["forward", "python"]
    # the controller's model has none: its mixer refuses one, as it refuses rotor factors
    with pytest.raises(ValueError, match="cg_x_m, cg_y_m"):
        Mixer.from_airframe(fwd)
    with pytest.raises(ValueError, match="within half the arm"):
        replace(THESIS_AIRFRAME, cg_y_m=-0.2).validate()


def test_an_airframe_file_takes_a_signed_centre_of_mass(tmp_path):
    f = tmp_path / "a.toml"
    f.write_text("[airframe]\ncg_x_m = -0.01\ncg_y_m = 0.005\n")
    af = load_airframe(f)
    assert (af.cg_x_m, af.cg_y_m) == (-0.01, 0.005) and not af.uniform_rotors
    f.write_text("[airframe]\nmass_kg = -1.0\n")
    with pytest.raises(ValueError, match="mass_kg must be > 0"):
        load_airframe(f)
