"""Linear stability margins at hover, per axis and controller (python-control).

The controller is not written down again for this: its tick (``fc.laws.tick.fly_attitude``,
the one source the vehicle flies) is linearised numerically at hover. One tick maps the
laws' memory S and the measurement y of the axis (angle and rate, or altitude and climb
rate) to the new memory and the command u (torque, or thrust):

    S⁺ = Ac·S + Bc·y,   u = Cc·S + Dc·y          (central differences, 1e-6)

which is exact for the linear parts and is the linearisation of the rest (the thesis's
estimates move with products of errors and the state, so at a level hover they drop out,
except the altitude ones, whose regressor is the altitude itself). The plant of the axis
at hover is the rigid body's: the motors' first-order lag on the torque (or thrust) and
the inertia (or mass), discretised with a zero-order hold over the tick. The loop is
broken at the actuator: L(z) = −C(z)·G(z), and ``control.margin`` gives its gain margin
(how many times the loop gain can grow before instability; ∞: never), phase margin and
their crossover frequencies. The controller's memory that the axis's loop neither drives
nor reads (the other axes' filters and estimates, the targets kept for logging) is taken
out first (``loop_states``): the altitude estimates, for one, run open loop while the
roll axis is linearised alone.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fc.laws import tick as laws
from fc.params import ParamStore, controller_gains
from mixer import Mixer
from vehicle.airframe import THESIS_AIRFRAME, Airframe

AXES = ("roll", "pitch", "yaw", "altitude")
HOVER_ALT_M = 5.0
EPS = 1e-6


@dataclass(frozen=True)
class Margins:
    gain_up_db: float      # how far the loop gain can grow before instability (inf: never)
    gain_up_hz: float      # at this phase crossover (nan: none)
    gain_down_db: float    # how far it can shrink (a conditionally stable loop: integral
    gain_down_hz: float    # action on a double integrator; -inf: no lower limit)
    phase_deg: float       # the smallest phase margin (inf: |L| never crosses 1)
    phase_hz: float        # at this gain crossover
    stability: float       # the Nyquist curve's least distance to -1 (1/max|S|)
    stable: bool           # the closed loop's poles inside the unit circle


def _tick(S, P, M, axis: str, y: tuple[float, float]):
    """One fly_attitude tick at hover with the axis's measurement y: (new S, command)."""
    S = list(S)
    x = {"roll": 0.0, "pitch": 0.0, "yaw": 0.0, "d": -HOVER_ALT_M, "vd": 0.0, "p": 0.0,
         "q": 0.0, "r": 0.0}
    if axis == "altitude":
        x["d"], x["vd"] = -y[0], -y[1]
    else:
        x[axis] = y[0]
        x[{"roll": "p", "pitch": "q", "yaw": "r"}[axis]] = y[1]
    r = laws.fly_attitude(S, P, M, 0.0, 0.0, x["d"], 0.0, 0.0, x["vd"], x["roll"], x["pitch"],
                          x["yaw"], x["p"], x["q"], x["r"], 0.0, 0.0, 0.0, True, HOVER_ALT_M,
                          False, 0.0, 0)
    u = r[9] if axis == "altitude" else r[{"roll": 10, "pitch": 11, "yaw": 12}[axis]]
    return S, u


def controller_ss(overrides: dict, axis: str, model: Airframe = THESIS_AIRFRAME,
                  dt_s: float = 0.002):
    """(Ac, Bc, Cc, Dc, u0) of the controller's tick on one axis at hover (module
    docstring), after 2 s of hover to settle its filters."""
    gains = controller_gains(ParamStore(overrides=overrides))
    mixer = Mixer.from_airframe(model)
    P = laws.pack_params(gains, model, mixer.max_thrust_n, dt_s).tolist()
    M = list(mixer._m)
    S = laws.new_state().tolist()
    laws.init_state(S, -HOVER_ALT_M, 0.0, 0.0, 0.0)
    y0 = (HOVER_ALT_M, 0.0) if axis == "altitude" else (0.0, 0.0)
    for _ in range(int(2.0 / dt_s)):
        S, u0 = _tick(S, P, M, axis, y0)
    n = len(S)
    Ac, Cc = np.zeros((n, n)), np.zeros((1, n))
    Bc, Dc = np.zeros((n, 2)), np.zeros((1, 2))
    for j in range(n):
        hi, lo = list(S), list(S)
        hi[j] += EPS
        lo[j] -= EPS
        (s1, u1), (s2, u2) = _tick(hi, P, M, axis, y0), _tick(lo, P, M, axis, y0)
        Ac[:, j] = (np.array(s1) - np.array(s2)) / (2 * EPS)
        Cc[0, j] = (u1 - u2) / (2 * EPS)
    for j in range(2):
        yh, yl = list(y0), list(y0)
        yh[j] += EPS
        yl[j] -= EPS
        (s1, u1), (s2, u2) = _tick(S, P, M, axis, tuple(yh)), _tick(S, P, M, axis, tuple(yl))
        Bc[:, j] = (np.array(s1) - np.array(s2)) / (2 * EPS)
        Dc[0, j] = (u1 - u2) / (2 * EPS)
    return Ac, Bc, Cc, Dc, u0


