"""The runs of tools/reproduce_thesis.py: the controller columns and plant groups flown,
one run per (group, column, case) (``_fly``), and the verdict of a run against the
thesis's claim."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fcsim.metrics import StepFigures
from fcsim.thesis_cases import CASES, claimed_settling_s, draw_uncertainty, run_case
from sitl import Uncertainty
from vehicle.airframe import THESIS_AIRFRAME

OS_ALLOWANCE_PCT = 0.5    # overshoot allowance for "beat" / "matched"
MATCH_TOL = 0.10          # "matched": settling within 10 % of the claim

AXIS_NAME = {"alt": "Altitude", "yaw": "Yaw", "pitch": "Pitch", "roll": "Roll"}
AXIS_UNIT = {"alt": "m", "yaw": "rad", "pitch": "rad", "roll": "rad"}
AXIS_UNC = {"alt": ("ε", "eps_1_s", "1/s"), "yaw": ("ρ", "rho_1_s2", "1/s²"),
            "roll": ("η", "eta_1_s2", "1/s²"), "pitch": ("μ", "mu_1_s2", "1/s²")}


@dataclass(frozen=True)
class Column:
    key: str
    label: str
    controller: str
    design: str
    adapt: bool = True


COLUMNS = {
    "thesis": Column("thesis", "Thesis law", "backstepping", "thesis"),
    "project": Column("project", "Project", "backstepping", "project"),
    "noadapt": Column("noadapt", "Project, no adapt.", "backstepping", "project", False),
    "pid": Column("pid", "PID", "pid", "thesis"),
}


@dataclass(frozen=True)
class Group:
    key: str
    title: str
    plant: str
    ideal: bool
    uncertain: bool
    columns: tuple[str, ...]
    short: str = ""


GROUPS = (
    Group("thesis_ideal_unc", "Thesis plant, ideal actuator, with the drawn uncertainty "
          "(the thesis's own setting)", "thesis", True, True, ("thesis", "project", "noadapt", "pid"),
          "thesis plant, ideal, uncertain"),
    Group("thesis_ideal_nom", "Thesis plant, ideal actuator, no uncertainty",
          "thesis", True, False, ("thesis", "project", "pid"), "thesis plant, ideal, nominal"),
    Group("thesis_sat_unc", "Thesis plant, saturated motors (ω ∈ [0, 400] rad/s), with the drawn "
          "uncertainty", "thesis", False, True, ("thesis", "project", "noadapt", "pid"),
          "thesis plant, saturated, uncertain"),
    Group("thesis_sat_nom", "Thesis plant, saturated motors (ω ∈ [0, 400] rad/s), no uncertainty",
          "thesis", False, False, ("thesis", "project", "pid"), "thesis plant, saturated, nominal"),
    Group("rigid_ideal", "Rigid-body plant, ideal actuator (no injected uncertainty)",
          "rigid_body", True, False, ("thesis", "project", "pid"), "rigid body, ideal"),
    Group("rigid_sat", "Rigid-body plant, saturated motors with motor lag (no injected uncertainty)",
          "rigid_body", False, False, ("thesis", "project", "pid"), "rigid body, saturated"),
)
GROUPS_BY_KEY = {g.key: g for g in GROUPS}


@dataclass
class Run:
    group: str
    column: str
    case: str
    figures: StepFigures
    diverged: bool
    t: np.ndarray
    y: np.ndarray
    w: np.ndarray          # 4 × n rotor speeds, rad/s
    sat_frac: float        # fraction of ticks with a mixer limit active
    peak_thrust_ratio: float  # max |U1| / weight
    peak_omega: float      # max |ω|, rad/s


def _fly(job: tuple[str, str, int, int, float]) -> Run:
    gkey, ckey, idx, seed, duration = job
    g, col, case = GROUPS_BY_KEY[gkey], COLUMNS[ckey], CASES[idx]
    unc = draw_uncertainty(seed + idx) if g.uncertain else Uncertainty()
    with np.errstate(all="ignore"):
        res = run_case(case, col.design, g.plant, g.ideal, unc, col.controller, col.adapt,
                       duration)
        log = res.log
        y = np.asarray(res.output(), dtype=float)
        step = abs(case.setpoint - case.initial)
        diverged = bool(not np.all(np.isfinite(y))
                        or np.nanmax(np.abs(y - case.setpoint)) > 10.0 * max(step, 0.1))
        w = np.vstack([log[f"w{i}"] for i in range(1, 5)])
        u1 = np.abs(log["U1"])
        peak_thrust = float(np.nanmax(u1)) / THESIS_AIRFRAME.weight_n if u1.size else math.nan
        peak_omega = float(np.nanmax(np.abs(w)))
    return Run(gkey, ckey, case.key, res.figures, diverged, np.asarray(log["t"]), y, w,
               float(np.mean(log["sat"])), peak_thrust, peak_omega)


def verdict(fig: StepFigures, diverged: bool, ts_claim: float, os_claim: float) -> str:
    """beat / matched / missed (with the reason) against the thesis's claim."""
    if diverged:
        return "missed (diverged)"
    if not fig.settled:
        return "missed (not settled)"
    os_ok = fig.overshoot_pct <= os_claim + OS_ALLOWANCE_PCT
    if fig.settling_s < ts_claim and os_ok:
        return "beat"
    if abs(fig.settling_s - ts_claim) <= MATCH_TOL * ts_claim and os_ok:
        return "matched"
    return "missed (slow)" if os_ok else "missed (overshoot)"


def short(v: str) -> str:
    return v.split(" ")[0]


def tally(g: Group, k: str, cases, runs) -> dict[str, int]:
    out = {"beat": 0, "matched": 0, "missed": 0}
    for c in cases:
        r = runs[(g.key, k, c.key)]
        out[short(verdict(r.figures, r.diverged, claimed_settling_s(c), c.os_claim_pct))] += 1
    return out
