"""Per-rotor Kp/Kd factors of a plant airframe (a weak motor, a worn prop): rotor_kp_scale and
rotor_kd_scale, in both plant models, both backends, the battery and the airframe file."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mixer import Mixer
from sitl import Plant
from sitl.battery import BatteryParams
from sitl.models import rigid_body, thesis
from vehicle.airframe import THESIS_AIRFRAME as A
from vehicle.airframe import load_airframe
from vehicle.frames import euler_to_quat, rotation_nb
from vehicle.geometry import PLUS, X

W_H = A.hover_omega_rad_s
WEAK = replace(A, rotor_kp_scale=(1.0, 0.9, 1.1, 0.85), rotor_kd_scale=(1.0, 1.2, 0.8, 1.0))


def _reference_derivative(af, geom, x, w):
    """Forces, torques and rates of the rigid body with per-rotor Kp_i, Kd_i, by numpy."""
    eul = (0.3, -0.2, 1.1)
    om = np.array(x[10:13])
    J = np.diag([af.ix_kg_m2, af.iy_kg_m2, af.iz_kg_m2])
    tau, hr, thrust = np.zeros(3), 0.0, 0.0
    for rot, wi, a, b in zip(geom.rotors, w, af.rotor_kp_scale, af.rotor_kd_scale):
        px, py = rot.position_b_m(af.arm_m)
        F = af.kp_n_s2_rad2 * a * wi ** 2
        thrust += F
        tau += np.cross([px, py, 0.0], [0.0, 0.0, -F]) + [0, 0, -rot.spin * af.kd_nm_s2_rad2 * b * wi ** 2]
        hr += rot.spin * af.jr_kg_m2 * wi
    kfa = np.array([af.kfax_nm_s2_rad2, af.kfay_nm_s2_rad2, af.kfaz_nm_s2_rad2])
    rhs = -np.cross(om, J @ om) - np.cross(om, [0, 0, hr]) + tau - kfa * om * np.abs(om)
    R = np.array(rotation_nb(*eul))
    kft = np.array([af.kftx_n_s_m, af.kfty_n_s_m, af.kftz_n_s_m])
    acc = (R @ [0, 0, -thrust] + [0, 0, af.weight_n] - kft * np.array(x[3:6])) / af.mass_kg
    return acc, np.linalg.solve(J, rhs)


@pytest.mark.parametrize("geom", [PLUS, X])
def test_rigid_body_with_rotor_factors_against_numpy(geom):
    w = [W_H + 20, W_H, W_H - 10, W_H + 5]
    x = [0, 0, -5, 1.0, -2.0, 0.5, *euler_to_quat(0.3, -0.2, 1.1), 0.4, -0.6, 0.9, *w]
    dx = rigid_body.state_derivative(x, w, rigid_body.RigidBodyParams(WEAK, geom))
    acc, domega = _reference_derivative(WEAK, geom, x, w)
    assert dx[3:6] == pytest.approx(list(acc), abs=1e-12)
    assert dx[10:13] == pytest.approx(list(domega), abs=1e-12)


def test_nominal_factors_change_nothing_to_the_bit():
    """Multiplying by 1.0 is exact: the factors cost a nominal airframe no precision."""
    w = [W_H + 20, W_H, W_H - 10, W_H + 5]
    x = [0, 0, -5, 1.0, -2.0, 0.5, *euler_to_quat(0.3, -0.2, 1.1), 0.4, -0.6, 0.9, *w]
    p = rigid_body.RigidBodyParams(A)
    kp_m = A.kp_n_s2_rad2 / A.mass_kg
    dx = rigid_body.state_derivative(x, w, p)
    f = [wi * abs(wi) for wi in w]
    assert dx[5] == -kp_m * (f[0] + f[1] + f[2] + f[3]) * (1.0 - 2.0 * (x[7] ** 2 + x[8] ** 2)) \
        + A.gravity_m_s2 - A.kftz_n_s_m / A.mass_kg * 0.5


def test_thesis_model_uses_the_factors_for_thrust_and_torque():
    w = [W_H] * 4
    x = [0.0] * 12
    nominal = thesis.state_derivative(x, w, thesis.ThesisParams(A))
    weak4 = thesis.state_derivative(x, w, thesis.ThesisParams(
        replace(A, rotor_kp_scale=(1.0, 1.0, 1.0, 0.85))))
    # rotor 4 loses 15 % of its thrust: less lift, and a roll torque -y4·ΔF4
    y4 = PLUS.rotors[3].position_b_m(A.arm_m)[1]
    assert weak4[5] > nominal[5] and nominal[7] == 0.0
    assert weak4[7] == pytest.approx(0.15 * y4 * A.kp_n_s2_rad2 * W_H ** 2 / A.ix_kg_m2)


def _fly(plant, n=1500):
    out = []
    for i in range(n):
        w = W_H * (1.05 + 0.05 * np.sin(0.01 * i + np.arange(4)))
        plant.step(list(w), 0.002)
        out.append((list(plant._x), plant.on_ground, plant.battery_reading))
    return out


def test_numba_plant_with_rotor_factors_is_bit_identical_to_python():
    pytest.importorskip("numba")
    bat = BatteryParams()
    ref = _fly(Plant(airframe=WEAK, battery=bat, backend="python"))
    got = _fly(Plant(airframe=WEAK, battery=bat, backend="numba"))
    assert got == ref
    # and the factors act: the same commands fly elsewhere on the nominal airframe
    assert _fly(Plant(airframe=A, battery=bat, backend="numba"))[-1][0] != ref[-1][0]


def test_battery_power_follows_the_kd_factors():
    from sitl.battery import motor_power_w
    w = (200.0, 210.0, 190.0, 205.0)
    assert motor_power_w(w, 1e-7, 0.8, (1.0, 1.2, 0.8, 1.0)) == pytest.approx(
        (200.0 ** 3 + 1.2 * 210.0 ** 3 + 0.8 * 190.0 ** 3 + 205.0 ** 3) * 1e-7 / 0.8)


@pytest.mark.parametrize("backend", ["python", "numba"])
def test_batch_plant_follows_the_python_plant_with_factors(backend):
    if backend == "numba":
        pytest.importorskip("numba")
    from sitl.batch import BatchPlant
    p = Plant(airframe=WEAK, battery=None)
    b = BatchPlant.from_states([p.state] * 2, WEAK, backend=backend)
    for i in range(500):
        w = W_H * (1.05 + 0.05 * np.sin(0.01 * i + np.arange(4)))
        b.step(np.tile(w, (2, 1)), 0.002)
        p.step(list(w), 0.002)
    assert b.to_state(1).pos_ned_m == pytest.approx(p.state.pos_ned_m, abs=1e-9)
    assert b.to_state(0).euler_rad == pytest.approx(p.state.euler_rad, abs=1e-9)
    assert p.state.euler_rad[0] != 0.0         # the weak rotors roll it


def test_airframe_file_with_factors_and_the_mixer_refuses_them(tmp_path):
    f = tmp_path / "weak.toml"
    f.write_text("[airframe]\nmass_kg = 0.5\nrotor_kp_scale = [1, 1, 1, 0.85]\n")
    af = load_airframe(f)
    assert af.rotor_kp_scale == (1.0, 1.0, 1.0, 0.85) and af.rotor_kd_scale == (1.0,) * 4
    assert af.max_thrust_n == pytest.approx(3.85 * A.kp_n_s2_rad2 * 400.0 ** 2)
    with pytest.raises(ValueError, match="plant"):
        Mixer.from_airframe(af)
    for bad in ("rotor_kp_scale = [1, 1, 1]", "rotor_kp_scale = [1, 1, 1, 0]",
                "rotor_kd_scale = 1.0", "mass_kg = 'heavy'", "rotor_kp_scale = [1, 1, 1, nan]"):
        f.write_text(f"[airframe]\n{bad}\n")
        with pytest.raises(ValueError, match=str(f.name)):
            load_airframe(f)
