"""The two paths of the one source of the control laws (fc/laws, vehicle/jit.py): the
numba backend (compiled) against the python backend (the same functions interpreted),
tick by tick. They agree by construction as long as the kernels keep to the subset whose
results IEEE 754 fixes (vehicle/jit.py); these tests catch a kernel that does not.

Two FlightControllers, one per backend, get the same sensor samples and the same
commands and parameter sets at the same ticks; every motor command (speeds, limits,
achieved output) and, every few ticks, the whole memory of the laws must be equal
bit for bit (compared by ``repr``, which also tells 0.0 from -0.0). The plant is
driven by the Python controller's commands.
"""
from __future__ import annotations

import math
import random

import pytest

from fc.backend import BACKENDS, numba_available, resolve_backend
from fc.commands import (Arm, AttitudeTarget, Disarm, FlightMode, GuidedTarget, Land,
                         ManualControl, SetMode, Takeoff)
from fc.runtime.flight_controller import FlightController
from fc.params import ParamStore, controller_gains, with_feasible_accel_limits
from fcsim.closed_loop import SimConfig, position_tick, simulate
from sitl import Plant, SensorNoise, sense
from vehicle.airframe import THESIS_AIRFRAME
from vehicle.types import MixerLimits, NO_LIMITS, PositionSetpoint, SensorSample

needs_numba = pytest.mark.skipif(not numba_available(), reason="numba is not installed")
NOISE = SensorNoise(0.01, 0.01, 0.001, 0.002, 0.02)
DT = 0.002


def _twin(events, repeat, n_ticks: int, memory_every: int = 5, seed: int = 1):
    """Fly python and numba FlightControllers side by side; assert equality every tick.

    events: {tick: [fn(fc)]} applied to both before the tick's sample; repeat:
    [(k0, k1, fn)] applied on every tick in [k0, k1). Returns (python fc, numba fc,
    number of ticks the mixer saturated on, set of demand kinds flown).
    """
    fcs = [FlightController(ParamStore(), THESIS_AIRFRAME, backend=b) for b in ("python", "numba")]
    assert [fc.backend for fc in fcs] == ["python", "numba"]
    plant = Plant("rigid_body")
    rng = random.Random(seed)
    saturated = 0
    kinds = set()
    for k in range(n_ticks):
        for fn in events.get(k, ()):
            for fc in fcs:
                fn(fc)
        for k0, k1, fn in repeat:
            if k0 <= k < k1:
                for fc in fcs:
                    fn(fc)
        sample = sense(plant.state, THESIS_AIRFRAME, NOISE, rng, plant.accel_ned_m_s2)
        cmd_py, cmd_jit = (fc.tick(sample) for fc in fcs)
        assert repr(cmd_jit) == repr(cmd_py), f"tick {k}"
        kinds.add(type(fcs[0].last_demand).__name__)
        saturated += cmd_py.limits.any
        if k % memory_every == 0:
            assert repr(fcs[1].memory) == repr(fcs[0].memory), f"tick {k}"
            assert repr(fcs[1].status()) == repr(fcs[0].status()), f"tick {k}"
        plant.step(cmd_py.omega_rad_s, DT)
    assert repr(fcs[1].memory) == repr(fcs[0].memory)
    return fcs[0], fcs[1], saturated, kinds


def _cmd(c):
    return lambda fc: fc.commander.handle(c)


def _param(name, value):
    def apply(fc):
        fc.params.set(name, value)
        fc.params_changed()
    return apply


def _tick(t_s: float) -> int:
    return int(round(t_s / DT))


def test_resolve_backend():
    assert resolve_backend("python") == "python"
    assert resolve_backend("auto") == ("numba" if numba_available() else "python")
    assert set(BACKENDS) == {"auto", "python", "numba"}
    with pytest.raises(ValueError):
        resolve_backend("fortran")
    assert FlightController(ParamStore(), THESIS_AIRFRAME).backend == "python"


