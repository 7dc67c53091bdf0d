"""The in-process closed loop of ``fcsim.closed_loop.simulate`` as one compiled loop.

Used by ``simulate`` when both sides run compiled: a numba position tick
(``SimConfig.fc_backend="numba"``) and the numba rigid-body plant
(``SimConfig.plant_backend="numba"``, whose ``plant_tick`` also writes the noise-free
sensor sample into its observation array), with no sensor noise and a saturating
actuator. Per tick, in the same order as the Python loop:

    log the true state (observation[0:17])
    the feedback errors on the noise-free sample (observation[17:29], sitl.feedback_errors)
    laws + mixer on that sample                                   fc.laws.tick.fly_position
    log U1..U4, the shaped target, the estimates, the saturation flag
    plant step under the command of latency_ticks ago             the plant's plant_step
    the observation the next tick reads                           observe_state

The loop is wiring, not a model: it calls the one source of the laws and of the plant
(vehicle/jit.py), compiled with them into one call. The setpoints are evaluated before
the loop (``setpoint(t)`` at each tick's time, which the plant clock reproduces exactly:
t_{k+1} = t_k + dt), deduplicated by identity into a small table. The result is the
Python loop's log bit for bit. If a tick needs the Python side (the ideal actuator's
mixer, or a battery error the Python plant raises), the loop stops and returns the
tick index; ``simulate`` then reruns the flight with the Python loop, which reproduces
the same ticks and the exception.
"""
from __future__ import annotations

import numpy as np

from fc.laws import tick as L
from fc.laws.layout import S_EPS1, S_TGT
from sitl.feedback_errors import N_CHANNELS, noise_state, perturb
from sitl.latency import delayed
from sitl.plant_kernel import observe, observe_state, plant_step
from vehicle.jit import compiled, jitable

# setpoint table row: has_pos, pos (3), vel (3), acc (3), has_yaw, yaw
SP_SIZE = 12
N_LOG = 31                    # fcsim.closed_loop.LOG_FIELDS


def setpoint_row(sp) -> tuple:
    """A PositionSetpoint as one row of the setpoint table (None fields: flag 0)."""
    pos = sp.pos_ned_m
    y = sp.yaw_rad
    return ((0.0, 0.0, 0.0, 0.0) if pos is None else (1.0, *pos)) + tuple(sp.vel_ned_m_s) \
        + tuple(sp.acc_ned_m_s2) + ((0.0, 0.0) if y is None else (1.0, y))


@jitable(inline=True)
def feedback(obs, errors, fb_e, fb_w, fb_x):
    """The sample the laws fly on: the observation's noise-free sample (obs[17:29]), with
    the feedback errors when ``errors`` (sitl.feedback_errors; noise state fb_w, scratch
    fb_x). Returns (pn, pe, pd, vn, ve, vd, roll, pitch, yaw, p, q, r)."""
    if errors:
        for j in range(N_CHANNELS):
            fb_x[j] = obs[17 + j]
        perturb(fb_x, fb_e, fb_w)
        return (fb_x[0], fb_x[1], fb_x[2], fb_x[3], fb_x[4], fb_x[5], fb_x[6], fb_x[7],
                fb_x[8], fb_x[9], fb_x[10], fb_x[11])
    return (obs[17], obs[18], obs[19], obs[20], obs[21], obs[22], obs[23], obs[24], obs[25],
            obs[26], obs[27], obs[28])


@jitable(inline=True)
def log_tick(log, k, obs, S, thrust, tx, ty, tz, lim):
    """Tick k's log column: the true state (obs[0:17]), the laws' output, the shaped target
    and the estimates (S), the saturation flag (LOG_FIELDS)."""
    for j in range(17):
        log[j, k] = obs[j]
    log[17, k] = thrust
    log[18, k] = tx
    log[19, k] = ty
    log[20, k] = tz
    log[21, k] = S[S_TGT]
    log[22, k] = S[S_TGT + 3]
    log[23, k] = S[S_TGT + 6]
    log[24, k] = S[S_TGT + 9]
    for j in range(5):
        log[25 + j, k] = S[S_EPS1 + j]
    log[30, k] = 1.0 if lim != 0 else 0.0


