"""The cProfile sections of tools/bench.py: one in-process run and the FC process of the
two-process path, the top functions per tick."""
from __future__ import annotations

import cProfile
import pstats
from pathlib import Path

from bench_common import FAST, RATE_HZ, ROOT, Bench, write_scenario
from fc.runtime.flight_controller import FlightController
from fc.runtime.loop import FlightLoop
from fc.params import ParamStore
from fcsim.inprocess_port import InProcessPlantPort
from fcsim.scenario import ScenarioLink, load_scenario
from sitl import Plant
from sitl import process as plant_process
from vehicle.airframe import THESIS_AIRFRAME
from vehicle.geometry import PLUS


def _label(key: tuple) -> str:
    filename, line, func = key
    if filename == "~":
        return func
    p = Path(filename)
    try:
        rel = p.resolve().relative_to(ROOT)
        name = str(rel)
    except ValueError:
        parts = p.parts
        name = "/".join(parts[parts.index("site-packages") + 1:]) if "site-packages" in parts \
            else p.name
    return f"{name}:{line} {func}"


def top_functions(prof: cProfile.Profile, ticks: int, n: int = 14) -> tuple[float, list[tuple]]:
    st = pstats.Stats(prof).stats
    total = sum(v[2] for v in st.values())
    rows = sorted(st.items(), key=lambda kv: kv[1][2], reverse=True)[:n]
    out = [(_label(k), v[1] / ticks, v[2] / ticks * 1e6, v[3] / ticks * 1e6, 100 * v[2] / total)
           for k, v in rows]
    return total / ticks * 1e6, out


def bench_profiles(b: Bench, sim_s: float) -> None:
    ticks = int(round(sim_s * RATE_HZ))
    fc = FlightController(ParamStore(), THESIS_AIRFRAME, PLUS, RATE_HZ, backend=FAST)
    port = InProcessPlantPort(Plant("rigid_body", backend=FAST))
    scen = ScenarioLink(load_scenario(write_scenario(b)), fc.commander.handle)
    loop = FlightLoop(fc, port, [scen], speedup=0)
    prof = cProfile.Profile()
    prof.runcall(loop.run, sim_s)
    total, rows = top_functions(prof, ticks)
    b.profiles.append((f"In-process full FC, backend {FAST} (row 1b), {ticks} ticks "
                       f"({sim_s:g} s sim), {total:.0f} µs per tick under cProfile",
                       "The compiled kernels show as single calls (`fly_position`, "
                       "`plant_tick`); everything else is the Python around them.", rows))

    from fcsim.startup import start_shm_plant_port
    port, proc = start_shm_plant_port(["--model", "rigid_body", "--frame", "plus", "--idle-timeout",
                                       "3", "--backend", FAST], True, None)
    fc = FlightController(ParamStore(), THESIS_AIRFRAME, PLUS, RATE_HZ, backend=FAST)
    scen = ScenarioLink(load_scenario(write_scenario(b)), fc.commander.handle)
    loop = FlightLoop(fc, port, [scen], speedup=0)
    prof = cProfile.Profile()
    try:
        prof.runcall(loop.run, sim_s)
    finally:
        port.bye()
        port.close()
        plant_process.stop(proc)
    total, rows = top_functions(prof, ticks)
    b.profiles.append((f"FC process of the two-process path (`FlightLoop` + `ShmPlantPort` "
                       f"against a `sitl-plant --shm` child, backend {FAST}, speedup 0, "
                       f"scenario), {ticks} ticks, {total:.0f} µs per tick under cProfile",
                       "The FC waits for the plant's reply in the shm channel's `_wait` "
                       "(spinning, with sched_yield since nothing is pinned here): that covers "
                       "the plant's step and the two hand-overs.", rows))