@needs_numba
def test_mode_flips_and_parameter_changes_mid_flight():
    """GUIDED take-off and goto (saturating climb), WPNAV_SPEED and ABS_* gains changed in
    flight, the thesis altitude law, adaptation off and on, LOITER, ALT_HOLD and STABILIZE
    sticks (FlyAttitude with and without alt_m, thrust override), GUIDED attitude target,
    LAND (descent override), disarm on the ground and a second flight."""
    e = {
        _tick(0.1): [_cmd(SetMode(FlightMode.GUIDED))], _tick(0.2): [_cmd(Arm())],
        _tick(0.3): [_cmd(Takeoff(4.0))],
        _tick(2.5): [_cmd(GuidedTarget(pos_ned_m=(12.0, -6.0, -5.0), yaw_rad=2.5))],
        _tick(3.0): [_param("WPNAV_SPEED", 300.0), _param("ABS_C1", 12.0)],
        _tick(3.6): [_param("ABS_ALT_LAW", 0), _param("ABS_LAM1", 0.05), _param("ABS_C6", 45.0)],
        _tick(4.2): [_param("ABS_ADAPT", 0)],
        _tick(4.6): [_param("ABS_ADAPT", 1), _param("ABS_ALT_LAW", 1), _param("ABS_LAM3", 0.01),
                     _param("ABS_ATT_WN", 18.0), _param("PSC_VELXY_IMAX", 0.0)],
        _tick(5.0): [_cmd(GuidedTarget(vel_ned_m_s=(1.0, -0.5, -0.3), yaw_rad=-3.0))],
        _tick(5.6): [_cmd(SetMode(FlightMode.LOITER)), _param("WPNAV_SPEED_DN", 90.0)],
        _tick(6.4): [_cmd(SetMode(FlightMode.ALT_HOLD))],
        _tick(7.2): [_cmd(SetMode(FlightMode.STABILIZE))],
        _tick(8.0): [_cmd(SetMode(FlightMode.GUIDED))],
        _tick(9.2): [_cmd(Land())],
    }
    repeat = [(_tick(5.6), _tick(6.2), _cmd(ManualControl(0.6, -0.4, 0.5, 0.7))),
              (_tick(6.4), _tick(7.2), _cmd(ManualControl(-0.3, 0.5, 0.7, -0.4))),
              (_tick(7.2), _tick(8.0), _cmd(ManualControl(0.2, 0.2, 0.62, 0.3))),
              (_tick(8.3), _tick(9.0), _cmd(AttitudeTarget(0.1, -0.15, 0.4, 0.0, 0.6)))]
    py, jit, saturated, kinds = _twin(e, repeat, _tick(12.0))
    assert kinds >= {"MotorsOff", "MotorsIdle", "FlyPosition", "FlyAttitude"}
    assert saturated > 0                       # the Python-mixer fallback ran
    assert py.commander.mode == FlightMode.LAND


@needs_numba
def test_rearm_and_memory_set_from_outside():
    """Disarm in flight (laws reset on the idle ticks), re-arm; FlightController.memory
    assigned from outside (the numba backend loads it into its arrays)."""
    def copy_memory(fc):
        fc.memory = fc._twin_memory
    mem_box = {}

    def grab(fc):        # the Python controller's memory, handed to both
        if fc.backend == "python":
            mem_box["m"] = fc.memory
        fc._twin_memory = mem_box["m"]

    e = {_tick(0.1): [_cmd(SetMode(FlightMode.GUIDED))], _tick(0.2): [_cmd(Arm())],
         _tick(0.3): [_cmd(Takeoff(2.0))],
         _tick(2.0): [grab, copy_memory],
         _tick(2.5): [_cmd(Disarm(force=True))],
         _tick(3.0): [_cmd(Arm()), _cmd(Takeoff(1.5))],
         _tick(4.0): [_cmd(GuidedTarget(pos_ned_m=(2.0, 1.0, -2.0)))]}
    py, jit, _, kinds = _twin(e, [], _tick(5.0), memory_every=3)
    assert "MotorsOff" in kinds and "FlyPosition" in kinds


@needs_numba
def test_memory_read_between_ticks_does_not_change_the_flight():
    """Reading fc.memory (the numba backend builds it lazily) is side-effect free."""
    e = {_tick(0.1): [_cmd(SetMode(FlightMode.GUIDED))], _tick(0.2): [_cmd(Arm())],
         _tick(0.3): [_cmd(Takeoff(3.0))]}
    repeat = [(0, _tick(3.0), lambda fc: fc.memory)]
    _twin(e, repeat, _tick(3.0), memory_every=1)


