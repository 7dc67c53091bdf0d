"""Load (or, the first time after an install, compile) every numba kernel, and say how long it took.

numba compiles a kernel at its first call and keeps the machine code in its on-disk
cache (``cache=True``: ``__pycache__`` beside each source file, or ``NUMBA_CACHE_DIR``).
A cold compile of all of them takes tens of seconds; a cached load about a second.
``warm_up()`` does it up front so no flight pays it mid-air: the test suite calls it
once per session (tests/conftest.py), ``tools/bench.py`` reports both costs.
"""
from __future__ import annotations

# numba: ahead-of-time signatures (vehicle.aot: an edit of this file builds them afresh)

import time

from fc.backend import numba_available


def _fc_exports():
    from fc.runtime.kernels import aot_exports
    return aot_exports()


def _plant_exports():
    from sitl.plant import aot_exports
    return aot_exports()


#: the modules built ahead of time (vehicle.aot): fc-sim's three entry points, its plant's
AOT_MODULES = {"fc_kernels": _fc_exports, "plant_kernel": _plant_exports}
#: a child's statement that builds some of them (build_aot)
AOT_CHILD = "import fcsim.kernels as _k; _k.build_aot({names!r}, wait={wait})\n"


def build_aot(names: tuple[str, ...] | None = None, wait: bool = True) -> tuple[str, ...]:
    """Build the missing modules of AOT_MODULES (``names``: those) in this process, under
    a lock per module (``vehicle.aot.build_locked``); the names built."""
    from vehicle import aot
    return aot.build_locked(AOT_MODULES, names, wait)


def build_aot_in_children() -> tuple[str, ...]:
    """Build the missing modules, one child each, at once (``vehicle.jit.compile_in_child``);
    the names that were missing. RuntimeError if a build fails (no C compiler: then the
    JIT path flies, as before)."""
    from vehicle import aot
    from vehicle.jit import compile_in_child
    names = aot.missing(tuple(AOT_MODULES)) if aot.enabled() else ()
    if names:
        compile_in_child(tuple(AOT_CHILD.format(names=(n,), wait=True) for n in names))
    return names


INSTALL_CHILD = ("from vehicle import aot; import fcsim.kernels as _k\n"
                 "_to = aot.installed_folder({root!r}); aot._remove_leftovers({name!r}, _to)\n"
                 "aot.build({name!r}, _k.AOT_MODULES[{name!r}](), _to)\n")


def build_installed(root: str) -> tuple[str, ...]:
    """``pip install`` (setup.py): build the modules of AOT_MODULES that
    ``vehicle.aot.installed_folder(root)`` lacks, one child each, at once, and remove the
    folders of earlier sources beside it (an editable install's source tree would keep
    them all); the names built. RuntimeError if a build fails (then setup.py says so and
    the install goes on without them: fc-sim compiles on its first run, as without a C
    compiler)."""
    import shutil

    from vehicle import aot
    from vehicle.jit import compile_in_child
    target = aot.installed_folder(root)
    if target.parent.is_dir():
        for old in target.parent.glob("aot-*"):
            if old != target:
                shutil.rmtree(old, ignore_errors=True)
    names = tuple(n for n in AOT_MODULES if not aot.module_path(n, target).is_file())
    if names:
        try:
            compile_in_child(tuple(INSTALL_CHILD.format(name=n, root=str(root)) for n in names))
        except BaseException:         # a child killed at the bound leaves its work folder:
            for n in names:           # never shipped in a wheel
                aot._remove_leftovers(n, target)
            raise
    return names


def build_aot_in_background():
    """fc-sim, paced, with its JIT kernels flying: one child at the lowest priority builds
    the missing modules for the next start (``vehicle.aot.build_in_background``); the
    child (Popen) or None."""
    from vehicle import aot
    names = tuple(AOT_MODULES)
    return aot.build_in_background(AOT_CHILD.format(names=names, wait=False), names)


def warm_up() -> dict[str, float]:
    """Compile or load every kernel, and build the modules of AOT_MODULES ahead of time;
    seconds per kernel group ({} without numba)."""
    if not numba_available():
        return {}
    out: dict[str, float] = {}
    t = time.perf_counter()
    try:
        if build_aot_in_children():
            out["ahead-of-time modules (vehicle.aot, built)"] = time.perf_counter() - t
    except (OSError, RuntimeError) as exc:
        print(f"fcsim: no ahead-of-time modules ({exc}); the JIT path flies", flush=True)
    t = time.perf_counter()
    from fc.runtime.kernels import load_kernels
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
