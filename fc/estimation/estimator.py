"""The flight controller's estimator at the edge of its kernel (``fc.estimation.ekf``):
parameters in, a SensorSample of the estimate out, the filter's status for telemetry,
pre-arm and the EKF failsafe.

``Estimator.update(sample)`` runs one tick of the filter on ``sample.sensors`` (the raw
readings) and returns the estimate as a SensorSample (position, velocity, attitude,
bias-corrected gyro and accelerometer; the rest of the sample as it came, the raw
readings included, so telemetry shows the sensors). The laws, the position loop, the land
detector and the failsafes see only that sample when AHRS_EKF_TYPE is 3 (the default);
with 10 they see the simulator's truth as ArduPilot's SITL AHRS does.
"""
from __future__ import annotations

# numba: ahead-of-time signatures (vehicle.aot: an edit of this file builds them afresh)

import math
from dataclasses import dataclass

import numpy as np

from fc.estimation import ekf
from fc.estimation.layout import (E_ALIGN_T, E_ALIGNED, E_BA, E_BARO_T, E_BG, E_COV, E_GPS_N,
                                  E_GPS_T, E_HAVE_POS, E_HGT_OK_T, E_MAG_OK_T,
                                  E_POS_OK_T, E_POS_REJ_T, E_R_HGT, E_R_MAG, E_R_POS, E_R_VEL,
                                  E_RESETS, E_T, E_VEL_OK_T, N_OUT, NX, X_ATT, X_POS, X_VEL)
from fc.estimation.params import AHRS_EKF3, GPS_RETRY_S, pack
from vehicle.slot_new import new_sensor_sample
from vehicle.sensor_layout import N_SENSORS, S_GPS_FIX, S_GPS_SATS
from vehicle.types import SensorSample

# EKF_STATUS_REPORT.flags (MAVLink ESTIMATOR_STATUS_FLAGS)
ATTITUDE, VELOCITY_HORIZ, VELOCITY_VERT = 1, 2, 4
POS_HORIZ_REL, POS_HORIZ_ABS, POS_VERT_ABS = 8, 16, 32
CONST_POS_MODE, PRED_POS_HORIZ_REL, PRED_POS_HORIZ_ABS = 128, 256, 512
UNINITIALIZED, GPS_GLITCH = 1024, 32768

AID_TIMEOUT_S = 5.0       # a measurement older than this no longer counts as aiding
SETTLE_S = 1.0            # after alignment, before the filter calls itself healthy
MIN_GPS_FUSIONS = 5       # GPS readings fused before the position counts
MIN_SATS = 6              # AP_GPS: fewer than this is no 3D fix worth arming on
_isfinite = math.isfinite
WIND_DT_S, WIND_TAU_S = 0.1, 3.0   # the wind estimate's rate and time constant
BARO_STALE_S = 0.5        # AP_Baro: no new reading this long is unhealthy


@dataclass(frozen=True, slots=True)
class EstimatorStatus:
    """What the filter says of itself (EKF_STATUS_REPORT; AP_AHRS's variances).

    flags: ESTIMATOR_STATUS_FLAGS bits. *_ratio: the innovation test ratios' square roots
    as ArduPilot reports them (1.0: at the gate). pos_horiz_sd_m: the horizontal position's
    standard deviation from P. ready: attitude, velocity, horizontal and vertical position
    all good. gps_glitching: the GPS position is being rejected.
    """

    flags: int = UNINITIALIZED
    velocity_ratio: float = 0.0
    pos_horiz_ratio: float = 0.0
    pos_vert_ratio: float = 0.0
    compass_ratio: float = 0.0
    pos_horiz_sd_m: float = math.inf
    ready: bool = False
    gps_glitching: bool = False
    resets: int = 0
    baro_healthy: bool = True

    @property
    def has_position(self) -> bool:
        return bool(self.flags & (POS_HORIZ_ABS | POS_HORIZ_REL))


NOT_RUNNING = EstimatorStatus()


