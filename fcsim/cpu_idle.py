"""How idle the CPUs are for fc-sim's pinning choice, measured without waiting for it.

``fcsim.startup.choose_cpus`` pins fc-sim and its plant one CPU each only when the machine
has two CPUs to spare. It used to sleep IDLE_SAMPLE_S (50 ms) between two reads of
/proc/stat before it launched the plant: 50 ms on the way to the vehicle's first flying
tick. Now ``fcsim.cli`` takes a ``snapshot`` when it is imported (its first line); by the
time the plant is launched, 0.1-0.2 s of fc-sim's own start have passed, and
``idle_cpus`` counts what the CPUs did over that window, less what this process did in it
(its own utime + stime from /proc/self/stat, in the same clock ticks): what is left is
other jobs' work. A snapshot that is too young or too old (a test calling the CLI long
after the import) is not used: then it samples over ``window_s`` as before.

Standard library only: it is imported before anything else of fc-sim's.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

IDLE_SAMPLE_S = 0.05   # the sampling window when no usable snapshot is given
MIN_WINDOW_S = 0.05    # a snapshot younger than this is too coarse (ticks of 10 ms)
MAX_AGE_S = 2.0        # older than this, it no longer says how busy the machine is now


@dataclass(frozen=True)
class CpuSnapshot:
    """The CPUs' counters at one moment: per CPU (idle + iowait, all) clock ticks, this
    process's utime + stime in the same ticks, and time.monotonic()."""

    per_cpu: dict
    own_ticks: int
    t_s: float


def _own_ticks() -> int:
    with open("/proc/self/stat") as fh:
        after = fh.read().rpartition(")")[2].split()   # fields after the command name
    return int(after[11]) + int(after[12])             # utime, stime (fields 14, 15)


def snapshot() -> CpuSnapshot | None:
    """The counters now, or None where /proc cannot be read (not Linux)."""
    try:
        per_cpu = {}
        with open("/proc/stat") as fh:
            for line in fh:
                name, *fields = line.split()
                if name.startswith("cpu") and name[3:].isdigit():
                    v = [int(x) for x in fields[:8]]
                    per_cpu[int(name[3:])] = (v[3] + v[4], sum(v))
        return CpuSnapshot(per_cpu, _own_ticks(), time.monotonic())
    except (OSError, ValueError, IndexError):
        return None


def idle_between(a: CpuSnapshot, b: CpuSnapshot, cpus: list[int]) -> float:
    """CPUs of ``cpus`` left idle by other processes between snapshots a and b, summed
    (0..len(cpus)): the CPUs' idle share, plus this process's own work in the window."""
    idle, span = 0.0, 0.0
    for cpu in cpus:
        if cpu in a.per_cpu and cpu in b.per_cpu and b.per_cpu[cpu][1] > a.per_cpu[cpu][1]:
            d_total = b.per_cpu[cpu][1] - a.per_cpu[cpu][1]
            idle += (b.per_cpu[cpu][0] - a.per_cpu[cpu][0]) / d_total
            span += d_total
        else:
            idle += 1.0
    if span > 0:
        idle += max(0, b.own_ticks - a.own_ticks) / (span / len(cpus))
    return min(float(len(cpus)), idle)


def idle_cpus(cpus: list[int], window_s: float = IDLE_SAMPLE_S,
              since: CpuSnapshot | None = None) -> float:
    """How many of ``cpus`` other processes left idle, summed (0..len(cpus)): since the
    snapshot ``since`` if it is between MIN_WINDOW_S and MAX_AGE_S old (no wait), or
    younger (then after the rest of MIN_WINDOW_S), else over the next ``window_s``;
    len(cpus) if /proc cannot be read (nothing is known to be busy)."""
    now = snapshot()
    if now is None:
        return float(len(cpus))
    age = now.t_s - since.t_s if since is not None else math.inf
    if 0.0 <= age < MIN_WINDOW_S:          # young: wait for the rest of the window only
        time.sleep(MIN_WINDOW_S - age)
        now = snapshot()
    elif not 0.0 <= age <= MAX_AGE_S:
        time.sleep(window_s)
        since, now = now, snapshot()
    if now is None:
        return float(len(cpus))
    return idle_between(since, now, cpus)