def _closed_loop(backend: str, setpoint, gains=None, **cfg_kw):
    cfg = SimConfig(noise=NOISE, seed=4, fc_backend=backend, **cfg_kw)
    gains = gains or controller_gains(ParamStore())
    return simulate(cfg, position_tick(cfg, gains, setpoint), 6.0)


def _same_logs(a, b):
    for name in a.columns:
        assert a.columns[name].tobytes() == b.columns[name].tobytes(), name


@needs_numba
def test_closed_loop_non_finite_setpoints_velocity_only_and_accel_limits():
    """position_tick: NaN and inf setpoints (brake and hold), velocity-only setpoints,
    yaw None and across ±π, feasible acceleration limits on the references."""
    def setpoint(t):
        if t < 1.5:
            return PositionSetpoint((0.0, 0.0, -2.0), yaw_rad=3.1)
        if t < 2.0:
            return PositionSetpoint((math.nan, 0.0, -2.0))
        if t < 2.5:
            return PositionSetpoint((3.0, 2.0, -3.0), vel_ned_m_s=(0.0, math.inf, 0.0))
        if t < 4.0:
            return PositionSetpoint(None, vel_ned_m_s=(-1.0, 1.5, 0.4), yaw_rad=-3.1)
        return PositionSetpoint((4.0, -4.0, -6.0), acc_ned_m_s2=(0.5, 0.0, 0.0))
    gains = with_feasible_accel_limits(controller_gains(ParamStore()), THESIS_AIRFRAME)
    _same_logs(_closed_loop("python", setpoint, gains), _closed_loop("numba", setpoint, gains))


@needs_numba
def test_closed_loop_saturating_and_ideal_mixer():
    """A fast gain and a far step saturate the motors (Python-mixer fallback); with the
    ideal actuator every tick falls back."""
    store = ParamStore()
    store.set("ABS_C2", 200.0)
    gains = controller_gains(store)

    def setpoint(t):
        return PositionSetpoint((20.0, 10.0, -8.0), yaw_rad=1.0)
    py = _closed_loop("python", setpoint, gains)
    assert py["sat"].sum() > 100
    _same_logs(py, _closed_loop("numba", setpoint, gains))
    _same_logs(_closed_loop("python", setpoint, gains, ideal_actuator=True),
               _closed_loop("numba", setpoint, gains, ideal_actuator=True))


@needs_numba
def test_jit_tick_fn_protocol_matches_python():
    """The numba position_tick is also a plain TickFn: (u, target, estimates) as Python's."""
    cfg = SimConfig()
    gains = controller_gains(ParamStore())
    sp = lambda t: PositionSetpoint((1.0, -1.0, -2.0), yaw_rad=0.5)  # noqa: E731
    ticks = [position_tick(cfg, gains, sp, backend=b) for b in ("python", "numba")]
    limits = [NO_LIMITS, MixerLimits(thrust_high=True), MixerLimits(roll_pitch=True),
              MixerLimits(yaw=True), MixerLimits(thrust_low=True, yaw=True)]
    for k in range(40):
        s = SensorSample(k * DT, (0.01 * k, -0.02 * k, -0.05 * k), (0.1, -0.2, -0.3),
                         (0.01, -0.02, 0.03 * k), (0.1, 0.05, -0.2))
        lim = limits[k % len(limits)]
        assert repr(ticks[1](s, lim)) == repr(ticks[0](s, lim)), k


def test_python_backend_needs_no_numba():
    """The python backend never imports numba."""
    import subprocess
    import sys
    code = ("import sys\n"
            "from fc.runtime.flight_controller import FlightController\n"
            "from fc.params import ParamStore\n"
            "from fcsim.closed_loop import SimConfig, position_tick\n"
            "from vehicle.airframe import THESIS_AIRFRAME\n"
            "FlightController(ParamStore(), THESIS_AIRFRAME)\n"
            "assert 'numba' not in sys.modules\n")
    subprocess.run([sys.executable, "-c", code], check=True)


