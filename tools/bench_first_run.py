"""Row 0c of tools/bench.py: the first run of fc-sim after ``pip install``.

An install is imitated without pip (no download, no new virtualenv): the packages are
copied into a folder of their own as a wheel lays them out, and the install's step that
``setup.py`` adds — the kernels built ahead of time into ``vehicle/_aot`` — is run there as
setup.py runs it (``fcsim.kernels.build_installed``). fc-sim is then launched from that
folder with numba's cache empty and no bytecode cache, as a user's first ``fc-sim`` is;
and once more without the install's modules (``FCSIM_AOT=cache``, the case of an install
that had no C compiler, or of an edited kernel), where fc-sim flies the python path while
numba compiles.
"""
from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from bench_common import LOOPBACK, PACKAGES, TREE, Bench, met

FIRST_RUN_TARGET_S = 10.0


def _installed_copy(dest: Path) -> float:
    """The packages of TREE copied to ``dest``, the modules built there; seconds of the
    build (setup.py's share of ``pip install``)."""
    for pkg in PACKAGES:
        shutil.copytree(TREE / pkg, dest / pkg,
                        ignore=shutil.ignore_patterns("__pycache__", "_aot"))
    env = dict(os.environ, PYTHONPATH=str(dest))
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c",
                    f"import fcsim.kernels as k; k.build_installed({str(dest)!r})"],
                   cwd=dest, env=env, check=True, capture_output=True, text=True)
    return time.perf_counter() - t0


def _first_run(site: Path, env_extra: dict, until: tuple[str, ...],
               timeout_s: float = 300.0) -> dict[str, float]:
    """Launch fc-sim from ``site`` (its defaults, a GCS socket listening before the
    launch); seconds from the launch to its first HEARTBEAT ("boot"), to the vehicle's own
    (not MAV_STATE_BOOT: "up"), and to each line of ``until`` on its stderr; stopped then."""
    from pymavlink import mavutil
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((LOOPBACK, 0))
        port = s.getsockname()[1]
    conn = mavutil.mavlink_connection(f"udpin:{LOOPBACK}:{port}")
    logs = tempfile.mkdtemp(prefix="fc-bench-logs-")
    env = dict(os.environ, PYTHONPATH=str(site), **env_extra)
    env.pop("PYTHONDONTWRITEBYTECODE", None)     # a user's Python writes its bytecode cache
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "fcsim.cli", "--no-param-store",
                             "--bin-dir", logs, "--gcs", f"udpout:{LOOPBACK}:{port}"],
                            cwd=site, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    out: dict[str, float] = {}
    lines: list[str] = []

    def read():
        for line in proc.stderr:
            lines.append(line)
            for want in until:
                if want in line and want not in out:
                    out[want] = time.perf_counter() - t0
    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + timeout_s
        while "up" not in out or any(w not in out for w in until):
            if time.monotonic() > deadline or proc.poll() is not None:
                raise RuntimeError("first run: " + " | ".join(lines[-5:]))
            hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
            if hb is not None:
                out.setdefault("boot", time.perf_counter() - t0)
                if hb.system_status != mavutil.mavlink.MAV_STATE_BOOT:
                    out.setdefault("up", time.perf_counter() - t0)
        out["banner_aot"] = float(any("(laws built ahead of time)" in x for x in lines))
    finally:
        conn.close()
        proc.terminate()             # fc-sim stops its plant and its builder child
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        reader.join(5)
        shutil.rmtree(logs, ignore_errors=True)
    return out


def bench_first_run(b: Bench) -> None:
    what = "first run of fc-sim after `pip install` (numba's cache empty)"
    if b.quick:
        b.row("0c", what, "skipped (--quick)", status="skipped")
        return
    with tempfile.TemporaryDirectory(prefix="fc-bench-install-") as tmp:
        site, cache = Path(tmp) / "site", Path(tmp) / "numba"
        build_s = _installed_copy(site)
        up = _first_run(site, {"NUMBA_CACHE_DIR": str(cache / "a")}, ())
        compiled = "control-law kernels compiled in"
        plant = "plant kernel compiled"
        cold = _first_run(site, {"NUMBA_CACHE_DIR": str(cache / "b"), "FCSIM_AOT": "cache"},
                          (compiled, plant))
    ok = up["banner_aot"] == 1.0 and up["up"] < FIRST_RUN_TARGET_S
    b.row("0c", what,
          f"{up['up']:.2f} s to the vehicle's own HEARTBEAT on the compiled laws "
          f"(boot HEARTBEAT {up['boot']:.2f} s; "
          + ("laws built ahead of time" if up["banner_aot"] else "NOT on the install's modules")
          + f"); the install's share: the two modules built in {build_s:.1f} s inside "
          f"`pip install`. Without them (no C compiler at install, an edited kernel): up "
          f"{cold['up']:.2f} s on the python path, compiled laws flying at {cold[compiled]:.1f} s, "
          f"plant at {cold[plant]:.1f} s",
          target=f"< {FIRST_RUN_TARGET_S:g} s", status=met(ok),
          how="the packages copied as a wheel lays them out and setup.py's build run there "
              "(`fcsim.kernels.build_installed`); `fc-sim --gcs udpout:...` launched from "
              "that folder with an empty NUMBA_CACHE_DIR and no bytecode cache; then with "
              "FCSIM_AOT=cache (the install's modules not looked at)")
