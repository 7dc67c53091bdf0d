"""The compiled kernels' two forms in tests: numba's JIT and the modules built ahead of
time (vehicle.aot, built by the session's warm-up, tests/conftest.py)."""
from __future__ import annotations

import shutil

import pytest

KINDS = ("jit", "aot")


def require_aot(kind: str) -> None:
    """Fail when a kernel that should come from a module built ahead of time came from
    numba's JIT (the warm-up did not build it); skip without a C compiler (pycc needs one:
    then nothing is built and the JIT flies, by design)."""
    if kind == "aot":
        return
    if shutil.which("cc") is None and shutil.which("gcc") is None:
        pytest.skip("no C compiler: no module built ahead of time")
    pytest.fail(f"the kernel came from {kind!r}, not from the module built ahead of time")
