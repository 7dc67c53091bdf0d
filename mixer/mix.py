"""The mixer: ControlOutput (U1 in N, body torques in N·m) -> rotor speeds (rad/s).

``Mixer`` is built once from a frame geometry and an airframe; ``Mixer.mix`` is the
500 Hz hot path and works on plain Python floats (no numpy per call).

Desaturation priority (saturated mode), highest first — see ``docs/mixer.md``:

1. **Roll/pitch torque.** Kept exactly whenever the spread of rotor forces they
   need fits between the force limits. To make it fit, the collective thrust is
   shifted (down at full throttle, up near idle). Only if the spread itself is
   wider than [F_min, F_max] are τx and τy scaled down together (direction kept)
   and the collective centred. ArduPilot ``AP_MotorsMatrix::output_armed_stabilizing``
   (roll/pitch first, throttle adjusted "to give priority to roll/pitch", rpy_scale
   when even that fails) and PX4's sequential desaturation in airmode "roll/pitch".
2. **Collective thrust.** As close to the demand as step 1 allows (using any
   yaw scale that helps); clamped to the motors' range.
3. **Yaw torque.** Scaled down to the headroom left by 1 and 2; it never moves
   thrust or roll/pitch (PX4 ``mixYaw``: yaw is desaturated along its own
   direction only; ArduPilot ``yaw_allowed``).

This is the lexicographic optimum of (k, -|c - U1|, m) over
F_i = a_i0·c + k·(roll/pitch part) + m·(yaw part) in [F_min, F_max]; the tests
check it against scipy's linprog. If the exact solution fits, it is used as is.

Why: roll/pitch keep the vehicle upright and are what every other axis acts
through; a short thrust error is absorbed by the altitude loop; a yaw error is the
least harmful (drag torque is weak, Kt ≈ 1 cm, so yaw authority is small anyway).

Limits hit are reported in ``MixerLimits``: ``thrust_high`` (achieved thrust below
demand), ``thrust_low`` (above demand), ``roll_pitch`` (τx, τy scaled), ``yaw``
(τz scaled). ``MotorCommand.achieved`` holds the ControlOutput the speeds really
produce, for anti-windup.

Non-finite input (NaN or ±inf in any component) never raises: torques are taken
as zero, a finite thrust is kept (clamped to the motor range), a non-finite thrust
as 0 N (all rotors at omega_min), and *all four* limit flags are set, so the
controller freezes every adaptation and integrator. Finite torques beyond
1e100 N·m are pre-scaled (direction kept) so no intermediate overflows; they
saturate and are flagged anyway.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

from vehicle.airframe import Airframe
from vehicle.geometry import PLUS, FrameGeometry
from vehicle.types import NO_LIMITS, ControlOutput, MixerLimits, MotorCommand

from .allocation import allocation_matrix, effectiveness_matrix
from .kernel import BIG as _BIG
from .kernel import L_ROLL_PITCH, L_THRUST_HIGH, L_THRUST_LOW, L_YAW, mix, pack_mixer
_ALL_LIMITS = MixerLimits(thrust_high=True, thrust_low=True, roll_pitch=True, yaw=True)


@dataclass(frozen=True, slots=True)
class Mixer:
    """Rotor-speed mixer for one frame and airframe.

    Parameters
    ----------
    geometry : FrameGeometry
        Rotor table (``vehicle.geometry.PLUS`` or ``X``), motor order 1..4.
    arm_m : float
        Arm length d, m.
    kt_m : float
        Kt = Kd/Kp, m.
    kp_n_s2_rad2 : float
        Thrust coefficient Kp, F = Kp·ω², N/(rad/s)².
    omega_min_rad_s, omega_max_rad_s : float
        Rotor speed limits, rad/s (ignored when ``ideal``).
    ideal : bool
        True: ideal, reversible, unbounded actuator for reproducing the thesis —
        no saturation, signed speeds with F = Kp·ω·|ω|, no limit ever flagged
        (except for non-finite input, see module docstring).
    """

    geometry: FrameGeometry
    arm_m: float
    kt_m: float
    kp_n_s2_rad2: float
    omega_min_rad_s: float
    omega_max_rad_s: float
    ideal: bool = False
    # derived, plain floats: a[i][j] allocation (F_i per u_j), b[j][i] effectiveness
    _a: tuple[tuple[float, ...], ...] = field(init=False, repr=False, compare=False)
    _b: tuple[tuple[float, ...], ...] = field(init=False, repr=False, compare=False)
    _c0: tuple[float, ...] = field(init=False, repr=False, compare=False)  # thrust shares
    _l: tuple[float, ...] = field(init=False, repr=False, compare=False)   # F_min / c0_i
    _h: tuple[float, ...] = field(init=False, repr=False, compare=False)   # F_max / c0_i
    f_min_n: float = field(init=False)
    f_max_n: float = field(init=False)
    # the kernel's parameter array (mixer.kernel.pack_mixer), as a list of floats for Python
    _m: list = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not (self.kp_n_s2_rad2 > 0.0 and math.isfinite(self.kp_n_s2_rad2)):
            raise ValueError("kp_n_s2_rad2 must be finite and > 0")
        if not self.ideal and not (0.0 <= self.omega_min_rad_s < self.omega_max_rad_s
                                   and math.isfinite(self.omega_max_rad_s)):
            raise ValueError("need 0 <= omega_min_rad_s < omega_max_rad_s < inf")
        a = allocation_matrix(self.geometry, self.arm_m, self.kt_m)
        b = effectiveness_matrix(self.geometry, self.arm_m, self.kt_m)
        if not self.ideal and not all(a[i, 0] > 0.0 for i in range(4)):
            raise ValueError("every rotor must take a positive share of the thrust")
        object.__setattr__(self, "_a", tuple(tuple(float(v) for v in row) for row in a))
        object.__setattr__(self, "_b", tuple(tuple(float(v) for v in row) for row in b))
        kp = self.kp_n_s2_rad2
        object.__setattr__(self, "f_min_n", kp * self.omega_min_rad_s**2)   # F = Kp·ω²
        object.__setattr__(self, "f_max_n", kp * self.omega_max_rad_s**2)
        if not self.ideal:
            c0 = tuple(self._a[i][0] for i in range(4))
            object.__setattr__(self, "_c0", c0)
            object.__setattr__(self, "_l", tuple(self.f_min_n / c for c in c0))
            object.__setattr__(self, "_h", tuple(self.f_max_n / c for c in c0))
        object.__setattr__(self, "_m", pack_mixer(self).tolist())

    @classmethod
    def from_airframe(cls, airframe: Airframe, geometry: FrameGeometry = PLUS,
                      ideal: bool = False) -> "Mixer":
        """Build the mixer for ``airframe`` (Kp, Kt = Kd/Kp, d, ω limits) on ``geometry``.

        The mixer is the controller's model: one Kp and one Kd for every rotor. An airframe
        with per-rotor factors (``rotor_kp_scale``, ``rotor_kd_scale``) describes a plant
        and is refused (ValueError) rather than silently flown as a nominal one.
        """
        if not airframe.uniform_rotors:
            raise ValueError("per-rotor factors (rotor_kp_scale, rotor_kd_scale) and a centre "
                             "of mass off the frame's centre (cg_x_m, cg_y_m) describe a "
                             "plant, not the controller's model: give that airframe to the "
                             "plant (fc-sim --plant-airframe) and keep a nominal one for the "
                             "controller (--airframe)")
        return cls(geometry=geometry, arm_m=airframe.arm_m, kt_m=airframe.kt_m,
                   kp_n_s2_rad2=airframe.kp_n_s2_rad2,
                   omega_min_rad_s=airframe.omega_min_rad_s,
                   omega_max_rad_s=airframe.omega_max_rad_s, ideal=ideal)

    @property
    def max_thrust_n(self) -> float:
        """The largest collective thrust the rotors can give with no torque, N (every rotor
        at omega_max for the symmetric frames; inf for the ideal actuator)."""
        return math.inf if self.ideal else min(self._h)

    # ------------------------------------------------------------------ exact chain
    def control_to_forces(self, u: ControlOutput) -> tuple[float, float, float, float]:
        """Unsaturated rotor forces F = A·[U1, τx, τy, τz], N (thesis eq. 3-11 inverted)."""
        tx, ty, tz = u.torque_b_nm
        return self._alloc(u.thrust_n, tx, ty, tz)

    def forces_to_speeds(self, forces: Sequence[float]) -> tuple[float, float, float, float]:
        """ω_i = sign(F_i)·sqrt(|F_i|/Kp), rad/s (= sqrt(F/Kp) for F >= 0). No limits."""
        kp = self.kp_n_s2_rad2
        return tuple(math.copysign(math.sqrt(abs(f) / kp), f) for f in forces)  # type: ignore[return-value]

    def speeds_to_forces(self, omega: Sequence[float]) -> tuple[float, float, float, float]:
        """F_i = Kp·ω_i·|ω_i|, N (= Kp·ω² for the non-negative speeds of a real motor)."""
        kp = self.kp_n_s2_rad2
        return tuple(kp * w * abs(w) for w in omega)  # type: ignore[return-value]

    def forces_to_control(self, forces: Sequence[float], time_s: float) -> ControlOutput:
        """[U1, τx, τy, τz] = B·F (thrust N, torques N·m), thesis eq. 3-11."""
        f1, f2, f3, f4 = forces
        b0, b1, b2, b3 = self._b
        return ControlOutput(
            time_s=time_s,
            thrust_n=b0[0] * f1 + b0[1] * f2 + b0[2] * f3 + b0[3] * f4,
            torque_b_nm=(b1[0] * f1 + b1[1] * f2 + b1[2] * f3 + b1[3] * f4,
                         b2[0] * f1 + b2[1] * f2 + b2[2] * f3 + b2[3] * f4,
                         b3[0] * f1 + b3[1] * f2 + b3[2] * f3 + b3[3] * f4))

    def _alloc(self, t: float, tx: float, ty: float, tz: float) -> tuple[float, float, float, float]:
        a0, a1, a2, a3 = self._a
        return (a0[0] * t + a0[1] * tx + a0[2] * ty + a0[3] * tz,
                a1[0] * t + a1[1] * tx + a1[2] * ty + a1[3] * tz,
                a2[0] * t + a2[1] * tx + a2[2] * ty + a2[3] * tz,
                a3[0] * t + a3[1] * tx + a3[2] * ty + a3[3] * tz)

    # ------------------------------------------------------------------ hot path
    def mix(self, u: ControlOutput) -> MotorCommand:
        """Rotor speed commands (rad/s, motor order 1..4) realising ``u`` as well as possible.

        Never raises for a ControlOutput of floats. Saturated mode: every speed is
        finite and in [omega_min, omega_max]; desaturation priority and flags as in
        the module docstring (the arithmetic is ``mixer.kernel.mix``, the same function
        the compiled flight-controller tick calls). Ideal mode: ω = sign(F)·sqrt(|F|/Kp),
        no limits.
        """
        t = u.thrust_n
        tx, ty, tz = u.torque_b_nm
        if self.ideal:
            return self._mix_ideal(u.time_s, t, tx, ty, tz)
        r = mix(self._m, t, tx, ty, tz)
        time_s = u.time_s
        return MotorCommand(time_s, (r[1], r[2], r[3], r[4]), LIMITS_BY_CODE[r[9]],
                            ControlOutput(time_s, r[5], (r[6], r[7], r[8])))

    def _mix_ideal(self, time_s: float, t: float, tx: float, ty: float,
                   tz: float) -> MotorCommand:
        """The ideal actuator: F = A·u, signed speeds, no limits; non-finite input as the
        saturated mixer takes it (zero torque, a finite thrust kept, else 0 N), all flags."""
        limits = NO_LIMITS
        if not (math.isfinite(t) and math.isfinite(tx) and math.isfinite(ty)
                and math.isfinite(tz)):
            t = t if math.isfinite(t) else 0.0
            t = min(_BIG, max(-_BIG, t))
            tx = ty = tz = 0.0
            limits = _ALL_LIMITS
        omega = self.forces_to_speeds(self._alloc(t, tx, ty, tz))
        achieved = self.forces_to_control(self.speeds_to_forces(omega), time_s)
        return MotorCommand(time_s=time_s, omega_rad_s=omega, limits=limits, achieved=achieved)


# the kernels' limits bit mask -> MixerLimits (0 is NO_LIMITS itself)
LIMITS_BY_CODE = tuple(
    NO_LIMITS if code == 0 else
    MixerLimits(thrust_high=bool(code & L_THRUST_HIGH), thrust_low=bool(code & L_THRUST_LOW),
                roll_pitch=bool(code & L_ROLL_PITCH), yaw=bool(code & L_YAW))
    for code in range(16))


def limits_code(limits: MixerLimits) -> int:
    """MixerLimits -> the kernels' bit mask."""
    return ((L_THRUST_HIGH if limits.thrust_high else 0)
            | (L_THRUST_LOW if limits.thrust_low else 0)
            | (L_ROLL_PITCH if limits.roll_pitch else 0) | (L_YAW if limits.yaw else 0))
