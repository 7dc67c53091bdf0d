"""The SIM_* parameters reach the plant: FlightLoop hands every change to the port between
two steps (WORLD over the plant link), the flight controller itself never reads them."""
from __future__ import annotations

import pytest

from fc.params import ParamError, ParamStore
from fc.runtime.flight_controller import FlightController
from fc.runtime.loop import FlightLoop
from fcsim.inprocess_port import InProcessPlantPort
from sitl import Plant
from vehicle.airframe import THESIS_AIRFRAME
from vehicle.world import WORLD_DEFAULTS, WORLD_PARAMS


class ParamSetter:
    """A ground link that sets parameters at simulated times, as a PARAM_SET would."""

    uses_status = False

    def __init__(self, store, sets):
        self.store, self.sets, self.seen = store, list(sets), []

    def poll(self, now_s, status):
        while self.sets and now_s >= self.sets[0][0]:
            _, name, value = self.sets.pop(0)
            self.store.set(name, value)
        return 0

    def send_telemetry(self, now_s, status):
        pass

    def send_statustext(self, st):
        pass


class RecordingPort(InProcessPlantPort):
    def __init__(self, plant):
        super().__init__(plant)
        self.worlds = []

    def set_world(self, values):
        self.worlds.append((self.plant.time_s, tuple(values)))
        super().set_world(values)


def test_world_parameters_go_to_the_plant_at_start_and_when_they_change():
    store = ParamStore()
    store.set("SIM_WIND_SPD", 3.0)          # before the start (fc-sim --param)
    fc = FlightController(store, THESIS_AIRFRAME)
    port = RecordingPort(Plant("rigid_body"))
    link = ParamSetter(store, [(0.5, "SIM_WIND_DIR", 270.0), (0.7, "ANGLE_MAX", 3000.0),
                               (0.9, "SIM_WIND_TURB", 1.5)])
    FlightLoop(fc, port, [link], speedup=0).run(1.5)
    first = dict(zip(WORLD_PARAMS, WORLD_DEFAULTS), SIM_WIND_SPD=3.0)
    assert port.worlds[0] == (0.0, tuple(first[n] for n in WORLD_PARAMS))
    assert len(port.worlds) == 3                      # ANGLE_MAX is not the world's
    (t1, w1), (t2, w2) = port.worlds[1:]
    assert 0.5 <= t1 <= 0.51 and w1[WORLD_PARAMS.index("SIM_WIND_DIR")] == 270.0
    assert 0.9 <= t2 <= 0.91 and w2[WORLD_PARAMS.index("SIM_WIND_TURB")] == 1.5
    assert port.plant.world == w2


def test_sim_parameters_have_arduPilots_names_units_and_ranges():
    store = ParamStore()
    for name, default in zip(WORLD_PARAMS, WORLD_DEFAULTS):
        assert store.get(name) == default
    assert store.get("SIM_WIND_DIR") == 180.0 and store.get("SIM_WIND_TC") == 5.0
    with pytest.raises(ParamError):
        store.set("SIM_WIND_SPD", -1.0)
    with pytest.raises(ParamError):
        store.set("SIM_WIND_T", float("nan"))
    store.set("SIM_WIND_T", 2.7)                      # AP_Int8: truncated as ArduPilot does
    assert store.get("SIM_WIND_T") == 2.0


def test_a_shove_sets_its_time_back_to_zero_once_done_as_arduPilot():
    store = ParamStore()
    fc = FlightController(store, THESIS_AIRFRAME)
    port = RecordingPort(Plant("rigid_body"))
    saved = []
    fc.commander.on_param_saved = lambda n, v: saved.append((n, v))
    link = ParamSetter(store, [(0.2, "SIM_SHOVE_Z", -2.0), (0.2, "SIM_SHOVE_TIME", 300)])
    FlightLoop(fc, port, [link], speedup=0).run(1.0)
    i = WORLD_PARAMS.index("SIM_SHOVE_TIME")
    times = [(round(t, 3), w[i]) for t, w in port.worlds]
    assert times[-2][1] == 300.0 and times[-1][1] == 0.0
    assert 0.3 <= times[-1][0] - times[-2][0] <= 0.31        # 300 ms of simulated time
    assert store.get("SIM_SHOVE_TIME") == 0.0 and ("SIM_SHOVE_TIME", 0.0) in saved
