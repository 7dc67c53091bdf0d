"""Closed-loop flights of the flight controller on its onboard estimator, in process (the
FC's own loop over an ``InProcessPlantPort``), with things done at simulation times: the
tests' and ``tools/estimator_flights.py``'s flights (docs/results/estimator.md)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fc.commands import Arm, FlightMode, GuidedTarget, SetMode, Takeoff
from fc.params import ParamStore
from fc.runtime.flight_controller import FlightController
from fc.runtime.loop import FlightLoop
from fcsim.inprocess_port import InProcessPlantPort
from sitl import Plant
from vehicle.airframe import DEFAULT_PLANT_AIRFRAME_FILE, THESIS_AIRFRAME, Airframe, load_airframe


class Pilot:
    """A ground link that does things at simulation times: (t, fn(fc)) in time order; it
    keeps the STATUSTEXTs the vehicle sends, with their times."""

    def __init__(self, fc: FlightController, actions) -> None:
        self.fc, self.actions = fc, sorted(actions, key=lambda a: a[0])
        self.texts: list[str] = []
        self.text_times: list[tuple[float, str]] = []
        self._now = 0.0

    def poll(self, now_s: float, status) -> int:
        self._now = now_s
        while self.actions and now_s >= self.actions[0][0]:
            self.actions.pop(0)[1](self.fc)
        return 0

    def send_telemetry(self, now_s: float, status) -> None:
        pass

    def send_statustext(self, st) -> None:
        self.texts.append(st.text)
        self.text_times.append((self._now, st.text))


def arm_when_ready(fc: FlightController) -> None:
    """What a script does once the pre-arm checks pass: GUIDED, arm, take off to 5 m."""
    ok, why = fc.commander.prearm_check()
    if not ok:
        raise RuntimeError(f"not ready to arm: {why}")
    for cmd in (SetMode(FlightMode.GUIDED), Arm(), Takeoff(5.0)):
        res = fc.commander.handle(cmd)
        if not res.ok:
            raise RuntimeError(f"{cmd} refused: {res.reason}")


def goto(n: float, e: float, d: float, yaw: float | None = None):
    return lambda fc: fc.commander.handle(GuidedTarget(pos_ned_m=(n, e, d), yaw_rad=yaw))


def set_param(name: str, value: float):
    return lambda fc: fc.params.set(name, value)


# take off, then a box at two heights and turns, back over home (about 35 s)
MISSION = [(1.5, arm_when_ready), (9.0, goto(10.0, 0.0, -5.0)),
           (16.0, goto(10.0, 10.0, -8.0, 1.5)), (24.0, goto(0.0, 10.0, -8.0, 3.0)),
           (31.0, goto(0.0, 0.0, -5.0, 0.0))]

# the columns of Flight.rows
T, TRUE_POS, TRUE_VEL, TRUE_EUL, EST_POS, EST_VEL, EST_EUL = 0, 1, 4, 7, 10, 13, 16
MODE, ARMED = 19, 20


@dataclass
class Flight:
    fc: FlightController
    pilot: Pilot
    rows: list = field(default_factory=list)

    def errors(self, t0: float = 0.0, t1: float = math.inf):
        """(position, velocity, attitude) errors estimate - truth between t0 and t1 (rows
        of 3; yaw wrapped), m, m/s, rad."""
        a = np.array([r[:19] for r in self.rows if t0 <= r[0] <= t1])
        dp = a[:, EST_POS:EST_POS + 3] - a[:, TRUE_POS:TRUE_POS + 3]
        dv = a[:, EST_VEL:EST_VEL + 3] - a[:, TRUE_VEL:TRUE_VEL + 3]
        de = a[:, EST_EUL:EST_EUL + 3] - a[:, TRUE_EUL:TRUE_EUL + 3]
        de[:, 2] = (de[:, 2] + math.pi) % (2 * math.pi) - math.pi
        return dp, dv, de


def fly(actions, duration_s: float, seed: int = 1, backend: str = "auto",
        plant_airframe: Airframe | None = None, extra=None, **params: float) -> Flight:
    """Fly ``actions`` for ``duration_s`` of simulated time with the default parameters
    (``params`` on top: SIM_* for the world, AHRS_EKF_TYPE, ...); the controller believes
    Table 3-1, the plant flies ``plant_airframe`` (default: fc-sim's, with rotor drag).
    Every tick's true and estimated state, the mode and the arming go into rows, then
    ``extra(fc)``'s tuple if given."""
    plant_af = plant_airframe or load_airframe(DEFAULT_PLANT_AIRFRAME_FILE)
    fc = FlightController(ParamStore(overrides=params), THESIS_AIRFRAME, backend=backend)
    port = InProcessPlantPort(Plant("rigid_body", plant_af, backend=backend, seed=seed))
    flight = Flight(fc, Pilot(fc, actions))
    rows = flight.rows

    def on_tick(t, state, cmd):
        est = fc.last_sample
        rows.append((t, *state.pos_ned_m, *state.vel_ned_m_s, *state.euler_rad,
                     *est.pos_ned_m, *est.vel_ned_m_s, *est.euler_rad, fc.commander.mode,
                     fc.commander.armed, *(extra(fc) if extra is not None else ())))
    FlightLoop(fc, port, [flight.pilot], speedup=0, on_tick=on_tick).run(duration_s)
    return flight
