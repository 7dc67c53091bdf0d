"""Which path of the control laws a FlightController (or a closed loop) runs.

``"python"``: the laws' functions (fc/laws) called as they are, always there.
``"numba"``: the same functions compiled (vehicle/jit.py; needs numba, the ``fast``
extra). ``"auto"``: numba if it is importable, else Python. numba is imported only
when the numba backend is used.
"""
from __future__ import annotations

import importlib.util

BACKENDS = ("auto", "python", "numba")


def numba_available() -> bool:
    """True if numba can be imported (without importing it)."""
    return importlib.util.find_spec("numba") is not None


def resolve_backend(name: str) -> str:
    """"auto" | "python" | "numba" -> the backend to use ("python" or "numba").

    ValueError for an unknown name; ImportError for "numba" without numba.
    """
    if name not in BACKENDS:
        raise ValueError(f"unknown control-law backend {name!r}; known: {BACKENDS}")
    if name == "python":
        return "python"
    if numba_available():
        return "numba"
    if name == "numba":
        raise ImportError("the numba control-law backend needs numba: pip install numba "
                          "(or the 'fast' extra)")
    return "python"
