"""``pip install`` builds the kernels ahead of time (setup.py): a wheel of the project holds
fc-sim's and its plant's modules, and the first fc-sim of that install, numba's cache empty,
flies them at once without compiling anything or loading numba; a build that cannot be done
leaves the install going."""
import os
import shutil
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from conftest import child_pids, client, cmdline, free_udp_port, mavutil

pytest.importorskip("numba")
from aot_support import aot_buildable  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
MAV = mavutil.mavlink


def _source_copy(dest: Path) -> Path:
    """What an sdist holds of the project (no caches, logs, or modules built before)."""
    dest.mkdir()
    for name in ("pyproject.toml", "setup.py", "README.md"):
        shutil.copy(ROOT / name, dest / name)
    for pkg in ("vehicle", "mixer", "sitl", "fc", "mavlink_bridge", "dataflash", "fcsim"):
        shutil.copytree(ROOT / pkg, dest / pkg,
                        ignore=shutil.ignore_patterns("__pycache__", "_aot"))
    return dest


def _wheel(tmp_path: Path, env: dict | None = None) -> tuple[Path, str]:
    """A wheel of a copy of the sources, built as pip builds one (the build requirements
    from this environment: no download); the wheel and pip's verbose output."""
    src = _source_copy(tmp_path / "src")
    built = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-v",
         "-w", str(tmp_path / "wheel"), str(src)], capture_output=True, text=True,
        timeout=600, env=env)
    assert built.returncode == 0, built.stdout + built.stderr
    return next((tmp_path / "wheel").glob("*.whl")), built.stdout + built.stderr


@pytest.mark.slow
@pytest.mark.skipif(not aot_buildable(), reason="FCSIM_AOT=0 or no compilers: no module built")
def test_the_install_builds_the_modules_and_the_first_run_flies_them(tmp_path, sitl_factory):
    from fcsim.kernels import AOT_MODULES
    from vehicle import aot
    wheel, out = _wheel(tmp_path)
    assert "fcsim: kernels built ahead of time (fc_kernels plant_kernel against numpy" in out
    assert "-none-any" not in wheel.name and "linux" in wheel.name, wheel.name  # not pure
    folder = f"vehicle/_aot/{aot.installed_folder().name}/"
    names = zipfile.ZipFile(wheel).namelist()
    for name in AOT_MODULES:       # named after the sources' hash, as this checkout's would be
        assert folder + aot.module_path(name).name in names, names
    assert not [n for n in names if "/_aot/" in n and "/." in n], names   # no work folder
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)

    port = free_udp_port()
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    env = dict(os.environ, PYTHONPATH=str(site), NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    sitl = sitl_factory("--gcs", f"udpout:127.0.0.1:{port}", env=env, cwd=run_dir)
    assert f"{site}/vehicle/airframe" in sitl.banner, sitl.banner      # the installed copy
    assert "(laws built ahead of time)" in sitl.banner, sitl.banner
    m = client(port)
    t0 = time.monotonic()
    while True:
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=1.0)
        if hb is not None and hb.system_status != MAV.MAV_STATE_BOOT:
            break
        assert time.monotonic() - t0 < 30, sitl.stderr_so_far()
    assert m.recv_match(type="ATTITUDE", blocking=True, timeout=5.0) is not None
    for pid in (sitl.proc.pid, sitl.plant_pid):       # neither process loaded numba's LLVM
        assert "llvmlite" not in Path(f"/proc/{pid}/maps").read_text()
    assert not [c for c in child_pids(sitl.proc.pid) if "build_aot" in cmdline(c)]
    err = sitl.stop()
    assert sitl.proc.returncode == 0, err
    assert "compiling" not in err, err
    assert not (tmp_path / "numba").exists() or not any((tmp_path / "numba").rglob("*.nbi"))


def _setup_py():
    import importlib.util
    spec = importlib.util.spec_from_file_location("fcsim_setup", ROOT / "setup.py")
    setup_py = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(setup_py)               # not __main__: setup() is not called
    return setup_py


def test_a_failed_build_says_why_and_leaves_the_install_going(tmp_path):
    """setup.py's step never raises: a build that cannot be done (here: the modules'
    folder is a file) is reported with its cause, and nothing is left half-built."""
    (tmp_path / "vehicle").mkdir()
    (tmp_path / "vehicle" / "_aot").write_text("not a folder")
    ok, message = _setup_py().build_kernels(tmp_path)
    assert not ok and "WARNING: the kernels were not built ahead of time" in message, message
    assert "NotADirectoryError" in message or "FileExistsError" in message, message
    assert "fc-sim compiles them on its first run" in message
    assert (tmp_path / "vehicle" / "_aot").read_text() == "not a folder"


def test_without_a_c_compiler_pip_still_builds_the_wheel(tmp_path):
    """pip's own build with no working C compiler (CC=false: pycc refuses at once): the
    wheel is built, without modules, and the build said why."""
    wheel, out = _wheel(tmp_path, env=dict(os.environ, CC="false"))
    assert "WARNING: the kernels were not built ahead of time" in out, out[-2000:]
    assert not [n for n in zipfile.ZipFile(wheel).namelist() if "/_aot/" in n]


def test_an_editable_install_puts_the_modules_in_the_source_tree(tmp_path):
    """The root setup.py builds into: the source tree when setuptools builds an editable
    install (it sets ``editable_mode`` on build_py), the wheel's build folder otherwise."""
    from setuptools import Distribution
    setup_py = _setup_py()
    cmd = setup_py.build_py_and_kernels(Distribution())
    cmd.build_lib = str(tmp_path / "build" / "lib")
    assert cmd.kernels_root() == tmp_path / "build" / "lib"
    cmd.editable_mode = True
    assert cmd.kernels_root() == ROOT
