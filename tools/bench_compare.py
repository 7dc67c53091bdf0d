"""Rows C1a, C1b, C2a, C4, C5c of tools/bench.py (``--baseline REV``): rows 1a, 1b, 2a, 4 and
5c measured on this tree and on another revision in the same run, alternately, so the
comparison is a ratio on one machine at one load.

The other revision is checked out with ``git worktree add --detach`` into a temporary
folder (removed afterwards). The in-process rows (1a, 1b, 5c) run in a child process
whose ``sys.path`` starts with the tree being measured (``--measure ROW --tree DIR``:
the code below imports from either layout of the packages); rows 2a and 4 launch that
tree's fc-sim (``bench_common.TREE``).
"""
from __future__ import annotations

import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import bench_common
from bench_common import ROOT, Bench

ROWS = ("1a", "1b", "2a", "4", "5c")
WHAT = {"1a": "laws-only closed loop, numba (× real time)",
        "1b": "in-process full FC, numba (× real time)",
        "2a": "two-process lockstep, fc-sim's defaults (× real time)",
        "4": "scripted flight, first connection → disarm (s)",
        "5c": "batch plant N = 1000, numba (µs per vehicle-step)"}
HIGHER_IS_BETTER = {"1a": True, "1b": True, "2a": True, "4": False, "5c": False}


# ------------------------------------------------------------------ child: one measurement
def _import_fc():
    try:
        from fc.runtime.flight_controller import FlightController
        from fc.runtime.loop import FlightLoop
    except ImportError:          # the layout before fc/ had subpackages
        from fc.flight_controller import FlightController
        from fc.loop import FlightLoop
    return FlightController, FlightLoop


def measure(row: str, sim_s: float) -> float:
    import numpy as np
    from fc.commands import Arm, FlightMode, GuidedTarget, SetMode, Takeoff
    from fc.params import ParamStore, controller_gains
    from fcsim.closed_loop import SimConfig, position_tick, simulate
    from sitl import Plant
    from vehicle.airframe import THESIS_AIRFRAME
    from vehicle.types import PositionSetpoint
    if row == "1a":
        legs = ((0.0, PositionSetpoint((0.0, 0.0, -5.0), yaw_rad=0.0)),
                (8.0, PositionSetpoint((5.0, 0.0, -5.0), yaw_rad=0.0)))
        cfg = SimConfig(fc_backend="numba", plant_backend="numba")
        sp = lambda t: legs[0][1] if t < legs[1][0] else legs[1][1]  # noqa: E731
        simulate(cfg, position_tick(cfg, controller_gains(ParamStore()), sp), 0.1)  # warm-up
        t0 = time.perf_counter()
        simulate(cfg, position_tick(cfg, controller_gains(ParamStore()), sp), sim_s)
        return sim_s / (time.perf_counter() - t0)
    if row == "1b":
        from fcsim.inprocess_port import InProcessPlantPort
        from fcsim.scenario import ScenarioLink, TimedCommand
        FlightController, FlightLoop = _import_fc()
        fc = FlightController(ParamStore(), THESIS_AIRFRAME, backend="numba")
        port = InProcessPlantPort(Plant("rigid_body", backend="numba"))
        # armed at 2 s: the onboard estimator is ready about 1 s after the start
        cmds = [TimedCommand(0.1, SetMode(FlightMode.GUIDED)), TimedCommand(2.0, Arm()),
                TimedCommand(2.1, Takeoff(5.0)),
                TimedCommand(8.0, GuidedTarget(pos_ned_m=(5.0, 0.0, -5.0), yaw_rad=0.0))]
        loop = FlightLoop(fc, port, [ScenarioLink(cmds, fc.commander.handle)], speedup=0)
        t0 = time.perf_counter()
        loop.run(sim_s)
        return sim_s / (time.perf_counter() - t0)
    if row == "5c":
        from sitl.batch import BatchPlant
        n, dt = 1000, 0.002
        plant = BatchPlant(n, backend="numba")
        w = Plant("rigid_body").airframe.omega_max_rad_s * 0.55
        cmd = np.full((n, 4), w)
        plant.step(cmd, dt)
        steps = max(10, int(sim_s * 50))
        t0 = time.perf_counter()
        for _ in range(steps):
            plant.step(cmd, dt)
        return (time.perf_counter() - t0) / (steps * n) * 1e6
    raise ValueError(row)


def _child(tree: Path, row: str, sim_s: float) -> float:
    env = dict(os.environ, PYTHONPATH=str(tree))
    out = subprocess.run([sys.executable, str(Path(__file__)), "--measure", row, "--tree",
                          str(tree), "--sim-s", str(sim_s)], cwd=tree, env=env, check=True,
                         capture_output=True, text=True, timeout=900).stdout
    return float(out.strip().splitlines()[-1])


