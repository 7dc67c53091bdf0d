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
"""
import os
import subprocess
import sys
import time
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent
OFF = ("0", "no", "false", "off")


def build_kernels(root: Path) -> tuple[bool, str]:
    """Build the modules into ``root``/vehicle/_aot with this interpreter (the build's, which
    has numba), in a child; (whether they are there now, what to say). Never raises."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(HERE)] + [p for p in sys.path if p]))
    t0 = time.monotonic()
    try:
        done = subprocess.run(
            [sys.executable, "-c",
             f"import fcsim.kernels as k; print(' '.join(k.build_installed({str(root)!r})))"],
            cwd=HERE, env=env, capture_output=True, text=True, timeout=1800)
    except (OSError, subprocess.SubprocessError) as exc:
        done = subprocess.CompletedProcess([], 1, "", str(exc))
    if done.returncode == 0:
        built = (done.stdout.strip().splitlines() or [""])[-1]
        if not built:
            return True, "fcsim: the kernels built ahead of time are up to date"
        return True, (f"fcsim: kernels built ahead of time ({built}) into "
                      f"{root / 'vehicle' / '_aot'} in {time.monotonic() - t0:.0f} s")
    tail = " | ".join((done.stdout + done.stderr).strip().splitlines()[-3:])
    return False, (f"fcsim: WARNING: the kernels were not built ahead of time ({tail}); "
                   "fc-sim compiles them on its first run instead")


class build_py_and_kernels(build_py):
    """setuptools' build_py, then the kernels built ahead of time where it installs."""

    def run(self):
        super().run()
        if os.environ.get("FCSIM_AOT", "1").strip().lower() in OFF:
            return
        root = HERE if getattr(self, "editable_mode", False) else Path(self.build_lib).resolve()
        ok, message = build_kernels(root)
        print(message, file=sys.stdout if ok else sys.stderr, flush=True)


if __name__ == "__main__":          # as setuptools' build backend runs this file
    setup(cmdclass={"build_py": build_py_and_kernels})
