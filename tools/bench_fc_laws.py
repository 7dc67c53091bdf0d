"""Cost of the flight controller's control laws per tick: the python and the numba paths of
the one source (fc/laws, vehicle/jit.py).

    python tools/bench_fc_laws.py [--ticks N]

1. Records a flight (GUIDED take-off, goto, LOITER, STABILIZE sticks, LAND; the
   rigid-body plant, sensor noise) as the list of (sample, demand, limits) the laws
   saw, then replays it through the laws and the mixer only (no commander):
   ``FlightController._fly`` (``fc.laws.tick.fly_position`` / ``fly_attitude``) on each
   backend. Both replays are checked equal to the recording.
2. The whole ``FlightController.tick`` (commander included) on the same samples.
3. The closed loop of benchmark row 1a (``simulate`` + ``position_tick``, 60 s),
   each backend combination.
4. numba: import + first call, with numba's cache warm and cold (subprocesses).

Timings are the best of a few repetitions in one process, after a warm-up (numba's
cache loads at the first call); the machine is shared: compare the ratios.
"""
from __future__ import annotations

import argparse
import os
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fc.commands import (Arm, FlightMode, GuidedTarget, Land, ManualControl,  # noqa: E402
                         SetMode, Takeoff)
from fc.laws.controller import initial_memory  # noqa: E402
from fc.runtime.flight_controller import FlightController           # noqa: E402
from fc.params import ParamStore, controller_gains          # noqa: E402
from fcsim.closed_loop import SimConfig, position_tick, simulate  # noqa: E402
from sitl import Plant, SensorNoise, sense                  # noqa: E402
from vehicle.airframe import THESIS_AIRFRAME                # noqa: E402
from vehicle.types import PositionSetpoint                  # noqa: E402

DT = 0.002


def record(n_ticks: int):
    """Fly the Python FC; return the (sample, demand, limits, command) of its first
    uninterrupted stretch of flying ticks, the memory it started from, and all samples."""
    fc = FlightController(ParamStore(), THESIS_AIRFRAME)
    plant = Plant("rigid_body")
    rng = random.Random(1)
    noise = SensorNoise(0.01, 0.01, 0.001, 0.002, 0.02)
    events = {50: SetMode(FlightMode.GUIDED), 100: Arm(), 150: Takeoff(5.0),
              2500: GuidedTarget(pos_ned_m=(8.0, 3.0, -6.0), yaw_rad=1.0),
              6000: SetMode(FlightMode.LOITER), 7000: SetMode(FlightMode.STABILIZE),
              8000: SetMode(FlightMode.GUIDED), 8500: Land()}
    rec, samples = [], []
    start, prev, flying_done = None, None, False
    for k in range(n_ticks):
        if k in events:
            fc.commander.handle(events[k])
        if 6000 <= k < 8000:
            fc.commander.handle(ManualControl(0.1, -0.1, 0.55, 0.1))
        s = sense(plant.state, THESIS_AIRFRAME, noise, rng, plant.accel_ned_m_s2)
        limits = fc.last_cmd.limits
        cmd = fc.tick(s)
        samples.append(s)
        if type(fc.last_demand).__name__ in ("FlyPosition", "FlyAttitude"):
            if not flying_done:
                if start is None:
                    start = initial_memory(prev)   # what the idle tick before left
                rec.append((s, fc.last_demand, limits, cmd))
        elif start is not None:
            flying_done = True
        prev = s
        plant.step(cmd.omega_rad_s, DT)
    return rec, start, samples


def replay(fc: FlightController, rec, start) -> list:
    fc.memory = start
    fly = fc._fly
    return [fly(s, d, lim) for s, d, lim, _ in rec]


def best_of(fn, reps: int = 5) -> float:
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def import_cost(cold: bool) -> float:
    code = ("import time; t0 = time.perf_counter()\n"
            "from fc.runtime.flight_controller import FlightController\n"
            "from fc.params import ParamStore\n"
            "from vehicle.airframe import THESIS_AIRFRAME\n"
            "from vehicle.types import SensorSample\n"
            "from fc.flight.demands import FlyPosition, FlyAttitude\n"
            "from vehicle.types import PositionSetpoint, NO_LIMITS\n"
            "fc = FlightController(ParamStore(), THESIS_AIRFRAME, backend='numba')\n"
            "s = SensorSample(0.0, (0.0, 0.0, -1.0), (0.0,) * 3, (0.0,) * 3, (0.0,) * 3)\n"
            "fc._fly(s, FlyPosition(PositionSetpoint((0.0, 0.0, -1.0)), 5.0), NO_LIMITS)\n"
            "fc._fly(s, FlyAttitude(0.0, 0.0, 0.0, None, 0.5), NO_LIMITS)\n"
            "print(time.perf_counter() - t0)\n")
    env = dict(os.environ)
    with tempfile.TemporaryDirectory() as tmp:
        if cold:
            env["NUMBA_CACHE_DIR"] = tmp
        out = subprocess.run([sys.executable, "-c", code], env=env, check=True,
                             capture_output=True, text=True,
                             cwd=Path(__file__).resolve().parents[1]).stdout
    return float(out.split()[-1])


