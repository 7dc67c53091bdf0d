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

The runs are in thesis_runs.py, the plots in thesis_plots.py and the report in
thesis_report.py.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

TOOLS = Path(__file__).resolve().parent
if str(TOOLS) not in sys.path:
    sys.path.insert(0, str(TOOLS))

from fcsim.thesis_cases import CASES, DURATION_S, claimed_settling_s, draw_uncertainty  # noqa: E402
from thesis_plots import plot_axis, plot_rotors  # noqa: E402
from thesis_report import write_report  # noqa: E402
from thesis_runs import AXIS_UNC, COLUMNS, GROUPS, _fly, tally  # noqa: E402

QUICK_CASES = ("alt_1", "yaw_0.5", "pitch_0.5", "roll_0_from_0.3")  # one per axis
QUICK_DURATION_S = 2.0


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