@jitable(inline=True)
def to_rotors(w, obs, plant_params, dt, queue, k, c1, c2, c3, c4):
    """The plant's step under the command of ``queue.shape[0]`` ticks ago (this tick's
    command queued in its place: sitl.latency), then the observation the next tick
    reads. Returns the plant step's status bits."""
    c1, c2, c3, c4 = delayed(queue, k, c1, c2, c3, c4)
    status = plant_step(w, plant_params, dt, c1, c2, c3, c4)
    if status <= 1:
        observe_state(w, obs, plant_params)
    return status


@jitable
def run_position_loop(w, obs, plant_params, dt, S, P, M, started, sp_table, sp_index,
                      max_speed, descent, log, errors, fb_e, fb_w, fb_x, queue):
    """Fly ``sp_index.size`` ticks; fill ``log`` (31 × ticks: a row per LOG_FIELDS name,
    so each column of the flight's log is contiguous for the metrics).

    w, obs, plant_params: the numba Plant's work array, observation and parameters;
    S, P, M: the laws' state and parameters, the mixer's (fc/laws/layout.py); started: S already holds
    memory (else initial_memory of the first sample). errors: perturb the sample with
    ``fb_e`` (sitl.feedback_errors; noise state fb_w, scratch fb_x); queue: the commands
    on their way to the rotors (latency × 4, oldest at tick k's slot k % latency; 0 rows: no
    latency). Returns the number of ticks flown; fewer (or negative) when a tick needs the
    Python side (module docstring).
    """
    lim = 0
    n = sp_index.size
    for k in range(n):
        pn, pe, pd, vn, ve, vd, roll, pitch, yaw, gp, gq, gr = feedback(obs, errors, fb_e,
                                                                        fb_w, fb_x)
        if k == 0 and not started:
            L.init_state(S, pd, roll, pitch, yaw)
        i = sp_index[k]
        r = L.fly_position(S, P, M, pn, pe, pd, vn, ve, vd, roll, pitch, yaw, gp, gq, gr,
                           sp_table[i, 0] != 0.0, sp_table[i, 1], sp_table[i, 2],
                           sp_table[i, 3], sp_table[i, 4], sp_table[i, 5], sp_table[i, 6],
                           sp_table[i, 7], sp_table[i, 8], sp_table[i, 9],
                           sp_table[i, 10] != 0.0, sp_table[i, 11], max_speed, descent, lim)
        if r[0] != 0.0:
            return k                 # the Python mixer is needed for this output (ideal)
        lim = r[13]
        log_tick(log, k, obs, S, r[9], r[10], r[11], r[12], lim)
        if to_rotors(w, obs, plant_params, dt, queue, k, r[1], r[2], r[3], r[4]) > 1:
            return -1 - k            # the Python plant raises in this step
    observe(w, obs, plant_params)             # the whole observation, as plant_tick leaves it
    return n


class Legs:
    """A piecewise-constant setpoint: ``legs`` ((start_s, PositionSetpoint), ...) in time
    order, the first from the start; called at t it gives the last leg started by then.
    ``setpoint_index`` finds the legs of every tick at once instead of calling it."""

    def __init__(self, legs) -> None:
        self.legs = tuple(legs)
        self._starts = [s for s, _ in self.legs]

    def __call__(self, t: float):
        current = self.legs[0][1]
        for start, sp in self.legs:
            if t >= start:
                current = sp
        return current


