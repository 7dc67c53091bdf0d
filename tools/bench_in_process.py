"""Rows 1a-1d of tools/bench.py: the closed loop in the bench process, laws only
(``simulate`` + ``position_tick``) and the full FC (``FlightLoop`` + ``InProcessPlantPort``),
fast and pure Python."""
from __future__ import annotations

import time

from bench_common import FAST, LEGS, RATE_HZ, Bench, met, write_scenario
from fc.runtime.flight_controller import FlightController
from fc.runtime.loop import FlightLoop
from fc.params import ParamStore, controller_gains
from fcsim.closed_loop import SimConfig, position_tick, simulate
from fcsim.inprocess_port import InProcessPlantPort
from fcsim.scenario import ScenarioLink, load_scenario
from fcsim.scenarios import setpoint_at
from sitl import Plant
from vehicle.airframe import THESIS_AIRFRAME
from vehicle.geometry import PLUS


def _laws_only(sim_s: float, backend: str) -> tuple[float, tuple]:
    gains = controller_gains(ParamStore())
    cfg = SimConfig(rate_hz=RATE_HZ, fc_backend=backend, plant_backend=backend)
    t0 = time.perf_counter()
    log = simulate(cfg, position_tick(cfg, gains, lambda t: setpoint_at(LEGS, t)), sim_s)
    wall = time.perf_counter() - t0
    return wall, (log["n"][-1], log["e"][-1], -log["d"][-1])


def _full_fc(b: Bench, sim_s: float, backend: str) -> tuple[float, FlightController]:
    fc = FlightController(ParamStore(), THESIS_AIRFRAME, PLUS, RATE_HZ, backend=backend)
    port = InProcessPlantPort(Plant("rigid_body", backend=backend))
    scen = ScenarioLink(load_scenario(write_scenario(b)), fc.commander.handle)
    loop = FlightLoop(fc, port, [scen], speedup=0)
    t0 = time.perf_counter()
    loop.run(sim_s)
    return time.perf_counter() - t0, fc


def bench_in_process(b: Bench, sim_s: float) -> None:
    ticks = sim_s * RATE_HZ
    for key, backend in (("1a", FAST), ("1c", "python")):
        wall, end = _laws_only(sim_s, backend)
        rtf = sim_s / wall
        what = ("in-process closed loop, laws only (`simulate` + `position_tick`), 500 Hz, "
                + ("compiled (numba laws and plant: the whole loop in one kernel)"
                   if backend == "numba" else "pure-Python reference"))
        b.row(key, what,
              f"{rtf:.1f}x real time ({sim_s:g} s sim in {wall:.2f} s wall, "
              f"{wall / ticks * 1e6:.1f} µs/tick; ends at N {end[0]:.2f} E {end[1]:.2f} "
              f"alt {end[2]:.2f} m)", "≥ 300x", met(rtf >= 300),
              f"`simulate(SimConfig(rate_hz=500, fc_backend='{backend}', plant_backend="
              f"'{backend}'), position_tick(...), {sim_s:g})`, in the bench process")
    for key, backend in (("1b", FAST), ("1d", "python")):
        wall, fc = _full_fc(b, sim_s, backend)
        rtf = sim_s / wall
        s = fc.last_sample
        b.row(key, f"in-process full FC (`FlightLoop` + `InProcessPlantPort`, speedup 0, "
              f"scenario), backend {backend}",
              f"{rtf:.1f}x real time ({wall / ticks * 1e6:.1f} µs/tick; ends at "
              f"N {s.pos_ned_m[0]:.2f} E {s.pos_ned_m[1]:.2f} alt {-s.pos_ned_m[2]:.2f} m, "
              f"mode {fc.commander.mode.name})", "≥ 300x", met(rtf >= 300),
              f"`FlightLoop(FlightController(backend='{backend}'), InProcessPlantPort(Plant("
              f"backend='{backend}')), [ScenarioLink], speedup=0).run({sim_s:g})`, in the "
              "bench process")
