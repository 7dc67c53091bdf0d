"""Failsafes in closed-loop flight through the in-process plant port."""
import math

from fc.commands import Arm, FlightMode, GuidedTarget, SetMode, Takeoff
from fc.runtime.flight_controller import FlightController
from fc.runtime.loop import FlightLoop
from fc.params import ParamStore
from fc.status import LandedState
from fcsim.inprocess_port import InProcessPlantPort
from fcsim.scenario import ScenarioLink, TimedCommand
from sitl import Plant
from vehicle.airframe import THESIS_AIRFRAME
from truth import truth_params  # noqa: E402 - the logic flies on the truth

TAKEOFF = [(0.1, SetMode(FlightMode.GUIDED)), (0.2, Arm()), (0.3, Takeoff(5.0))]


def fly(commands, duration_s, **params):
    fc = FlightController(truth_params(**params), THESIS_AIRFRAME)
    port = InProcessPlantPort(Plant("rigid_body"))
    scen = ScenarioLink([TimedCommand(t, c) for t, c in commands], fc.commander.handle)
    track = []
    FlightLoop(fc, port, [scen], speedup=0,
               on_tick=lambda t, s, c: track.append((t, s.pos_ned_m))).run(duration_s)
    return fc, scen, track


def test_altitude_fence_breach_returns_and_lands():
    fc, scen, track = fly(TAKEOFF + [(6.0, GuidedTarget(pos_ned_m=(0.0, 0.0, -20.0)))], 60.0,
                          FENCE_ALT_MAX=12.0, RTL_ALT=1500.0)
    texts = [t.text for t in scen.texts]
    assert "Max Alt fence breached" in texts, texts
    assert FlightMode.RTL == fc.commander.mode
    assert max(-p[2] for _, p in track) < 14.0          # turned back right after the breach
    assert not fc.commander.armed and fc.commander.landed == LandedState.ON_GROUND
    assert math.hypot(*track[-1][1][:2]) < 1.0


def test_radius_fence_breach_in_guided_is_rtl():
    fc, scen, track = fly(TAKEOFF + [(6.0, GuidedTarget(pos_ned_m=(60.0, 0.0, -5.0)))], 20.0,
                          FENCE_RADIUS=40.0)
    assert fc.commander.mode == FlightMode.RTL
    assert max(p[0] for _, p in track) < 46.0


def test_outside_fence_cannot_arm():
    fc = FlightController(ParamStore(overrides={"FENCE_RADIUS": 30.0}), THESIS_AIRFRAME)
    port = InProcessPlantPort(Plant("rigid_body"))
    port.plant.reset(port.plant.state.__class__(0.0, pos_ned_m=(35.0, 0.0, 0.0)))
    scen = ScenarioLink([TimedCommand(0.1, SetMode(FlightMode.GUIDED)), TimedCommand(0.2, Arm())],
                        fc.commander.handle)
    FlightLoop(fc, port, [scen], speedup=0).run(0.5)
    res = scen.results[-1][2]
    assert not res.ok and res.reason == "Vehicle breaching Circle fence" and not fc.commander.armed


def _fly_with_battery(soc, commands, duration_s, **params):
    from sitl.battery import BatteryParams
    fc = FlightController(truth_params(**params), THESIS_AIRFRAME)
    port = InProcessPlantPort(Plant("rigid_body", battery=BatteryParams(initial_soc=soc)))
    scen = ScenarioLink([TimedCommand(t, c) for t, c in commands], fc.commander.handle)
    modes = []
    FlightLoop(fc, port, [scen], speedup=0,
               on_tick=lambda t, s, c: modes.append((t, fc.commander.mode))).run(duration_s)
    return fc, scen, modes


def test_low_battery_rtl_brings_it_home():
    # 3S at 10 % charge: 11.06 V at rest (it arms), ~11.0 V in hover: below a low threshold
    # of 11.03 V, above critical 10.0
    fc, scen, modes = _fly_with_battery(
        0.10, TAKEOFF + [(6.0, GuidedTarget(pos_ned_m=(8.0, 0.0, -5.0)))], 60.0,
        BATT_LOW_VOLT=11.03, BATT_CRT_VOLT=10.0, BATT_LOW_TIMER=2.0, RTL_ALT=600)
    texts = [t.text for t in scen.texts]
    low = next(i for i, t in enumerate(texts) if t.startswith("Battery 1 is low "))
    assert texts[low + 1] == "Battery Failsafe", texts
    assert FlightMode.RTL in {m for _, m in modes}
    assert not fc.commander.armed  # RTL brought it home and landed


def test_critical_battery_lands_where_it_is():
    fc, scen, modes = _fly_with_battery(
        0.10, TAKEOFF + [(6.0, GuidedTarget(pos_ned_m=(8.0, 0.0, -5.0)))], 30.0,
        BATT_LOW_VOLT=11.04, BATT_CRT_VOLT=11.03, BATT_LOW_TIMER=1.0)
    texts = [t.text for t in scen.texts]
    assert any(t.startswith("Battery 1 is critical ") for t in texts), texts
    assert FlightMode.LAND in {m for _, m in modes} and FlightMode.RTL not in {m for _, m in modes}
    assert not fc.commander.armed


def test_low_battery_refuses_to_arm():
    fc, scen, _ = _fly_with_battery(0.02, [(0.1, SetMode(FlightMode.GUIDED)), (0.2, Arm())], 0.5)
    res = scen.results[-1][2]
    assert not res.ok and res.reason == "Battery 1 low voltage failsafe"
    assert "Arm: Battery 1 low voltage failsafe" in [t.text for t in scen.texts]
