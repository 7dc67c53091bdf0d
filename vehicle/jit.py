"""One source for the compiled and the interpreted paths of every model and law.

A model or a law is written once, as plain Python on floats, float64 arrays and
tuples, in the subset numba compiles. ``@jitable`` marks such a function: it is
returned unchanged, so the ``python`` backend calls it as it stands (numba is not even
imported). ``compiled(fn)`` is the ``numba`` backend of an entry point: numba is
imported then, every ``@jitable`` function is registered with numba (as
``numba.extending.register_jitable``: a call from compiled code compiles the same
function object), and ``fn`` is compiled with ``njit(cache=True, fastmath=False)``.
Both paths therefore execute the same source; with ``fastmath=False`` (no
reassociation, no FMA contraction) and only operations whose result IEEE 754 fixes
(+, −, ×, ÷, sqrt; the CPython semantics of ``max``/``min``/``hypot`` are written out
as functions in ``vehicle.jit_math``), they agree to the bit.

numba's on-disk cache is keyed on the file of the compiled entry point only and does
not notice an edit in a callee elsewhere. The cache therefore lives in a folder named
after a hash of every source file that holds a ``@jitable`` function
(``~/.cache/fcsim-numba/<hash>``, or under ``NUMBA_CACHE_DIR`` if that is set; the hash
covers the checkout's path too, as numba's entries do): an edit anywhere in the kernels
starts a fresh cache instead of loading stale machine code.
"""
from __future__ import annotations

import contextlib
import hashlib
import os
import sys
import threading
from pathlib import Path

_JITABLE: dict[object, str] = {}           # function -> numba inline option
_REGISTERED: set[object] = set()
_COMPILED: dict[object, object] = {}


def jitable(fn=None, *, inline: bool = False):
    """Mark ``fn`` as part of a kernel: unchanged for Python, compiled where a compiled
    entry point calls it. ``inline=True`` inlines it into its callers (numba IR)."""
    def mark(f):
        _JITABLE[f] = "always" if inline else "never"
        return f
    return mark if fn is None else mark(fn)


# Modules numba's import loads that fc-sim's processes never use (lean_numba_import).
# numba.core.config reads this file from the working directory (with PyYAML) if it exists.
NUMBA_SKIPPED_MODULES = ("scipy", "yaml")
NUMBA_CONFIG_FILE = ".numba_config.yaml"
_LEAN_IMPORT = False


def lean_numba_import(on: bool = True) -> bool:
    """Whether numba is imported without scipy and PyYAML (``import_numba``) from now on
    in this process; returns the previous setting. About 20 ms of each of fc-sim's and
    its plant's starts, both on the way to the first flying tick. For the entry points
    that own their process and its threads (``fc-sim``, ``sitl-plant``): while numba
    imports, an import of scipy or yaml in another thread would fail, and none of
    theirs makes one."""
    global _LEAN_IMPORT
    previous, _LEAN_IMPORT = _LEAN_IMPORT, bool(on)
    return previous


def import_numba():
    """numba, imported as ``compiled`` needs it. After ``lean_numba_import``, the modules
    of NUMBA_SKIPPED_MODULES not yet loaded are answered absent while numba imports, then
    unmarked (a later ``import scipy`` works as usual): scipy only serves numba's check of
    its version at import (numba's linalg looks for scipy again when a kernel uses it, none
    of ours does), PyYAML only numba's config file, so yaml is left alone when that file
    is in the working directory."""
    if "numba" in sys.modules or not _LEAN_IMPORT:
        import numba
        return numba
    skip = [m for m in NUMBA_SKIPPED_MODULES if m not in sys.modules
            and not (m == "yaml" and os.path.exists(NUMBA_CONFIG_FILE))]
    with _absent(skip):
        import numba
    return numba


@contextlib.contextmanager
def _absent(names):
    """While the block runs, an import of each module of ``names`` raises ImportError at
    once (the module marked None in sys.modules); unmarked afterwards, so that it imports
    as usual later. For modules not loaded yet."""
    for m in names:
        sys.modules[m] = None
    try:
        yield
    finally:
        for m in names:
            if m in sys.modules and sys.modules[m] is None:
                del sys.modules[m]


