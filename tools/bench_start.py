"""Row 4c of tools/bench.py: where fc-sim's start goes, part by part.

fc-sim's start is two processes working at once, one CPU each: fc-sim itself (its command
line, then the plant's launch, its parameters, the ground links, the flight controller,
the MAVLink bridge, its three kernels) and the plant it launches (its imports, the plant
kernel); the kernels are the modules built ahead of time (vehicle.aot), numba's JIT is
measured beside them (its import and its cache's load). The
vehicle flies its first tick when both are done (row 4b). Each part is timed here in a
fresh interpreter of its own, in the order fc-sim does them, best of 3, with Python's
bytecode cache, the modules and numba's cache warm.
"""
from __future__ import annotations

import json
import subprocess
import sys

from bench_common import TREE, Bench, child_env

# each part: (key, what, code run after the previous parts in the same interpreter)
NUMBA_IMPORT = "import vehicle.jit as j\nj.lean_numba_import()\nj.import_numba()"   # as fc-sim
AOT_LOAD = "from vehicle import aot\nassert aot.load({!r}) is not None, 'not built'"
FC_PARTS = (
    ("cli", "fc-sim's command line and the plant's launch (click, airframes)",
     "import fcsim.cli, fcsim.startup"),
    ("params", "the parameters (fc.params, numpy)", "import fc.params"),
    ("ground", "the ground links (pymavlink, the ardupilotmega dialect)",
     "import mavlink_bridge.boot"),
    ("fc", "the flight controller's modules", "import fcsim.sitl_run"),
    ("bridge", "the MAVLink bridge and the DataFlash logger",
     "import mavlink_bridge.bridge, dataflash.logger"),
    ("kernels", "the FC's three kernels built ahead of time (vehicle.aot: fly_position, "
     "fly_attitude, ekf_tick; numba not imported)",
     AOT_LOAD.format("fc_kernels")),
)
PLANT_PARTS = (
    ("plant_imports", "the plant's modules (click, numpy, sitl)", "import sitl.server"),
    ("plant_kernel", "the plant kernel built ahead of time",
     AOT_LOAD.format("plant_kernel")),
)
# without the modules (FCSIM_AOT=0, or not built yet): numba's JIT, after the same imports
JIT_PARTS = (
    ("jit_pre", None, "import fcsim.sitl_run, mavlink_bridge.bridge, dataflash.logger"),
    ("numba", "import numba (without scipy and PyYAML, as fc-sim: vehicle.jit.import_numba)",
     NUMBA_IMPORT),
    ("jit_kernels", "the FC's three kernels from numba's cache",
     "from fc.runtime.kernels import load_kernels\nload_kernels()"),
)
JIT_PLANT_PARTS = (
    ("jit_plant_pre", None, "import sitl.server"),
    ("plant_numba", "import numba (as fc-sim)",
     NUMBA_IMPORT),
    ("jit_plant_kernel", "the plant kernel from numba's cache",
     "from sitl.plant import load_kernel\nload_kernel()"),
)

_CHILD = """
import json, sys, time
t_start = time.perf_counter()
out = {}
for key, code in json.loads(sys.argv[1]):
    t = time.perf_counter()
    exec(compile(code, key, "exec"), {})
    out[key] = time.perf_counter() - t
print(json.dumps(out))
"""


def _run(parts, env) -> dict[str, float]:
    code = json.dumps([(k, c) for k, _, c in parts])
    r = subprocess.run([sys.executable, "-c", _CHILD, code], cwd=TREE, env=env, check=True,
                       capture_output=True, text=True, timeout=120)
    return json.loads(r.stdout.strip().splitlines()[-1])


def _interpreter_s(env) -> float:
    import time
    best = float("inf")
    for _ in range(3):
        t = time.perf_counter()
        subprocess.run([sys.executable, "-c", "pass"], env=env, check=True)
        best = min(best, time.perf_counter() - t)
    return best


def start_parts(tries: int = 3) -> tuple[float, dict[str, float]]:
    """(interpreter start, s; {part: s, best of ``tries``})."""
    env = child_env(TREE)
    best: dict[str, float] = {}
    for _ in range(tries):
        for parts in (FC_PARTS, PLANT_PARTS, JIT_PARTS, JIT_PLANT_PARTS):
            for k, v in _run(parts, env).items():
                best[k] = min(best.get(k, v), v)
    return _interpreter_s(env), best


def bench_start(b: Bench) -> None:
    interp, t = start_parts(2 if b.quick else 3)
    fc = interp + sum(t[k] for k, _, _ in FC_PARTS)
    plant = interp + sum(t[k] for k, _, _ in PLANT_PARTS)
    parts = "; ".join(f"{what} {t[k] * 1e3:.0f} ms" for k, what, _ in FC_PARTS)
    plant_parts = "; ".join(f"{what} {t[k] * 1e3:.0f} ms" for k, what, _ in PLANT_PARTS)
    jit = "; ".join(f"{what} {t[k] * 1e3:.0f} ms" for k, what, _ in JIT_PARTS + JIT_PLANT_PARTS
                    if what is not None)
    jit_fc = t["numba"] + t["jit_kernels"] - t["kernels"]
    jit_plant = t["plant_numba"] + t["jit_plant_kernel"] - t["plant_kernel"]
    b.row("4c", "where the start of row 4b goes (each part alone, in a fresh interpreter)",
          f"fc-sim's process {fc:.2f} s of work: interpreter {interp * 1e3:.0f} ms; {parts}. "
          f"The plant's process {plant:.2f} s: interpreter {interp * 1e3:.0f} ms; "
          f"{plant_parts}. The two processes run at once on two CPUs, and the vehicle's "
          f"first tick waits for the longer. On numba's JIT instead (FCSIM_AOT=0, or "
          f"before the modules are built): {jit}, i.e. +{jit_fc:.2f} s in fc-sim's process "
          f"and +{jit_plant:.2f} s in the plant's",
          how="each part timed in the order fc-sim runs it, in one fresh interpreter per "
              "process (`tools/bench_start.py`), best of 3; Python's bytecode cache warm, the "
              "modules built ahead of time (`python -m fcsim.kernels`) and numba's cache warm")
