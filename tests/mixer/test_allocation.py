"""Geometry -> effectiveness / allocation matrices (mixer.allocation).

Expected matrices are written out by hand from the rotor positions, not computed
by the code under test.
"""
import math

import numpy as np
import pytest

from mixer import allocation_matrix, effectiveness_matrix
from vehicle.airframe import THESIS_AIRFRAME
from vehicle.geometry import PLUS, X, FrameGeometry, Rotor

D = THESIS_AIRFRAME.arm_m
KT = THESIS_AIRFRAME.kt_m


def test_kt_is_kd_over_kp():
    assert KT == pytest.approx(3.232e-7 / 2.9842e-5, rel=1e-15)


def test_plus_matches_thesis_eq_3_11_in_frd():
    # thesis eq. 3-11 (ERRATA) in FRD: U1 = ΣF, τx = d(F3-F1), τy = d(F2-F4),
    # τz = Kt(-F1+F2-F3+F4)
    expected = np.array([
        [1.0, 1.0, 1.0, 1.0],
        [-D, 0.0, D, 0.0],
        [0.0, D, 0.0, -D],
        [-KT, KT, -KT, KT],
    ])
    np.testing.assert_allclose(effectiveness_matrix(PLUS, D, KT), expected, rtol=0, atol=1e-15)


def test_x_matches_independent_derivation():
    # ArduCopter QUAD/X: 1 front-right CCW, 2 back-left CCW, 3 front-left CW,
    # 4 back-right CW; s = d/√2. Roll (right side down) needs more thrust on the left
    # (y < 0), pitch (nose up) more on the front; CCW rotors push the body CW (+yaw).
    s = D / math.sqrt(2.0)
    expected = np.array([
        [1.0, 1.0, 1.0, 1.0],
        [-s, s, s, -s],
        [s, -s, s, -s],
        [KT, KT, -KT, -KT],
    ])
    np.testing.assert_allclose(effectiveness_matrix(X, D, KT), expected, rtol=0, atol=1e-15)


@pytest.mark.parametrize("geometry", [PLUS, X], ids=lambda g: g.name)
def test_allocation_times_effectiveness_is_identity(geometry):
    a = allocation_matrix(geometry, D, KT)
    b = effectiveness_matrix(geometry, D, KT)
    np.testing.assert_allclose(a @ b, np.eye(4), atol=1e-14)
    np.testing.assert_allclose(b @ a, np.eye(4), atol=1e-14)


def test_plus_allocation_written_out():
    # inverse of the '+' matrix by hand: F1 = U1/4 - τx/(2d) - τz/(4Kt), ...
    expected = np.array([
        [0.25, -1 / (2 * D), 0.0, -1 / (4 * KT)],
        [0.25, 0.0, 1 / (2 * D), 1 / (4 * KT)],
        [0.25, 1 / (2 * D), 0.0, -1 / (4 * KT)],
        [0.25, 0.0, -1 / (2 * D), 1 / (4 * KT)],
    ])
    np.testing.assert_allclose(allocation_matrix(PLUS, D, KT), expected, rtol=1e-13, atol=0)


def test_allocation_matches_numpy_solve():
    b = effectiveness_matrix(X, D, KT)
    u = np.array([4.8, 0.05, -0.02, 0.003])
    np.testing.assert_allclose(allocation_matrix(X, D, KT) @ u, np.linalg.solve(b, u), rtol=1e-13)


def test_matrix_follows_the_table_not_a_hand_copy():
    # rotate the '+' frame by 45°: must equal the 'x' entries for the same spins
    rotated = FrameGeometry("rot", tuple(Rotor(r.angle_deg - 45.0, r.spin) for r in PLUS.rotors))
    b = effectiveness_matrix(rotated, D, KT)
    s = D / math.sqrt(2.0)
    np.testing.assert_allclose(b[1], [-s, s, s, -s], atol=1e-15)
    np.testing.assert_allclose(b[2], [s, s, -s, -s], atol=1e-15)


def test_singular_geometry_rejected():
    coaxial = FrameGeometry("bad", (Rotor(0.0, 1), Rotor(0.0, -1), Rotor(180.0, 1), Rotor(180.0, -1)))
    with pytest.raises(ValueError):
        allocation_matrix(coaxial, D, KT)