def numba_importable() -> bool:
    import importlib.util
    return importlib.util.find_spec("numba") is not None


_ROOT = Path(__file__).resolve().parent.parent
_PACKAGES = ("vehicle", "mixer", "fc", "sitl", "fcsim")
_cache_dir: Path | None = None
_keys: tuple | None = None     # ((root, cache folder) they were read with, kernels, signatures)


CONSTANTS_MARK = "# numba: kernel constants"
SIGNATURES_MARK = "# numba: ahead-of-time signatures"   # vehicle.aot's example calls


def _marked() -> dict[str, list[Path]]:
    """The project's source files, read once: "kernel" those that hold a @jitable function
    or carry CONSTANTS_MARK, "signatures" those that carry SIGNATURES_MARK."""
    out: dict[str, list[Path]] = {"kernel": [], "signatures": []}
    for pkg in _PACKAGES:
        for path in sorted((_ROOT / pkg).rglob("*.py")):
            text = path.read_text(encoding="utf-8")
            if "@jitable" in text or CONSTANTS_MARK in text:
                out["kernel"].append(path)
            if SIGNATURES_MARK in text:
                out["signatures"].append(path)
    return out


def kernel_sources() -> list[Path]:
    """Every project source file that holds a @jitable function, or whose constants the
    kernels use (it carries the line CONSTANTS_MARK: numba bakes a global's value into the
    machine code, so an edit there must start a fresh cache too); found by reading them,
    so the answer does not depend on what was imported. A function handed to ``compiled``
    is marked @jitable too, so its file is among them."""
    return _marked()["kernel"]


def _digest(paths: list[Path], seed: bytes = b"") -> str:
    h = hashlib.sha256(seed)
    for path in paths:
        h.update(path.relative_to(_ROOT).as_posix().encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def cache_dir() -> Path:
    """numba's cache folder for the kernels as they are now (see the module doc)."""
    global _cache_dir, _keys
    if _cache_dir is None:
        marked = _marked()    # numba keys its entries by source path too: the root is hashed
        digest = _digest(marked["kernel"], str(_ROOT).encode())
        base = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
            os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "fcsim-numba")
        _cache_dir = Path(base) / digest[:16]
        _keys = ((_ROOT, _cache_dir), _digest(marked["kernel"])[:16],
                 _digest(marked["signatures"])[:8])
    return _cache_dir


def _read_keys() -> tuple:
    """``_keys``, read again if the root or the cache folder was set from outside since
    (a test's)."""
    global _keys
    read_with = (_ROOT, cache_dir())
    if _keys is None or _keys[0] != read_with:
        marked = _marked()
        _keys = (read_with, _digest(marked["kernel"])[:16], _digest(marked["signatures"])[:8])
    return _keys


def kernels_digest() -> str:
    """A hash of the kernels' sources alone (``cache_dir``'s without the checkout's path):
    it names the modules an install builds ahead of time (``vehicle.aot.installed_folder``),
    the same wherever the files are installed."""
    return _read_keys()[1]


def signatures_digest() -> str:
    """A hash of the files carrying SIGNATURES_MARK, read with ``cache_dir``'s sources."""
    return _read_keys()[2]


LOAD_SWITCH_INTERVAL_S = 0.0002   # the interpreter's thread switch interval during a load