@needs_numba
@pytest.mark.parametrize("frame", ["plus", "x"])
@pytest.mark.parametrize("omega_min", [0.0, 60.0])
def test_compiled_mixer_equals_interpreted_mixer(frame, omega_min):
    """mixer.kernel.mix compiled vs as Python (Mixer.mix) on random demands: inside the
    envelope, thrust high and low, roll/pitch scaled, yaw scaled, negligible yaw, zero
    torques, non-finite and absurd inputs."""
    from dataclasses import replace
    from mixer import Mixer
    from mixer.kernel import mix
    from mixer.mix import LIMITS_BY_CODE
    from vehicle.geometry import PLUS, X
    from vehicle.jit import compiled
    from vehicle.types import ControlOutput, MotorCommand
    af = replace(THESIS_AIRFRAME, omega_min_rad_s=omega_min)
    mixer = Mixer.from_airframe(af, PLUS if frame == "plus" else X)
    import numpy as np
    params = np.array(mixer._m)
    cmix = compiled(mix)

    def compiled_command(u):
        tx, ty, tz = u.torque_b_nm
        r = cmix(params, u.thrust_n, tx, ty, tz)
        return MotorCommand(u.time_s, (r[1], r[2], r[3], r[4]), LIMITS_BY_CODE[r[9]],
                            ControlOutput(u.time_s, r[5], (r[6], r[7], r[8])))
    rng = random.Random(7)
    w = af.weight_n
    seen = set()
    for k in range(20000):
        scale = rng.choice((0.01, 0.1, 0.5, 2.0, 10.0))
        u = ControlOutput(k * DT, rng.uniform(-0.5, 5.0) * w,
                          (rng.gauss(0.0, scale), rng.gauss(0.0, scale),
                           rng.choice((0.0, 1e-300, rng.gauss(0.0, 0.01 * scale)))))
        if k % 97 == 0:
            u = ControlOutput(u.time_s, u.thrust_n, (0.0, 0.0, 0.0))
        ref = mixer.mix(u)
        assert repr(compiled_command(u)) == repr(ref), u
        seen.add(ref.limits)
    assert len(seen) >= 5          # every desaturation branch was exercised
    for bad in (math.nan, math.inf, 2e100, -2e100):
        for u in (ControlOutput(0.0, bad, (0.0, 0.0, 0.0)), ControlOutput(0.0, w, (bad, 0.0, 0.0)),
                  ControlOutput(0.0, w, (0.0, 0.0, bad))):
            assert repr(compiled_command(u)) == repr(mixer.mix(u)), u


def _plan(t):
    if t < 2.0:
        return PositionSetpoint((0.0, 0.0, -3.0), yaw_rad=3.0)
    if t < 2.4:
        return PositionSetpoint((math.nan, 0.0, -2.0))
    if t < 4.0:
        return PositionSetpoint(None, vel_ned_m_s=(1.0, -1.5, 0.5), yaw_rad=-3.0)
    return PositionSetpoint((6.0, 3.0, -6.0), acc_ned_m_s2=(0.2, 0.0, 0.0))


@needs_numba
@pytest.mark.parametrize("start_in_air", [False, True])
def test_fused_closed_loop_equals_python_loop(start_in_air):
    """numba laws + numba plant + no noise: simulate runs one compiled loop
    (fcsim.fused_loop); its log equals the all-Python loop's bit for bit."""
    from vehicle.types import VehicleState
    from fcsim import fused_loop
    store = ParamStore()
    store.set("ABS_C2", 150.0)                    # saturating climbs
    gains = controller_gains(store)
    initial = (VehicleState(0.25, (1.0, -1.0, -2.0), (0.5, 0.0, 0.0), (0.1, -0.1, 0.3))
               if start_in_air else None)
    logs = []
    for fc_b, plant_b in (("python", "python"), ("numba", "numba")):
        cfg = SimConfig(fc_backend=fc_b, plant_backend=plant_b)
        tick = position_tick(cfg, gains, _plan)
        if fc_b == "numba":
            plant = Plant("rigid_body", backend="numba")
            assert fused_loop.fused_possible(cfg, tick, plant)
        logs.append(simulate(cfg, tick, 6.0, initial))
    assert logs[0]["sat"].sum() > 0
    _same_logs(*logs)
    # and the compiled loop itself (not a silent fallback) gives that log
    cfg = SimConfig(fc_backend="numba", plant_backend="numba")
    log = fused_loop.run(cfg, position_tick(cfg, gains, _plan),
                              Plant("rigid_body", initial=initial, backend="numba"), 3000,
                              1.0 / cfg.rate_hz)
    assert log is not None
    from fcsim.closed_loop import LOG_FIELDS
    for i, name in enumerate(LOG_FIELDS):
        assert log[i].tobytes() == logs[0][name].tobytes(), name


