"""Load (or, the first time after an install, compile) every numba kernel, and say how long it took.

numba compiles a kernel at its first call and keeps the machine code in its on-disk
cache (``cache=True``: ``__pycache__`` beside each source file, or ``NUMBA_CACHE_DIR``).
A cold compile of all of them takes tens of seconds; a cached load about a second.
``warm_up()`` does it up front so no flight pays it mid-air: the test suite calls it
once per session (tests/conftest.py), ``tools/bench.py`` reports both costs.
"""
from __future__ import annotations

import time

from fc.backend import numba_available


def warm_up() -> dict[str, float]:
    """Compile or load every kernel; seconds per kernel group ({} without numba)."""
    if not numba_available():
        return {}
    out: dict[str, float] = {}
    t = time.perf_counter()
    from fc.runtime.flight_controller import load_kernels
    load_kernels()
    out["control laws (fc.laws.tick, compiled)"] = time.perf_counter() - t

    t = time.perf_counter()
    from sitl.plant import load_kernel
    load_kernel()
    out["plant (sitl.plant_kernel.plant_tick)"] = time.perf_counter() - t

    t = time.perf_counter()
    import numpy as np
    from sitl.batch import BatchPlant
    BatchPlant(2, backend="numba").step(np.zeros((2, 4)), 0.002)
    out["batch plant (sitl.batch.batch_step)"] = time.perf_counter() - t

    t = time.perf_counter()
    from fc.params import ParamStore, controller_gains
    from fcsim.closed_loop import SimConfig, position_tick, simulate
    from vehicle.types import PositionSetpoint
    cfg = SimConfig(fc_backend="numba", plant_backend="numba")
    sp = PositionSetpoint((0.0, 0.0, -1.0), yaw_rad=0.0)
    simulate(cfg, position_tick(cfg, controller_gains(ParamStore()), lambda _t: sp), 0.01)
    out["compiled closed loop (fcsim.fused_loop)"] = time.perf_counter() - t

    t = time.perf_counter()
    from fcsim.campaign.flight import fly_many
    from fcsim.campaign.spec import AIRFRAME_FACTORS, VALUES
    nominal = {**{k: 1.0 for k in AIRFRAME_FACTORS}, **{k: 0.0 for k in VALUES}}
    fly_many([(nominal, 0)], "takeoff_hover", "adaptive", "numba")
    out["campaign batch (fcsim.batch_loop, parallel)"] = time.perf_counter() - t

    t = time.perf_counter()
    from fcsim.thesis_cases import CASES, run_case
    run_case(CASES[0], "project", "rigid_body", ideal_actuator=False, duration_s=0.01,
             backend="numba")
    out["thesis cases (fcsim.fused_attitude)"] = time.perf_counter() - t
    return out


if __name__ == "__main__":
    for name, s in warm_up().items():
        print(f"{name}: {s:.2f} s")
