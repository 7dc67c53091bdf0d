"""RK4 at 500 Hz against scipy's DOP853 (rtol = atol = 1e-12) on both plant models.

Same state_derivative, time-varying rotor speeds ω(t) passed as a function of time
to both integrators, 5 s manoeuvre away from any ground (the models have none).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sitl.integrator import rk4_step
from sitl.models import rigid_body, thesis
from sitl.uncertainty import Uncertainty
from vehicle.airframe import THESIS_AIRFRAME
from vehicle.frames import euler_to_quat, quat_to_euler

DT = 0.002
T_END = 5.0
W_H = THESIS_AIRFRAME.hover_omega_rad_s
# (amplitude rad/s, frequency Hz, phase rad) per rotor: hover ± sinusoids
WAVES = ((3.0, 1.0, 0.0), (3.0, 1.3, 0.5), (3.0, 0.7, 1.0), (3.0, 1.7, 2.0))


def omega_of_t(t: float) -> list[float]:
    return [W_H + a * math.sin(2.0 * math.pi * f * t + ph) for a, f, ph in WAVES]


def run_rk4(deriv, params, x0, post=None):
    xs, x, n = [list(x0)], list(x0), int(round(T_END / DT))
    f = lambda t, y: deriv(y, omega_of_t(t), params)  # noqa: E731
    for i in range(n):
        x = rk4_step(f, i * DT, x, DT, post)
        xs.append(x)
    return np.array(xs), np.arange(n + 1) * DT


def run_scipy(deriv, params, x0, t_eval):
    sol = solve_ivp(lambda t, y: deriv(list(y), omega_of_t(t), params), (0.0, T_END), x0,
                    method="DOP853", rtol=1e-12, atol=1e-12, t_eval=t_eval)
    assert sol.success, sol.message
    return sol.y.T


def wrapped(a):
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


@pytest.mark.parametrize("params", [
    thesis.ThesisParams(),
    thesis.ThesisParams(full_terms=True,
                        uncertainty=Uncertainty(eps_1_s=0.05, rho_1_s2=0.5, eta_1_s2=0.5, mu_1_s2=0.5)),
], ids=["nominal", "full_terms+uncertainty"])
def test_thesis_model_rk4_matches_dop853(params):
    x0 = [0.0, 0.2, 0.0, -0.1, -10.0, 0.0, 0.05, 0.1, -0.03, -0.05, 0.2, 0.1]
    xr, t = run_rk4(thesis.state_derivative, params, x0)
    xs = run_scipy(thesis.state_derivative, params, x0, t)
    pos_err = np.max(np.abs(xr[:, [0, 2, 4]] - xs[:, [0, 2, 4]]))
    att_err = np.max(np.abs(wrapped(xr[:, [6, 8, 10]] - xs[:, [6, 8, 10]])))
    # the manoeuvre really manoeuvres
    assert np.max(np.abs(xs[:, 6])) > 0.02 and np.max(np.abs(xs[:, 8])) > 0.02
    assert pos_err <= 1e-6, pos_err
    assert att_err <= 1e-6, att_err


def test_rigid_body_rk4_matches_dop853_with_motor_lag():
    params = rigid_body.RigidBodyParams(motor_lag=True)
    assert params.has_lag
    q0 = euler_to_quat(0.05, -0.03, 0.2)
    x0 = [0.0, 0.0, -10.0, 0.2, -0.1, 0.0, *q0, 0.1, -0.05, 0.1, *omega_of_t(0.0)]
    xr, t = run_rk4(rigid_body.state_derivative, params, x0, rigid_body.normalize_quaternion)
    xs = run_scipy(rigid_body.state_derivative, params, x0, t)
    pos_err = np.max(np.abs(xr[:, 0:3] - xs[:, 0:3]))
    eul_r = np.array([quat_to_euler(*row[6:10]) for row in xr])
    eul_s = np.array([quat_to_euler(*(row[6:10] / np.linalg.norm(row[6:10]))) for row in xs])
    att_err = np.max(np.abs(wrapped(eul_r - eul_s)))
    assert np.max(np.abs(eul_s[:, 0])) > 0.02 and np.max(np.abs(eul_s[:, 1])) > 0.02
    assert np.max(np.abs(xr[:, 13] - xs[:, 13])) < 1e-6  # the lagged rotor speed too
    assert pos_err <= 1e-6, pos_err
    assert att_err <= 1e-6, att_err


def test_plant_substeps_are_rk4_step_bit_for_bit():
    """The plant's sub-step kernel (sitl.plant_kernel.substeps, what Plant and BatchPlant
    integrate with) is the RK4 checked above: ``rk4_step`` of the same derivative with the
    quaternion renormalised, under each step's held command, to the bit."""
    from sitl.plant_kernel import SCRATCH_SIZE, pack_params, substeps
    params = rigid_body.RigidBodyParams(motor_lag=True)
    p = pack_params(params, ground=False).tolist()
    q0 = euler_to_quat(0.05, -0.03, 0.2)
    x0 = [0.0, 0.0, -10.0, 0.2, -0.1, 0.0, *q0, 0.1, -0.05, 0.1, *omega_of_t(0.0)]
    ref, got, s = list(x0), list(x0), [0.0] * SCRATCH_SIZE
    for i in range(1000):
        w = omega_of_t(i * DT)
        ref = rk4_step(lambda t, y: rigid_body.state_derivative(y, w, params), i * DT, ref, DT,
                       rigid_body.normalize_quaternion)
        substeps(got, 0, w, 0, s, 0, DT, 1, p, False)
        assert got == ref, i
    assert abs(quat_to_euler(*got[6:10])[0]) > 0.01     # it manoeuvred
