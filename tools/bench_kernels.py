"""Rows 0a, 0b of tools/bench.py: the numba kernels' start-up, cached load and cold compile."""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

from bench_common import ROOT, Bench


def bench_kernels(b: Bench) -> None:
    """numba start-up: cached load (this process) and a cold compile (fresh cache, a child)."""
    from fcsim.kernels import warm_up
    t0 = time.perf_counter()
    parts = warm_up()
    total = time.perf_counter() - t0
    b.row("0a", "numba kernels: cached load (import numba + load every kernel)",
          f"{total:.2f} s (" + "; ".join(f"{k} {v:.2f} s" for k, v in parts.items()) + ")",
          how="`fcsim.kernels.warm_up()` in the bench process, numba's on-disk cache warm; "
              "on the JIT fc-sim pays the laws' share at start, its plant the plant's; with "
              "the modules built ahead of time neither imports numba (row 4c)")
    if b.quick:
        b.row("0b", "numba kernels: cold compile of every kernel (the test suite's warm-up)",
              "skipped (--quick)", status="skipped")
        return
    with tempfile.TemporaryDirectory(prefix="fc-bench-numba-") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        t0 = time.perf_counter()
        out = subprocess.run([sys.executable, "-m", "fcsim.kernels"], cwd=ROOT, env=env,
                             check=True, capture_output=True, text=True).stdout
        cold = time.perf_counter() - t0
    aot = [line.rpartition(":")[2].strip() for line in out.splitlines()
           if line.startswith("ahead-of-time modules")]
    b.row("0b", "numba kernels: cold compile of every kernel (the test suite's warm-up)",
          f"{cold:.1f} s, once; cached afterwards (row 0a); fc-sim needs three of them, and "
          "not even those when the install built its modules (row 0c)"
          + (f"; of which the two modules built ahead of time (vehicle.aot, side by side) "
             f"{aot[0]}, the JIT's kernels the rest" if aot else ""),
          how="`NUMBA_CACHE_DIR=<empty dir> python -m fcsim.kernels` (includes interpreter "
              "start-up)")
