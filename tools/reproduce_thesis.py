#!/usr/bin/env python3
"""Reproduce the closed-loop results of thesis §5.5 (and Table 5-1) and report them.

    python tools/reproduce_thesis.py [--seed N] [--out docs/results] [--quick] [--jobs J]

Flies every case of ``fcsim.thesis_cases.CASES`` through

* the thesis state-space plant ("thesis"): backstepping with the thesis's own
  laws (design "thesis") and with the project design ("project"), ideal actuator
  and saturated motors, each without and with the uncertainty drawn for the case;
  the project design with adaptation switched off (uncertain runs only); and the
  PID baseline (raw steps);
* the full Newton-Euler rigid-body plant ("rigid_body"), nominal only (its
  "uncertainty" is what the thesis model leaves out: drag, gyroscopic terms,
  motor lag), backstepping (both designs) and PID, ideal and saturated;

and writes ``thesis_reproduction.md`` plus PNG plots into ``--out``. Every
number and every verdict in the report is computed here from the runs.
"""
from __future__ import annotations

import argparse
import datetime as _dt
import math
import os
import shlex
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from fcsim.metrics import StepFigures  # noqa: E402
from fcsim.thesis_cases import (CASES, DURATION_S, TABLE_5_1_TS_S, ThesisCase,  # noqa: E402
                                claimed_settling_s, draw_uncertainty, run_case)
from sitl import Uncertainty  # noqa: E402
from vehicle.airframe import THESIS_AIRFRAME  # noqa: E402

BAND_FRAC = 0.02          # what fcsim.metrics.step_figures uses by default
OS_ALLOWANCE_PCT = 0.5    # overshoot allowance for "beat" / "matched"
MATCH_TOL = 0.10          # "matched": settling within 10 % of the claim
QUICK_CASES = ("alt_1", "yaw_0.5", "pitch_0.5", "roll_0_from_0.3")  # one per axis
QUICK_DURATION_S = 2.0

# Table 5-1 of the thesis: (settling s, overshoot %) for "this paper" and for the PID of [25]
TABLE_5_1 = {
    "alt": ((0.6, 0.0), (0.3, 10.0)),
    "yaw": ((0.5, 0.0), (0.15, 10.0)),
    "roll": ((0.3, 3.0), (0.3, 20.0)),
    "pitch": ((0.4, 4.0), (0.3, 20.0)),
}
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


# --- verdicts -------------------------------------------------------------------------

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


# --- formatting -----------------------------------------------------------------------

def f_ts(r: Run, duration: float) -> str:
    if r.diverged:
        return "div."
    if not r.figures.settled:
        return f"> {duration:g} (n.s.)"
    return f"{r.figures.settling_s:.3f}"


def f_os(r: Run) -> str:
    if r.diverged or not math.isfinite(r.figures.overshoot_pct):
        return "div."
    return f"{r.figures.overshoot_pct:.1f}"


def f_sse(r: Run) -> str:
    if r.diverged or not math.isfinite(r.figures.sse):
        return "div."
    return f"{r.figures.sse:.1e}" if r.figures.sse >= 1e-12 else "0"


def claim_text(case: ThesisCase) -> tuple[str, str]:
    if case.ts_claim_s is None:
        ts = f"({claimed_settling_s(case):g}, Table 5-1)"
    else:
        ts = f"{case.ts_claim_s:g}"
    return ts, f"{case.os_claim_pct:g}"


# --- plots ----------------------------------------------------------------------------

PLOT_STYLE = {"thesis": ("C0", "-", "thesis law"), "project": ("C1", "-", "project"),
              "pid": ("C2", "-", "PID")}


