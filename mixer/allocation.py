"""Control effectiveness and allocation matrices, built from the rotor table.

Pure functions of the frame geometry (``vehicle.geometry``), the arm length and
Kt = Kd/Kp. Nothing here is typed by hand: each column is derived from one rotor's
position and spin, the way PX4's ``ActuatorEffectivenessRotors`` and RotorPy's
multirotor model do it.

Conventions (``vehicle.types``): body frame FRD; the control vector is
``u = [U1, τx, τy, τz]`` with U1 the total thrust along -z_b (N) and τ the body
torques (N·m). Rotor i sits at ``(x_i, y_i)`` and pushes with ``F_i`` (N) along
-z_b, so it contributes

    U1 += F_i
    τ  += r_i × (0, 0, -F_i) = (-y_i·F_i, +x_i·F_i, 0)
    τz += -spin_i·Kt·F_i            (drag reaction; spin +1 = clockwise from above)

For the thesis '+' frame this is thesis eq. 3-11 with the ERRATA correction
(yaw torque Kt·U4 with Kt = Kd/Kp), rewritten from the thesis's z-up body axes to
FRD: τx = d(F3 - F1), τy = d(F2 - F4), τz = Kt(-F1 + F2 - F3 + F4).
"""
from __future__ import annotations

import numpy as np

from vehicle.geometry import FrameGeometry

# Entries of the inverse smaller than this (relative to the largest entry) are
# LU round-off of exact zeros (e.g. the thrust column's share of roll on a '+'
# frame) and are snapped to 0.0 so symmetric frames give exactly symmetric mixes.
_SNAP_REL = 1e-14


def effectiveness_matrix(geometry: FrameGeometry, arm_m: float, kt_m: float) -> np.ndarray:
    """Control effectiveness B (4x4): ``[U1, τx, τy, τz] = B @ F``.

    Thesis eq. 3-11 (thrust and torques as functions of the four rotor forces),
    generalised to any rotor table and written in the FRD body frame.

    Parameters
    ----------
    geometry : FrameGeometry
        Rotor table: arm angle (deg, from +x_b towards +y_b) and spin of each rotor,
        in motor order 1..4.
    arm_m : float
        Distance from the centre of mass to each rotor hub d, m.
    kt_m : float
        Kt = Kd/Kp, yaw reaction torque per newton of rotor thrust, m (ERRATA eq. 3-11).

    Returns
    -------
    numpy.ndarray, shape (4, 4)
        Row 0: thrust (N per N), rows 1-3: torque about x_b, y_b, z_b (N·m per N).
        Column i: rotor i + 1.
    """
    b = np.zeros((4, 4))
    for i, rotor in enumerate(geometry.rotors):
        x_m, y_m = rotor.position_b_m(arm_m)
        b[0, i] = 1.0                       # U1 = ΣF_i
        b[1, i] = -y_m + 0.0                # τx = Σ -y_i·F_i (+0.0: no -0.0 entries)
        b[2, i] = x_m                       # τy = Σ +x_i·F_i
        b[3, i] = -rotor.spin * kt_m + 0.0  # τz = Σ -spin_i·Kt·F_i
    return b


def allocation_matrix(geometry: FrameGeometry, arm_m: float, kt_m: float) -> np.ndarray:
    """Allocation A = B⁻¹ (4x4): ``F = A @ [U1, τx, τy, τz]``.

    The inverse of thesis eq. 3-11 — what the thesis's model (eq. 3-13) needs to turn
    its control inputs back into rotor forces and speeds. Raises ``ValueError`` if the
    geometry cannot produce all four axes independently (singular B).

    Parameters as for :func:`effectiveness_matrix`. Returns rotor forces, N, per unit
    of [N, N·m, N·m, N·m]; row i: rotor i + 1.
    """
    b = effectiveness_matrix(geometry, arm_m, kt_m)
    if not np.all(np.isfinite(b)) or abs(np.linalg.det(b)) < 1e-300:
        raise ValueError(f"frame {geometry.name!r}: effectiveness matrix is singular")
    a = np.linalg.inv(b)
    scale = np.max(np.abs(a))
    a[np.abs(a) < _SNAP_REL * scale] = 0.0
    return a
