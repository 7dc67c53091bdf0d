"""A non-finite sample changes nothing in the flight controller, on both backends."""
from __future__ import annotations

import math
from dataclasses import replace

import pytest

from fc.backend import numba_available
from fc.commands import Arm, SetMode, FlightMode, Takeoff
from fc.runtime.flight_controller import FlightController
from fc.runtime.loop import FlightLoop
from fcsim.inprocess_port import InProcessPlantPort
from sitl import Plant
from vehicle.airframe import THESIS_AIRFRAME
from truth import truth_params  # noqa: E402 - the logic flies on the truth

BACKENDS = ["python"] + (["numba"] if numba_available() else [])


def _flying(backend: str) -> tuple[FlightController, InProcessPlantPort]:
    fc = FlightController(truth_params(), THESIS_AIRFRAME, backend=backend)
    port = InProcessPlantPort(Plant("rigid_body"))
    loop = FlightLoop(fc, port, [], speedup=0)
    loop.run(0.2)                                        # sensor data first, then arm
    for cmd in (SetMode(FlightMode.GUIDED), Arm(), Takeoff(3.0)):
        assert fc.commander.handle(cmd).ok
    loop.run(2.0)
    return fc, port


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("field,index", [("time_s", None), ("pos_ned_m", 2), ("vel_ned_m_s", 0),
                                         ("euler_rad", 1), ("gyro_b_rad_s", 2)])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_sample_holds_the_last_command(backend, field, index, bad):
    fc, port = _flying(backend)
    ref, _ = _flying(backend)
    good = fc.last_sample
    before = fc.last_cmd
    if index is None:
        broken = replace(good, **{field: bad})
    else:
        vec = list(getattr(good, field))
        vec[index] = bad
        broken = replace(good, **{field: tuple(vec)})
    assert fc.tick(broken) is before                 # held, no exception
    assert fc.bad_samples == 1 and fc.last_sample is good
    # and the flight goes on exactly as if the bad sample had never come
    _, sample = port.exchange(port.frame + 1, fc.dt_s, before.omega_rad_s)
    a = fc.tick(sample)
    b = ref.tick(sample)
    assert a.omega_rad_s == b.omega_rad_s and a.limits == b.limits
    assert fc.memory == ref.memory


@pytest.mark.parametrize("backend", BACKENDS)
def test_publish_gets_each_ticks_speeds_first_and_nothing_for_a_refused_sample(backend):
    """tick(sample, publish): publish is called once per accepted tick with exactly the
    returned command's speeds (motors off, idle, flying; the kernel's and the Python
    mixer's), before tick returns; never for a refused sample."""
    fc = FlightController(truth_params(), THESIS_AIRFRAME, backend=backend)
    port = InProcessPlantPort(Plant("rigid_body"))
    frame, _, sample = port.hello()
    script = {100: SetMode(FlightMode.GUIDED), 200: Arm(), 300: Takeoff(3.0)}
    published, kinds, fallbacks = [], set(), []
    cmd = None
    for k in range(1, 1500):
        if k in script:
            assert fc.commander.handle(script[k]).ok
        got = []
        cmd = fc.tick(sample, got.append)
        assert got == [cmd.omega_rad_s], k
        published.append(got[0])
        kinds.add(type(fc.last_demand).__name__)
        if k == 900 and backend == "numba":   # from here on the kernel's result goes
            kernel = fc._fly_position          # through the Python mixer (flag r[0])

            def via_python_mixer(*args, kernel=kernel):
                r = kernel(*args)
                fallbacks.append(k)
                return (1, *r[1:])
            fc._fly_position = via_python_mixer
        if k == 1000:   # a refused sample: nothing published, the last command held
            broken = replace(sample, pos_ned_m=(math.nan, 0.0, 0.0))
            held = []
            assert fc.tick(broken, held.append) is cmd and held == []
        _, sample = port.exchange(frame + k, fc.dt_s, cmd.omega_rad_s)
    assert {"MotorsOff", "MotorsIdle", "FlyPosition"} <= kinds
    assert -sample.pos_ned_m[2] > 2.5 and fc.bad_samples == 1
    assert backend == "python" or len(fallbacks) > 500


def test_split_loop_sends_the_held_command_for_a_refused_sample():
    """At speedup 0 over a split port the SERVO goes out from inside the tick; a sample the
    tick refuses still gets its SERVO (the held command), and the flight goes on."""
    events = []

    class SplitPort(InProcessPlantPort):
        def __init__(self):
            super().__init__(Plant("rigid_body"))
            self._pending = None

        def send_servo(self, frame, dt, omega):
            assert self._pending is None
            events.append(("send", frame, omega))
            self._pending = (frame, dt, omega)

        def receive_state(self, want_state=True):
            frame, dt, omega = self._pending
            self._pending = None
            state, sample = self.exchange(frame, dt, omega)
            if frame == 300:
                sample = replace(sample, vel_ned_m_s=(0.0, math.inf, 0.0))
            return state, sample

    from fcsim.scenario import ScenarioLink, TimedCommand
    fc = FlightController(truth_params(), THESIS_AIRFRAME)
    scen = ScenarioLink([TimedCommand(0.1, SetMode(FlightMode.GUIDED)), TimedCommand(0.2, Arm()),
                         TimedCommand(0.3, Takeoff(3.0))], fc.commander.handle)
    loop = FlightLoop(fc, SplitPort(), [scen], speedup=0)
    loop.run(1.0)
    frames = [e[1] for e in events]
    assert frames == list(range(2, 501))           # every frame sent once, in order
    assert fc.bad_samples == 1
    omegas = [e[2] for e in events]
    assert omegas[299] == omegas[298]              # frame 301 carries the held command of 300
    assert len({omegas[k] for k in range(290, 310)}) == 19   # flying: each other tick differs
    assert fc.last_sample.pos_ned_m[2] < -0.5