def setpoint_index(setpoint, t0: float, n_ticks: int, dt: float):
    """(index per tick, table rows): the setpoint at each tick's time (t_{k+1} = t_k + dt,
    as the plant's clock), deduplicated by identity into a small table."""
    table: list[tuple] = []
    index = np.empty(n_ticks, dtype=np.int64)
    if isinstance(setpoint, Legs) and n_ticks:
        # the same clock: a sequential sum (np.add.accumulate adds in order, as t + dt)
        t = np.add.accumulate(np.concatenate(([t0], np.full(n_ticks - 1, dt))))
        rows, seen = [], {}
        for _, sp in setpoint.legs:
            if id(sp) not in seen:
                seen[id(sp)] = len(rows)
                rows.append(setpoint_row(sp))
        leg = np.zeros(n_ticks, dtype=np.int64)
        for j, (start, _) in enumerate(setpoint.legs):
            leg[t >= start] = j                 # the last leg started by then
        index[:] = np.array([seen[id(sp)] for _, sp in setpoint.legs])[leg]
        return index, rows
    t = t0
    last, last_i = None, -1
    for k in range(n_ticks):
        sp = setpoint(t)
        if sp is not last:
            last, last_i = sp, len(table)
            table.append(setpoint_row(sp))
        index[k] = last_i
        t = t + dt
    return index, table


def plant_compiled_whole(cfg, plant) -> bool:
    """True if ``plant`` and ``cfg`` let a compiled loop fly it (both loops here and
    ``fcsim.fused_attitude``): the numba rigid body, saturating motors, no sensor noise."""
    noise = cfg.noise
    return (getattr(plant, "backend", None) == "numba" and plant.model == "rigid_body"
            and not cfg.ideal_actuator and hasattr(plant, "_w") and hasattr(plant, "_obs")
            and hasattr(plant, "_jit_params")
            and noise.pos_m == 0.0 and noise.vel_m_s == 0.0 and noise.attitude_rad == 0.0
            and noise.gyro_rad_s == 0.0 and noise.accel_m_s2 == 0.0)


def fused_possible(cfg, tick, plant) -> bool:
    """True if ``simulate`` can run this configuration as one compiled loop."""
    return tick.backend == "numba" and plant_compiled_whole(cfg, plant)


def loop_inputs(cfg, plant) -> tuple:
    """The compiled loops' (errors, fb_e, fb_w, fb_x, queue) arguments for ``cfg`` on a
    fresh ``plant``: the feedback errors on or off, their array (sitl.feedback_errors), the
    noise's state and scratch, and the commands on their way (latency × 4: the speeds the
    rotors start at, the observation's w1..w4, as the Python loop)."""
    errors = cfg.feedback_errors is not None
    fb_e = np.array(cfg.feedback_errors if errors else (0.0,) * (2 * N_CHANNELS))
    queue = np.empty((cfg.latency_ticks, 4), dtype=np.float64)
    queue[:] = plant._obs[13:17]
    return errors, fb_e, np.array(noise_state(cfg.feedback_seed)), np.zeros(N_CHANNELS), queue


def loop_args(cfg, tick, plant, n_ticks: int, dt: float, log=None) -> tuple:
    """``run_position_loop``'s arguments for flying ``tick`` on a fresh ``plant`` for
    n_ticks; log: the array to fill (31 × n_ticks; None: a new one, ``args[LOG_ARG]``).
    cfg: the SimConfig (its feedback errors and latency)."""
    index, table = setpoint_index(tick.setpoint, plant.time_s, n_ticks, dt)
    sp_table = np.array(table, dtype=np.float64).reshape(-1, SP_SIZE)
    if log is None:
        log = np.empty((N_LOG, n_ticks), dtype=np.float64)
    return (plant._w, plant._obs, plant._jit_params, float(dt), tick.state, tick.params,
            tick.mixer_params, tick._started, sp_table, index, tick.speed_m_s,
            tick.descent_m_s, log, *loop_inputs(cfg, plant))


LOG_ARG = 12


def run(cfg, tick, plant, n_ticks: int, dt: float):
    """The compiled loop on a fresh plant: the log array (31 × n_ticks), or None if a
    tick needs the Python side (the tick's memory is then restored, the plant is spent).
    cfg: the SimConfig (its feedback errors and latency)."""
    args = loop_args(cfg, tick, plant, n_ticks, dt)
    saved = tick.state.copy()
    done = compiled(run_position_loop)(*args)
    if done != n_ticks:
        tick.state[:] = saved
        return None
    tick._started = True
    return args[LOG_ARG]