def python_import_cost() -> float:
    code = ("import time; t0 = time.perf_counter()\n"
            "from fc.runtime.flight_controller import FlightController\n"
            "from fc.params import ParamStore\n"
            "from vehicle.airframe import THESIS_AIRFRAME\n"
            "FlightController(ParamStore(), THESIS_AIRFRAME)\n"
            "print(time.perf_counter() - t0)\n")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                         text=True, cwd=Path(__file__).resolve().parents[1]).stdout
    return float(out.split()[-1])


def closed_loop(fc_backend: str, plant_backend: str, sim_s: float) -> tuple[float, float]:
    legs = ((0.0, PositionSetpoint((0.0, 0.0, -5.0), yaw_rad=0.0)),
            (8.0, PositionSetpoint((5.0, 0.0, -5.0), yaw_rad=0.0)),
            (16.0, PositionSetpoint((5.0, 0.0, -5.0), yaw_rad=0.5)))

    def setpoint(t):
        sp = legs[0][1]
        for t0, s in legs:
            if t >= t0:
                sp = s
        return sp
    cfg = SimConfig(rate_hz=500.0, fc_backend=fc_backend, plant_backend=plant_backend)
    gains = controller_gains(ParamStore())
    t0 = time.perf_counter()
    log = simulate(cfg, position_tick(cfg, gains, setpoint), sim_s)
    wall = time.perf_counter() - t0
    return wall / (sim_s * 500.0) * 1e6, float(log["n"][-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=10000)
    ap.add_argument("--sim-s", type=float, default=60.0)
    args = ap.parse_args()
    print(f"load average at start: {os.getloadavg()}")
    rec, start, samples = record(args.ticks)
    n = len(rec)
    fc_py = FlightController(ParamStore(), THESIS_AIRFRAME)
    fc_jit = FlightController(ParamStore(), THESIS_AIRFRAME, backend="numba")
    expect = [repr(c) for *_, c in rec]
    assert [repr(c) for c in replay(fc_py, rec, start)] == expect
    assert [repr(c) for c in replay(fc_jit, rec, start)] == expect
    sat = sum(c.limits.any for *_, c in rec)
    t_py = best_of(lambda: replay(fc_py, rec, start)) / n * 1e6
    t_jit = best_of(lambda: replay(fc_jit, rec, start)) / n * 1e6
    print(f"laws + mixer, {n} recorded flying ticks ({sat} saturated): "
          f"python {t_py:.1f} µs/tick, numba {t_jit:.2f} µs/tick, ratio {t_py / t_jit:.0f}x")

    def whole(backend):
        def run():
            fc = FlightController(ParamStore(), THESIS_AIRFRAME, backend=backend)
            events = {50: SetMode(FlightMode.GUIDED), 100: Arm(), 150: Takeoff(5.0),
                      2500: GuidedTarget(pos_ned_m=(8.0, 3.0, -6.0), yaw_rad=1.0)}
            for k, s in enumerate(samples):
                if k in events:
                    fc.commander.handle(events[k])
                fc.tick(s)
        return best_of(run, 3) / len(samples) * 1e6
    w_py, w_jit = whole("python"), whole("numba")
    print(f"FlightController.tick (commander included), {len(samples)} ticks: "
          f"python {w_py:.1f} µs/tick, numba {w_jit:.1f} µs/tick")
    for fcb, plb in (("python", "python"), ("numba", "python"), ("numba", "numba")):
        closed_loop(fcb, plb, 0.2)                  # warm-up: kernels loaded from the cache
        us, north = min(closed_loop(fcb, plb, args.sim_s) for _ in range(2))
        print(f"closed loop row 1a (simulate + position_tick, {args.sim_s:g} s): fc {fcb}, "
              f"plant {plb}: {us:.1f} µs/tick = {2000.0 / us:.0f}x real time (ends N {north:.2f})")
    print(f"import + FlightController + first ticks: python {python_import_cost():.2f} s; "
          f"numba, cache warm {import_cost(False):.2f} s, cache cold (compile) "
          f"{import_cost(True):.2f} s")
    print(f"load average at end: {os.getloadavg()}")


if __name__ == "__main__":
    main()
