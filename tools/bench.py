#!/usr/bin/env python3
"""Benchmarks of the emulator, measured in one run, written as ``docs/benchmarks.md``.

    python tools/bench.py [--quick] [--out docs/benchmarks.md]

Measures (every network socket on 127.0.0.1; "fast" = the numba backend when numba is
installed, as fc-sim's ``--backend auto`` picks it):

0. the numba kernels' start-up: cached load, and a cold compile into an empty cache;
1. the in-process closed loop at 500 Hz, a take-off / step / hover scenario of 60 s
   of simulated time: ``fcsim.closed_loop.simulate`` + ``position_tick`` (laws only;
   compiled it runs as one kernel), and ``fc.runtime.loop.FlightLoop`` (commander, laws, mixer)
   against an ``InProcessPlantPort`` at speedup 0, each fast and pure Python:
   real-time factor = sim s / wall s;
2. the same scenario through the two-process lockstep (``fc-sim --speedup 0
   --scenario FILE``, no MAVLink endpoint): fc-sim's defaults, shm pinned and not,
   UDP fast and pure Python; beside the raw IPC ceilings of this machine (UDP echo
   server process, blocking send/recv, 60 B and 300 B, not pinned, one core, two cores;
   the shared-memory channel's echo, pinned and not), as a ratio;
3. real time (speedup 1): lateness median, p99, max, deadlines > 1 ms late, and the
   drift of simulation time against the wall clock (fc-sim's wiring -- FlightLoop,
   ShmPlantPort, a ``sitl-plant --shm`` child -- run in this process to read every
   tick's lateness);
4. the wall time of a complete scripted flight with pymavlink against ``fc-sim
   --speedup 0 --gcs udpout:...``, from the script's first connection to disarm; from
   fc-sim's launch to its first HEARTBEAT (4a) and to the disarm (4b), and where that
   start goes, part by part (4c);
5. ``sitl.batch.BatchPlant`` at N = 1, 100, 1000, numba and python: µs per vehicle-step;
6. peak RSS (VmHWM) of the FC and plant processes of item 2 (and of item 4);
7. RotorPy, if installed (``pip install -e '.[rotorpy]'``), against the laws-only loop.

and profiles (cProfile) one in-process run and the FC tick of the two-process path.
``--quick`` shortens every run (for the smoke test); its figures are not the ones
to publish.

Each group of rows is a module beside this one: bench_kernels.py (0a-b), bench_first_run.py
(0c), bench_in_process.py
(1), bench_lockstep.py (2, 6a-b), bench_real_time.py (3), bench_flight.py (4, 6c-d),
bench_start.py (4c), bench_batch.py (5), bench_rotorpy.py (7), bench_tick_parts.py (8)
and bench_profiles.py; what they share is in bench_common.py, the markdown in bench_report.py.
"""
from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"  # pymavlink picks MAVLink 2 at import (what fc-sim speaks)

import argparse  # noqa: E402
import shlex  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import traceback  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

from bench_batch import bench_batch  # noqa: E402
from bench_campaign import bench_campaign  # noqa: E402
from bench_common import Bench  # noqa: E402
from bench_compare import ROWS as COMPARED  # noqa: E402
from bench_compare import bench_compare  # noqa: E402
from bench_flight import bench_scripted_flights  # noqa: E402
from bench_in_process import bench_in_process  # noqa: E402
from bench_first_run import bench_first_run  # noqa: E402
from bench_kernels import bench_kernels  # noqa: E402
from bench_lockstep import bench_lockstep  # noqa: E402
from bench_profiles import bench_profiles  # noqa: E402
from bench_real_time import bench_real_time  # noqa: E402
from bench_report import machine, markdown  # noqa: E402
from bench_rotorpy import bench_rotorpy  # noqa: E402
from bench_start import bench_start  # noqa: E402
from bench_tick_parts import bench_components  # noqa: E402

# Row keys, in table order (the smoke test checks that every one is in the markdown).
ROWS = (
    "0a", "0b", "0c",
    "1a", "1b", "1c", "1d",
    "2a", "2p", "2b", "2c", "2l", "2m", "2d", "2e", "2f", "2g", "2h", "2i", "2j", "2n", "2o", "2k",
    "3a", "3b", "3c", "3d", "3e", "3f",
    "4", "4a", "4b", "4c",
    "5a", "5b", "5c", "5d", "5e", "5f",
    "6a", "6b", "6c", "6d",
    "7",
    "8",
    "9a", "9b", "9c", "9d", "9e", "9f",
)
COMPARE_ROWS = tuple("C" + r for r in COMPARED)     # with --baseline only


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short runs (smoke test)")
    ap.add_argument("--baseline", metavar="REV",
                    help="also measure rows 1a, 1b, 2a, 4, 5c on this git revision, in the "
                         "same run (rows C1a..C5c), e.g. HEAD~1")
    ap.add_argument("--out", default=str(ROOT / "docs" / "benchmarks.md"),
                    help="markdown file to write (default docs/benchmarks.md)")
    args = ap.parse_args(argv)
    q = args.quick
    b = Bench(q)
    t_all = time.perf_counter()
    mach = machine()
    print("machine: " + "; ".join(f"{k} {v}" for k, v in mach.items()), flush=True)
    b.load("start")
    sections = [
        ("0 numba kernels", lambda: bench_kernels(b)),
        ("0c first run after an install", lambda: bench_first_run(b)),
        ("1 in-process", lambda: bench_in_process(b, 5.0 if q else 60.0)),
        ("2 two-process lockstep + UDP ceiling + RSS",
         lambda: bench_lockstep(b, 5.0 if q else 60.0, 2000 if q else 20000)),
        ("3 real time", lambda: bench_real_time(b, 5.0 if q else 60.0)),
        ("4 scripted flight", lambda: bench_scripted_flights(b, 1 if q else 3)),
        ("4c start-up parts", lambda: bench_start(b)),
        ("5 batch plant", lambda: bench_batch(b, 0.2 if q else 1.0)),
        ("7 RotorPy", lambda: bench_rotorpy(b, 1.0 if q else 5.0)),
        ("8 tick parts", lambda: bench_components(b)),
        ("9 campaign engine", lambda: bench_campaign(b)),
        ("profiles", lambda: bench_profiles(b, 2.0 if q else 10.0)),
    ]
    if args.baseline:
        sections.append((f"C against {args.baseline}",
                         lambda: bench_compare(b, args.baseline, 5.0 if q else 20.0)))
    for name, fn in sections:
        print(f"== {name}", flush=True)
        try:
            fn()
        except Exception as exc:  # noqa: BLE001 - report and go on with the next section
            traceback.print_exc()
            b.errors.append(f"{name}: {type(exc).__name__}: {exc}")
        b.load(f"after {name}")
    wall = time.perf_counter() - t_all
    shown = [a for a in (argv if argv is not None else sys.argv[1:])]
    command = "python tools/bench.py" + (" " + shlex.join(shown) if shown else "")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(markdown(b, mach, command, wall,
                            ROWS + (COMPARE_ROWS if args.baseline else ())))
    print(f"wrote {out} ({wall:.0f} s)", flush=True)
    for e in b.errors:
        print(f"ERROR {e}", file=sys.stderr)
    return 1 if b.errors else 0


if __name__ == "__main__":
    sys.exit(main())
