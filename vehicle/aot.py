"""Ahead-of-time builds of the compiled entry points: the same source, loaded without numba.

The ``numba`` backend of an entry point is normally numba's JIT (``vehicle.jit.compiled``):
a process that flies it imports numba and loads the machine code from numba's on-disk
cache at every start, about 0.2 s of each of fc-sim's and its plant's starts (import
numba 0.15 s, the load 0.05-0.07 s: docs/benchmarks.md row 4c), on the way to the
vehicle's first flying tick. Here the same ``jitable`` functions are compiled once by
numba's ahead-of-time compiler (``numba.pycc``) into a CPython extension module that needs
numba neither to load nor to run (numpy only): it loads in about a millisecond.

One source still: the module is built from the very functions the python backend calls
and the JIT compiles (``vehicle.jit``: ``fastmath=False``, only IEEE-exact operations),
with the argument types of the same example call the JIT path is warmed with, and the
tests fly both against the same digests (tests/fc/test_fc_tick_golden.py, ...). The code
is generic x86-64 (pycc's default), not tuned to this CPU as the JIT's is: portable across
the machines that share a home folder, and measured 5 % slower per call of the laws
(1.18 against 1.13 µs), nothing beside 0.2 s of start.

A module's functions convert and check float, int and bool arguments as the JIT's entry
points do (TypeError), but a list where a tuple or an array is declared crashes the process
instead of raising TypeError as the JIT's entry does (measured, numba 0.68); neither form
checks an array's dtype or dimensions. The callers pass float64 arrays of their own, and a
tuple that comes from outside (the estimator's readings) is made one before the call.

Where, looked at in this order (``find``): what ``pip install`` built (setup.py,
``fcsim.kernels.build_installed``), ``vehicle/_aot/aot-<kernels>-<tag>/`` in the installed
package (the source tree of an editable install), named after a hash of the kernels'
sources that does not include where they are (``vehicle.jit.kernels_digest``), so an edited
kernel never loads them and a wheel's match the checkout it was built from; then this
checkout's own, ``<vehicle.jit.cache_dir()>/aot-<tag>/`` (the cache folder is keyed on the
kernels' sources). The tag (``_tag``) is a hash of the files that give the signatures and
build the modules (they carry ``vehicle.jit.SIGNATURES_MARK``: the example calls, the
registry, this file), the interpreter and numpy's major version.

When: ``pip install`` builds them (a failed build leaves the install without them, and
says so); where they are missing or stale, ``fcsim.kernels.warm_up`` builds them into the
cache (the test suite's session start, and ``python -m fcsim.kernels``), and ``fc-sim``,
paced, builds them in a child at the lowest priority once its JIT kernels are flying
(``build_in_background``), so that the next start loads them. Which modules exist, and what
each exports, is fcsim's wiring (``fcsim.kernels.AOT_MODULES``). Without a C compiler (pycc
needs one) or with ``FCSIM_AOT=0`` the modules are never built or loaded, and the JIT path
flies as before; ``FCSIM_AOT=cache`` ignores the install's.
"""
from __future__ import annotations

import contextlib
import importlib.util
import os
import sys
import sysconfig
from pathlib import Path

from vehicle.jit import cache_dir

# numba: ahead-of-time signatures (this file builds the modules: an edit builds them afresh)
ENV = "FCSIM_AOT"    # "0": neither load nor build (the JIT path only); "cache": not the install's
INSTALLED = Path(__file__).resolve().parent / "_aot"   # what `pip install` built (setup.py)
_OFF = ("0", "no", "false", "off")
_enabled: bool | None = None
_LOADED: dict[str, object] = {}


def enabled() -> bool:
    """Whether modules are loaded and built in this process (``FCSIM_AOT`` unless
    ``use`` said otherwise)."""
    if _enabled is None:
        return os.environ.get(ENV, "1").strip().lower() not in _OFF
    return _enabled


def installed_enabled() -> bool:
    """Whether the modules the install built are looked at (not with ``FCSIM_AOT=cache``:
    the tests of a first run without them, and a developer who wants the cache's only)."""
    return enabled() and os.environ.get(ENV, "1").strip().lower() != "cache"