def compile_in_child(statements: str | tuple[str, ...], timeout_s: float = 900.0) -> None:
    """Run each of ``statements`` (Python that compiles kernels into numba's cache) in a
    child interpreter of its own with this one's import path, all at once, and wait for
    them. A compile is mostly Python (numba's typing and lowering): in a thread it holds the
    GIL for most of its 10-20 s and the loop beside it falls seconds behind real time
    (measured 2026-12-25: lateness p99 4.7 s on a first run); a child has its own, and runs
    at the lowest priority (``vehicle.procs.lowest_priority``), and children side by side
    use the cores a machine has free. RuntimeError with a failed child's last output lines (the others are
    still waited for: what they compiled is cached), or when ``timeout_s`` (one bound for
    all the children) ends first: the children still compiling are killed."""
    import subprocess
    import tempfile
    import time
    if isinstance(statements, str):
        statements = (statements,)
    env = child_env()
    prologue = child_prologue()
    deadline = time.monotonic() + timeout_s          # one bound for all of them
    children = []
    failed = None
    try:
        for statement in statements:      # output to files: no child stalls on a full pipe
            out = tempfile.TemporaryFile("w+")
            try:
                child = subprocess.Popen([sys.executable, "-c", prologue + statement], env=env,
                                         stdout=out, stderr=subprocess.STDOUT, text=True,
                                         stdin=subprocess.DEVNULL)
            except BaseException:
                out.close()
                raise
            children.append((child, out))
        for child, out in children:
            try:
                child.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                failed = failed or f"compiling in a child took longer than {timeout_s:g} s"
                break
            if child.returncode != 0 and failed is None:
                out.seek(0)
                tail = " | ".join(out.read().strip().splitlines()[-3:])
                failed = f"compiling in a child failed (exit {child.returncode}): {tail}"
    finally:
        for child, out in children:
            if child.poll() is None:
                child.kill()
                child.wait()
            out.close()
    if failed is not None:
        raise RuntimeError(failed)