@needs_numba
def test_fused_closed_loop_falls_back_to_python(monkeypatch):
    """If the compiled loop stops early (a tick needs the Python mixer or plant), simulate
    flies the same ticks again in Python: the same log."""
    from fcsim import fused_loop
    from vehicle import jit
    cfg_py = SimConfig()
    cfg = SimConfig(fc_backend="numba", plant_backend="numba")
    gains = controller_gains(ParamStore())
    ref = simulate(cfg_py, position_tick(cfg_py, gains, _plan), 3.0)
    real = jit.compiled(fused_loop.run_position_loop)
    calls = []

    def stops_early(*args):
        calls.append(real(*args[:9], args[9][:700], *args[10:]))     # sp_index cut short
        return calls[-1]
    monkeypatch.setattr(fused_loop, "compiled", lambda fn: stops_early)
    _same_logs(ref, simulate(cfg, position_tick(cfg, gains, _plan), 3.0))
    assert calls == [700]


@needs_numba
@pytest.mark.parametrize("variant", ["substeps", "x_frame", "controller_model", "250hz"])
def test_fused_closed_loop_configurations(variant):
    """The compiled loop with RK4 sub-steps, the 'x' frame, a controller model unlike the
    plant, another rate, and acceleration-limited references: the Python loop's log."""
    from dataclasses import replace
    from vehicle.geometry import X
    kw = {"substeps": {"plant_substeps": 3}, "x_frame": {"geometry": X},
          "controller_model": {"controller_model": replace(THESIS_AIRFRAME, mass_kg=0.52,
                                                           ix_kg_m2=4e-3)},
          "250hz": {"rate_hz": 250.0}}[variant]
    gains = with_feasible_accel_limits(controller_gains(ParamStore()), THESIS_AIRFRAME)
    logs = []
    for b in ("python", "numba"):
        cfg = SimConfig(fc_backend=b, plant_backend=b, **kw)
        logs.append(simulate(cfg, position_tick(cfg, gains, _plan), 4.0))
    _same_logs(*logs)


