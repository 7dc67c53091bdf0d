"""The PNG plots of tools/reproduce_thesis.py: the step responses per axis and the rotor
speeds of one saturated run."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from fcsim.thesis_cases import DURATION_S, ThesisCase  # noqa: E402
from thesis_runs import AXIS_NAME, AXIS_UNIT, COLUMNS  # noqa: E402
from vehicle.airframe import THESIS_AIRFRAME  # noqa: E402

BAND_FRAC = 0.02          # what fcsim.metrics.step_figures uses by default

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
