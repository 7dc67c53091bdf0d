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

_BIG = 1e100                      # pre-scale bound for absurd finite inputs (N, N·m)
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

    @classmethod
    def from_airframe(cls, airframe: Airframe, geometry: FrameGeometry = PLUS,
                      ideal: bool = False) -> "Mixer":
        """Build the mixer for ``airframe`` (Kp, Kt = Kd/Kp, d, ω limits) on ``geometry``.

        The mixer is the controller's model: one Kp and one Kd for every rotor. An airframe
        with per-rotor factors (``rotor_kp_scale``, ``rotor_kd_scale``) describes a plant
        and is refused (ValueError) rather than silently flown as a nominal one.
        """
        if not airframe.uniform_rotors:
            raise ValueError("per-rotor factors (rotor_kp_scale, rotor_kd_scale) describe a "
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
        the module docstring. Ideal mode: ω = sign(F)·sqrt(|F|/Kp), no limits.
        """
        t = u.thrust_n
        tx, ty, tz = u.torque_b_nm
        if not (math.isfinite(t) and math.isfinite(tx) and math.isfinite(ty)
                and math.isfinite(tz)):
            return self._mix_nonfinite(u)
        if self.ideal:
            forces = self._alloc(t, tx, ty, tz)
            omega = self.forces_to_speeds(forces)
            achieved = self.forces_to_control(self.speeds_to_forces(omega), u.time_s)
            return MotorCommand(time_s=u.time_s, omega_rad_s=omega, limits=NO_LIMITS,
                                achieved=achieved)
        # keep absurd finite inputs from overflowing (they saturate and are flagged anyway)
        m = max(abs(tx), abs(ty))
        if m > _BIG:
            tx, ty = tx * (_BIG / m), ty * (_BIG / m)
        tz = min(_BIG, max(-_BIG, tz))
        t = min(_BIG, max(-_BIG, t))
        f1, f2, f3, f4 = self._alloc(t, tx, ty, tz)                  # F = A·u
        lo, hi = self.f_min_n, self.f_max_n
        if lo <= f1 <= hi and lo <= f2 <= hi and lo <= f3 <= hi and lo <= f4 <= hi:
            # common case: the exact solution fits; ω = sqrt(F/Kp), clip is round-off only
            return self._mix_unsaturated(u.time_s, f1, f2, f3, f4)
        return self._mix_saturated(u.time_s, t, tx, ty, tz, NO_LIMITS)

    def _mix_unsaturated(self, time_s: float, f1: float, f2: float, f3: float,
                         f4: float) -> MotorCommand:
        """Fast path of ``mix`` when F = A·u is inside [F_min, F_max] on every rotor.

        ω_i = sqrt(F_i/Kp) clipped to [ω_min, ω_max] (round-off only), and the achieved
        output B·(Kp·ω·|ω|); the same arithmetic, in the same order, as
        ``speeds_to_forces`` and ``forces_to_control``, written out on locals.
        """
        kp, w_lo, w_hi = self.kp_n_s2_rad2, self.omega_min_rad_s, self.omega_max_rad_s
        sqrt = math.sqrt
        w1 = min(w_hi, max(w_lo, sqrt(f1 / kp)))
        w2 = min(w_hi, max(w_lo, sqrt(f2 / kp)))
        w3 = min(w_hi, max(w_lo, sqrt(f3 / kp)))
        w4 = min(w_hi, max(w_lo, sqrt(f4 / kp)))
        # realised forces F_i = Kp·ω_i·|ω_i| (ω_i >= ω_min >= 0 here)
        g1, g2, g3, g4 = kp * w1 * abs(w1), kp * w2 * abs(w2), kp * w3 * abs(w3), kp * w4 * abs(w4)
        b0, b1, b2, b3 = self._b
        achieved = ControlOutput(
            time_s,
            b0[0] * g1 + b0[1] * g2 + b0[2] * g3 + b0[3] * g4,
            (b1[0] * g1 + b1[1] * g2 + b1[2] * g3 + b1[3] * g4,
             b2[0] * g1 + b2[1] * g2 + b2[2] * g3 + b2[3] * g4,
             b3[0] * g1 + b3[1] * g2 + b3[2] * g3 + b3[3] * g4))
        return MotorCommand(time_s, (w1, w2, w3, w4), NO_LIMITS, achieved)

    def _c_interval(self, k: float, s: list[float], q: list[float]) -> tuple[float, float]:
        """Collective thrusts c (N) for which some yaw scale m in [0, 1] is feasible.

        Rotor i (forces divided by its thrust share c0_i): L_i <= c + k·s_i + m·q_i <= H_i.
        m is eliminated by Fourier-Motzkin: every (lower bound on m, upper bound on m)
        pair gives one linear inequality in c. Returns (c_min, c_max); empty if c_min > c_max.
        """
        lows: list[tuple[float, float]] = [(0.0, 0.0)]     # m >= const + coef·c
        ups: list[tuple[float, float]] = [(1.0, 0.0)]      # m <= const + coef·c
        c_min, c_max = -math.inf, math.inf
        for i in range(4):
            a_i = self._l[i] - k * s[i]
            b_i = self._h[i] - k * s[i]
            qi = q[i]
            if qi > 0.0:
                lows.append((a_i / qi, -1.0 / qi))
                ups.append((b_i / qi, -1.0 / qi))
            elif qi < 0.0:
                lows.append((b_i / qi, -1.0 / qi))
                ups.append((a_i / qi, -1.0 / qi))
            else:
                c_min, c_max = max(c_min, a_i), min(c_max, b_i)
        for l_const, l_coef in lows:
            for u_const, u_coef in ups:
                coef, rhs = l_coef - u_coef, u_const - l_const     # coef·c <= rhs
                if coef > 0.0:
                    c_max = min(c_max, rhs / coef)
                elif coef < 0.0:
                    c_min = max(c_min, rhs / coef)
                elif rhs < 0.0:
                    return math.inf, -math.inf
        return c_min, c_max

    def _mix_saturated(self, time_s: float, t: float, tx: float, ty: float, tz: float,
                       forced: MixerLimits) -> MotorCommand:
        """Lexicographic desaturation: max roll/pitch scale k, then collective c nearest
        the demand, then max yaw scale m (see module docstring)."""
        lo, hi = self.f_min_n, self.f_max_n
        a, c0 = self._a, self._c0
        # only reached when the exact solution does not fit (or the input was non-finite)
        # per-rotor parts divided by the rotor's thrust share: s roll/pitch, q yaw
        s = [(a[i][1] * tx + a[i][2] * ty) / c0[i] for i in range(4)]
        q = [a[i][3] * tz / c0[i] for i in range(4)]
        if max(abs(qi) for qi in q) <= 1e-12 * self._h[0]:
            q = [0.0, 0.0, 0.0, 0.0]      # negligible yaw (e.g. subnormal): realised by rounding
        # 1. roll/pitch scale k: 1 if some (c, m) fits, else the largest k that fits
        #    with m = 0 (exact for '+' and 'x': yaw moves each opposite/diagonal
        #    pair together, so it cannot widen the roll/pitch envelope)
        k = 1.0
        c_lo, c_hi = self._c_interval(1.0, s, q)
        if c_lo > c_hi:
            # max_i (L_i - k·s_i) <= min_j (H_j - k·s_j)  ->  k <= (H_j - L_i)/(s_j - s_i)
            for i in range(4):
                for j in range(4):
                    ds = s[j] - s[i]
                    if ds > 0.0:
                        k = min(k, (self._h[j] - self._l[i]) / ds)
            # 1e-12 below the exact limit so the interval below is not emptied by rounding
            k = max(0.0, k * (1.0 - 1e-12))
            c_lo, c_hi = self._c_interval(k, s, q)
            if not c_lo <= c_hi:
                # round-off at the exact limit k: use the m = 0 interval, which is
                # non-empty by construction of k (up to rounding: then its midpoint)
                c_lo = max(self._l[i] - k * s[i] for i in range(4))
                c_hi = min(self._h[i] - k * s[i] for i in range(4))
                if not c_lo <= c_hi:
                    c_lo = c_hi = 0.5 * (c_lo + c_hi)
        # 2. collective: as demanded if some yaw scale allows it, else the nearest
        c = min(c_hi, max(c_lo, t))
        # 3. yaw scale m: the largest in [0, 1] with L_i <= c + k·s_i + m·q_i <= H_i
        m, m_low = 1.0, 0.0
        for i in range(4):
            base, qi = c + k * s[i], q[i]
            if qi > 0.0:
                m = min(m, (self._h[i] - base) / qi)
                m_low = max(m_low, (self._l[i] - base) / qi)
            elif qi < 0.0:
                m = min(m, (self._l[i] - base) / qi)
                m_low = max(m_low, (self._h[i] - base) / qi)
        m = min(1.0, max(m_low, m, 0.0))
        f = [c0[i] * (c + k * s[i] + m * q[i]) for i in range(4)]
        # 4. final clip (round-off only) and speeds ω = sqrt(F/Kp)
        kp = self.kp_n_s2_rad2
        w_lo, w_hi = self.omega_min_rad_s, self.omega_max_rad_s
        omega = tuple(min(w_hi, max(w_lo, math.sqrt(min(hi, max(lo, fi)) / kp))) for fi in f)
        if not all(math.isfinite(w) for w in omega):     # belt and braces
            omega = (w_lo, w_lo, w_lo, w_lo)
            forced = _ALL_LIMITS
        if forced is _ALL_LIMITS:
            limits = _ALL_LIMITS
        elif c == t and k == 1.0 and m == 1.0:
            limits = NO_LIMITS
        else:
            limits = MixerLimits(thrust_high=c < t, thrust_low=c > t,
                                 roll_pitch=k < 1.0, yaw=m < 1.0)
        achieved = self.forces_to_control(self.speeds_to_forces(omega), time_s)
        return MotorCommand(time_s=time_s, omega_rad_s=omega, limits=limits,  # type: ignore[arg-type]
                            achieved=achieved)

    def _mix_nonfinite(self, u: ControlOutput) -> MotorCommand:
        """Safe output for NaN/inf input: zero torque, finite thrust kept (else 0 N), all flags."""
        t = u.thrust_n
        t = t if math.isfinite(t) else 0.0
        t = min(_BIG, max(-_BIG, t))
        if self.ideal:
            omega = self.forces_to_speeds(self._alloc(t, 0.0, 0.0, 0.0))
            achieved = self.forces_to_control(self.speeds_to_forces(omega), u.time_s)
            return MotorCommand(time_s=u.time_s, omega_rad_s=omega, limits=_ALL_LIMITS,
                                achieved=achieved)
        return self._mix_saturated(u.time_s, t, 0.0, 0.0, 0.0, _ALL_LIMITS)
