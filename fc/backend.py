"""Which implementation of the control laws a FlightController (or a closed loop) runs.

``"python"``: the pure-Python reference (``fc.controller``, ``mixer``), always there.
``"numba"``: the compiled kernel ``fc.laws_jit`` (needs numba, the ``fast`` extra),
bit-identical to the reference. ``"auto"``: numba if it is importable, else Python.
numba is imported only when the numba backend is asked for (or "auto" resolves).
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
    return "numba" if load_kernel(required=name == "numba") is not None else "python"


def load_kernel(required: bool = True):
    """The compiled kernel module ``fc.laws_jit``, or None if numba is missing and not required."""
    try:
        from fc import laws_jit
    except ImportError as exc:
        if required:
            raise ImportError("the numba control-law backend needs numba: pip install numba "
                              f"(or the 'fast' extra) [{exc}]") from exc
        return None
    return laws_jit
