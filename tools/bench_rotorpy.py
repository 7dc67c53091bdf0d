"""Row 7 of tools/bench.py: RotorPy, if installed, against this emulator's laws-only loop on
a comparable scenario."""
from __future__ import annotations

import importlib.util
import time

import numpy as np

from bench_common import FAST, RATE_HZ, Bench
from fc.params import ParamStore, controller_gains
from fcsim.closed_loop import SimConfig, position_tick, simulate
from fcsim.scenarios import Leg, setpoint_at
from vehicle.types import PositionSetpoint

ROTORPY_WHAT = ("RotorPy on a comparable hover-and-step scenario (reference: 1.2-1.8x at 500 Hz), "
                "against this emulator's laws-only loop on the same scenario")


def fast_sim_kwargs() -> dict:
    """SimConfig fields selecting the fastest available backends."""
    return {"fc_backend": FAST, "plant_backend": FAST}


def rotorpy_rtf(sim_s: float) -> tuple[float, tuple[float, float, float]]:
    """RotorPy 3 (its Crazyflie, SE3 controller): hover at the origin, step to (1, 0, 1) m, 500 Hz."""
    from rotorpy.controllers.quadrotor_control import SE3Control
    from rotorpy.environments import Environment
    from rotorpy.trajectories.hover_traj import HoverTraj
    from rotorpy.vehicles.crazyflie_params import quad_params
    from rotorpy.vehicles.multirotor import Multirotor
    x0 = {"x": np.zeros(3), "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]),
          "w": np.zeros(3), "wind": np.zeros(3), "rotor_speeds": np.full(4, 1788.53)}
    env = Environment(vehicle=Multirotor(quad_params, initial_state=x0),
                      controller=SE3Control(quad_params),
                      trajectory=HoverTraj(x0=np.array([1.0, 0.0, 1.0])), sim_rate=int(RATE_HZ))
    t0 = time.perf_counter()
    res = env.run(t_final=sim_s, use_mocap=False, terminate=False, plot=False,
                  animate_bool=False, verbose=False)
    wall = time.perf_counter() - t0
    end = res["state"]["x"][-1]
    return sim_s / wall, (float(end[0]), float(end[1]), float(end[2]))


def bench_rotorpy(b: Bench, sim_s: float) -> None:
    how = ("`pip install -e '.[rotorpy]'` (RotorPy 3 and its dependencies: cvxopt, pandas, "
           "gymnasium, ...); `rotorpy.environments.Environment(Multirotor(crazyflie), "
           f"SE3Control, HoverTraj((1, 0, 1)), sim_rate=500).run(t_final={sim_s:g})` from rest "
           "at the origin, in the bench process; ours: `simulate` + `position_tick` from the "
           f"ground to (1, 0, -1) m NED, {sim_s:g} s, fastest backend")
    if importlib.util.find_spec("rotorpy") is None:
        b.row("7", ROTORPY_WHAT, "skipped: RotorPy is not installed (it is optional: "
              "`pip install -e '.[rotorpy]'`)", "—", "skipped", how)
        return
    rp_rtf, rp_end = rotorpy_rtf(sim_s)
    gains = controller_gains(ParamStore())
    cfg = SimConfig(rate_hz=RATE_HZ, **fast_sim_kwargs())
    legs = (Leg(0.0, PositionSetpoint((1.0, 0.0, -1.0), yaw_rad=0.0), "step"),)
    t0 = time.perf_counter()
    log = simulate(cfg, position_tick(cfg, gains, lambda t: setpoint_at(legs, t)), sim_s)
    ours = sim_s / (time.perf_counter() - t0)
    b.row("7", ROTORPY_WHAT,
          f"RotorPy {rp_rtf:.2f}x real time (ends at x {rp_end[0]:.2f} y {rp_end[1]:.2f} "
          f"z {rp_end[2]:.2f} m); ours {ours:.1f}x (ends at N {log['n'][-1]:.2f} alt "
          f"{-log['d'][-1]:.2f} m): ratio {ours / rp_rtf:.0f}", "—", "measured", how)