def test_kernel_cache_folder_follows_every_kernel_source(tmp_path, monkeypatch):
    """numba's cache watches only an entry point's own file: vehicle.jit keeps the cache
    in a folder named after every kernel source, so an edit of a callee in another file
    (here: a copy of the tree with one kernel changed) gets a fresh cache."""
    import shutil
    from pathlib import Path
    from vehicle import jit
    root = Path(jit.__file__).resolve().parent.parent
    for pkg in jit._PACKAGES:
        shutil.copytree(root / pkg, tmp_path / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(jit, "_ROOT", tmp_path)
    monkeypatch.setattr(jit, "_cache_dir", None)
    sources = [p.relative_to(tmp_path).as_posix() for p in jit.kernel_sources()]
    assert {"mixer/kernel.py", "fc/laws/altitude.py", "vehicle/jit_math.py", "sitl/wind.py",
            "fc/laws/layout.py", "vehicle/world.py"} <= set(sources)   # the last two: constants
    before = jit.cache_dir()
    monkeypatch.setattr(jit, "_cache_dir", None)
    assert jit.cache_dir() == before                     # deterministic
    with open(tmp_path / "fc/laws/altitude.py", "a", encoding="utf-8") as f:
        f.write("\n# an edit\n")
    monkeypatch.setattr(jit, "_cache_dir", None)
    after_kernel = jit.cache_dir()
    assert after_kernel != before
    with open(tmp_path / "vehicle/world.py", "a", encoding="utf-8") as f:   # constants only
        f.write("\n# an edit\n")
    monkeypatch.setattr(jit, "_cache_dir", None)
    assert jit.cache_dir() != after_kernel


@needs_numba
@pytest.mark.parametrize("kind", ["jit", "aot"])
def test_flying_tick_calls_the_compiled_entry_and_int_arguments_fly_as_floats(kind):
    """FlightController calls the kernels' compiled entry (numba's JIT: its entry point, no
    per-call dispatch; or the module built ahead of time); integer setpoints and speeds
    (converted to float64 as they are passed) fly as in Python."""
    import contextlib

    from aot_support import require_aot
    from fc.laws import tick as laws
    from vehicle import aot
    from vehicle.jit import compiled
    with aot.jit_only() if kind == "jit" else contextlib.nullcontext():
        fc = FlightController(ParamStore(), THESIS_AIRFRAME, backend="numba")
        if kind == "jit":
            assert fc.kernels == "jit"
            assert fc._fly_position is not compiled(laws.fly_position)
            assert fc._fly_attitude_k is not compiled(laws.fly_attitude)
            assert type(fc._fly_position).__name__ == "builtin_function_or_method"
        else:
            require_aot(fc.kernels)
            module = aot.load("fc_kernels")
            assert fc._fly_position is module.fly_position
            assert fc._fly_attitude_k is module.fly_attitude
        e = {_tick(0.1): [_cmd(SetMode(FlightMode.GUIDED))], _tick(0.2): [_cmd(Arm())],
             _tick(0.3): [_cmd(Takeoff(3))],
             _tick(2.0): [_cmd(GuidedTarget(pos_ned_m=(4, -2, -4), yaw_rad=1))],
             _tick(2.5): [_param("WPNAV_SPEED", 250)]}
        _, twin, _, kinds = _twin(e, [], _tick(4.0))
    assert "FlyPosition" in kinds and twin.kernels == fc.kernels


@needs_numba
def test_deferred_compile_switches_between_ticks_and_the_flight_is_the_same(monkeypatch, jit_path):
    """fc-sim's start: fly on the python path while a thread loads the compiled kernels,
    switch between two ticks (here: forced to happen mid-climb). Every motor command and
    the memory equal a python FlightController's, before and after the switch."""
    import threading
    gate = threading.Event()                  # the load finishes when the test says so
    real = FlightController._load_compiled
    monkeypatch.setattr(FlightController, "_load_compiled",
                        lambda self: (gate.wait(120.0), real(self)))
    seen = []
    ref = FlightController(ParamStore(), THESIS_AIRFRAME, backend="python")
    fc = FlightController(ParamStore(), THESIS_AIRFRAME, backend="numba", defer_compile=True,
                          on_compiled=seen.append)
    plant = Plant("rigid_body")
    rng = random.Random(3)
    events = {_tick(0.1): [_cmd(SetMode(FlightMode.GUIDED))], _tick(0.2): [_cmd(Arm())],
              _tick(0.3): [_cmd(Takeoff(4.0))],
              _tick(1.5): [_cmd(GuidedTarget(pos_ned_m=(3.0, 1.0, -4.0), yaw_rad=0.5))]}
    switched_at = None
    for k in range(_tick(3.0)):
        if k == _tick(1.0):
            assert not fc.compiled_ready()
            gate.set()
            assert fc.wait_compiled(120.0) and not fc.compiled_ready()
        for fn in events.get(k, ()):
            fn(ref)
            fn(fc)
        sample = sense(plant.state, THESIS_AIRFRAME, NOISE, rng, plant.accel_ned_m_s2)
        a, b = ref.tick(sample), fc.tick(sample)
        assert repr(b) == repr(a), f"tick {k}"
        if switched_at is None and fc.compiled_ready():
            switched_at = k
        if k % 50 == 0:
            assert repr(fc.memory) == repr(ref.memory), f"tick {k}"
        plant.step(a.omega_rad_s, DT)
    assert switched_at == _tick(1.0)
    assert len(seen) == 1 and seen[0] > 0.0
    assert -plant.state.pos_ned_m[2] > 3.0
