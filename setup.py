"""The install builds the compiled kernels ahead of time; everything else is pyproject.toml.

``pip install`` (editable or not) runs setuptools' ``build_py``; after it, numba's
ahead-of-time compiler builds fc-sim's and its plant's kernels (``vehicle.aot``,
``fcsim.kernels.AOT_MODULES``: about 20 s, two children side by side) into
``vehicle/_aot/`` of what is installed — the source tree for ``pip install -e .``
(git ignores it), the wheel otherwise. The first ``fc-sim`` then loads them in a few
milliseconds instead of compiling numba's JIT for 15-20 s. numba and numpy are therefore
build requirements too (pyproject.toml ``[build-system]``).

A build that fails (no C compiler, an exotic platform) does not fail the install: it says
so, and fc-sim compiles on its first run as it always could. ``FCSIM_AOT=0`` skips it.

pip builds in an environment of its own, with the newest numpy that numba allows. The
modules' folder names numpy's major version, so an environment that pins numpy 1.x does not
use modules built against numpy 2 (fc-sim then compiles numba's JIT on its first run and
builds modules of its own beside the flight); ``pip install --no-build-isolation -e .``
builds against the environment's numpy. The message of the build names the numpy it used.
"""
import os
import subprocess
import sys
import time
from pathlib import Path

from setuptools import Distribution, setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent
OFF = ("0", "no", "false", "off")


def build_kernels(root: Path) -> tuple[bool, str]:
    """Build the modules into ``root``/vehicle/_aot with this interpreter (the build's, which
    has numba), in a child; (whether they are there now, what to say). Never raises."""
    t0 = time.monotonic()
    try:
        env = dict(os.environ,
                   PYTHONPATH=os.pathsep.join([str(HERE)] + [p for p in sys.path if p]))
        code = ("import numpy, fcsim.kernels as k\n"
                f"built = k.build_installed({str(root)!r})\n"
                "print((' '.join(built) or '-') + ' against numpy ' + numpy.__version__)\n")
        done = subprocess.run([sys.executable, "-c", code], cwd=HERE, env=env,
                              capture_output=True, text=True, errors="replace", timeout=1800)
        if done.returncode == 0:
            built = (done.stdout.strip().splitlines() or [""])[-1]
            if built.startswith("- "):
                return True, "fcsim: the kernels built ahead of time are up to date"
            return True, (f"fcsim: kernels built ahead of time ({built}) into "
                          f"{root / 'vehicle' / '_aot'} in {time.monotonic() - t0:.0f} s")
        why = " | ".join((done.stdout + done.stderr).strip().splitlines()[-3:])
    except Exception as exc:  # noqa: BLE001 - the install goes on without the modules
        why = f"{type(exc).__name__}: {exc}"
    return False, (f"fcsim: WARNING: the kernels were not built ahead of time ({why}); "
                   "fc-sim compiles them on its first run instead")


class build_py_and_kernels(build_py):
    """setuptools' build_py, then the kernels built ahead of time where it installs."""

    def run(self):
        super().run()
        if os.environ.get("FCSIM_AOT", "1").strip().lower() in OFF:
            return
        ok, message = build_kernels(self.kernels_root())
        print(message, file=sys.stdout if ok else sys.stderr, flush=True)

    def kernels_root(self) -> Path:
        """Where the modules go: the source tree of an editable install (setuptools sets
        ``editable_mode``; the package is imported from there), the wheel's build folder
        otherwise."""
        if getattr(self, "editable_mode", False):
            return HERE
        return Path(self.build_lib).resolve()


class BinaryDistribution(Distribution):
    """A wheel that holds the modules is for this platform and interpreter, not
    ``py3-none-any``."""

    def has_ext_modules(self):
        return os.environ.get("FCSIM_AOT", "1").strip().lower() not in OFF


if __name__ == "__main__":          # as setuptools' build backend runs this file
    setup(cmdclass={"build_py": build_py_and_kernels}, distclass=BinaryDistribution)
