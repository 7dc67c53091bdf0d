#!/usr/bin/env python3
"""Does adaptation earn its keep? One motor at 80 % thrust (SIM_ENGINE_FAIL 1,
SIM_ENGINE_MUL 0.8), adaptive (ABS_ADAPT 1) against non-adaptive (ABS_ADAPT 0, the same
gains) and against the extension beyond the thesis (ABS_EFF 1), in closed loop on the onboard estimator (``fcsim.estimator_flights``, in process,
compiled): a 5 m GUIDED hover with the motor weakened at 10 s, and the box mission with
the motor weak from the start. For each: the attitude tracking error (the laws' shaped
target - the estimate), the true tilt and position error, and the adaptive estimates over
time with their settling (docs/results/adaptation.md, adaptation_estimates.png).

Usage::

    python tools/adaptation_flights.py [--out docs/results/adaptation.md]
"""
from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import click
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from fcsim.estimator_flights import (ARMED, EST_EUL, MISSION, TRUE_EUL, TRUE_POS,  # noqa: E402
                                     arm_when_ready, fly, set_param)

WEAK = {"SIM_ENGINE_FAIL": 1, "SIM_ENGINE_MUL": 0.8}
EXTRA = ARMED + 1          # the extra columns: shaped roll, pitch targets, then ε̂ ε̂2 ρ̂ η̂ μ̂,
NAMES = ("ε̂", "ε̂2", "ρ̂2", "η̂2", "μ̂2")   # then the extension's σ̂z σ̂φ σ̂θ σ̂ψ δ̂φ δ̂θ δ̂ψ
# the three controllers: the thesis's adaptation, the same gains without, the extension
CONFIGS = (("ABS_ADAPT 1", {"ABS_ADAPT": 1}), ("ABS_ADAPT 0", {"ABS_ADAPT": 0}),
           ("ABS_EFF 1", {"ABS_EFF": 1}))


def _extra(fc):
    _, roll, pitch, _ = fc.shaped_targets()
    e = fc.estimates()
    return (roll, pitch, e.eps1, e.eps2, e.rho, e.eta, e.mu, *fc.extension_estimates())


def settling_s(t: np.ndarray, x: np.ndarray, t0: float, band: float = 0.1) -> float:
    """Time from t0 until x stays within band × |final value| of its final value (the
    final value: the mean of the last 2 s); nan if it never moves."""
    final = x[t >= t[-1] - 2.0].mean()
    if abs(final) < 1e-9:
        return math.nan
    outside = np.nonzero((t >= t0) & (np.abs(x - final) > band * abs(final)))[0]
    return float(t[outside[-1]] - t0) if len(outside) else 0.0


def flight(scenario: str, params: dict) -> dict:
    if scenario == "hover":
        actions = [(1.5, arm_when_ready), (10.0, set_param("SIM_ENGINE_FAIL", 1)),
                   (10.0, set_param("SIM_ENGINE_MUL", 0.8))]
        f = fly(actions, 40.0, backend="numba", extra=_extra, **params)
        t0, t_ss = 10.0, 30.0
    else:
        f = fly(MISSION, 38.0, backend="numba", extra=_extra, **params, **WEAK)
        t0, t_ss = 3.0, 34.0
    a = np.array([r for r in f.rows if r[0] >= t0])
    t = a[:, 0]
    err = a[:, EXTRA:EXTRA + 2] - a[:, EST_EUL:EST_EUL + 2]           # roll, pitch
    ss = t >= t_ss
    tilt = np.degrees(np.hypot(a[:, TRUE_EUL], a[:, TRUE_EUL + 1]))
    out = {"t": t, "err": err, "est": a[:, EXTRA + 2:EXTRA + 7],
           "err_rms_deg": np.degrees(np.sqrt((err ** 2).mean(0))),
           "err_ss_deg": np.degrees(err[ss].mean(0)),
           "tilt_ss_deg": float(tilt[ss].mean()), "tilt_max_deg": float(tilt.max()),
           "final": a[-1, EXTRA + 2:EXTRA + 7], "ext": a[-1, EXTRA + 7:EXTRA + 14],
           "settle_s": [settling_s(t, a[:, EXTRA + 2 + k], t0) for k in range(5)]}
    if scenario == "hover":
        d = np.hypot(a[:, TRUE_POS], a[:, TRUE_POS + 1])
        out["pos"] = f"{np.sqrt((d ** 2).mean()):.3f} m RMS, {d.max():.3f} m max from the hover point"
    else:
        out["pos"] = "landed back at home" if not f.fc.commander.armed else (
            f"ended {math.hypot(*f.rows[-1][1:3]):.2f} m from home, still flying")
    return out


def plot(results: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(2, 2, figsize=(11, 6.5), sharex="col")
    for col, scenario in enumerate(("hover", "mission")):
        for (name, _), style in zip(CONFIGS, ("-", "--", ":")):
            r = results[(scenario, name)]
            ax[0, col].plot(r["t"], np.degrees(r["err"][:, 0]), style, lw=0.9,
                            label=f"roll, {name}")
            ax[0, col].plot(r["t"], np.degrees(r["err"][:, 1]), style, lw=0.9,
                            label=f"pitch, {name}")
        r = results[(scenario, "ABS_ADAPT 1")]
        for k in (0, 2, 3, 4):
            ax[1, col].plot(r["t"], r["est"][:, k], lw=0.9, label=NAMES[k])
        ax[0, col].set_title(f"{scenario}: motor 1 at 80 %")
        ax[0, col].set_ylabel("shaped target - estimate, deg")
        ax[1, col].set_ylabel("estimates (ABS_ADAPT 1)")
        ax[1, col].set_xlabel("simulated time, s")
        for a in ax[:, col]:
            a.grid(alpha=0.3)
            a.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


@click.command()
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path),
              default=ROOT / "docs" / "results" / "adaptation.md", show_default=True)
