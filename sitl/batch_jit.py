"""Numba kernel of ``BatchPlant(n, backend="numba")``: every vehicle's step in one compiled call.

The loop over vehicles runs the scalar plant's compiled sub-step loop
(``sitl.models.rigid_body_jit._substeps``: RK4, quaternion renormalisation, the no-lag
rotor copy, the ground contact after every sub-step) on each vehicle's row of the
(N, 17) state (the numba backend keeps ``BatchPlant``'s state vehicle-major, so a
vehicle's 17 values are contiguous), with the scalar plant's command handling
(``_sanitize``), both inlined into the loop (``inline="always"``). Each vehicle
therefore follows ``sitl.Plant(backend="python")`` bit for bit (same expressions,
``fastmath=False``); the numpy path reorganises the arithmetic and agrees to ~1e-12.
No allocation per step: the scratch rows are the ``work`` array built once.

The kernel itself is defined in ``sitl.models.rigid_body_jit`` (``batch_step``), next
to the functions it inlines: numba's on-disk cache is invalidated per source file
and does not follow calls into other files, so a kernel and its callees live in one
file. Importing this module imports numba (``ImportError`` without it).
"""
from __future__ import annotations

import numpy as np

from sitl.models.rigid_body_jit import BATCH_WORK_ROWS as WORK_ROWS
from sitl.models.rigid_body_jit import STATE_SIZE, batch_step, pack_params

__all__ = ["WORK_ROWS", "batch_step", "new_work", "pack_params"]


def new_work() -> np.ndarray:
    """The scratch array ``batch_step`` needs (one per BatchPlant)."""
    return np.zeros((WORK_ROWS, STATE_SIZE), dtype=np.float64)
