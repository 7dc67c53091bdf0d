"""In-process closed loop: plant, sensors, controller and mixer in one plain loop.

No sockets and no wall clock: simulation time advances one controller tick at a
time. Every tick:

    sample = sense(plant.state)                       (sitl.sensors)
    u      = controller(sample, ...)                  (fc)
    cmd    = mixer.mix(u)                             (mixer)
    plant.step(cmd.omega_rad_s, dt)                   (sitl, RK4 sub-stepped)

and the limits the mixer hit are fed back to the next controller tick.

Two things the loop can add between the plant and the laws (``SimConfig``): errors on the
feedback (``feedback_errors``: a bias and white noise per channel of the sample,
``sitl.feedback_errors``) and a control-loop latency (``latency_ticks``: the plant turns
its rotors to the command of that many ticks ago; until then to the speeds it started
with). The laws' mixer limits are their own command's, without the delay.

Backends: ``SimConfig.fc_backend`` selects how the laws of ``position_tick`` run
(``fc.laws.tick.fly_position``, laws and mixer in one call: "python" calls it as it
is, "numba" compiled, the same source; "auto": numba if importable) and
``SimConfig.plant_backend`` the plant's integrator (``sitl.Plant(backend=...)``).
With both numba, no sensor noise and a saturating actuator, the whole loop runs
compiled (``fcsim.fused_loop``); the log is the same bit for bit.
"""
from __future__ import annotations

import math
import random
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from fc.backend import resolve_backend
from fc.laws import tick as laws
from fc.laws.layout import S_EPS1, S_TGT
from fc.laws.controller import CONTROLLERS, filters_at, shape_references
from fc.laws.estimates import AdaptiveEstimates
from fc.params import ControllerGains
from mixer import Mixer
from mixer.mix import limits_code
from sitl import Plant, SensorNoise, Uncertainty, sense
from sitl.feedback_errors import N_ERRORS, noise_state, perturb
from sitl.latency import delayed
from vehicle.airframe import THESIS_AIRFRAME, Airframe
from vehicle.geometry import PLUS, FrameGeometry
from vehicle.types import (AttitudeAltitudeTarget, ControlOutput, MixerLimits, NO_LIMITS,
                           MotorCommand, PositionSetpoint, Reference, SensorSample,
                           VehicleState)

LOG_FIELDS = ("t", "n", "e", "d", "vn", "ve", "vd", "roll", "pitch", "yaw", "p", "q", "r",
              "w1", "w2", "w3", "w4", "U1", "tx", "ty", "tz",
              "alt_ref", "roll_ref", "pitch_ref", "yaw_ref",
              "eps1", "eps2", "rho", "eta", "mu", "sat")


