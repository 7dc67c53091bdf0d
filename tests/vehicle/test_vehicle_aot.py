"""Modules built ahead of time (vehicle.aot): the same source as the python path, to the bit;
loaded without numba; never a stale, broken or half-written one; one builder at a time."""
from __future__ import annotations

import fcntl
import math
import random
import subprocess
import sys

import pytest

pytest.importorskip("numba")
from aot_support import aot_buildable  # noqa: E402

if not aot_buildable():
    pytest.skip("FCSIM_AOT=0 or no compilers: pycc builds nothing", allow_module_level=True)

import numpy as np  # noqa: E402

import vehicle.jit as jit  # noqa: E402
from vehicle import aot  # noqa: E402
from vehicle.jit_math import py_atan2, py_hypot  # noqa: E402


def kernel(w, x, y, flag, n):
    """A small entry point on the kernels' types: a float64 array written in place, floats,
    a bool, an int, a tuple returned; it calls two @jitable functions of vehicle.jit_math."""
    w[0] = py_hypot(x, y)
    w[1] = py_atan2(y, x) if flag else math.sqrt(abs(x) + 1.0) / 3.0
    return w[0] * w[1], n + 1, not flag


@pytest.fixture
def folder(tmp_path, monkeypatch):
    """A cache folder of this test's own (the session's modules are not touched)."""
    monkeypatch.setattr(jit, "_cache_dir", tmp_path / "kernels")
    monkeypatch.setattr(aot, "_LOADED", {})
    monkeypatch.setattr(aot, "_REFUSED", set())
    return tmp_path / "kernels"


@pytest.fixture
def built(folder):
    args = (np.zeros(2), 0.5, -0.25, True, 3)
    path = aot.build("aot_probe", [("kernel", kernel, args)])
    return path


def test_built_module_gives_the_python_bits(built):
    assert built == aot.module_path("aot_probe") and built.is_file()
    assert not [p for p in built.parent.iterdir() if p.name.startswith(".aot_probe-")]
    module = aot.load("aot_probe")
    rng = random.Random(5)
    for _ in range(2000):
        x, y = rng.uniform(-1e3, 1e3), rng.uniform(-1e-3, 1e3)
        flag = rng.random() < 0.5
        a, b = [0.0, 0.0], np.zeros(2)
        want = kernel(a, x, y, flag, 7)
        got = module.kernel(b, x, y, flag, 7)
        assert got == want and b.tolist() == a
        assert [float(v).hex() for v in b] == [v.hex() for v in a]


