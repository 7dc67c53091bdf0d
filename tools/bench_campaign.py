"""Rows 9a-9e of tools/bench.py: the robustness campaigns' engine (fcsim/campaign):
vehicle-seconds of closed-loop flight per wall second per core, where a flight's time
goes, a two-worker Dask LocalCluster against one process, and memory per 1000 vehicles."""
from __future__ import annotations

import os
import shutil
import time
import tracemalloc

import numpy as np

from bench_common import ROOT, Bench, met

SMALL = ROOT / "examples" / "campaigns" / "small.toml"
TARGET_VS = 2000.0       # vehicle-s per wall s per core (issue 14)
TARGET_SCALING = 1.7     # two workers against one process


def _campaign(samples: int):
    from fcsim.campaign.flight import CONTROLLERS, SCENARIOS
    from fcsim.campaign.spec import load_campaign, parse_campaign
    c = load_campaign(SMALL, SCENARIOS, CONTROLLERS)
    d = c.to_dict()
    d.update(samples=samples, chunk=max(1, samples // 8), name=f"bench{samples}")
    return parse_campaign(d, SCENARIOS, CONTROLLERS)


def bench_campaign(b: Bench) -> None:
    from fcsim.campaign import engine
    from fcsim.campaign.flight import SCENARIOS, fly
    from fcsim.campaign.sampling import draw, noise_seed
    c = _campaign(4 if b.quick else 8)
    flights = [(draw(c, i), s, k, noise_seed(c, i)) for i in range(c.samples)
               for s in c.scenarios for k in c.controllers]
    fly(*flights[0][:3], "auto", flights[0][3])                 # kernels loaded
    t0, c0 = time.perf_counter(), time.process_time()
    for sample, s, k, seed in flights:
        fly(sample, s, k, "auto", seed)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    vs = sum(SCENARIOS[s].duration_s for _, s, _, _ in flights)
    rate = vs / cpu
    b.row("9a", "campaign flights, vehicle-seconds of closed-loop flight (plant + laws + "
          "mixer at 500 Hz) per wall second per core",
          f"{rate:.0f} vehicle-s/s per core ({len(flights)} flights, {vs:.0f} s of flight in "
          f"{cpu:.2f} s of CPU, {wall:.2f} s wall; {len(flights) / cpu:.1f} flights/s)",
          f"≥ {TARGET_VS:.0f}", met(rate >= TARGET_VS),
          f"`fcsim.campaign.flight.fly` on {c.samples} samples of examples/campaigns/small.toml "
          f"× its 5 scenarios × 5 controllers, one process (RotorPy reports 1.2-1.8x real "
          "time per core at 500 Hz, row 7)")
    # where a flight's time goes: the compiled loop itself against the rest
    import fcsim.fused_loop as fused
    from vehicle.jit import compiled
    kernel = compiled(fused.run_position_loop)
    spent = [0.0]

    def timed(*args):
        t = time.perf_counter()
        out = kernel(*args)
        spent[0] += time.perf_counter() - t
        return out
    real = fused.compiled
    fused.compiled = lambda fn: timed
    try:
        t0 = time.perf_counter()
        for sample, s, k, seed in flights:
            fly(sample, s, k, "auto", seed)
        total = time.perf_counter() - t0
    finally:
        fused.compiled = real
    ticks = vs * 500.0
    b.row("9b", "a campaign flight's time: the compiled loop (laws, mixer, plant, the log "
          "written every tick) against the Python around it",
          f"compiled loop {spent[0] / ticks * 1e6:.2f} µs per tick = "
          f"{100 * spent[0] / total:.0f} % of the flight; the rest (setting up the plant and "
          f"the laws, the metrics from the log) {(total - spent[0]) / len(flights) * 1e3:.1f} "
          "ms per flight; ceiling of the compiled loop alone "
          f"{1.0 / (spent[0] / ticks * 500.0):.0f} vehicle-s/s per core",
          "—", "—", "the same flights, the compiled loop's calls timed")
    # two workers against one process, the same campaign, start-up included
    big = _campaign(8 if b.quick else 48)
    out1, out2 = b.tmp / "campaign-1", b.tmp / "campaign-2"
    for d in (out1, out2):
        shutil.rmtree(d, ignore_errors=True)
    t0 = time.perf_counter()
    engine.run(big, out1, log=lambda s: None)
    one = time.perf_counter() - t0
    t0 = time.perf_counter()
    engine.run(big, out2, workers=2, log=lambda s: None)
    two = time.perf_counter() - t0
    n = len(engine.read_results(out1))
    files = sorted(p.name for p in out1.glob("chunk-*.csv"))
    same = files == sorted(p.name for p in out2.glob("chunk-*.csv")) and all(
        (out1 / f).read_bytes() == (out2 / f).read_bytes() for f in files)
    scaling = one / two
    cores = len(os.sched_getaffinity(0))
    b.row("9c", "campaign on a two-worker Dask LocalCluster (127.0.0.1) against one process",
          f"{scaling:.2f}x ({n} flights: one process {one:.1f} s, two workers {two:.1f} s "
          f"including the cluster's start and each worker's kernel load; result files "
          f"{'identical byte for byte' if same else 'DIFFERENT'}; {cores} usable cores)",
          f"≥ {TARGET_SCALING}x", met(scaling >= TARGET_SCALING and same),
          f"`engine.run` of {big.samples} samples of small.toml, then `engine.run(workers=2)`")
    # memory per 1000 vehicles: the batch plant's state, and a campaign flight's log
    from sitl.batch import BatchPlant
    tracemalloc.start()
    base = tracemalloc.take_snapshot()
    plant = BatchPlant(1000, backend="auto")
    plant.step(np.zeros((1000, 4)), 0.002)
    size = sum(st.size_diff for st in tracemalloc.take_snapshot().compare_to(base, "filename"))
    tracemalloc.stop()
    del plant
    log_mib = 40.0 * 500 * 31 * 8 / 2**20
    b.row("9d", "memory per 1000 vehicles",
          f"batch plant (`BatchPlant(1000)`: state, parameters, work arrays) "
          f"{size / 2**20:.2f} MiB; a campaign flight holds its per-tick log while it flies "
          f"(31 float64 per tick: {log_mib:.1f} MiB for the 40 s hover in wind), one flight "
          "per worker at a time",
          "—", "—", "`tracemalloc` around `BatchPlant(1000).step`; the log's size from its shape")
