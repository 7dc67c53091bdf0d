"""ArduCopter's cascaded PID (fc.laws.cascaded_pid, ABS_ENABLE 0): its AC_PID against
ArduPilot's definition, its output scale, a roll step on the rigid body against the
linearised loop integrated by scipy, and closed-loop flights on both backends."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from fc.laws import tick as laws
from fc.laws.cascaded_pid import (CascadeGains, PidGains, ac_pid, full_output_torques,
                                  lowpass_alpha)
from fc.laws.layout import K_SLOTS, PID_INT, S_EPS1, S_PID_ROLL
from fc.params import ParamStore, controller_gains
from fcsim.closed_loop import SimConfig, position_tick, simulate
from mixer import Mixer
from sitl import Plant
from vehicle.airframe import THESIS_AIRFRAME
from vehicle.geometry import PLUS, X
from vehicle.types import PositionSetpoint, VehicleState

DT = 0.002
PID_PARAMS = {"ABS_ENABLE": 0}


def _pid_block(g: PidGains) -> list[float]:
    return [g.p, g.i, g.d, g.imax, g.fltt_hz, g.flte_hz, g.fltd_hz]


def test_ac_pid_is_arduPilots_update_all():
    P = _pid_block(PidGains(0.2, 0.5, 0.01, 0.3, 0.0, 0.0, 0.0))
    S = [0.0] * 5
    assert ac_pid(S, 0, P, 0, 1.0, 0.25, DT, False) == pytest.approx(0.2 * 0.75 + 0.5 * 0.75 * DT)
    out = [ac_pid(S, 0, P, 0, 1.0, 0.25, DT, False) for _ in range(2000)]
    assert S[3] == pytest.approx(0.3) and out[-1] == pytest.approx(0.2 * 0.75 + 0.3)  # IMAX
    S[3] = 0.1
    ac_pid(S, 0, P, 0, 1.0, 0.25, DT, True)           # at the limit: I holds ...
    assert S[3] == 0.1
    ac_pid(S, 0, P, 0, 0.0, 0.25, DT, True)           # ... unless the error shrinks it
    assert S[3] == pytest.approx(0.1 - 0.5 * 0.25 * DT)
    # ArduPilot's calc_lowpass_alpha_dt, and the derivative of the filtered error
    assert lowpass_alpha(DT, 20.0) == pytest.approx(DT / (DT + 1.0 / (2 * math.pi * 20.0)))
    assert lowpass_alpha(DT, 0.0) == 1.0
    P = _pid_block(PidGains(0.0, 0.0, 1.0, 0.0))
    S = [0.0] * 5
    ac_pid(S, 0, P, 0, 0.0, 0.0, DT, False)
    assert ac_pid(S, 0, P, 0, 0.0, -0.01, DT, False) == pytest.approx(0.01 / DT)


def test_a_full_output_is_half_the_thrust_range_across_the_frame():
    a = THESIS_AIRFRAME
    f_max = a.max_thrust_n / 4.0
    roll, pitch, yaw = full_output_torques(PLUS, a.arm_m, a.kt_m, a.max_thrust_n)
    assert roll == pytest.approx(a.arm_m * f_max) and pitch == pytest.approx(roll)
    assert yaw == pytest.approx(2.0 * a.kt_m * f_max)
    x_roll, _, _ = full_output_torques(X, a.arm_m, a.kt_m, a.max_thrust_n)
    assert x_roll == pytest.approx(math.sqrt(2.0) * a.arm_m * f_max)


def _roll_step_flight(step_rad: float, duration_s: float):
    """fly_attitude (ALT_HOLD's kernel call) with ABS_ENABLE 0 on the rigid body hovering
    at 5 m: a roll step; the roll angle at each tick."""
    a = THESIS_AIRFRAME
    gains = controller_gains(ParamStore(overrides=PID_PARAMS))
    mixer = Mixer.from_airframe(a)
    P = laws.pack_params(gains, a, mixer.max_thrust_n, DT).tolist()
    M = list(mixer._m)
    S = laws.new_state().tolist()
    w = a.hover_omega_rad_s
    plant = Plant("rigid_body", a, initial=VehicleState(0.0, pos_ned_m=(0.0, 0.0, -5.0),
                                                       rotor_omega_rad_s=(w,) * 4),
                  sensors=False)
    laws.init_state(S, -5.0, 0.0, 0.0, 0.0)
    roll, lim = [], 0
    for _ in range(int(round(duration_s / DT))):
        s = plant.state
        (pn, pe, pd), (vn, ve, vd) = s.pos_ned_m, s.vel_ned_m_s
        r = laws.fly_attitude(S, P, M, pn, pe, pd, vn, ve, vd, *s.euler_rad, *s.rates_b_rad_s,
                              step_rad, 0.0, 0.0, True, 5.0, False, 0.0, lim)
        lim = r[13]
        roll.append(s.euler_rad[0])
        plant.step((r[1], r[2], r[3], r[4]), DT)
    assert S[S_EPS1:S_EPS1 + 5] == [0.0] * 5          # no estimate moves
    return np.array(roll), gains.cascade, P


def test_a_small_roll_step_follows_the_linearised_loop_scipy_integrates():
    step = 0.05
    roll, g, P = _roll_step_flight(step, 1.5)
    a, tau_full = THESIS_AIRFRAME, P[laws.P_TAU_ROLL]
    wn, wt, wd = P[laws.P_ATT_WN], 2 * math.pi * g.roll.fltt_hz, 2 * math.pi * g.roll.fltd_hz
    kp, ki, kd, pa = g.roll.p, g.roll.i, g.roll.d, g.angle_roll_p

    def xdot(x, r):
        """The continuous loop: command filter, angle P, rate PID with its target and
        derivative filters, the motors' lag on the torque, the roll inertia."""
        ff, fr, tg, it, df, tq, phi, p = x
        rate_t = fr + pa * (ff - phi)
        tg_dot = wt * (rate_t - tg)
        err = tg - p
        p_dot = tq / a.ix_kg_m2
        df_dot = wd * ((tg_dot - p_dot) - df)
        u = kp * err + it + kd * df
        return [fr, wn * wn * (r - ff) - 2 * wn * fr, tg_dot, ki * err, df_dot,
                (u * tau_full - tq) / a.motor_tau_s, p, p_dot]

    n = 8
    A = np.array([xdot(np.eye(n)[j], 0.0) for j in range(n)]).T
    B = np.array(xdot(np.zeros(n), 1.0)).reshape(n, 1)
    C = np.eye(n)[6:7]
    t = np.arange(len(roll)) * DT
    _, y, _ = signal.lsim(signal.StateSpace(A, B, C, np.zeros((1, 1))), step * np.ones_like(t), t)
    assert np.max(np.abs(roll - y)) < 0.03 * step, np.max(np.abs(roll - y))
    assert abs(roll[-1] - step) < 0.01 * step                      # and it gets there


def test_abs_enable_0_flies_the_pid_in_the_position_loop_on_both_backends():
    sp0 = PositionSetpoint((0.0, 0.0, -5.0), yaw_rad=0.0)
    sp1 = PositionSetpoint((5.0, 0.0, -5.0), yaw_rad=0.5)
    gains = controller_gains(ParamStore(overrides=PID_PARAMS))
    assert not gains.backstepping and gains.cascade == CascadeGains()
    logs = {}
    for backend in ("python", "numba"):
        if backend == "numba":
            pytest.importorskip("numba")
        cfg = SimConfig(fc_backend=backend, plant_backend=backend)
        logs[backend] = simulate(cfg, position_tick(cfg, gains, lambda t: sp0 if t < 6 else sp1),
                                 16.0).columns
    log = logs["python"]
    assert all(np.array_equal(log[k], logs["numba"][k]) for k in log)
    assert abs(-log["d"][-1] - 5.0) < 0.02 and abs(log["n"][-1] - 5.0) < 0.05
    assert abs(log["yaw"][-1] - 0.5) < 0.02
    assert np.all(log["eps1"] == 0.0) and np.all(log["eta"] == 0.0)
    bs = simulate(cfg, position_tick(cfg, controller_gains(ParamStore()),
                                     lambda t: sp0 if t < 6 else sp1), 16.0).columns
    assert not np.array_equal(bs["roll"], log["roll"])              # another law flew


def test_the_pid_integrators_start_from_zero_at_engagement():
    S = laws.new_state()
    S[S_PID_ROLL + PID_INT] = 0.4
    laws.init_state(S, -1.0, 0.0, 0.0, 0.0)
    assert not S[S_PID_ROLL:].any() and K_SLOTS == 7
