"""fc-sim over the shared-memory plant link flies the same flight, bit for bit, as over UDP."""
import os
import subprocess
import sys
import time

import pytest

from test_fcsim_sitl_determinism import _fly  # the same scenario and fc-sim invocation
from vehicle.shm_file import shm_supported

pytestmark = pytest.mark.skipif(not shm_supported(),
                                reason="shm plant link needs x86-64 and /dev/shm")


def test_shm_and_udp_links_give_byte_identical_logs(tmp_path):
    shm, err_shm = _fly(tmp_path, "shm", 0, extra=("--plant-link", "shm"))
    udp, err_udp = _fly(tmp_path, "udp", 0, extra=("--plant-link", "udp"))
    assert "plant over shm /dev/shm/qdst-link-" in err_shm and "shm plant link:" in err_shm
    assert "plant at 127.0.0.1:" in err_udp
    assert shm.count("\n") == 3001  # header + 6 s at 500 Hz
    assert shm == udp


@pytest.mark.parametrize("affinity", ["same", "none"])
def test_shm_link_same_flight_with_other_affinities(tmp_path, affinity):
    """One core (no spinning, every wait on the doorbell) or unpinned: still the same bits."""
    udp, _ = _fly(tmp_path, "udp", 0, duration=1.0, extra=("--plant-link", "udp"))
    shm, err = _fly(tmp_path, affinity, 0, duration=1.0,
                    extra=("--plant-link", "shm", "--cpu-affinity", affinity))
    assert shm == udp and "plant over shm" in err


def test_plant_addr_excludes_shm():
    r = subprocess.run([sys.executable, "-m", "fcsim.cli", "--no-param-store", "--plant-link",
                        "shm", "--plant-addr", "127.0.0.1:9810", "--duration", "1"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--plant-addr attaches over UDP" in r.stderr


def test_cpu_affinity_defaults_and_one_cpu(monkeypatch):
    from fcsim import startup
    monkeypatch.setattr(startup.os, "sched_getaffinity", lambda _pid: {2, 5})
    monkeypatch.setattr(startup, "idle_cpus", lambda cpus, since=None: 1.9)
    assert startup.choose_cpus(None, "shm") == (2, 5, "split")
    assert startup.choose_cpus(None, "shm", 1.0) == (None, None, "none")  # paced: unpinned
    assert startup.choose_cpus("split", "shm", 1.0) == (2, 5, "split")
    assert startup.choose_cpus(None, "udp") == (None, None, "none")
    assert startup.choose_cpus("same", "shm") == (2, 2, "same")
    assert startup.choose_cpus("split", "udp") == (2, 5, "split")
    monkeypatch.setattr(startup, "idle_cpus", lambda cpus, since=None: 1.0)  # another job keeps one busy
    assert startup.choose_cpus(None, "shm") == (None, None, "none")
    assert startup.choose_cpus("split", "shm") == (2, 5, "split")
    monkeypatch.setattr(startup.os, "sched_getaffinity", lambda _pid: {3})
    assert startup.choose_cpus("split", "shm") == (None, None, "none")  # needs 2 CPUs


def test_idle_cpus_reads_proc_stat():
    from fcsim.cpu_idle import idle_cpus, snapshot
    cpus = sorted(os.sched_getaffinity(0))
    assert 0.0 <= idle_cpus(cpus, 0.02) <= len(cpus) + 1e-9
    first = snapshot()
    time.sleep(0.06)
    assert 0.0 <= idle_cpus(cpus, since=first) <= len(cpus) + 1e-9


def test_idle_cpus_counts_other_jobs_not_this_process():
    """fc-sim's own start-up work in the window is not "busy": only other processes' is."""
    from fcsim.cpu_idle import CpuSnapshot, idle_between
    a = CpuSnapshot({0: (0, 0), 1: (0, 0)}, own_ticks=100, t_s=0.0)
    # 20 ticks on each CPU; CPU 0 idle 5 of them, CPU 1 all 20: 15 ticks busy, all of
    # them this process's own -> both CPUs free for fc-sim and its plant
    b = CpuSnapshot({0: (5, 20), 1: (20, 20)}, own_ticks=115, t_s=0.2)
    assert abs(idle_between(a, b, [0, 1]) - 2.0) < 1e-9
    # the same CPU time, but this process did only 5 ticks: another job took 10 of CPU 0
    b = CpuSnapshot({0: (5, 20), 1: (20, 20)}, own_ticks=105, t_s=0.2)
    assert abs(idle_between(a, b, [0, 1]) - 1.5) < 1e-9
    # another job keeps CPU 1 busy throughout, this process half of CPU 0
    b = CpuSnapshot({0: (10, 20), 1: (0, 20)}, own_ticks=110, t_s=0.2)
    assert abs(idle_between(a, b, [0, 1]) - 1.0) < 1e-9


def test_idle_cpus_samples_when_the_snapshot_is_stale(monkeypatch):
    from fcsim import cpu_idle
    slept = []
    monkeypatch.setattr(cpu_idle.time, "sleep", lambda s: slept.append(s))
    cpus = sorted(os.sched_getaffinity(0))
    young = cpu_idle.snapshot()
    cpu_idle.idle_cpus(cpus, 0.05, since=young)           # too young: waits for the rest
    assert len(slept) == 1 and 0.0 < slept[0] <= 0.05
    old = cpu_idle.CpuSnapshot(young.per_cpu, young.own_ticks, young.t_s - 10.0)
    cpu_idle.idle_cpus(cpus, 0.05, since=old)             # long before this call
    assert slept[1:] == [0.05]
    older = cpu_idle.CpuSnapshot(young.per_cpu, young.own_ticks, young.t_s - 0.03)
    cpu_idle.idle_cpus(cpus, 0.05, since=older)           # 30 ms old: 20 ms more
    assert len(slept) == 3 and slept[2] < 0.0201
    fine = cpu_idle.CpuSnapshot(young.per_cpu, young.own_ticks, young.t_s - 0.2)
    cpu_idle.idle_cpus(cpus, 0.05, since=fine)
    assert len(slept) == 3                                # no wait
