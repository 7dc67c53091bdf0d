"""The rigid-body plant's one source (sitl.plant_kernel): compiled (numba) and interpreted
(Python) paths agree to the bit; backend selection; Python never imports numba."""
from __future__ import annotations

import math
import subprocess
import sys

import pytest

pytest.importorskip("numba")

from aot_support import KINDS, require_aot  # noqa: E402
from vehicle import aot  # noqa: E402

import numpy as np  # noqa: E402

from fc.runtime.plant_port import UdpPlantPort  # noqa: E402
from sitl import Plant  # noqa: E402
from sitl.models.rigid_body import RigidBodyParams  # noqa: E402
from sitl.plant_kernel import SCRATCH_SIZE, pack_params, substeps  # noqa: E402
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


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("kw", CONFIGS, ids=["default", "sub3", "ideal", "x-sub2", "airborne"])
def test_compiled_and_interpreted_agree_over_5s_manoeuvre(kw, kind):
    """Both compiled forms: numba's JIT and the module built ahead of time (vehicle.aot)."""
    ref = fly(Plant(backend="python", **kw))
    if kind == "jit":
        with aot.jit_only():
            plant = Plant(backend="numba", **kw)
        assert plant.kernel == "jit"
    else:
        plant = Plant(backend="numba", **kw)
        require_aot(plant.kernel)
    got = fly(plant)
    grounded = [g for _, g, _, _ in ref]
    assert any(grounded) and not all(grounded)          # contact and lift-off both happen
    assert any(a and not b for a, b in zip(grounded, grounded[1:]))  # lift-off
    assert any(b and not a for a, b in zip(grounded, grounded[1:]))  # landing
    assert all(math.isfinite(v) for xg, *_ in got for v in xg)
    # one source, fastmath=False: the same bits, not merely close
    assert [x for x, *_ in got] == [x for x, *_ in ref]
    assert [g for _, g, _, _ in got] == grounded
    assert [s for _, _, s, _ in got] == [s for _, _, s, _ in ref]
    assert [b for _, _, _, b in got] == [b for _, _, _, b in ref]


def test_numba_repeat_runs_bit_identical():
    a, b = fly(Plant(backend="numba", substeps=2)), fly(Plant(backend="numba", substeps=2))
    assert [x for x, *_ in a] == [x for x, *_ in b]
    assert [s for _, _, s, _ in a] == [s for _, _, s, _ in b]


@pytest.mark.parametrize("buffer", [list, np.array], ids=["list", "float64"])
def test_substeps_kernel_with_and_without_ground(buffer):
    """The sub-step kernel on a list (as the Python backend runs it) and on a float64 array."""
    p = buffer(pack_params(RigidBodyParams()).tolist())
    x0 = list(Plant(initial=VehicleState(0.0, pos_ned_m=(0.0, 0.0, -0.001)))._x)
    c = buffer([H * 0.5] * 4)
    free, gnd = buffer(x0), buffer(x0)
    s = buffer([0.0] * SCRATCH_SIZE)
    assert not substeps(free, 0, c, 0, s, 0, 0.05, 5, p, False)   # no ground: falls through
    assert substeps(gnd, 0, c, 0, s, 0, 0.05, 5, p, True)
    assert free[2] > 0.0 and gnd[2] == 0.0
    assert abs(math.fsum(v * v for v in free[6:10]) - 1.0) < 1e-15


def test_python_backend_never_imports_numba():
    code = ("import sys, numpy as np; from sitl import Plant; from sitl.batch import BatchPlant; "
            "p = Plant(backend='python'); p.step([300.0] * 4, 0.002); p.observation(); "
            "BatchPlant(2).step(np.full((2, 4), 300.0), 0.002); "
            "Plant('thesis').step([300.0] * 4, 0.002); "
            "sys.exit('numba' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code], timeout=60).returncode == 0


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
    monkeypatch.setitem(sys.modules, "numba", None)           # import numba -> ImportError
    assert Plant(backend="auto").backend == "python"
    with pytest.raises(ImportError, match="needs numba"):
        Plant(backend="numba")