def use(on: bool | None) -> bool | None:
    """Turn loading and building on or off in this process (None: back to ``FCSIM_AOT``);
    returns the previous setting. For tests that fly the JIT path on purpose."""
    global _enabled
    previous, _enabled = _enabled, on
    return previous


@contextlib.contextmanager
def jit_only():
    """While the block runs, nothing loads from a module: what flies there is numba's JIT
    (warming its cache, the tests of that path)."""
    previous = use(False)
    try:
        yield
    finally:
        use(previous)


_folder: Path | None = None


def _tag() -> str:
    """The part of a modules' folder name that the files carrying
    ``vehicle.jit.SIGNATURES_MARK`` (the example calls, the registry, this file: an edited
    example call never loads a module of the former signatures), the interpreter and numpy's
    major version fix, with the machine's architecture (an extension's file name does not
    always say it: macOS). numpy's C API is the same across a major version, and a module built
    against a newer one than the running numpy refuses to import (ImportError, numpy's own
    check at ``import_array``): then the JIT flies."""
    import platform

    import numpy
    from vehicle.jit import signatures_digest
    major = numpy.__version__.split(".")[0]
    return (f"{signatures_digest()}-{sys.implementation.cache_tag}-{platform.machine()}"
            f"-numpy{major}")


def folder() -> Path:
    """The folder of the modules this checkout builds itself (the warm-up, fc-sim's
    builder): inside the kernels' cache folder (keyed on their sources), named ``_tag``."""
    global _folder
    if _folder is None or _folder.parent != cache_dir():
        _folder = cache_dir() / f"aot-{_tag()}"
    return _folder


def installed_folder(root: str | os.PathLike | None = None) -> Path:
    """The folder of the modules ``pip install`` built (``setup.py``): in this package
    (``INSTALLED``; under ``root``/vehicle/_aot for the build itself), named after a hash of
    the kernels' sources (not of where they are: ``vehicle.jit.kernels_digest``) and
    ``_tag``, so that an edited kernel in an editable install never loads them."""
    from vehicle.jit import kernels_digest
    base = INSTALLED if root is None else Path(root) / "vehicle" / "_aot"
    return base / f"aot-{kernels_digest()}-{_tag()}"


def module_path(name: str, where: Path | None = None) -> Path:
    """Module ``name``'s file in ``where`` (by default this checkout's ``folder``)."""
    return (where or folder()) / f"{name}{sysconfig.get_config_var('EXT_SUFFIX') or '.so'}"


_REFUSED: set[Path] = set()       # files that did not import in this process


def _candidates(name: str) -> list[Path]:
    """The files module ``name`` may load from, in order: the install's (if
    ``installed_enabled``), then this checkout's; those that exist and did not fail to
    import here before."""
    paths = [module_path(name, installed_folder())] if installed_enabled() else []
    paths.append(module_path(name))
    return [p for p in paths if p not in _REFUSED and p.is_file()]


def find(name: str) -> Path | None:
    """The file module ``name`` loads from first (``_candidates``); None if there is none."""
    found = _candidates(name)
    return found[0] if found else None


def _load_any(name: str):
    """Module ``name`` from the first of its files that imports (one that does not is
    reported, and the next is tried: a broken install's module falls back to this
    checkout's), or None. Loaded once per process."""
    found = _candidates(name)
    got = _LOADED.get(name)
    if got is not None and Path(got.__file__) in found:
        return got
    for path in found:
        try:
            spec = importlib.util.spec_from_file_location(name, path)
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
        except (ImportError, OSError) as exc:
            _REFUSED.add(path)
            print(f"fcsim: ahead-of-time module {path} does not load ({exc})",
                  file=sys.stderr)
            continue
        _LOADED[name] = module
        return module
    return None


def load(name: str):
    """The built module ``name`` (``_load_any``), or None (not built, turned off, or not
    loadable: then the caller flies the JIT path)."""
    return _load_any(name) if enabled() else None


def missing(names: tuple[str, ...]) -> tuple[str, ...]:
    """Those of ``names`` that no file gives (``_load_any``: a module that exists but does
    not import counts as missing, so that a builder makes this checkout's), whether or not
    loading is on."""
    return tuple(n for n in names if _load_any(n) is None)


