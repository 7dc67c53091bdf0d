"""Read ArduPilot ``.parm`` parameter files (``NAME VALUE`` or ``NAME,VALUE``, ``#`` comments)."""
from __future__ import annotations

from pathlib import Path

from fc.params import ParamError, ParamStore


def load_parm_file(path: str | Path, store: ParamStore) -> list[str]:
    """Apply a .parm file to ``store``; returns the names it does not know (skipped).

    A malformed line, or a bad value for a parameter this vehicle has, raises
    ValueError naming the file and line, and the store is left unchanged.
    """
    staged: list[tuple[str, float]] = []
    unknown: list[str] = []
    known = set(store.names)
    for lineno, raw in enumerate(Path(path).read_text().splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.replace(",", " ").replace("\t", " ").split()
        if len(parts) != 2:
            raise ValueError(f"{path}:{lineno}: expected 'NAME VALUE', got {raw!r}")
        name, value = parts[0].upper(), parts[1]
        if name not in known:
            unknown.append(name)
            continue
        try:
            staged.append((name, float(value)))
        except ValueError:
            raise ValueError(f"{path}:{lineno}: {value!r} is not a number") from None
    trial = ParamStore(overrides=store.as_dict())
    for name, value in staged:
        try:
            trial.set(name, value)
        except ParamError as exc:
            raise ValueError(f"{path}: {exc}") from None
    for name, value in staged:
        store.set(name, value)
    return unknown
