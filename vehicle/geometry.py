"""Rotor layouts as data: where each rotor sits and which way it spins.

Shared by the mixer (which builds its allocation matrix from it) and the plant
(which sums each rotor's force and torque from it), so both use one table.

Body frame FRD. ``spin = +1``: the rotor turns clockwise seen from above (its
angular velocity points along +z_b, down); its drag reaction on the body is then
``-Kd·ω²`` about +z_b. ``spin = -1``: counter-clockwise, reaction ``+Kd·ω²``.

'+' frame (``PLUS``) follows the thesis numbering, derived from eq. 3-11
(T = [d(F3-F1), d(F4-F2), Kt(F1-F2+F3-F4)] in the thesis's z-up body frame, which
is roll +d(F3-F1), pitch +d(F2-F4), yaw Kt(-F1+F2-F3+F4) in FRD):

    motor 1: right (+y_b), spins CW      motor 2: front (+x_b), spins CCW
    motor 3: left  (-y_b), spins CW      motor 4: back  (-x_b), spins CCW

'x' frame (``X``) uses ArduCopter's QUAD/X motor order (so SERVO_OUTPUT_RAW means
the same as on a real ArduCopter): 1 front-right CCW, 2 back-left CCW,
3 front-left CW, 4 back-right CW.
"""
from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Rotor:
    """One rotor: direction of its arm (angle from +x_b towards +y_b, deg) and spin (+1 CW, -1 CCW)."""

    angle_deg: float
    spin: int

    def position_b_m(self, arm_m: float) -> tuple[float, float]:
        """(x_b, y_b) of the rotor hub, m, for an arm length arm_m."""
        a = math.radians(self.angle_deg)
        x, y = arm_m * math.cos(a), arm_m * math.sin(a)
        # snap the float noise of cos(90°) etc. so '+' frame entries are exact zeros
        return (0.0 if abs(x) < 1e-15 else x, 0.0 if abs(y) < 1e-15 else y)


@dataclass(frozen=True, slots=True)
class FrameGeometry:
    name: str
    rotors: tuple[Rotor, Rotor, Rotor, Rotor]


PLUS = FrameGeometry("plus", (Rotor(90.0, +1), Rotor(0.0, -1), Rotor(-90.0, +1), Rotor(180.0, -1)))
X = FrameGeometry("x", (Rotor(45.0, -1), Rotor(-135.0, -1), Rotor(-45.0, +1), Rotor(135.0, +1)))

FRAMES: dict[str, FrameGeometry] = {PLUS.name: PLUS, X.name: X}


def frame_by_name(name: str) -> FrameGeometry:
    try:
        return FRAMES[name]
    except KeyError:
        raise ValueError(f"unknown frame {name!r}; known: {sorted(FRAMES)}") from None
