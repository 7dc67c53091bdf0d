"""Rows 5a-5f of tools/bench.py: ``sitl.batch.BatchPlant`` at N = 1, 100, 1000, fast and python,
in µs per vehicle-step."""
from __future__ import annotations

import time

import numpy as np

from bench_common import DT, FAST, Bench, met
from sitl import Plant
from sitl.batch import BatchPlant
from vehicle.airframe import THESIS_AIRFRAME


def bench_batch(b: Bench, seconds: float) -> None:
    hover = THESIS_AIRFRAME.hover_omega_rad_s
    rows = [("5a", 1, FAST), ("5b", 100, FAST), ("5c", 1000, FAST),
            ("5d", 1, "python"), ("5e", 100, "python"), ("5f", 1000, "python")]
    for key, n, backend in rows:
        plant = BatchPlant(n, backend=backend)
        cmd = np.full((n, 4), hover * 1.01)
        for _ in range(20):   # warm-up (the kernel's cache load is row 0a)
            plant.step(cmd, DT)
        steps, t0, c0 = 0, time.perf_counter(), time.process_time()
        while True:
            for _ in range(50):
                plant.step(cmd, DT)
            steps += 50
            wall = time.perf_counter() - t0
            if wall >= seconds:
                break
        cpu = time.process_time() - c0
        per_vs = wall / (steps * n) * 1e6
        judged = key == "5c"
        b.row(key, f"batch plant (`BatchPlant`), N = {n}, backend {plant.backend}",
              f"{per_vs:.3f} µs per vehicle-step wall ({wall / steps * 1e6:.1f} µs per step of "
              f"all N; CPU time {cpu / (steps * n) * 1e6:.3f} µs)",
              "≤ 0.5 µs" if judged else "—", met(per_vs <= 0.5) if judged else "—",
              f"`BatchPlant({n}, backend='{plant.backend}').step(omega, 0.002)` × {steps}, "
              "RK4, 1 sub-step")
    for backend in ("python", FAST):
        p = Plant("rigid_body", backend=backend)
        w = (hover * 1.01,) * 4
        n_steps = 2000 if b.quick else 10000
        p.step(w, DT)
        t0 = time.perf_counter()
        for _ in range(n_steps):
            p.step(w, DT)
        b.notes.append(f"For comparison, the scalar `sitl.Plant('rigid_body', backend="
                       f"'{backend}').step` costs "
                       f"{(time.perf_counter() - t0) / n_steps * 1e6:.1f} µs per step.")