# ------------------------------------------------------------------ parent: the comparison
def _fcsim_row(tree: Path, row: str, sim_s: float) -> float | None:
    """Rows 2a and 4 of this bench, against ``tree``'s fc-sim."""
    scratch = Bench(quick=True)
    old = bench_common.TREE
    bench_common.TREE = tree
    try:
        if row == "2a":
            from bench_lockstep import lockstep_run
            rtf, _ = lockstep_run(scratch, "2a", "", sim_s, [])
            return rtf
        from bench_flight import bench_scripted_flight, row_seconds
        bench_scripted_flight(scratch)
        wall = row_seconds(scratch, "4")
        return None if wall == math.inf else wall
    finally:
        bench_common.TREE = old


def one(tree: Path, row: str, sim_s: float) -> float | None:
    try:
        if row in ("2a", "4"):
            return _fcsim_row(tree, row, sim_s)
        return _child(tree, row, sim_s)
    except (subprocess.SubprocessError, ValueError, OSError) as exc:
        print(f"  compare {row} on {tree}: {exc}", flush=True)
        return None


# Each comparison is the median of the ratios of alternating pairs (the two trees' runs
# right after each other, the baseline first in every other pair, so that running first
# or second biases no ratio the same way): the host's speed moves by 2x within minutes,
# which a pair shares and a best or a median of each tree's own runs does not (row 4's
# best of 4 moved between 0.84x and 1.03x across single bench runs of the same two trees;
# row 1b's best of 4 said 0.91x where six pairs' ratios were 0.89-1.05, median 1.02;
# 2026-12-25).
# Row 4 (one scripted flight of ~0.6 s, launched afresh) takes more pairs.
PAIRS_OF = {"4": 8}    # row -> how many alternating pairs it takes (else ``repeat``)


def pair_ratio(base: float, this: float, higher_is_better: bool) -> float:
    """How much better this tree did than the baseline in one pair (> 1: better)."""
    return this / base if higher_is_better else base / this


def bench_compare(b: Bench, baseline: str, sim_s: float, repeat: int = 4) -> None:
    """Rows C<row>: this tree against ``baseline`` (a git revision), on the median of the
    ratios of ``repeat`` alternating pairs of runs (PAIRS_OF: more for some rows); the row
    also gives each tree's best run."""
    rev = subprocess.run(["git", "rev-parse", "--short", baseline], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout.strip()
    tmp = Path(tempfile.mkdtemp(prefix="fc-bench-base-")) / "tree"
    subprocess.run(["git", "worktree", "add", "--detach", "-q", str(tmp), rev], cwd=ROOT,
                   check=True)
    try:
        for row in ROWS:
            n = PAIRS_OF.get(row, repeat)
            hib = HIGHER_IS_BETTER[row]
            pairs = []
            for k in range(n):            # which tree runs first alternates pair by pair
                if k % 2 == 0:
                    base = one(tmp, row, sim_s)
                    this = one(ROOT, row, sim_s)
                else:
                    this = one(ROOT, row, sim_s)
                    base = one(tmp, row, sim_s)
                if base is not None and this is not None:
                    pairs.append((base, this))
            if not pairs:
                b.row("C" + row, f"row {row} against {rev}: {WHAT[row]}",
                      f"error (no pair of runs of this tree and {rev} completed)",
                      "not worse", "error")
                b.errors.append(f"C{row}: a run failed")
                continue
            better = statistics.median(pair_ratio(bs, th, hib) for bs, th in pairs)
            best = max if hib else min
            b.row("C" + row, f"row {row} against {rev}: {WHAT[row]}",
                  f"{better:.2f}x as good (median of the ratios of {len(pairs)} alternating "
                  f"pairs of runs; best run this tree {best(th for _, th in pairs):.3g}, "
                  f"{rev} {best(bs for bs, _ in pairs):.3g}; medians "
                  f"{statistics.median(th for _, th in pairs):.3g} and "
                  f"{statistics.median(bs for bs, _ in pairs):.3g})",
                  "≥ 0.95x (no regression)", "met" if better >= 0.95 else "missed",
                  f"`git worktree` of {rev}; the same measurement on both trees")
    finally:
        subprocess.run(["git", "worktree", "remove", "--force", str(tmp)], cwd=ROOT,
                       capture_output=True)


if __name__ == "__main__":
    import argparse
    ap = argparse.ArgumentParser(description="one comparison measurement (bench.py --baseline)")
    ap.add_argument("--measure", required=True, choices=("1a", "1b", "5c"))
    ap.add_argument("--tree", required=True)
    ap.add_argument("--sim-s", type=float, default=20.0)
    a = ap.parse_args()
    sys.path.insert(0, a.tree)
    import fc                            # the tree's, not an installed copy of another
    if not Path(fc.__file__).resolve().is_relative_to(Path(a.tree).resolve()):
        sys.exit(f"bench_compare: {a.tree} holds no fc package (found {fc.__file__})")
    print(json.dumps(measure(a.measure, a.sim_s)))
