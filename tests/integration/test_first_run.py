"""The first run after an install that built no module ahead of time (no C compiler at
install time, or an edited kernel): numba's cache is empty (a folder of its own here) and
FCSIM_AOT=cache keeps the install's modules out."""
import os
import time

from aot_support import aot_buildable
from conftest import child_pids, client, cmdline, free_udp_port, mavutil
from sitl.process import alive

MAV = mavutil.mavlink


def test_first_run_flies_at_once_and_compiles_beside_it(tmp_path, sitl_factory):
    """fc-sim with its defaults on a cold cache: it says it compiles, the vehicle is up and
    answering (its own HEARTBEAT, not MAV_STATE_BOOT) while the child processes compile,
    then it says the compiled laws took over and the plant's kernel is compiled too; the
    cache holds every kernel afterwards."""
    import vehicle.jit as jit
    from fc.runtime.kernels import KERNEL_ENTRIES
    from sitl.plant import KERNEL_ENTRIES as PLANT_ENTRIES
    port = free_udp_port()
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"), FCSIM_AOT="cache")
    sitl = sitl_factory("--gcs", f"udpout:127.0.0.1:{port}", env=env)
    m = client(port)
    t0 = time.monotonic()
    while True:      # the vehicle's own state: up on the python path of the same code
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=1.0)
        if hb is not None and hb.system_status != MAV.MAV_STATE_BOOT:
            break
        assert time.monotonic() - t0 < 30, sitl.stderr_so_far()
    assert "compiled in" not in sitl.stderr_so_far()      # still compiling, already up
    assert "compiling the numba kernels for the first time" in sitl.stderr_so_far()
    for line in ("control-law kernels compiled in", "plant kernel compiled"):
        while line not in sitl.stderr_so_far():     # flying (answering) all along
            assert time.monotonic() - t0 < 300, sitl.stderr_so_far()
            # HEARTBEAT is 1 Hz: 5 s of silence is a vehicle down, a shorter gap can be the
            # shared host stalling every process at once (seen in CI: 2 s, both tests)
            assert m.recv_match(type="HEARTBEAT", blocking=True, timeout=5.0) is not None, \
                sitl.stderr_so_far()
    # the JIT flies: a child builds the modules for the next start ahead of time (vehicle.aot)
    builders = [c for c in child_pids(sitl.proc.pid) if "build_aot" in cmdline(c)]
    err = sitl.stop()
    assert sitl.proc.returncode == 0, err
    if aot_buildable():                                     # pycc needs compilers
        assert len(builders) == 1 and not alive(builders[0])    # stopped with fc-sim
    folder = next((tmp_path / "numba").iterdir())          # the kernels' hashed folder
    jit_dir = jit._cache_dir
    try:
        jit._cache_dir = folder
        assert jit.kernel_cache_warm(KERNEL_ENTRIES) and jit.kernel_cache_warm(PLANT_ENTRIES)
    finally:
        jit._cache_dir = jit_dir