class Estimator:
    """One filter. ``active``: the laws fly on it (AHRS_EKF_TYPE 3 and the plant has
    sensors). The python path runs the kernel on lists; ``load_compiled`` (from the flight
    controller's loading thread) and ``use_compiled`` (between ticks) switch it to the
    compiled kernel on the same values, as the laws switch."""

    def __init__(self, params, gravity_m_s2: float) -> None:
        self.params = params
        self._g = gravity_m_s2
        self._q = pack(params.get, gravity_m_s2)
        self._q_version = params.version
        self._e = ekf.new_work()
        self._tick = ekf.ekf_tick
        self._out = (0.0,) * N_OUT     # the kernel's last outputs (held over a bad reading)
        self._compiled = None
        self.ran = False
        self._wanted = self._wants()
        self._mcoef = params.get("EK3_DRAG_MCOEF")
        self.wind_ned_m_s = (0.0, 0.0, 0.0)
        self._wind_t = -1.0

    # ------------------------------------------------------------------ backends
    def example_call(self) -> tuple:
        """Arguments of a tick on a fresh work array, of the types a flying tick passes
        (what the JIT path is warmed with, the ahead-of-time signature)."""
        return (np.array(ekf.new_work()), np.array(self._q), (0.0,) * N_SENSORS, 0.0)

    def load_compiled(self, tick=None) -> None:
        """Compile (or load) the tick for a tuple of readings and take its entry point
        (no per-call dispatch: ``vehicle.jit.entry_point``); ``tick``: the tick built ahead
        of time (``vehicle.aot``), taken as it is."""
        if tick is not None:
            self._compiled = tick
            return
        from vehicle.jit import compiled, entry_point
        tick = compiled(ekf.ekf_tick)
        args = self.example_call()
        tick(*args)
        self._compiled = entry_point(tick, args)

    def use_compiled(self) -> None:
        if self._compiled is None:
            return
        self._tick, self._compiled = self._compiled, None
        self._e = np.array(self._e, dtype=np.float64)
        self._q = np.array(self._q, dtype=np.float64)

    # ------------------------------------------------------------------ filter
    def _wants(self) -> bool:
        return int(self.params.get("AHRS_EKF_TYPE")) == AHRS_EKF3

    def wanted(self) -> bool:
        """AHRS_EKF_TYPE asked for this filter when it was made (a change needs a restart,
        as ArduPilot's needs a reboot)."""
        return self._wanted

    def update(self, sample: SensorSample) -> SensorSample:
        """One filter tick on ``sample.sensors``; the estimate as a SensorSample. A reading
        that is not finite is not used (the tick is skipped: the estimate holds)."""
        if self.params.version != self._q_version:
            self._q_version = self.params.version
            q = pack(self.params.get, self._g)
            self._q[:] = q
            self._mcoef = self.params.get("EK3_DRAG_MCOEF")
        raw = sample.sensors
        e = self._e
        t = sample.time_s
        # finite: one sum on the common path, exact when it overflows
        if _isfinite(sum(raw)) or all(map(_isfinite, raw)):
            # the compiled entries want a tuple of N_SENSORS floats: numba's JIT raises
            # TypeError for anything else, the module built ahead of time does not check
            # (vehicle.aot), so any other sequence is made one here, for both
            if type(raw) is not tuple or len(raw) != N_SENSORS:
                raw = tuple(map(float, raw))
                if len(raw) != N_SENSORS:
                    raise TypeError(f"{len(raw)} sensor readings, not {N_SENSORS}")
            try:
                o = self._tick(e, self._q, raw, t)
            except TypeError:        # ints among the readings, for the JIT's entry
                o = self._tick(e, self._q, tuple(map(float, raw)), float(t))
            self._out = o
            self.ran = True
        else:
            o = self._out
        if t - self._wind_t >= WIND_DT_S or t < self._wind_t:
            self._update_wind(t, o[12:15], o)
        return new_sensor_sample(t, o[9:12], o[12:15], o[0:3], o[3:6], o[6:9],
                                 sample.rotor_omega_rad_s, sample.on_ground, sample.battery_v,
                                 sample.battery_a, sample.battery_used_mah, raw)

    def _update_wind(self, t: float, v, o) -> None:
        """The wind from the accelerometer's drag (EKF3's drag fusion idea, as a filter of its
        own): the body's horizontal specific force is -EK3_DRAG_MCOEF x the air-relative
        velocity, so wind = ground velocity - R_yaw x air velocity, low-passed over
        WIND_TAU_S. EK3_DRAG_MCOEF 0: no estimate (zero, as ArduCopter without drag)."""
        dt = t - self._wind_t if self._wind_t >= 0.0 else 0.0
        self._wind_t = t
        if self._mcoef <= 0.0 or not self.ran:
            self.wind_ned_m_s = (0.0, 0.0, 0.0)
            return
        yaw = o[2]
        ax, ay = -o[6] / self._mcoef, -o[7] / self._mcoef    # air velocity, body x/y
        c, s = math.cos(yaw), math.sin(yaw)
        wn = v[0] - (c * ax - s * ay)
        we = v[1] - (s * ax + c * ay)
        k = min(dt / WIND_TAU_S, 1.0)
        n0, e0, _ = self.wind_ned_m_s
        self.wind_ned_m_s = (n0 + k * (wn - n0), e0 + k * (we - e0), 0.0)

    # ------------------------------------------------------------------ status
    def _var(self, i: int) -> float:
        return float(self._e[E_COV + i * NX + i])

    def status(self) -> EstimatorStatus:
        """The filter's flags and ratios now (NOT_RUNNING before its first reading)."""
        e = self._e
        if not self.ran or e[E_ALIGNED] == 0.0:
            return NOT_RUNNING
        t = float(e[E_T])
        fresh = lambda k: e[k] >= 0.0 and t - e[k] <= AID_TIMEOUT_S   # noqa: E731
        settled = t - e[E_ALIGN_T] >= SETTLE_S
        att_ok = settled and max(self._var(X_ATT), self._var(X_ATT + 1)) < 0.05 ** 2
        flags = ATTITUDE if att_ok else 0
        have_pos = e[E_HAVE_POS] != 0.0 and e[E_GPS_N] >= MIN_GPS_FUSIONS
        if have_pos and fresh(E_VEL_OK_T):
            flags |= VELOCITY_HORIZ | VELOCITY_VERT
        if fresh(E_HGT_OK_T):
            flags |= POS_VERT_ABS
        sd = math.sqrt(max(self._var(X_POS), self._var(X_POS + 1)))
        # the position counts while GPS readings arrive (AID_TIMEOUT_S) and one was accepted
        # within EKF3's retry time (a glitch rejected for longer resets to the GPS)
        if have_pos and fresh(E_GPS_T) and t - e[E_POS_OK_T] <= GPS_RETRY_S:
            flags |= POS_HORIZ_ABS | POS_HORIZ_REL
        elif not have_pos:
            flags |= CONST_POS_MODE
        if have_pos:
            flags |= PRED_POS_HORIZ_ABS | PRED_POS_HORIZ_REL
        glitching = bool(e[E_POS_REJ_T] >= 0.0 and have_pos)
        if glitching:
            flags |= GPS_GLITCH
        ready = (att_ok and bool(flags & POS_HORIZ_ABS) and bool(flags & POS_VERT_ABS)
                 and bool(flags & VELOCITY_HORIZ) and fresh(E_MAG_OK_T))
        return EstimatorStatus(
            flags=flags, velocity_ratio=math.sqrt(float(e[E_R_VEL])),
            pos_horiz_ratio=math.sqrt(float(e[E_R_POS])),
            pos_vert_ratio=math.sqrt(float(e[E_R_HGT])),
            compass_ratio=math.sqrt(float(e[E_R_MAG])), pos_horiz_sd_m=sd, ready=bool(ready),
            gps_glitching=glitching, resets=int(e[E_RESETS]),
            baro_healthy=bool(e[E_BARO_T] >= 0.0 and t - e[E_BARO_T] <= BARO_STALE_S))

    def biases(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """(gyro bias rad/s, accelerometer bias m/s²) as estimated."""
        e = self._e
        return (tuple(float(x) for x in e[E_BG:E_BG + 3]),
                tuple(float(x) for x in e[E_BA:E_BA + 3]))

    @property
    def velocity_sd_m_s(self) -> float:
        return math.sqrt(max(self._var(X_VEL), self._var(X_VEL + 1), self._var(X_VEL + 2)))


def gps_fix(sample: SensorSample | None) -> tuple[int, int]:
    """(fix type, satellites) of the sample's raw GPS reading; (0, 0) without sensors."""
    if sample is None or not sample.sensors:
        return 0, 0
    return int(sample.sensors[S_GPS_FIX]), int(sample.sensors[S_GPS_SATS])