def plot_axis(axis: str, cases: list[ThesisCase], runs: dict, out: Path, claim_fn) -> Path | None:
    cs = [c for c in cases if c.axis == axis]
    path = out / f"thesis_{'altitude' if axis == 'alt' else axis}.png"
    fig, axs = plt.subplots(1, max(len(cs), 1), figsize=(4.2 * max(len(cs), 1), 3.4), squeeze=False)
    for ax, c in zip(axs[0], cs):
        lo, hi = min(c.setpoint, c.initial), max(c.setpoint, c.initial)
        span = hi - lo
        for ckey, (color, ls, label) in PLOT_STYLE.items():
            r = runs.get(("thesis_ideal_unc", ckey, c.key))
            if r is not None:
                ax.plot(r.t, r.y, color=color, ls=ls, lw=1.3, label=f"{label}, ideal")
        r = runs.get(("thesis_sat_unc", "project", c.key))
        if r is not None:
            ax.plot(r.t, r.y, color="C1", ls="--", lw=1.3, label="project, saturated")
        ax.axhline(c.setpoint, color="k", lw=0.7, ls=":")
        band = BAND_FRAC * span
        ax.axhspan(c.setpoint - band, c.setpoint + band, color="0.85", zorder=0)
        ts = claim_fn(c)
        ax.axvline(ts, color="0.4", lw=0.8, ls="-.", label=f"thesis Ts = {ts:g} s")
        ax.set_ylim(lo - 0.6 * span, hi + 0.6 * span)
        ax.set_xlim(0.0, float(r.t[-1]) if r is not None else DURATION_S)
        unit = AXIS_UNIT[axis]
        if c.initial != 0.0:
            sub = f"set point {c.setpoint:g} {unit} from {c.initial:g} {unit}"
        else:
            sub = f"set point {c.setpoint:g} {unit}"
        ax.set_title(f"{AXIS_NAME[axis]}, {sub}\n(thesis Fig. {c.figure})", fontsize=9)
        ax.set_xlabel("t (s)", fontsize=8)
        ax.set_ylabel(f"{AXIS_NAME[axis].lower()} ({unit})", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, loc="best")
    if not cs:
        axs[0][0].set_axis_off()
        axs[0][0].text(0.5, 0.5, "no case run for this axis", ha="center")
    fig.suptitle(f"{AXIS_NAME[axis]}: thesis plant with the drawn uncertainty "
                 "(grey band: ±2 % of the step)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_rotors(case: ThesisCase, runs: dict, out: Path, group: str) -> Path:
    path = out / "thesis_rotor_speeds.png"
    cols = [k for k in ("thesis", "project", "pid") if (group, k, case.key) in runs]
    fig, axs = plt.subplots(1, len(cols), figsize=(4.2 * len(cols), 3.2), squeeze=False,
                            sharey=True)
    for ax, k in zip(axs[0], cols):
        r = runs[(group, k, case.key)]
        for i in range(4):
            ax.plot(r.t, r.w[i], lw=1.0, label=f"ω{i + 1}")
        ax.axhline(THESIS_AIRFRAME.omega_max_rad_s, color="r", ls="--", lw=0.8, label="ω_max")
        ax.axhline(THESIS_AIRFRAME.hover_omega_rad_s, color="k", ls=":", lw=0.8, label="hover")
        ax.set_xlim(0.0, float(r.t[-1]))
        ax.set_title(f"{COLUMNS[k].label}: {AXIS_NAME[case.axis].lower()} {case.setpoint:g} "
                     f"{AXIS_UNIT[case.axis]}, saturated\n(thesis Fig. {case.figure}); "
                     f"limited {100 * r.sat_frac:.0f} % of ticks", fontsize=8)
        ax.set_xlabel("t (s)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    axs[0][0].set_ylabel("rotor speed (rad/s)", fontsize=8)
    axs[0][0].legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


# --- report ---------------------------------------------------------------------------

def group_table(g: Group, cases, runs, duration, seed) -> list[str]:
    hdr = ["Case", "Fig.", "Uncertainty acting" if g.uncertain else None,
           "Thesis Ts (s)", "Thesis OS (%)"]
    hdr = [h for h in hdr if h]
    for k in g.columns:
        lab = COLUMNS[k].label
        hdr += [f"{lab} Ts (s)", f"{lab} OS (%)", f"{lab} SSE"]
    hdr += ["Verdict (" + " / ".join(COLUMNS[k].label for k in g.columns) + ")"]
    lines = ["| " + " | ".join(hdr) + " |", "|" + "---|" * len(hdr)]
    for c in cases:
        ts_c, os_c = claim_text(c)
        row = [f"`{c.key}`", c.figure]
        if g.uncertain:
            sym, attr, unit = AXIS_UNC[c.axis]
            row.append(f"{sym} = {getattr(draw_uncertainty(seed + CASES.index(c)), attr):.2f} {unit}")
        row += [ts_c, os_c]
        verdicts = []
        for k in g.columns:
            r = runs[(g.key, k, c.key)]
            row += [f_ts(r, duration), f_os(r), f_sse(r)]
            verdicts.append(verdict(r.figures, r.diverged, claimed_settling_s(c), c.os_claim_pct))
        row.append(" / ".join(verdicts))
        lines.append("| " + " | ".join(row) + " |")
    return lines


def tally(g: Group, k: str, cases, runs) -> dict[str, int]:
    out = {"beat": 0, "matched": 0, "missed": 0}
    for c in cases:
        r = runs[(g.key, k, c.key)]
        out[short(verdict(r.figures, r.diverged, claimed_settling_s(c), c.os_claim_pct))] += 1
    return out


def write_report(out: Path, cases, runs, seed, duration, argv, elapsed_s, pngs, quick) -> Path:
    lines: list[str] = []
    now = _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
    cmd = "python tools/reproduce_thesis.py " + " ".join(shlex.quote(a) for a in argv)
    af = THESIS_AIRFRAME
    lines += [
        "# Reproduction of the closed-loop results of thesis §5.5 and Table 5-1",
        "",
        "Generated by `tools/reproduce_thesis.py`; every number, verdict and remark below is "
        "computed from the runs, nothing is typed in by hand.",
        "",
        f"- **Command:** `{cmd.strip()}`" + (" (quick subset: not the full report)" if quick else ""),
        f"- **Seed:** {seed} (case *i* of `fcsim.thesis_cases.CASES` uses "
        f"`draw_uncertainty({seed} + i)`)",
        f"- **Date:** {now}; wall time of the run {elapsed_s:.0f} s",
        f"- **Cases:** {', '.join(f'`{c.key}`' for c in cases)} "
        f"(thesis Figs. {', '.join(c.figure for c in cases)}); simulated {duration:g} s each at "
        "500 Hz controller rate.",
        "- **Settling band:** `fcsim.metrics.step_figures` uses ±2 % of the step size "
        "|set point − initial value|. The three regulation cases (yaw 0 from 0.2, pitch 0 from "
        "0.4, roll 0 from 0.3 rad) have a non-zero step, so the same 2 % band applies "
        "(±0.004, ±0.008, ±0.006 rad); the absolute band of 1e-3 is only used for a step of "
        "exactly zero, which no case has. Settling time is the time of the first sample after "
        "the last one outside the band; a run still outside the band at the end is \"not "
        "settled\" (n.s.). Overshoot is the excursion beyond the set point in % of the step; "
        "SSE is |mean error| over the last 0.5 s (m or rad). The thesis does not say which "
        "band it used.",
        "- **Roll regulation case:** initial roll 0.3 rad as the §5.5.4 text says; the caption "
        "of Fig. 5-22 says 0.25 rad.",
        f"- **Number of cases:** §5.5 shows {len(CASES)} closed-loop runs (three per axis); "
        "all of them are here.",
        "- **Thesis claims:** settling time and overshoot from the §5.5 text; for Fig. 5-13 "
        "(altitude 0.5 m), where the text gives no time, the Table 5-1 altitude value "
        f"({TABLE_5_1_TS_S['alt']:g} s) is used. The pitch/roll regulation cases give no "
        "overshoot figure; 0 % is assumed (\"offset error = 0\" only).",
        f"- **Verdict:** *beat* = settled, settling shorter than the claim and overshoot no more "
        f"than the claim + {OS_ALLOWANCE_PCT:g} %; *matched* = settling within "
        f"{100 * MATCH_TOL:.0f} % of the claim and overshoot within the same allowance; "
        "*missed* otherwise (reason in brackets). PID is judged against the same backstepping "
        "claim, to show what the baseline does on the same task.",
        "",
        "## Set-up",
        "",
        "- **Controllers.** *Thesis law*: the corrected backstepping laws of chapter 4 as the "
        "thesis designs them (two altitude estimates, λ = λi = 1, raw step references). "
        "*Project*: the same laws with a tuning-function altitude law, faster normalised "
        "adaptation and command-filtered references — and, with saturated motors, reference "
        "accelerations limited to what the motors can realise. *Project, no adapt.*: the "
        "project design with every estimate frozen at zero. *PID*: the baseline of `fc/pid.py` "
        "(ωn ≈ 20 rad/s, ζ ≈ 0.6, conditional integration), on raw steps.",
        "- **Plants.** *Thesis*: the state-space model of eqs. 3-13..3-24 with the chapter-4 "
        "uncertainties (ε on altitude, ρ yaw, η roll, μ pitch). *Rigid body*: the full "
        "Newton-Euler model; uncertainties cannot be injected there — its \"uncertainty\" is what "
        "the controller's model omits (drag, gyroscopic terms, motor lag); the attitude cases "
        "fly at 10 m so the ground does not level the vehicle.",
        "- **Actuator.** *Ideal*: signed, unbounded rotor speeds acting at once (what the "
        "thesis's settling times need). *Saturated*: rotor speed limited to "
        f"[ω_min, ω_max] = [{af.omega_min_rad_s:g}, {af.omega_max_rad_s:g}] rad/s "
        f"(`vehicle/airframe.py`), i.e. maximum thrust {af.max_thrust_n:.1f} N = "
        f"{af.max_thrust_n / af.weight_n:.1f} × weight (hover at "
        f"{af.hover_omega_rad_s:.0f} rad/s). Typical small quadrotors have a thrust/weight ratio "
        "of 2 to 4, so 4 is a generous real motor; the thesis's settling times need far more "
        "than any real motor gives (peak demands in the ideal runs are listed below).",
        "",
        "## Uncertainty drawn per case",
        "",
        "ε, ρ, η, μ each uniform in [0, 10] (ε in 1/s, the others in 1/s²); only the one of the "
        "case's axis acts on it, the others are listed for completeness.",
        "",
        "| i | Case | ε (1/s) | ρ (1/s²) | η (1/s²) | μ (1/s²) | acting |",
        "|---|---|---|---|---|---|---|",
    ]
    for c in cases:
        i = CASES.index(c)
        u = draw_uncertainty(seed + i)
        lines.append(f"| {i} | `{c.key}` | {u.eps_1_s:.3f} | {u.rho_1_s2:.3f} | {u.eta_1_s2:.3f} | "
                     f"{u.mu_1_s2:.3f} | {AXIS_UNC[c.axis][0]} |")
    lines += ["", "## Summary", "",
              "Cases that beat / matched / missed the thesis claim, per mode and controller:", "",
              "| Mode | " + " | ".join(COLUMNS[k].label for k in COLUMNS) + " |",
              "|---|" + "---|" * len(COLUMNS)]
    for g in GROUPS:
        cells = []
        for k in COLUMNS:
            if k in g.columns:
                t = tally(g, k, cases, runs)
                cells.append(f"{t['beat']} / {t['matched']} / {t['missed']}")
            else:
                cells.append("—")
        lines.append(f"| {g.title} | " + " | ".join(cells) + " |")
    lines += ["", "### Remarks (computed)", ""] + remarks(cases, runs, duration, seed)

    lines += ["", "## Plots", ""]
    for p in pngs:
        lines.append(f"![{p.stem}]({p.name})")
        lines.append("")
    lines.append("Axis plots: thesis plant with the drawn uncertainty; solid lines ideal actuator "
                 "(thesis law, project, PID), dashed the project design with saturated motors; "
                 "dash-dotted vertical line the thesis's settling time; grey band ±2 %; the "
                 "y range is the step ± 60 %, so larger excursions are clipped (see the tables). "
                 "The rotor-speed plot shows the saturated, nominal run named in its title.")

    for g in GROUPS:
        lines += ["", f"## {g.title}", ""] + group_table(g, cases, runs, duration, seed)
        if not g.ideal:
            sat = ", ".join(
                f"{COLUMNS[k].label} {100 * np.mean([runs[(g.key, k, c.key)].sat_frac for c in cases]):.0f} %"
                for k in g.columns)
            lines += ["", f"Mean share of ticks with a motor limit active: {sat}."]
        else:
            pk = ", ".join(
                f"{COLUMNS[k].label} {max(runs[(g.key, k, c.key)].peak_thrust_ratio for c in cases):.0f}"
                f" × weight / {max(runs[(g.key, k, c.key)].peak_omega for c in cases):.0f} rad/s"
                for k in g.columns)
            lines += ["", f"Peak |U1| / peak |ω| demanded over these cases (ω_max of a real motor "
                      f"here: {af.omega_max_rad_s:g} rad/s, 4 × weight): {pk}."]

    lines += ["", "## Table 5-1 comparison (backstepping vs PID on the same runs)", "",
              "Table 5-1 compares the thesis's backstepping (with uncertainty) with the PID of "
              "ref. [25] (without). It does not say which set point each row is for, so each "
              "axis is summarised here by its worst case over the axis's cases run "
              "(longest settling, largest overshoot; n.s. = not settled in the run, div. = "
              "diverged).", "",
              "| Axis | Mode | Thesis BS Ts / OS | [25] PID Ts / OS | Thesis law | Project | PID | "
              "Less overshoot | Faster |",
              "|---|---|---|---|---|---|---|---|---|"]
    for axis in ("alt", "yaw", "roll", "pitch"):
        cs = [c for c in cases if c.axis == axis]
        if not cs:
            continue
        (bts, bos), (pts, pos) = TABLE_5_1[axis]
        for gkey in ("thesis_ideal_unc", "thesis_ideal_nom", "thesis_sat_unc", "rigid_ideal",
                     "rigid_sat"):
            g = GROUPS_BY_KEY[gkey]
            worst = {}
            for k in ("thesis", "project", "pid"):
                rs = [runs[(gkey, k, c.key)] for c in cs]
                if any(r.diverged for r in rs):
                    worst[k] = (math.inf, math.inf, "div.")
                    continue
                ts = max(r.figures.settling_s if r.figures.settled else math.inf for r in rs)
                os_ = max(r.figures.overshoot_pct for r in rs)
                txt = (f"{ts:.2f} s / {os_:.1f} %" if math.isfinite(ts) else f"n.s. / {os_:.1f} %")
                worst[k] = (ts, os_, txt)
            bs_best = min(("thesis", "project"), key=lambda k: (worst[k][0], worst[k][1]))
            b, p = worst[bs_best], worst["pid"]

            def cmp(i):
                if not (math.isfinite(b[i]) or math.isfinite(p[i])):
                    return "— (neither settles)" if i == 0 else "— (both diverge)"
                if b[i] < p[i]:
                    return f"BS ({COLUMNS[bs_best].label.lower()})"
                if p[i] < b[i]:
                    return "PID"
                return "tie"
            lines.append(f"| {AXIS_NAME[axis]} | {g.short} | {bts:g} s / {bos:g} % | "
                         f"{pts:g} s / {pos:g} % | {worst['thesis'][2]} | {worst['project'][2]} | "
                         f"{worst['pid'][2]} | {cmp(1)} | {cmp(0)} |")
    lines += ["", "\"Less overshoot\" / \"Faster\" compare the better backstepping design on that "
              "axis (by worst settling time) with the PID. The thesis's reading of Table 5-1 is "
              "\"the proposed controller causes less overshoot although it seems to take more "
              "settling time\"."]
    path = out / "thesis_reproduction.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def remarks(cases, runs, duration, seed) -> list[str]:
    out: list[str] = []
    n = len(cases)
    for gkey in ("thesis_ideal_unc", "thesis_ideal_nom", "thesis_sat_unc", "thesis_sat_nom",
                 "rigid_ideal", "rigid_sat"):
        g = GROUPS_BY_KEY[gkey]
        parts = []
        for k in g.columns:
            t = tally(g, k, cases, runs)
            rs = [runs[(gkey, k, c.key)] for c in cases]
            ndiv = sum(r.diverged for r in rs)
            nns = sum((not r.figures.settled) and not r.diverged for r in rs)
            ok = [r for r in rs if r.figures.settled and not r.diverged]
            extra = []
            if ok:
                extra.append(f"median settling {np.median([r.figures.settling_s for r in ok]):.2f} s, "
                             f"worst overshoot {max(r.figures.overshoot_pct for r in ok):.1f} % "
                             f"among the {len(ok)} settled")
            if nns:
                extra.append(f"{nns} not settled")
            if ndiv:
                extra.append(f"{ndiv} diverged")
            parts.append(f"{COLUMNS[k].label} beat {t['beat']}, matched {t['matched']}, missed "
                         f"{t['missed']} of {n}" + (f" ({'; '.join(extra)})" if extra else ""))
        out.append(f"- **{g.title}:** " + "; ".join(parts) + ".")
    # adaptation
    for gkey in ("thesis_ideal_unc", "thesis_sat_unc"):
        g = GROUPS_BY_KEY[gkey]
        better_sse = better_ts = 0
        diffs = []
        for c in cases:
            a, b = runs[(gkey, "project", c.key)], runs[(gkey, "noadapt", c.key)]
            if a.diverged or b.diverged:
                continue
            if a.figures.sse < 0.5 * b.figures.sse:
                better_sse += 1
            ta = a.figures.settling_s if a.figures.settled else math.inf
            tb = b.figures.settling_s if b.figures.settled else math.inf
            if ta < 0.95 * tb:
                better_ts += 1
            if math.isfinite(ta) and math.isfinite(tb):
                diffs.append(tb - ta)
        md = f"; median settling gain {np.median(diffs):+.3f} s" if diffs else ""
        out.append(f"- **Adaptation ({g.short}):** switching adaptation on "
                   f"(project vs project without adaptation) at least halves the steady-state "
                   f"error in {better_sse} of {n} cases and shortens settling by more than 5 % in "
                   f"{better_ts} of {n}{md}.")
    # saturation cost
    d = []
    for c in cases:
        a, b = runs[("thesis_ideal_unc", "project", c.key)], runs[("thesis_sat_unc", "project", c.key)]
        if a.figures.settled and b.figures.settled and not (a.diverged or b.diverged):
            d.append(b.figures.settling_s - a.figures.settling_s)
    if d:
        out.append(f"- **Cost of real motors (project design, with uncertainty):** in the {len(d)} "
                   f"cases settled both ways, saturated motors add {np.median(d):+.3f} s settling "
                   f"(median; range {min(d):+.3f} to {max(d):+.3f} s).")
    div = [(g, k, c) for g in GROUPS for k in g.columns for c in cases
           if runs[(g.key, k, c.key)].diverged]
    if div:
        by = {}
        for g, k, c in div:
            by.setdefault((g.short, c.key), []).append(COLUMNS[k].label)
        out.append(f"- **Diverged runs:** {len(div)} — " + "; ".join(
            f"`{ck}` ({gs}): {', '.join(labs)}" for (gs, ck), labs in by.items()) + ".")
        alt_div = [c for g, k, c in div if c.axis == "alt" and not g.ideal and g.uncertain]
        if alt_div:
            eps = sorted({round(draw_uncertainty(seed + CASES.index(c)).eps_1_s, 2) for c in alt_div})
            out.append("  The altitude uncertainty ḋ = v_d + ε·d is an open-loop unstable pole at "
                       f"ε (here ε = {', '.join(f'{e:g}' for e in eps)} 1/s): holding altitude h "
                       "needs a steady descent rate ε·h, and with saturated motors (no reverse "
                       "thrust: at most g of downward acceleration) the controller cannot pull "
                       "the climb back once it outruns that.")
    pk = max(runs[("thesis_ideal_unc", "thesis", c.key)].peak_thrust_ratio for c in cases)
    out.append(f"- **Ideal-actuator demand:** the thesis law with uncertainty asks for up to "
               f"{pk:.0f} × the weight in |U1| — a real motor with thrust/weight 2 to 4 cannot "
               "give that, which is why the saturated tables differ.")
    return out


# --- main -----------------------------------------------------------------------------

def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=0, help="uncertainty seed (case i uses seed + i)")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "results", help="output folder")
    ap.add_argument("--quick", action="store_true",
                    help=f"subset for tests: cases {', '.join(QUICK_CASES)}, {QUICK_DURATION_S:g} s each")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="worker processes")
    args = ap.parse_args(argv)
    raw_argv = sys.argv[1:] if argv is None else argv
    t0 = time.perf_counter()
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    cases = [c for c in CASES if c.key in QUICK_CASES] if args.quick else list(CASES)
    duration = QUICK_DURATION_S if args.quick else DURATION_S

    print(f"seed = {args.seed}; {len(cases)} cases, {duration:g} s each")
    for c in cases:
        i = CASES.index(c)
        u = draw_uncertainty(args.seed + i)
        print(f"  [{i:2d}] {c.key:18s} (Fig. {c.figure}): ε = {u.eps_1_s:6.3f}  ρ = {u.rho_1_s2:6.3f}"
              f"  η = {u.eta_1_s2:6.3f}  μ = {u.mu_1_s2:6.3f}   (acting: {AXIS_UNC[c.axis][0]})")

    jobs = [(g.key, k, CASES.index(c), args.seed, duration)
            for g in GROUPS for k in g.columns for c in cases]
    print(f"flying {len(jobs)} runs on {args.jobs} process(es) ...", flush=True)
    if args.jobs > 1:
        with ProcessPoolExecutor(max_workers=args.jobs) as pool:
            results = list(pool.map(_fly, jobs, chunksize=4))
    else:
        results = [_fly(j) for j in jobs]
    runs = {(r.group, r.column, r.case): r for r in results}
    print(f"runs done in {time.perf_counter() - t0:.1f} s")

    pngs = [plot_axis(a, cases, runs, out, claimed_settling_s) for a in ("alt", "yaw", "pitch", "roll")]
    rotor_case = next((c for c in cases if c.key == "alt_5"), cases[0])
    pngs.append(plot_rotors(rotor_case, runs, out, "thesis_sat_nom"))
    elapsed = time.perf_counter() - t0
    md = write_report(out, cases, runs, args.seed, duration, raw_argv, elapsed, pngs, args.quick)
    for g in GROUPS:
        print(f"{g.title}:")
        for k in g.columns:
            t = tally(g, k, cases, runs)
            print(f"    {COLUMNS[k].label:20s} beat {t['beat']:2d}  matched {t['matched']:2d}  "
                  f"missed {t['missed']:2d}")
    print(f"wrote {md} and {len(pngs)} PNGs in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