@dataclass(frozen=True)
class SimConfig:
    """What to simulate. rate_hz is the controller rate; plant_substeps RK4 steps per tick.

    fc_backend: control laws of ``position_tick`` ("python", "numba", "auto");
    plant_backend: the plant's integrator (``sitl.Plant``'s backend). Both bit-identical.
    """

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
    seed: int = 0            # the sensor noise's generator and the plant's world (turbulence)
    fc_backend: str = "python"
    plant_backend: str = "python"
    world: tuple[float, ...] | None = None   # SIM_* (vehicle.world order); None: calm air
    # errors on the laws' feedback (sitl.feedback_errors: 12 biases, 12 deviations) and
    # the seed of their noise; None: the sample as it is
    feedback_errors: tuple[float, ...] | None = None
    feedback_seed: int = 0
    latency_ticks: int = 0                   # the command reaches the rotors this late

    def __post_init__(self) -> None:
        if isinstance(self.latency_ticks, bool) or not isinstance(self.latency_ticks, int) \
                or not 0 <= self.latency_ticks <= 100:
            raise ValueError(f"latency_ticks must be an integer in [0, 100], got "
                             f"{self.latency_ticks!r}")
        e = self.feedback_errors
        if e is not None and (len(e) != N_ERRORS or not all(map(math.isfinite, e))
                              or min(e[N_ERRORS // 2:]) < 0.0):
            raise ValueError(f"feedback_errors must be {N_ERRORS} finite numbers (12 biases, "
                             "12 standard deviations >= 0)")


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
    plant = _plant(cfg, initial)
    rng = random.Random(cfg.seed)
    n_ticks = int(round(duration_s * cfg.rate_hz))
    if isinstance(tick, PositionTick):
        from fcsim import fused_loop as fused
        if fused.fused_possible(cfg, tick, plant):   # the whole loop compiled
            log = fused.run(cfg, tick, plant, n_ticks, dt)
            if log is not None:
                return SimLog(log_columns(log))
            # a tick needs the Python side: fly it again in Python (same ticks, same end)
            plant = _plant(cfg, initial)
        rows = _run_position(cfg, tick, plant, rng, n_ticks, dt)
    else:
        if isinstance(tick, AttitudeTick):
            from fcsim import fused_attitude
            if fused_attitude.fused_attitude_possible(cfg, plant, tick.controller):
                log = fused_attitude.run(cfg, tick, plant, n_ticks, dt)
                if log is not None:
                    return SimLog(log_columns(log))
                plant = _plant(cfg, initial)
        rows = _run(cfg, tick, plant, rng, n_ticks, dt)
    arr = np.array(rows, dtype=float).reshape(-1, len(LOG_FIELDS))
    return SimLog({name: arr[:, i] for i, name in enumerate(LOG_FIELDS)})


def log_columns(log: np.ndarray) -> dict[str, np.ndarray]:
    """The compiled loop's log array (a row per LOG_FIELDS name) as SimLog's columns."""
    return {name: log[i] for i, name in enumerate(LOG_FIELDS)}


def plant_of(cfg: SimConfig) -> Plant:
    """A fresh plant of ``cfg`` from its airframe's start on the ground (``simulate``'s)."""
    return _plant(cfg, None)


def _plant(cfg: SimConfig, initial: VehicleState | None) -> Plant:
    """The plant of a run: the laws fly on the ideal sample (no raw readings, no battery:
    nothing here reads either); the world's SIM_* parameters (wind, ...) if the
    configuration has them."""
    plant = Plant(cfg.plant_model, cfg.airframe, cfg.geometry, cfg.uncertainty, cfg.full_terms,
                  cfg.ideal_actuator, cfg.plant_substeps, initial, battery=None,
                  backend=cfg.plant_backend, seed=cfg.seed, sensors=False)
    if cfg.world is not None:
        plant.set_world(cfg.world)
    return plant


class _Between:
    """What the Python loop puts between the plant and the laws (SimConfig's
    feedback_errors and latency_ticks), as ``fcsim.fused_loop`` does compiled."""

    def __init__(self, cfg: SimConfig, plant: Plant) -> None:
        self.errors = None if cfg.feedback_errors is None else list(cfg.feedback_errors)
        self.w = noise_state(cfg.feedback_seed)
        self.latency = cfg.latency_ticks
        self.queue = np.empty((self.latency, 4), dtype=np.float64)
        self.queue[:] = plant.state.rotor_omega_rad_s
        self.k = 0

    def sample(self, s: SensorSample) -> SensorSample:
        if self.errors is None:
            return s
        x = [*s.pos_ned_m, *s.vel_ned_m_s, *s.euler_rad, *s.gyro_b_rad_s]
        perturb(x, self.errors, self.w)
        return SensorSample(s.time_s, tuple(x[0:3]), tuple(x[3:6]), tuple(x[6:9]),
                            tuple(x[9:12]), s.accel_b_m_s2, s.rotor_omega_rad_s, s.on_ground,
                            s.battery_v, s.battery_a, s.battery_used_mah, s.sensors)

    def command(self, omega):
        """The command the plant turns its rotors to this tick (sitl.latency, the same
        function the compiled loop calls)."""
        if self.latency == 0:
            return omega
        out = delayed(self.queue, self.k, *omega)
        self.k += 1
        return out


def _run(cfg: SimConfig, tick: TickFn, plant: Plant, rng, n_ticks: int, dt: float) -> list[tuple]:
    """The loop for any TickFn: laws, then the Python mixer (the controller's model, as in
    the FC: it cannot know the plant's Kp); one log row per tick."""
    mixer = Mixer.from_airframe(cfg.controller_model or cfg.airframe, cfg.geometry,
                                ideal=cfg.ideal_actuator)
    limits = NO_LIMITS
    rows: list[tuple] = []
    between = _Between(cfg, plant)
    for _ in range(n_ticks):
        state = plant.state
        sample = between.sample(sense(state, cfg.airframe, cfg.noise, rng, plant.accel_ned_m_s2))
        u, target, est = tick(sample, limits)
        cmd = mixer.mix(u)
        limits = cmd.limits
        e = est or AdaptiveEstimates()
        rows.append((state.time_s, *state.pos_ned_m, *state.vel_ned_m_s, *state.euler_rad,
                     *state.rates_b_rad_s, *state.rotor_omega_rad_s, u.thrust_n, *u.torque_b_nm,
                     target.alt.value, target.roll.value, target.pitch.value, target.yaw.value,
                     e.eps1, e.eps2, e.rho, e.eta, e.mu, float(limits.any)))
        plant.step(between.command(cmd.omega_rad_s), dt)
    return rows


def _run_position(cfg: SimConfig, tick: "PositionTick", plant: Plant, rng, n_ticks: int,
                  dt: float) -> list[tuple]:
    """The same loop for a position tick: laws and mixer in one call (``mix_step``),
    target and estimates read from its state array; the same log rows as ``_run``."""
    limits = NO_LIMITS
    rows: list[tuple] = []
    airframe, noise = cfg.airframe, cfg.noise
    mix_step, state = tick.mix_step, tick.state
    t0, e0 = S_TGT, S_EPS1
    i_alt, i_roll, i_pitch, i_yaw = t0, t0 + 3, t0 + 6, t0 + 9
    between = _Between(cfg, plant)
    for _ in range(n_ticks):
        st = plant.state
        sample = between.sample(sense(st, airframe, noise, rng, plant.accel_ned_m_s2))
        cmd, thrust, tx, ty, tz = mix_step(sample, limits)
        limits = cmd.limits
        s = list(state)
        rows.append((st.time_s, *st.pos_ned_m, *st.vel_ned_m_s, *st.euler_rad,
                     *st.rates_b_rad_s, *st.rotor_omega_rad_s, thrust, tx, ty, tz,
                     s[i_alt], s[i_roll], s[i_pitch], s[i_yaw], *s[e0:e0 + 5],
                     float(limits.any)))
        plant.step(between.command(cmd.omega_rad_s), dt)
    return rows


class AttitudeTick:
    """``attitude_tick``: a TickFn flying raw (alt_m, roll, pitch, yaw) references through
    one of CONTROLLERS; ``simulate`` flies the backstepping laws on the numba backend as one
    compiled loop (``fcsim.fused_attitude``), the same bits."""

    def __init__(self, cfg: SimConfig, raw_target: Callable[[float], tuple], law_gains,
                 controller: str, shaping: ControllerGains | None) -> None:
        self.raw_target, self.law_gains = raw_target, law_gains
        self.controller, self.shaping = controller, shaping
        self._law, memory_factory = CONTROLLERS[controller]
        self._model = cfg.controller_model or cfg.airframe
        self._dt = 1.0 / cfg.rate_hz
        self._mem, self._filters = memory_factory(), None

    def __call__(self, sample: SensorSample, limits: MixerLimits):
        alt, roll, pitch, yaw = self.raw_target(sample.time_s)
        if self.shaping is not None:
            if self._filters is None:
                self._filters = filters_at(sample)
            target, self._filters = shape_references(alt, roll, pitch, yaw, self._filters,
                                                     self.shaping, self._dt)
        else:
            target = AttitudeAltitudeTarget(Reference(alt), Reference(roll), Reference(pitch),
                                            Reference(yaw))
        u, self._mem = self._law(sample, target, self._mem, self.law_gains, self._model,
                                 limits, self._dt)
        est = self._mem if isinstance(self._mem, AdaptiveEstimates) else None
        return u, target, est


def attitude_tick(cfg: SimConfig, raw_target: Callable[[float], tuple], law_gains,
                  controller: str = "backstepping",
                  shaping: ControllerGains | None = None) -> TickFn:
    """A tick that flies raw (alt_m, roll, pitch, yaw) references through one of CONTROLLERS.

    law_gains: the gains the law takes (ControllerGains for "backstepping", PidGains
    for "pid"). shaping=None hands the raw step to the law (ż_r = z̈_r = 0, as the
    thesis does); otherwise the references pass through the command filters with
    the frequencies in ``shaping``. The laws run as ``cfg.fc_backend`` says (the
    backstepping laws compiled with the plant as one loop on "numba"; the PID in Python).
    """
    if controller not in CONTROLLERS:
        raise ValueError(f"unknown controller {controller!r}; known: {sorted(CONTROLLERS)}")
    return AttitudeTick(cfg, raw_target, law_gains, controller, shaping)


class PositionTick:
    """``position_tick``: a TickFn (``tick(sample, limits) -> (u, target, estimates)``) on
    ``fc.laws.tick.fly_position``, called as it is ("python", on lists of floats) or
    compiled ("numba"). ``simulate`` calls ``mix_step`` instead, which also mixes (the
    kernel's mixer; the Python ``Mixer.mix`` for an ideal actuator). The memory of the
    laws is the array ``state`` (fc/laws/layout.py).
    """

    def __init__(self, cfg: SimConfig, gains: ControllerGains,
                 setpoint: Callable[[float], PositionSetpoint], backend: str) -> None:
        model = cfg.controller_model or cfg.airframe
        self.mixer = Mixer.from_airframe(model, cfg.geometry, ideal=cfg.ideal_actuator)
        self.params = laws.pack_params(gains, model, self.mixer.max_thrust_n, 1.0 / cfg.rate_hz,
                                       cfg.geometry)
        self.mixer_params = np.array(self.mixer._m)
        self.state = laws.new_state()
        self.backend = backend
        if backend == "numba":
            from vehicle.jit import compiled
            self.fly_position = compiled(laws.fly_position)
        else:
            self.fly_position = laws.fly_position
            self.params, self.state = self.params.tolist(), self.state.tolist()
            self.mixer_params = self.mixer._m
        self.setpoint = setpoint
        self.speed_m_s = gains.position.max_speed_xy_m_s
        self.descent_m_s = gains.position.descent_max_m_s
        self._started = False

    def _laws(self, sample: SensorSample, limits: MixerLimits) -> tuple:
        state = self.state
        pn, pe, pd = sample.pos_ned_m
        vn, ve, vd = sample.vel_ned_m_s
        roll, pitch, yaw = sample.euler_rad
        gp, gq, gr = sample.gyro_b_rad_s
        if not self._started:            # initial_memory(sample)
            laws.init_state(state, pd, roll, pitch, yaw)
            self._started = True
        lim = 0 if limits is NO_LIMITS else limits_code(limits)
        return self.fly_position(state, self.params, self.mixer_params, pn, pe, pd, vn, ve, vd,
                                 roll, pitch, yaw, gp, gq, gr,
                                 *laws.setpoint_args(self.setpoint(sample.time_s)),
                                 self.speed_m_s, self.descent_m_s, lim)

    def mix_step(self, sample: SensorSample, limits: MixerLimits
                 ) -> tuple[MotorCommand, float, float, float, float]:
        """Laws and mixer: (MotorCommand, U1, τx, τy, τz) of the laws' output."""
        r = self._laws(sample, limits)
        t = sample.time_s
        if r[0]:   # ideal actuator: the Python mixer
            cmd = self.mixer.mix(ControlOutput(t, r[9], (r[10], r[11], r[12])))
        else:
            cmd = laws.motor_command(r, t)
        return cmd, r[9], r[10], r[11], r[12]

    def __call__(self, sample: SensorSample, limits: MixerLimits):
        r = self._laws(sample, limits)
        s = [float(x) for x in self.state]
        t0, e0 = S_TGT, S_EPS1
        target = AttitudeAltitudeTarget(Reference(*s[t0:t0 + 3]), Reference(*s[t0 + 3:t0 + 6]),
                                        Reference(*s[t0 + 6:t0 + 9]),
                                        Reference(*s[t0 + 9:t0 + 12]))
        return (ControlOutput(sample.time_s, r[9], (r[10], r[11], r[12])), target,
                AdaptiveEstimates(*s[e0:e0 + 5]))


def position_tick(cfg: SimConfig, gains: ControllerGains,
                  setpoint: Callable[[float], PositionSetpoint],
                  backend: str | None = None) -> TickFn:
    """A tick that flies a time-varying PositionSetpoint through the full position loop.

    backend: "python", "numba" or "auto"; None: ``cfg.fc_backend``.
    """
    return PositionTick(cfg, gains, setpoint,
                        resolve_backend(cfg.fc_backend if backend is None else backend))