def build(name: str, exports: list[tuple[str, object, tuple]],
          out: Path | None = None) -> Path:
    """Compile ``exports`` — (exported name, ``jitable`` function, an example call's
    arguments) — into module ``name`` in folder ``out`` (by default ``folder``) and put it
    in place atomically (a loader never sees half a file); returns its path. Needs numba
    and a C compiler; raises what pycc raises otherwise. Each function gets the argument types of its example call (``numba.typeof``:
    float64 arrays, floats, bools, ints, tuples), the return type inferred."""
    import shutil
    import tempfile

    from vehicle.jit import _register_all, import_numba
    numba = import_numba()
    _register_all(numba)
    import warnings
    with warnings.catch_warnings():     # "pending deprecation", since numba 0.57 (docs/control.md)
        warnings.simplefilter("ignore")
        from numba.pycc import CC
    out = Path(out or folder())
    out.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f".{name}-", dir=out))
    old_tempdir = tempfile.tempdir
    tempfile.tempdir = str(work)       # pycc's own build folder inside ours: one to remove
    try:
        cc = CC(name)
        cc.output_dir = str(work)
        cc.verbose = False
        for export_name, fn, args in exports:
            cc.export(export_name, tuple(numba.typeof(a) for a in args))(fn)
        cc.compile()
        built = work / cc.output_file
        final = module_path(name, out)
        os.replace(built, final)
        return final
    finally:
        tempfile.tempdir = old_tempdir
        shutil.rmtree(work, ignore_errors=True)


def _remove_leftovers(name: str, where: Path | None = None) -> None:
    """The work folders of builds of ``name`` in ``where`` (by default ``folder``) that
    were killed (SIGKILL runs no cleanup); called where no build of it is running (under
    the module's lock; the install's build)."""
    import shutil
    for path in (where or folder()).glob(f".{name}-*"):
        shutil.rmtree(path, ignore_errors=True)


def build_locked(registry: dict, names: tuple[str, ...] | None = None,
                 wait: bool = True) -> tuple[str, ...]:
    """Build those modules of ``registry`` (name -> a function returning the exports of
    ``build``; ``names``: those only) that are missing, each under a lock of its own (two
    processes never build the same module; two modules build side by side); returns the
    names built. ``wait=False``: skip a module another process is building."""
    import fcntl
    names = tuple(registry) if names is None else names
    if not enabled() or not missing(names):
        return ()
    out = folder()
    out.mkdir(parents=True, exist_ok=True)
    done = []
    for name in missing(names):
        with open(out / f".{name}.lock", "w") as lock:
            try:
                fcntl.flock(lock, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
            except BlockingIOError:
                continue
            if missing((name,)):         # again: a builder before us may have made it
                _remove_leftovers(name)
                build(name, registry[name]())
                done.append(name)
    return tuple(done)


def build_in_background(statement: str, names: tuple[str, ...]):
    """Start a child that runs ``statement`` (Python that builds modules ``names``, e.g.
    ``fcsim.kernels.build_aot(wait=False)``) at the lowest priority, dying with this
    process; returns it (``subprocess.Popen``), or None when none of ``names`` is missing,
    building is off, or numba is not installed. Its output is discarded: a failed build
    leaves the JIT path flying, as before."""
    import shutil
    import subprocess
    from vehicle.jit import child_env, child_prologue, numba_importable
    if not enabled() or not missing(names) or not numba_importable() or not (
            shutil.which("cc") or shutil.which("gcc")):
        return None
    # the child finds the cache folder from the sources as they are when it builds (an
    # edit since this process started builds into the edited sources' folder, not ours);
    # a session of its own, so that stop_builder ends the compiler it runs too
    return subprocess.Popen([sys.executable, "-c", child_prologue(pin_cache=False) + statement],
                            env=child_env(), stdin=subprocess.DEVNULL, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def stop_builder(child) -> None:
    """End a ``build_in_background`` child and what it runs (its process group: pycc's C
    compiler and linker), and reap it. Its work folder is removed by the next build."""
    import signal
    if child.poll() is None:
        try:
            os.killpg(child.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            child.kill()
    child.wait()