def plant_ss(axis: str, airframe: Airframe = THESIS_AIRFRAME, dt_s: float = 0.002):
    """The axis's plant at hover, discretised (ZOH): input torque (or thrust) command,
    outputs (angle, rate) (or altitude, climb rate)."""
    from scipy.signal import cont2discrete
    inertia = {"roll": airframe.ix_kg_m2, "pitch": airframe.iy_kg_m2, "yaw": airframe.iz_kg_m2,
               "altitude": airframe.mass_kg}[axis]
    tau = airframe.motor_tau_s
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0 / inertia], [0.0, 0.0, -1.0 / tau]])
    B = np.array([[0.0], [0.0], [1.0 / tau]])
    C = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    Ad, Bd, Cd, Dd, _ = cont2discrete((A, B, C, np.zeros((2, 1))), dt_s, method="zoh")
    return Ad, Bd, Cd, Dd


def loop(overrides: dict, axis: str, airframe: Airframe = THESIS_AIRFRAME,
         dt_s: float = 0.002, plant_gain: float = 1.0):
    """L(z) = −C(z)·G(z), broken at the actuator (a python-control StateSpace);
    plant_gain scales the plant (a stronger or weaker vehicle than the model)."""
    import control
    Ac, Bc, Cc, Dc, _ = controller_ss(overrides, axis, THESIS_AIRFRAME, dt_s)
    Ad, Bd, Cd, Dd = plant_ss(axis, airframe, dt_s)
    G = control.ss(Ad, Bd * plant_gain, Cd, Dd, dt_s)
    keep = loop_states(Ac, Bc, Cc)
    C = control.ss(Ac[np.ix_(keep, keep)], Bc[keep], Cc[:, keep], Dc, dt_s)
    return -control.series(G, C)


def loop_states(Ac, Bc, Cc) -> list[int]:
    """The controller's states the measurement reaches and the command depends on (the
    graph of the non-zero entries: the decoupling here is structural, so this is the
    minimal realisation without slycot)."""
    n = Ac.shape[0]
    nz = Ac != 0.0

    def closure(start, step):
        seen, todo = set(start), list(start)
        while todo:
            j = todo.pop()
            for i in step(j):
                if i not in seen:
                    seen.add(i)
                    todo.append(i)
        return seen
    reached = closure([j for j in range(n) if np.any(Bc[j] != 0.0)],
                      lambda j: np.nonzero(nz[:, j])[0])
    read = closure([j for j in range(n) if Cc[0, j] != 0.0], lambda i: np.nonzero(nz[i, :])[0])
    return sorted(reached & read)


def margins(overrides: dict, axis: str, airframe: Airframe = THESIS_AIRFRAME,
            dt_s: float = 0.002) -> Margins:
    """The loop's margins (module docstring): every crossing python-control finds, the
    tightest upward and downward gain margin and the smallest phase margin."""
    import warnings

    import control
    L = loop(overrides, axis, airframe, dt_s)
    with warnings.catch_warnings():       # its fallback to the 'frd' method is announced
        warnings.simplefilter("ignore")
        gm, pm, sm, wpc, wgc, _ = control.stability_margins(L, returnall=True)
    gm, pm, wpc, wgc = (np.atleast_1d(np.asarray(x, dtype=float)) for x in (gm, pm, wpc, wgc))
    hz = lambda w: float(w) / (2 * math.pi)   # noqa: E731
    up, down = gm > 1.0, (gm < 1.0) & (gm > 0.0)
    i_up = int(np.argmin(np.where(up, gm, np.inf))) if up.any() else None
    i_dn = int(np.argmax(np.where(down, gm, -np.inf))) if down.any() else None
    i_pm = int(np.argmin(np.abs(pm))) if pm.size else None
    closed = control.feedback(L, 1)
    return Margins(
        20 * math.log10(gm[i_up]) if i_up is not None else math.inf,
        hz(wpc[i_up]) if i_up is not None else math.nan,
        20 * math.log10(gm[i_dn]) if i_dn is not None else -math.inf,
        hz(wpc[i_dn]) if i_dn is not None else math.nan,
        float(pm[i_pm]) if i_pm is not None else math.inf,
        hz(wgc[i_pm]) if i_pm is not None else math.nan,
        float(np.min(sm)) if np.size(sm) else math.nan,
        bool(np.all(np.abs(control.poles(closed)) < 1.0)))
