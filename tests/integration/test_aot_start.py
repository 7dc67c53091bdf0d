"""fc-sim's start on the modules built ahead of time (vehicle.aot): neither process loads
numba; where they are missing, a paced fc-sim builds them in a child it stops with itself."""
import os
import shutil
import time
from pathlib import Path

import pytest

from conftest import child_pids, client, cmdline, free_udp_port, mavutil
from sitl.process import alive

pytest.importorskip("numba")
from aot_support import aot_buildable  # noqa: E402

if not aot_buildable():
    pytest.skip("FCSIM_AOT=0 or no compilers: no module is built ahead of time",
                allow_module_level=True)

MAV = mavutil.mavlink


def _maps_llvm(pid: int) -> bool:
    """Whether process ``pid`` has numba's LLVM (llvmlite's library) mapped."""
    return "llvmlite" in Path(f"/proc/{pid}/maps").read_text()


def _own_vehicle(m, sitl, timeout_s=30.0):
    t0 = time.monotonic()
    while True:
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=1.0)
        if hb is not None and hb.system_status != MAV.MAV_STATE_BOOT:
            return
        assert time.monotonic() - t0 < timeout_s, sitl.stderr_so_far()


def test_with_the_modules_built_neither_process_loads_numba(sitl_factory):
    """The session's warm-up built them: fc-sim says so, flies, and neither it nor its plant
    maps llvmlite (numba's LLVM) while the vehicle is up."""
    from fcsim.kernels import AOT_MODULES
    from vehicle import aot
    assert not aot.missing(tuple(AOT_MODULES)), "neither the install nor the warm-up built them"
    port = free_udp_port()
    sitl = sitl_factory("--gcs", f"udpout:127.0.0.1:{port}")
    assert "(laws built ahead of time)" in sitl.banner, sitl.banner
    m = client(port)
    _own_vehicle(m, sitl)
    assert m.recv_match(type="ATTITUDE", blocking=True, timeout=5.0) is not None
    assert sitl.plant_pid is not None
    assert not _maps_llvm(sitl.proc.pid) and not _maps_llvm(sitl.plant_pid)
    assert not [c for c in child_pids(sitl.proc.pid) if "build_aot" in cmdline(c)]
    sitl.stop()
    assert sitl.proc.returncode == 0


def test_missing_modules_are_built_beside_the_flight_and_stopped_with_it(tmp_path,
                                                                         sitl_factory):
    """numba's JIT cache warm, no module built (a cache folder of its own holding only the
    JIT's entries; FCSIM_AOT=cache: not the install's modules either): fc-sim flies the JIT kernels, starts one builder child at the lowest
    priority, and stops it when it stops itself (the builder does not outlive it)."""
    import vehicle.jit as jit
    own = tmp_path / "numba"
    shutil.copytree(jit.cache_dir(), own / jit.cache_dir().name,
                    ignore=shutil.ignore_patterns("aot-*"))
    port = free_udp_port()
    sitl = sitl_factory("--gcs", f"udpout:127.0.0.1:{port}",
                        env=dict(os.environ, NUMBA_CACHE_DIR=str(own), FCSIM_AOT="cache"))
    assert "(laws built ahead of time)" not in sitl.banner, sitl.banner
    m = client(port)
    _own_vehicle(m, sitl)
    t0, builders = time.monotonic(), []
    while not builders:
        builders = [c for c in child_pids(sitl.proc.pid) if "build_aot" in cmdline(c)]
        assert time.monotonic() - t0 < 30, sitl.stderr_so_far()
        time.sleep(0.1)
    assert len(builders) == 1
    while os.sched_getscheduler(builders[0]) != os.SCHED_IDLE:   # set once it has started
        assert time.monotonic() - t0 < 30
        time.sleep(0.05)
    assert _maps_llvm(sitl.proc.pid)           # the JIT flies in fc-sim meanwhile
    sitl.stop()
    assert sitl.proc.returncode == 0
    assert not alive(builders[0])               # stopped with fc-sim


def test_a_missing_module_is_built_during_a_flight_and_the_next_start_loads_it(
        tmp_path, sitl_factory):
    """The laws' module built, the plant's not (in a cache folder of its own; FCSIM_AOT=cache:
    not the install's): fc-sim flies the laws' module, builds the
    plant's beside the flight (its plant flies numba's JIT meanwhile), says so when it is
    done; the next start's plant then loads it and maps no llvmlite either."""
    import vehicle.jit as jit
    from vehicle import aot
    own = tmp_path / "numba"
    folder = own / jit.cache_dir().name
    shutil.copytree(jit.cache_dir(), folder, ignore=shutil.ignore_patterns("aot-*"))
    own_modules = folder / aot.folder().name            # the laws' module, wherever it was
    own_modules.mkdir()                                 # built (the install, the warm-up)
    shutil.copy(aot.find("fc_kernels"), own_modules)
    plant_module = own_modules / aot.module_path("plant_kernel").name
    env = dict(os.environ, NUMBA_CACHE_DIR=str(own), FCSIM_AOT="cache")
    port = free_udp_port()
    sitl = sitl_factory("--gcs", f"udpout:127.0.0.1:{port}", env=env)
    assert "(laws built ahead of time)" in sitl.banner, sitl.banner
    m = client(port)
    _own_vehicle(m, sitl)
    assert not _maps_llvm(sitl.proc.pid) and _maps_llvm(sitl.plant_pid)
    t0 = time.monotonic()
    while "kernels built ahead of time in" not in sitl.stderr_so_far():
        assert time.monotonic() - t0 < 240, sitl.stderr_so_far()
        # HEARTBEAT is 1 Hz: 5 s of silence is a vehicle down, a shorter gap can be the
        # shared host stalling every process at once (seen in CI: 2 s, both tests)
        assert m.recv_match(type="HEARTBEAT", blocking=True, timeout=5.0) is not None, \
            sitl.stderr_so_far()
    assert plant_module.is_file()
    sitl.stop()
    again = sitl_factory("--gcs", f"udpout:127.0.0.1:{port}", env=env)
    _own_vehicle(client(port), again)
    assert not _maps_llvm(again.proc.pid) and not _maps_llvm(again.plant_pid)
    assert "kernels built ahead of time in" not in again.stop()
