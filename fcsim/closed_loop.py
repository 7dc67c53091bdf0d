"""In-process closed loop: plant, sensors, controller and mixer in one plain loop.

No sockets and no wall clock: simulation time advances one controller tick at a
time. Every tick:

    sample = sense(plant.state)                       (sitl.sensors)
    u      = controller(sample, ...)                  (fc)
    cmd    = mixer.mix(u)                             (mixer)
    plant.step(cmd.omega_rad_s, dt)                   (sitl, RK4 sub-stepped)

and the limits the mixer hit are fed back to the next controller tick.
"""
from __future__ import annotations

import random
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from fc.controller import (CONTROLLERS, FlightMemory, filters_at, initial_memory,
                           position_control_step, shape_references)
from fc.estimates import AdaptiveEstimates
from fc.params import ControllerGains
from mixer import Mixer
from sitl import Plant, SensorNoise, Uncertainty, sense
from vehicle.airframe import THESIS_AIRFRAME, Airframe
from vehicle.geometry import PLUS, FrameGeometry
from vehicle.types import (AttitudeAltitudeTarget, ControlOutput, MixerLimits, NO_LIMITS,
                           PositionSetpoint, Reference, SensorSample, VehicleState)

LOG_FIELDS = ("t", "n", "e", "d", "vn", "ve", "vd", "roll", "pitch", "yaw", "p", "q", "r",
              "w1", "w2", "w3", "w4", "U1", "tx", "ty", "tz",
              "alt_ref", "roll_ref", "pitch_ref", "yaw_ref",
              "eps1", "eps2", "rho", "eta", "mu", "sat")


@dataclass(frozen=True)
class SimConfig:
    """What to simulate. rate_hz is the controller rate; plant_substeps RK4 steps per tick."""

    plant_model: str = "rigid_body"
    rate_hz: float = 500.0
    plant_substeps: int = 1
    ideal_actuator: bool = False
    full_terms: bool = False
    airframe: Airframe = THESIS_AIRFRAME
    controller_model: Airframe | None = None  # what the FC believes; None = the plant's
    geometry: FrameGeometry = PLUS
    uncertainty: Uncertainty = field(default_factory=Uncertainty)
    noise: SensorNoise = field(default_factory=SensorNoise)
    seed: int = 0


@dataclass
class SimLog:
    """Column arrays named by LOG_FIELDS (angles rad, SI units)."""

    columns: dict[str, np.ndarray]

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    @property
    def alt_m(self) -> np.ndarray:
        return -self.columns["d"]


TickFn = Callable[[SensorSample, MixerLimits], tuple[ControlOutput, AttitudeAltitudeTarget, AdaptiveEstimates | None]]


def simulate(cfg: SimConfig, tick: TickFn, duration_s: float,
             initial: VehicleState | None = None) -> SimLog:
    """Run ``tick`` (one controller tick) against the plant for duration_s of simulated time."""
    dt = 1.0 / cfg.rate_hz
    plant = Plant(cfg.plant_model, cfg.airframe, cfg.geometry, cfg.uncertainty, cfg.full_terms,
                  cfg.ideal_actuator, cfg.plant_substeps, initial)
    mixer = Mixer.from_airframe(cfg.airframe, cfg.geometry, ideal=cfg.ideal_actuator)
    rng = random.Random(cfg.seed)
    limits = NO_LIMITS
    rows: list[tuple] = []
    n_ticks = int(round(duration_s * cfg.rate_hz))
    for _ in range(n_ticks):
        state = plant.state
        sample = sense(state, cfg.airframe, cfg.noise, rng, plant.accel_ned_m_s2)
        u, target, est = tick(sample, limits)
        cmd = mixer.mix(u)
        limits = cmd.limits
        e = est or AdaptiveEstimates()
        rows.append((state.time_s, *state.pos_ned_m, *state.vel_ned_m_s, *state.euler_rad,
                     *state.rates_b_rad_s, *state.rotor_omega_rad_s, u.thrust_n, *u.torque_b_nm,
                     target.alt.value, target.roll.value, target.pitch.value, target.yaw.value,
                     e.eps1, e.eps2, e.rho, e.eta, e.mu, float(limits.any)))
        plant.step(cmd.omega_rad_s, dt)
    arr = np.array(rows, dtype=float).reshape(-1, len(LOG_FIELDS))
    return SimLog({name: arr[:, i] for i, name in enumerate(LOG_FIELDS)})


def attitude_tick(cfg: SimConfig, raw_target: Callable[[float], tuple], law_gains,
                  controller: str = "backstepping",
                  shaping: ControllerGains | None = None) -> TickFn:
    """A tick that flies raw (alt_m, roll, pitch, yaw) references through one of CONTROLLERS.

    law_gains: the gains the law takes (ControllerGains for "backstepping", PidGains
    for "pid"). shaping=None hands the raw step to the law (ż_r = z̈_r = 0, as the
    thesis does); otherwise the references pass through the command filters with
    the frequencies in ``shaping``.
    """
    law, memory_factory = CONTROLLERS[controller]
    model = cfg.controller_model or cfg.airframe
    dt = 1.0 / cfg.rate_hz
    box: dict = {"mem": memory_factory(), "filters": None}

    def tick(sample: SensorSample, limits: MixerLimits):
        alt, roll, pitch, yaw = raw_target(sample.time_s)
        if shaping is not None:
            if box["filters"] is None:
                box["filters"] = filters_at(sample)
            target, box["filters"] = shape_references(alt, roll, pitch, yaw, box["filters"],
                                                      shaping, dt)
        else:
            target = AttitudeAltitudeTarget(Reference(alt), Reference(roll), Reference(pitch),
                                            Reference(yaw))
        u, box["mem"] = law(sample, target, box["mem"], law_gains, model, limits, dt)
        est = box["mem"] if isinstance(box["mem"], AdaptiveEstimates) else None
        return u, target, est
    return tick


def position_tick(cfg: SimConfig, gains: ControllerGains,
                  setpoint: Callable[[float], PositionSetpoint]) -> TickFn:
    """A tick that flies a time-varying PositionSetpoint through the full position loop."""
    model = cfg.controller_model or cfg.airframe
    dt = 1.0 / cfg.rate_hz
    box: dict[str, FlightMemory | None] = {"mem": None}

    def tick(sample: SensorSample, limits: MixerLimits):
        if box["mem"] is None:
            box["mem"] = initial_memory(sample)
        u, box["mem"], target = position_control_step(sample, setpoint(sample.time_s), box["mem"],
                                                      gains, model, limits, dt)
        return u, target, box["mem"].estimates
    return tick
