"""Rows 3a-3f of tools/bench.py: real time (speedup 1), lateness, drift and the loop's CPU,
fc-sim's wiring run in the bench process."""
from __future__ import annotations

import time

import numpy as np

from bench_common import DT, FAST, RATE_HZ, Bench, met, write_scenario
from fc.runtime.flight_controller import FlightController
from fc.runtime.loop import FlightLoop
from fc.params import ParamStore
from fcsim.scenario import ScenarioLink, load_scenario
from sitl import process as plant_process
from vehicle.airframe import THESIS_AIRFRAME
from vehicle.geometry import PLUS


def bench_real_time(b: Bench, sim_s: float) -> None:
    from fcsim.startup import start_shm_plant_port
    port, proc = start_shm_plant_port(["--model", "rigid_body", "--frame", "plus", "--idle-timeout",
                                       "3", "--backend", FAST], True, None)
    fc = FlightController(ParamStore(), THESIS_AIRFRAME, PLUS, RATE_HZ, backend=FAST)
    scen = ScenarioLink(load_scenario(write_scenario(b)), fc.commander.handle)
    marks: list[tuple[float, float]] = []     # (wall perf_counter, sim time) of every tick

    def on_tick(sim_t, _state, _cmd):
        marks.append((time.perf_counter(), sim_t))
    loop = FlightLoop(fc, port, [scen], speedup=1.0, on_tick=on_tick)
    b.load("real time, start")
    cpu0, wall0 = time.process_time(), time.perf_counter()
    try:
        timing = loop.run(sim_s)
        cpu_s, wall_s = time.process_time() - cpu0, time.perf_counter() - wall0
    finally:
        port.bye()
        port.close()
        plant_process.stop(proc)
    b.load("real time, end")
    late = np.array(loop.meter._late) * 1e6        # µs, every tick (window 100 000 ticks)
    n = late.size
    over1 = int((late > 1000.0).sum())
    med, p99, mx = float(np.median(late)), float(np.percentile(late, 99)), float(late.max())
    m = np.array(marks)
    offset = m[:, 0] - m[:, 1]                  # wall − sim, s; constant when nothing drifts
    k = min(500, max(1, len(offset) // 4))
    drift_us = -(float(np.median(offset[-k:])) - float(np.median(offset[:k]))) * 1e6
    span = float(m[-1, 1] - m[0, 1])
    raw_us = ((m[-1, 1] - m[0, 1]) - (m[-1, 0] - m[0, 0])) * 1e6
    how = (f"`FlightLoop(speedup=1).run({sim_s:g})`, `FlightController(backend='{FAST}')` + "
           "`ShmPlantPort` against a `sitl-plant --shm` child, not pinned (fc-sim's wiring at "
           "--speedup 1, without the MAVLink bridge) in the bench process; `loop.meter._late`")
    b.row("3a", "real time: lateness median", f"{med:.1f} µs ({n} ticks)", "≤ 5 µs",
          met(med <= 5.0), how)
    b.row("3b", "real time: lateness p99", f"{p99:.1f} µs", how=how)
    b.row("3c", "real time: lateness max", f"{mx:.1f} µs", how=how)
    b.row("3d", "real time: deadlines > 1 ms late",
          f"{over1} of {n} ({100.0 * over1 / n:.3f} %); > 1 period (2 ms) late: "
          f"{timing.missed_deadlines}", "≤ 1 %", met(over1 <= 0.01 * n), how)
    b.row("3e", "real time: drift of sim time against the wall clock",
          f"{drift_us:+.1f} µs after {span:.3f} s ({drift_us / max(span, 1e-9):+.2f} ppm): change "
          f"of the median (sim − wall) offset from the first {k} to the last {k} ticks; "
          f"last tick against the first alone: {raw_us:+.1f} µs",
          "zero (|drift| ≤ 1 period)", met(abs(drift_us) <= DT * 1e6),
          how + "; wall = `perf_counter` after each tick (`on_tick`)")
    b.row("3f", "real time: CPU of the loop's process",
          f"{100.0 * cpu_s / wall_s:.1f} % of a core ({cpu_s:.2f} s of CPU in {wall_s:.2f} s; "
          f"the spin margin learnt from the sleeps: {loop.margin.margin_s * 1e6:.0f} µs at the end; "
          f"a fixed 1 ms margin spun about half of every 2 ms tick)", how=how
          + "; `time.process_time()` of the bench process over `run` (the plant's CPU not counted)")