def child_env() -> dict:
    """This process's environment with its import path, for a child interpreter."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
    return env


def child_prologue(pin_cache: bool = True) -> str:
    """The first lines of a child's program that builds kernels: this process's cache
    folder (``pin_cache``), the lowest priority (``vehicle.procs.lowest_priority``), and
    an end with this process (``vehicle.procs.die_with_parent``: with the thread that
    starts the child, on Linux)."""
    pin = f"_j._cache_dir = pathlib.Path({str(cache_dir())!r})\n" if pin_cache else ""
    return (f"import pathlib, vehicle.jit as _j, vehicle.procs as _p\n{pin}"
            f"_p.lowest_priority(); _p.die_with_parent({os.getpid()})\n")


def background_loader(target, name: str, child: str | tuple[str, ...] | None = None,
                      entries: tuple[str, ...] = ()) -> threading.Thread:
    """A daemon thread (not started) that runs ``target`` (a kernel load) with the
    interpreter's switch interval shortened to LOAD_SWITCH_INTERVAL_S, so the thread that
    paces the loop gets the GIL back within a fraction of a tick instead of after the
    default 5 ms; the interval is restored when the load ends. With ``child`` (a Python
    statement, or a tuple of them, one per child, that compiles the kernels ``target``
    loads) and a cache that lacks one of ``entries`` (``kernel_cache_warm``), the compile
    runs in child interpreters first (``compile_in_child``: the thread only waits for them)
    and ``target`` loads from the cache; if a child fails, ``target`` compiles what is
    missing here, as without ``child``."""
    def run() -> None:
        if child is not None and not kernel_cache_warm(entries):
            import subprocess
            try:
                compile_in_child(child)
            except (OSError, RuntimeError, ValueError, subprocess.TimeoutExpired) as exc:
                print(f"fcsim: {exc}; compiling in this process instead", file=sys.stderr)
        old = sys.getswitchinterval()
        sys.setswitchinterval(min(old, LOAD_SWITCH_INTERVAL_S))
        try:
            target()
        finally:
            sys.setswitchinterval(old)
    return threading.Thread(target=run, daemon=True, name=name)


def kernel_cache_warm(entries: tuple[str, ...] = ()) -> bool:
    """True if numba's cache folder for the kernels as they are now holds compiled code,
    and for each of ``entries`` ("module.function", e.g. "ekf.ekf_tick": numba's index
    names) an index: a run interrupted while compiling leaves some kernels uncached."""
    d = cache_dir()
    if not (d.is_dir() and any(d.rglob("*.nbc"))):
        return False
    return all(any(d.rglob(f"{name}-*.nbi")) for name in entries)


def _register_all(numba) -> None:
    from numba.extending import register_jitable
    for f, inline in list(_JITABLE.items()):
        if f not in _REGISTERED:
            register_jitable(inline=inline)(f)
            _REGISTERED.add(f)


_TARGET_READY = False
_LOAD_PATCHED = False
BLAS_PROBE = "scipy.linalg.cython_blas"


def _init_numba_target() -> None:
    """Initialise numba's CPU target (its typing and lowering registries) once: what a
    compile needs.

    The first initialisation imports ``numba.np.arraymath``, whose module-level BLAS probe
    (``_check_blas``) imports ``scipy.linalg``: 0.3 s of a 0.4 s kernel load from the
    cache, measured, for nothing the kernels use (they are scalar code; the probe only
    picks ``np.correlate``'s inner product). When scipy.linalg is not loaded yet the probe
    is answered "no BLAS" (the module is marked absent for the duration of the
    initialisation, then unmarked, so scipy imports normally afterwards); numba's own
    ``np.linalg`` and ``np.dot`` check for scipy again when a kernel uses them.
    """
    global _TARGET_READY
    if _TARGET_READY:
        return
    from numba.core.registry import cpu_target
    blocked = "scipy.linalg" not in sys.modules and BLAS_PROBE not in sys.modules
    with _absent([BLAS_PROBE] if blocked else []):
        cpu_target.typing_context.refresh()
        cpu_target.target_context.refresh()
    _TARGET_READY = True


def _load_without_registries() -> None:
    """Let numba load cached machine code without initialising the whole target first.

    numba's ``Cache.load_overload`` refreshes the target context before it looks in the
    cache: it imports every typing and lowering registry (about 70 modules, 0.15-0.3 s
    here, once per process: in fc-sim's process and again in its plant's, both on the
    way to the vehicle's first flying tick), though rebuilding cached code needs none of
    them, only numba's runtime (NRT: its symbols and atomic helpers). The load is
    replaced by one that initialises the NRT, looks in the cache, and on a miss
    initialises the whole target (``_init_numba_target``) before numba compiles; numba's
    compiler refreshes the target itself as well (``CompilerBase``), so a compile is
    exactly as before. Left as numba has it if its cache does not look as expected
    (then ``compiled`` initialises the target first, as it used to).
    """
    global _LOAD_PATCHED
    if _LOAD_PATCHED:
        return
    _LOAD_PATCHED = True
    try:
        from numba.core import caching
        from numba.core.runtime import nrt
        cache_cls = caching.Cache
        original = cache_cls.load_overload
        guard = cache_cls._guard_against_spurious_io_errors
        load = cache_cls._load_overload
        rtsys = nrt.rtsys
    except (ImportError, AttributeError):
        _init_numba_target()
        return

    def load_overload(self, sig, target_context):
        if target_context is not _cpu_target_context():
            return original(self, sig, target_context)
        rtsys.initialize(target_context)
        with guard(self):
            got = load(self, sig, target_context)
            if got is None:
                _init_numba_target()        # a miss: numba compiles next
            return got
        _init_numba_target()                # an I/O error swallowed: numba compiles next
        return None

    cache_cls.load_overload = load_overload


def _cpu_target_context():
    from numba.core.registry import cpu_target
    return cpu_target.target_context


def compiled(fn, parallel: bool = False):
    """The numba dispatcher of entry point ``fn`` (compiled, or loaded from the cache, at
    its first call). ImportError without numba. parallel: numba's ``parallel=True`` (a
    ``numba.prange`` loop in ``fn`` runs on numba's threads; in Python ``numba.prange``
    is ``range``); an entry point is compiled one way only."""
    got = _COMPILED.get(fn)
    if got is not None:
        return got
    numba = import_numba()
    _load_without_registries()
    _register_all(numba)
    numba.config.CACHE_DIR = str(cache_dir())
    got = numba.njit(cache=True, fastmath=False, parallel=parallel)(fn)
    _COMPILED[fn] = got
    return got


def entry_point(kernel, args: tuple):
    """The compiled entry of numba ``kernel`` for the argument types of ``args`` (a call
    the warm-up made): the same machine code the dispatcher calls for them, without its
    per-call type resolution of every argument (about 1 µs for the ~28 of a flying
    tick). Later arguments are converted to those types (float64, bool, int64) as they
    are passed. Falls back to the dispatcher if numba does not expose the entry."""
    try:
        from numba import typeof
        entry = kernel.overloads[tuple(typeof(a) for a in args)].entry_point
    except (ImportError, AttributeError, KeyError, TypeError, ValueError):
        return kernel
    return entry if callable(entry) else kernel