def main(out: Path) -> None:
    results = {(s, name): flight(s, p) for s in ("hover", "mission") for name, p in CONFIGS}
    png = out.with_name("adaptation_estimates.png")
    plot(results, png)
    lines = [
        "# Motor 1 at 80 % thrust: adaptive, non-adaptive, and the extension", "",
        f"Generated by `python tools/adaptation_flights.py` "
        f"({time.strftime('%Y-%m-%d', time.gmtime())}). SIM_ENGINE_FAIL 1, SIM_ENGINE_MUL "
        "0.8; the flight controller on its onboard estimator, in process over the plant "
        "(fc-sim's default airframe, seed 1), 500 Hz. Hover: GUIDED at 5 m, the motor "
        "weakened at 10 s, figures from 10 s (steady state: the last 10 s). Mission: the "
        "box of docs/results/estimator.md with the motor weak from the start, figures from "
        "3 s (steady state: the last 4 s). ABS_ADAPT 0 flies the same gains with the "
        "estimates held at zero; ABS_EFF 1 flies the extension beyond the thesis (the "
        "control effectiveness and a constant torque per axis also estimated, "
        "docs/control.md). Attitude error: the laws' shaped target minus the "
        "estimate (what the attitude law is asked to remove).", "",
        "| Flight | controller | attitude error RMS roll, pitch | steady roll, pitch | "
        "true tilt: steady, max | position | estimates at the end (ε̂, ε̂2 1/s; ρ̂2, η̂2, "
        "μ̂2 1/s²) | settling to 10 % (s) |", "|---|---|---|---|---|---|---|---|"]
    for (scenario, adapt), r in results.items():   # adapt: the controller's name
        settle = ", ".join("-" if math.isnan(x) else f"{x:.1f}" for x in r["settle_s"])
        lines.append(
            f"| {scenario} | {adapt} | {r['err_rms_deg'][0]:.3f}°, {r['err_rms_deg'][1]:.3f}° "
            f"| {r['err_ss_deg'][0]:.3f}°, {r['err_ss_deg'][1]:.3f}° | "
            f"{r['tilt_ss_deg']:.3f}°, {r['tilt_max_deg']:.2f}° | {r['pos']} | "
            f"{', '.join(f'{x:.2g}' for x in r['final'])} | {settle} |")
    h1, h0, he = (results[("hover", n)] for n, _ in CONFIGS)
    m1, me = results[("mission", "ABS_ADAPT 1")], results[("mission", "ABS_EFF 1")]
    lines += [
        "", f"![estimates and attitude errors]({png.name})", "",
        "## What this says", "",
        "Adaptation does not earn its keep against a weak motor, and cannot: the thesis's "
        "uncertainties (eqs. 4-10 to 4-30) are coefficients of the state (`ε·ż`, `ρ·ψ`, "
        "`η·φ`, `μ·θ`: `ϑ̂·xa` in docs/control.md), while a motor at 80 % is a constant "
        "torque. At hover the regressor `φ` is near zero, so `η̂·φ` cannot produce that "
        "torque whatever `η̂` learns; the estimates stay small "
        f"(η̂2 {h1['final'][3]:.2g} 1/s² at the end of the hover). The attitude law is "
        "then a proportional law on that axis and keeps the steady error "
        "`d/(I·(1 + ca·cb))` (docs/control.md, step 2 with a constant `d`): "
        f"{h1['err_ss_deg'][0]:.2f}° of roll with adaptation, {h0['err_ss_deg'][0]:.2f}° "
        "without. The vehicle still holds its position and flies level because the "
        "position loop's velocity integrator (PSC_VELXY_I) moves the roll target by that "
        "much: the outer loop, not the adaptation, absorbs the fault. ArduCopter's "
        "attitude controller has a rate-loop integrator (ATC_RAT_*_I) for this.", "",
        "The extension (ABS_EFF 1) is the adaptive answer: its constant-torque estimate δ̂ "
        f"takes the fault out of the attitude loop. Steady roll error "
        f"{he['err_ss_deg'][0]:.3f}° against {h1['err_ss_deg'][0]:.2f}°; δ̂ of roll "
        f"{he['ext'][4]:.3g} 1/s², σ̂ of the thrust {he['ext'][0]:.3f} at the end of the "
        f"hover. In the box mission the attitude error RMS falls from "
        f"{m1['err_rms_deg'][0]:.3f}°/{m1['err_rms_deg'][1]:.3f}° to "
        f"{me['err_rms_deg'][0]:.3f}°/{me['err_rms_deg'][1]:.3f}° (roll/pitch).", "",
        "The settling times are most of each window: the estimates do not converge to a "
        "value here, they creep with the small regressor (the plot), so 'settled' only "
        "means the end of the flight; with adaptation off they stay at zero (-).", ""]
    out.write_text("\n".join(lines) + "\n", encoding="utf-8")
    click.echo(f"wrote {out} and {png}")


if __name__ == "__main__":
    main()
