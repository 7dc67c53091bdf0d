"""The compiled kernels' two forms in tests: numba's JIT and the modules built ahead of
time (vehicle.aot, built by the session's warm-up, tests/conftest.py)."""
from __future__ import annotations

import functools

import pytest

KINDS = ("jit", "aot")


@functools.lru_cache(maxsize=1)
def aot_buildable() -> bool:
    """Whether modules can be built here: turned on (FCSIM_AOT), and the compilers pycc
    needs work (its own check: a C and a C++ compile)."""
    from vehicle import aot
    if not aot.enabled():
        return False
    import warnings
    try:
        with warnings.catch_warnings():      # pycc: "pending deprecation" (docs/control.md)
            warnings.simplefilter("ignore")
            from numba.pycc.platform import external_compiler_works
    except ImportError:
        return False
    return bool(external_compiler_works())


def require_aot(kind: str) -> None:
    """Fail when a kernel that should come from a module built ahead of time came from
    numba's JIT (the warm-up did not build it); skip where nothing can be built (no working
    compilers, or FCSIM_AOT=0: then the JIT flies, by design)."""
    if kind == "aot":
        return
    if not aot_buildable():
        pytest.skip("no module built ahead of time here (FCSIM_AOT=0 or no compilers)")
    pytest.fail(f"the kernel came from {kind!r}, not from the module built ahead of time")
