"""The campaign report's plots (matplotlib) and its table of linear stability margins at
hover (``fcsim.campaign.margins``, python-control)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from fcsim.campaign.flight import CONTROLLERS

# what the plots show per scenario: (metric, axis label, log scale)
PANELS = (("settle_s", "settling time, s", False), ("err_max_m", "largest error, m", True),
          ("sse_m", "steady error (square: mean cross-track), m", True),
          ("demand_max", "highest rotor demand, fraction of ω_max", False))


def plot(rows: list[dict], scenarios, controllers, path: Path) -> Path:
    """One PNG: the success rate per scenario and controller, then for each metric of
    PANELS its distribution (box: quartiles; whiskers: 5-95 %) per scenario and
    controller. Never-settled flights are left out of the settling panel (the success
    rate counts them)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    scen = [s for s in scenarios if any(r["scenario"] == s for r in rows)]
    ctl = [k for k in controllers if any(r["controller"] == k for r in rows)]
    fig, axes = plt.subplots(len(PANELS) + 1, 1, figsize=(max(8.0, 1.1 * len(scen) * len(ctl)),
                                                          3.0 * (len(PANELS) + 1)))
    width = 0.8 / max(len(ctl), 1)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for j, k in enumerate(ctl):
        rate = [np.mean([r["ok"] for r in rows if r["scenario"] == s and r["controller"] == k]
                        or [np.nan]) * 100 for s in scen]
        axes[0].bar(np.arange(len(scen)) + j * width, rate, width, label=k,
                    color=colours[j % len(colours)])
    axes[0].set_ylabel("ok, % of flights")
    axes[0].set_ylim(0, 105)
    axes[0].legend(fontsize=8, ncol=len(ctl))
    for ax, (metric, label, log) in zip(axes[1:], PANELS):
        for j, k in enumerate(ctl):
            data, pos = [], []
            for i, s in enumerate(scen):
                v = np.array([r[metric] for r in rows
                              if r["scenario"] == s and r["controller"] == k], dtype=float)
                v = v[np.isfinite(v)]
                if log:
                    v = np.maximum(v, 1e-6)
                if v.size:
                    data.append(v)
                    pos.append(i + j * width)
            if data:
                bp = ax.boxplot(data, positions=pos, widths=width * 0.85, whis=(5, 95),
                                showfliers=False, patch_artist=True)
                for b in bp["boxes"]:
                    b.set_facecolor(colours[j % len(colours)])
                    b.set_alpha(0.6)
        ax.set_ylabel(label, fontsize=8)
        if log:
            ax.set_yscale("log")
    for ax in axes:
        ax.set_xticks(np.arange(len(scen)) + 0.4 - width / 2)
        ax.set_xticklabels(scen, fontsize=7, rotation=20)
        ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def _db(x: float) -> str:
    return "∞" if math.isinf(x) and x > 0 else "—" if math.isinf(x) else f"{x:+.1f} dB"


def margins_table(controllers) -> list[str]:
    """Markdown lines: per position controller of the campaign and axis, the margins of
    its loop linearised at hover on Table 3-1 (fcsim.campaign.margins)."""
    from fcsim.campaign.margins import AXES, margins
    lines = ["| controller | axis | gain margin up (at Hz) | gain margin down (at Hz) | "
             "phase margin (at Hz) | least distance to −1 |", "|---|---|---|---|---|---|"]
    for k in controllers:
        overrides = CONTROLLERS.get(k)
        if overrides is None:
            continue
        for axis in AXES:
            m = margins(overrides, axis)
            hz = lambda f: "" if math.isnan(f) else f" ({f:.2g})"   # noqa: E731
            lines.append(f"| {k} | {axis} | {_db(m.gain_up_db)}{hz(m.gain_up_hz)} | "
                         f"{_db(m.gain_down_db)}{hz(m.gain_down_hz)} | "
                         f"{m.phase_deg:.1f}°{hz(m.phase_hz)} | {m.stability:.2f} |")
    return lines
