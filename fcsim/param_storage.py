"""Parameter persistence for fc-sim: the emulator's EEPROM, an ArduPilot ``.parm`` file.

What is stored
    The *persisted* value of every parameter of the table (the full set, not only
    the ones that differ from their defaults), one ``NAME VALUE`` line each, sorted
    by name, after a ``#`` header comment. Persisted values are: defaults, then the
    store file read at start, then every PARAM_SET accepted over MAVLink. Command-line
    ``--params FILE`` / ``--param NAME=VALUE`` / ``--sysid`` change the running
    vehicle only and are *not* written to the store (as ArduPilot SITL's defaults
    files are not written to its eeprom.bin); a later PARAM_SET saves the persisted
    view, so a one-off command-line override never becomes permanent by accident.

When it is written
    Synchronously, after each accepted PARAM_SET (``ParamStorage.record``). A set is
    rare (a GCS loading 40 parameters writes 40 small files, a few ms each), so there
    is no debounce and nothing is pending at exit or on a kill. A failed save (disk
    full, read-only directory) is reported on stderr and does not stop the flight loop.

How it is written (atomically)
    The text goes to a temporary file in the target's directory, which is flushed and
    ``os.fsync``-ed, then ``os.replace``-d onto the target, then the directory is
    fsync-ed so the rename itself is durable. A process killed at any point leaves
    either the previous complete file or the new complete file, never a truncated
    one; at worst an orphan ``.NAME.*.tmp`` stays next to it (harmless, ignored).

Loading at start
    Precedence: defaults < store file < ``--params FILE`` < ``--param NAME=VALUE``.
    A missing store file means defaults (the file is created at the first PARAM_SET).
    Names this vehicle does not have are skipped and returned so the caller can warn.
    An unreadable or corrupt store (unparseable line, a name that is not a parameter id,
    value out of range, empty file)
    raises ``ParamStoreError`` naming the file: fc-sim then refuses to start rather
    than fly on defaults and overwrite the user's tuning at the next PARAM_SET. The
    message says how to get going again (move the file aside, or ``--no-param-store``).
"""
from __future__ import annotations

import math
import os
import re
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable, Mapping

from fc.params import ParamStore
from fcsim.parm_file import load_parm_file

HEADER = "# fc-sim parameter store (ArduPilot .parm format: NAME VALUE)"

# Test hook: called after the temporary file is written and fsync-ed, before os.replace.
# Production code never sets it; the kill test uses it to widen the window to hit.
_before_replace: Callable[[], None] | None = None


class ParamStoreError(ValueError):
    """The parameter store file exists but cannot be used; nothing was changed."""


def default_store_path(sysid: int = 1, environ: Mapping[str, str] | None = None) -> Path:
    """``$XDG_STATE_HOME/fc-sim/sysid<N>.parm``, or ``~/.local/state/fc-sim/sysid<N>.parm``."""
    env = os.environ if environ is None else environ
    state = env.get("XDG_STATE_HOME", "")
    base = Path(state) if state and os.path.isabs(state) else Path.home() / ".local" / "state"
    return base / "fc-sim" / f"sysid{int(sysid)}.parm"


def format_value(value: float) -> str:
    """Shortest text that reads back as exactly ``value`` (integers without '.0')."""
    value = float(value)
    if math.isfinite(value) and value == int(value) and abs(value) < 1e15:
        return str(int(value))
    return repr(value)


def format_parm(values: Mapping[str, float], header: str = HEADER) -> str:
    lines = [header] if header else []
    lines += [f"{name} {format_value(values[name])}" for name in sorted(values)]
    return "\n".join(lines) + "\n"


def _fsync_dir(directory: Path) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:  # e.g. a platform without directory handles
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write_text(path: str | Path, text: str) -> None:
    """Replace ``path`` by ``text`` so that a crash leaves the old or the new file, whole."""
    path = Path(path)
    directory = path.parent
    directory.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=directory)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        if _before_replace is not None:
            _before_replace()
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    _fsync_dir(directory)


def save_params(path: str | Path, values: Mapping[str, float]) -> None:
    atomic_write_text(path, format_parm(values))


_NAME = re.compile(r"[A-Z0-9_]{1,16}")


def _check_names(path: Path) -> None:
    """Names must look like MAVLink parameter ids; anything else is corruption, not 'unknown'."""
    for lineno, raw in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        parts = raw.split("#", 1)[0].replace(",", " ").replace("\t", " ").split()
        if parts and not _NAME.fullmatch(parts[0].upper()):
            raise ValueError(f"{path}:{lineno}: {parts[0]!r} is not a parameter name")


def load_store_file(path: str | Path, store: ParamStore) -> list[str]:
    """Apply the store file at ``path`` to ``store``; returns unknown names (skipped).

    Raises ParamStoreError (store unchanged) if the file cannot be read or parsed.
    The caller checks that the file exists; a missing file is not an error of this one.
    """
    path = Path(path)
    try:
        if path.stat().st_size == 0:
            raise ValueError(f"{path}: empty file")
        _check_names(path)
        return load_parm_file(path, store)
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise ParamStoreError(
            f"parameter store {path} is unusable: {exc}\n"
            f"fc-sim will not start on defaults and overwrite your saved parameters. "
            f"Fix or move the file aside (e.g. mv '{path}' '{path}.bad'), "
            f"or start with --no-param-store.") from None


class ParamStorage:
    """The persisted parameter values of one vehicle and the file they live in."""

    def __init__(self, path: str | Path, warn: Callable[[str], None] | None = None) -> None:
        self.path = Path(path)
        self._persisted = ParamStore()  # defaults, then the file, then PARAM_SETs
        self._warn = warn or (lambda text: print(text, file=sys.stderr, flush=True))
        self.saves = 0
        self.last_save_s = 0.0

    def load_into(self, store: ParamStore) -> list[str]:
        """Load the store file (if it exists) into ``store`` and the persisted view.

        Call before any --params/--param is applied. Returns the skipped unknown names.
        """
        if not self.path.exists():
            return []
        unknown = load_store_file(self.path, self._persisted)
        for name, value in self._persisted.as_dict().items():
            if name in store.names:
                store.set(name, value)
        return unknown

    @property
    def persisted(self) -> dict[str, float]:
        return self._persisted.as_dict()

    def save(self) -> bool:
        """Write the persisted view now; False (and a warning) if the write failed."""
        t0 = time.perf_counter()
        try:
            save_params(self.path, self._persisted.as_dict())
        except OSError as exc:
            self._warn(f"fc-sim: could not save parameters to {self.path}: {exc}")
            return False
        self.saves += 1
        self.last_save_s = time.perf_counter() - t0
        return True

    def record(self, name: str, value: float) -> bool:
        """An accepted PARAM_SET: update the persisted value and save synchronously."""
        self._persisted.set(name, value)
        return self.save()
