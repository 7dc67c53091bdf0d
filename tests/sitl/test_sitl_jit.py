"""The numba backend of the rigid-body plant against the plain-Python reference."""
from __future__ import annotations

import math
import subprocess
import sys

import pytest

pytest.importorskip("numba")

import numpy as np  # noqa: E402

from fc.plant_port import UdpPlantPort  # noqa: E402
from sitl import Plant  # noqa: E402
from sitl.models import rigid_body_jit as jit  # noqa: E402
from sitl.models.rigid_body import RigidBodyParams  # noqa: E402
from sitl.process import start, stop  # noqa: E402
from vehicle.airframe import THESIS_AIRFRAME as A  # noqa: E402
from vehicle.geometry import X  # noqa: E402
from vehicle.types import VehicleState  # noqa: E402

DT = 0.002
H = A.hover_omega_rad_s
NAN, INF = float("nan"), float("inf")


def manoeuvre(i: int) -> list[float]:
    """5 s at 500 Hz: on the ground, lift-off, wobbling climb with yaw, NaN/inf
    commands, over-range commands, descent and landing, a second lift-off."""
    t = i * DT
    if t < 0.4:
        return [0.0, 0.0, 0.0, 0.0]                       # resting on the ground
    if 1.50 <= t < 1.53:
        return [NAN, H * 1.1, INF, -INF]                  # non-finite -> omega_min
    if 2.0 <= t < 2.05:
        return [1e6, H, 0.5 * H, -50.0]                   # clipped (unless ideal)
    if 3.0 <= t < 4.2:
        return [H * 0.85] * 4                             # descend, land, sit
    return [H * (1.12 + 0.08 * math.sin(3.0 * t + 1.3 * k)) for k in range(4)]


def fly(plant: Plant, steps: int = 2500):
    trace = []
    for i in range(steps):
        s = plant.step(manoeuvre(i), DT)
        trace.append((list(plant._x), plant.on_ground, s, plant.battery_reading))
    return trace


CONFIGS = [
    {},
    {"substeps": 3},
    {"ideal_actuator": True},
    {"geometry": X, "substeps": 2},
    {"initial": VehicleState(0.0, pos_ned_m=(0.0, 0.0, -3.0), euler_rad=(0.2, -0.1, 2.5),
                             rates_b_rad_s=(0.5, -0.3, 0.2), rotor_omega_rad_s=(H,) * 4)},
]


def test_backend_selection():
    assert Plant().backend == "python"  # the default: numba only pays off on long runs
    assert Plant(backend="auto").backend == "numba"  # numba importable here
    assert Plant(backend="python").backend == "python"
    assert Plant("thesis", backend="auto").backend == "python"
    with pytest.raises(ValueError):
        Plant("thesis", backend="numba")
    with pytest.raises(ValueError):
        Plant(backend="fortran")


@pytest.mark.parametrize("kw", CONFIGS, ids=["default", "sub3", "ideal", "x-sub2", "airborne"])
def test_numba_matches_python_over_5s_manoeuvre(kw):
    ref = fly(Plant(backend="python", **kw))
    got = fly(Plant(backend="numba", **kw))
    grounded = [g for _, g, _, _ in ref]
    assert any(grounded) and not all(grounded)          # contact and lift-off both happen
    assert any(a and not b for a, b in zip(grounded, grounded[1:]))  # lift-off
    assert any(b and not a for a, b in zip(grounded, grounded[1:]))  # landing
    worst = 0.0
    for (xr, gr, _, _), (xg, gg, _, _) in zip(ref, got):
        assert gr == gg
        assert all(math.isfinite(v) for v in xg)
        for a, b in zip(xr, xg):
            worst = max(worst, abs(a - b) / max(abs(a), 1e-9))
    assert worst <= 1e-12
    # in practice the kernel mirrors the Python expression order: bit-identical
    assert [s for _, _, s, _ in got] == [s for _, _, s, _ in ref]
    assert [b for _, _, _, b in got] == [b for _, _, _, b in ref]


def test_numba_repeat_runs_bit_identical():
    a, b = fly(Plant(backend="numba", substeps=2)), fly(Plant(backend="numba", substeps=2))
    assert [x for x, *_ in a] == [x for x, *_ in b]
    assert [s for _, _, s, _ in a] == [s for _, _, s, _ in b]


def test_kernel_direct_call_and_no_ground_variant():
    p = RigidBodyParams()
    pa = jit.pack_params(p)
    x = np.array(Plant(initial=VehicleState(0.0, pos_ned_m=(0.0, 0.0, -0.001)))._x)
    c = np.array([H * 0.5] * 4)
    x_free = jit.rk4_steps(x, c, 0.05, 5, pa)           # no ground: falls through d = 0
    x_gnd, on_ground = jit.plant_steps(x, c, 0.05, 5, pa)
    assert x_free[2] > 0.0 and x_gnd[2] == 0.0 and on_ground
    assert x[2] == -0.001                                # input not modified
    assert abs(math.fsum(v * v for v in x_free[6:10]) - 1.0) < 1e-15


def test_server_backend_numba_option():
    ref = Plant(backend="python")
    proc, addr = start("--backend", "numba", "--idle-timeout", "5")
    try:
        with UdpPlantPort(addr, reply_timeout_s=0.5, lost_after_s=30.0) as port:
            frame, state, _ = port.hello()
            assert frame == 0 and state == ref.state
            for i in range(1, 301):
                cmd = manoeuvre(i + 200)
                cmd = [w if math.isfinite(w) else 0.0 for w in cmd]  # the wire refuses NaN
                got, _ = port.exchange(i, DT, cmd)
                assert got == ref.step(cmd, DT), f"frame {i}"
            assert not got.on_ground and got.pos_ned_m[2] < 0.0
            port.bye()
        assert proc.wait(timeout=10) == 0
        out = proc.stdout.read()
        assert "stopped (bye)" in out and "stepped=300" in out
    finally:
        stop(proc, 3.0)


def test_server_rejects_unknown_backend():
    res = subprocess.run([sys.executable, "-m", "sitl.server", "--bind", "127.0.0.1:0",
                          "--backend", "fortran"], capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and "--backend" in res.stderr


def test_without_numba_auto_falls_back_and_numba_raises(monkeypatch):
    import sitl.models
    monkeypatch.setitem(sys.modules, "numba", None)           # import numba -> ImportError
    monkeypatch.delitem(sys.modules, "sitl.models.rigid_body_jit")
    monkeypatch.delattr(sitl.models, "rigid_body_jit", raising=False)
    assert Plant().backend == "python"
    with pytest.raises(ImportError, match="needs numba"):
        Plant(backend="numba")