def test_loads_and_runs_without_numba(built):
    code = ("import sys, pathlib, numpy as np, vehicle.jit as j, vehicle.aot as a\n"
            f"j._cache_dir = pathlib.Path({str(jit._cache_dir)!r})\n"
            "m = a.load('aot_probe'); w = np.zeros(2)\n"
            "print(repr(m.kernel(w, 3.0, 4.0, False, 1)), w.tolist())\n"
            "sys.exit(3 if 'numba' in sys.modules or 'llvmlite' in sys.modules else 0)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=jit.child_env(), timeout=60)
    assert out.returncode == 0, out.stderr
    w = [0.0, 0.0]
    assert out.stdout.split() == f"{kernel(w, 3.0, 4.0, False, 1)!r} {w}".split()


def test_nothing_to_load_until_built_and_not_when_turned_off(built, monkeypatch):
    assert aot.load("not_built") is None and aot.missing(("not_built", "aot_probe")) == (
        "not_built",)
    monkeypatch.setattr(aot, "_LOADED", {})
    with aot.jit_only():
        assert aot.load("aot_probe") is None and not aot.enabled()
        assert aot.build_in_background("raise SystemExit(1)", ("not_built",)) is None
    assert aot.enabled() and aot.load("aot_probe") is not None
    monkeypatch.setenv(aot.ENV, "0")
    monkeypatch.setattr(aot, "_LOADED", {})
    assert aot.load("aot_probe") is None


def test_the_installs_modules_come_first_and_cache_mode_ignores_them(built, monkeypatch,
                                                                      tmp_path):
    """What ``pip install`` built (setup.py: ``installed_folder``) is loaded before this
    checkout's own; ``FCSIM_AOT=cache`` looks at the checkout's only; the install's folder is
    named after the kernels' sources, not after where they are installed."""
    import shutil
    monkeypatch.setattr(aot, "INSTALLED", tmp_path / "site" / "vehicle" / "_aot")
    assert aot.installed_folder() == aot.installed_folder(tmp_path / "site")
    assert aot.find("aot_probe") == built                     # nothing installed: the cache's
    installed = aot.module_path("aot_probe", aot.installed_folder())
    installed.parent.mkdir(parents=True)
    shutil.copy(built, installed)
    assert aot.find("aot_probe") == installed
    assert aot.load("aot_probe").__file__ == str(installed)
    built.unlink()
    assert aot.missing(("aot_probe",)) == ()
    monkeypatch.setenv(aot.ENV, "cache")
    assert aot.enabled() and not aot.installed_enabled()
    assert aot.find("aot_probe") is None and aot.missing(("aot_probe",)) == ("aot_probe",)
    copy = tmp_path / "copy"                              # the same files, another root
    for pkg in ("vehicle", "mixer", "fc", "sitl", "fcsim"):
        shutil.copytree(jit._ROOT / pkg, copy / pkg,
                        ignore=shutil.ignore_patterns("__pycache__", "_aot"))
    code = "import vehicle.jit as j; print(j._ROOT, j.kernels_digest(), j.cache_dir().name)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=copy, env=dict(jit.child_env(), PYTHONPATH=str(copy)), timeout=60)
    assert out.returncode == 0, out.stderr
    root, key, cache_name = out.stdout.split()
    assert root == str(copy) and key == jit.kernels_digest()
    assert cache_name != jit.cache_dir().name                # numba's entries name the path
    with open(copy / "fc" / "laws" / "altitude.py", "a", encoding="utf-8") as f:
        f.write("\n# an edit of a kernel\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=copy, env=dict(jit.child_env(), PYTHONPATH=str(copy)), timeout=60)
    assert out.returncode == 0 and out.stdout.split()[1] != key, out.stderr


def test_an_installed_module_that_does_not_import_falls_back_to_the_checkouts(
        built, monkeypatch, tmp_path, capsys):
    """The install's file exists but does not import (another numpy, a broken file): it is
    reported, this checkout's module loads instead, and where there is none the name counts
    as missing, so that a builder makes it."""
    monkeypatch.setattr(aot, "INSTALLED", tmp_path / "site" / "vehicle" / "_aot")
    monkeypatch.setattr(aot, "_REFUSED", set())
    broken = aot.module_path("aot_probe", aot.installed_folder())
    broken.parent.mkdir(parents=True)
    broken.write_bytes(b"\x7fELF not really")
    assert aot.find("aot_probe") == broken
    module = aot.load("aot_probe")
    assert module is not None and module.__file__ == str(built)
    assert "does not load" in capsys.readouterr().err
    assert aot.find("aot_probe") == built and aot.missing(("aot_probe",)) == ()
    monkeypatch.setattr(aot, "_REFUSED", set())
    monkeypatch.setattr(aot, "_LOADED", {})
    built.unlink()
    assert aot.missing(("aot_probe",)) == ("aot_probe",)
    assert aot.load("aot_probe") is None


def test_a_broken_file_is_refused_and_the_jit_flies(folder, capsys):
    path = aot.module_path("broken")
    path.parent.mkdir(parents=True)
    path.write_bytes(b"\x7fELF not really")
    assert aot.load("broken") is None
    assert "does not load" in capsys.readouterr().err


def test_a_second_builder_gives_way_and_a_waiting_one_builds_what_is_left(folder):
    calls = []

    def exports():
        calls.append(1)
        return [("kernel", kernel, (np.zeros(2), 0.5, -0.25, True, 3))]
    aot.folder().mkdir(parents=True)
    with open(aot.folder() / ".aot_two.lock", "w") as held:
        fcntl.flock(held, fcntl.LOCK_EX)         # another process is building
        assert aot.build_locked({"aot_two": exports}, wait=False) == ()
        assert calls == [] and aot.missing(("aot_two",)) == ("aot_two",)
    assert aot.build_locked({"aot_two": exports}) == ("aot_two",)
    assert aot.build_locked({"aot_two": exports}) == ()      # built: nothing to do
    assert calls == [1] and aot.load("aot_two").kernel(np.zeros(2), 3.0, 4.0, True, 0)[1] == 1


def test_a_failed_build_leaves_nothing(folder):
    def bad(w):
        return w.no_such_attribute
    with pytest.raises(Exception):
        aot.build("aot_bad", [("bad", bad, (np.zeros(2),))])
    assert aot.missing(("aot_bad",)) == ("aot_bad",)
    assert [p.name for p in aot.folder().iterdir()] == []
