"""The flight log: a ground link of the loop (``fc.runtime.loop``) that writes ArduPilot
DataFlash logs (``dataflash.format``) into a log folder (``dataflash.store``).

As ArduCopter's AP_Logger:

* one log per arming (LOG_DISARMED 0, the default): a new numbered file when the vehicle
  arms, closed when it disarms; LOG_DISARMED 1: from boot, while disarmed too; LOG_BACKEND_TYPE
  0: no logs;
* LOG_BITMASK (ArduCopter's bits, default 176126) says what is written: ATTITUDE_MED (1)
  ATT, RATE and fc-sim's ABSE/ABSZ/ABSU at 10 Hz (ATTITUDE_FAST (0): at 50 Hz), GPS (2) on
  every new GPS reading, CTUN (4) at 10 Hz, NTUN (5) PSC, PSCN/E/D at 10 Hz, IMU (7) IMU
  and XKF1 at 25 Hz, XKF4 (the estimator's innovation test ratios) at 10 Hz, CMD (8) the mission when a log starts and after an upload, CURRENT
  (9) BAT at 10 Hz, RCOUT (10) RCOU at 10 Hz, COMPASS (13) MAG and BARO at 10 Hz; always
  PARM (every parameter at the start of a log, then each change), MODE, MSG (the status
  texts), EV (armed, disarmed, landed, took off), POWR and PM (the loop's timing) at 1 Hz; parameter changes are
  looked for once a second;
* times are the simulation's (TimeUS from boot).

The control loop's cost is building the messages at these rates from the snapshot the
loop already has and appending their bytes to a list; the file is written by
``LogFile``'s thread (docs/benchmarks.md shows the loop with and without the log).
"""
from __future__ import annotations

import logging
import math
import time
from pathlib import Path

from dataflash import format as F
from dataflash.store import LogFile
from fc.status import LandedState, StatusText
from mixer.mix import limits_code
from vehicle.frames import body_rates_to_euler_rates, wrap_pi
from vehicle.geodesy import ned_to_lla
from vehicle.sensor_layout import (S_ACC, S_BARO_ALT, S_BARO_T, S_GPS_FIX, S_GPS_POS,
                                   S_GPS_SATS, S_GPS_T, S_GPS_VEL, S_GYRO, S_MAG, S_MAG_T)
from vehicle.types import NO_LIMITS
from vehicle.units import omega_to_pwm

# ArduCopter's LOG_BITMASK bits (ArduCopter/defines.h)
ATTITUDE_FAST, ATTITUDE_MED, GPS_BIT, CTUN_BIT, NTUN_BIT = 1, 2, 4, 16, 32
IMU_BIT, CMD_BIT, CURRENT_BIT, RCOUT_BIT, COMPASS_BIT = 128, 256, 512, 1024, 8192
# AP_Logger's LogEvent ids
EV_ARMED, EV_DISARMED, EV_LAND_COMPLETE, EV_NOT_LANDED = 10, 11, 18, 28
GPS_EPOCH_UNIX_S = 315964800.0     # 1980-01-06, GPS time's start (leap seconds left out)
MED_DT, FAST_DT, IMU_DT, SLOW_DT = 0.1, 0.02, 0.04, 1.0
D = math.degrees
log = logging.getLogger(__name__)


class FlightLogger:
    """A GroundLink writing DataFlash logs; ``fc``: the FlightController (its parameters,
    commander, estimator and laws); ``home_lla``: the local origin (GPS positions)."""

    def __init__(self, fc, folder: str | Path, home_lla: tuple[float, float, float],
                 unix_at_zero_s: float | None = None) -> None:
        self.fc = fc
        self.folder = Path(folder)
        self.home_lla = home_lla
        self.unix_at_zero_s = time.time() if unix_at_zero_s is None else unix_at_zero_s
        self._status_fn = None
        self.file: LogFile | None = None
        self.files: list[Path] = []          # every log this run wrote
        self._next = {"med": 0.0, "fast": 0.0, "imu": 0.0, "slow": 0.0}
        self._armed = False
        self._mode = None
        self._landed = None
        self._param_version = -1
        self._param_values: dict[str, float] = {}
        self._mission_version = None
        self._gps_t = -1.0
        self.errors = 0                       # messages the log could not write
        self._due = 0.0                       # the next time something is due

    # ------------------------------------------------------------------ link protocol
    uses_status = True

    def set_status_source(self, fn) -> None:
        self._status_fn = fn

    def poll(self, now_s: float, status) -> int:
        return 0

    def send_statustext(self, st: StatusText) -> None:
        if self.file is not None:
            self.file.write(F.pack(F.MSG, self._us(self._last_t), st.text[:64]))

    _last_t = 0.0

    def _us(self, t: float) -> int:
        return int(round(t * 1e6))

    def _param(self, name: str) -> float:
        return self.fc.params.get(name)

    def send_telemetry(self, now_s: float, status) -> None:
        """Every tick: open or close the log on arming, then what is due (cheap when nothing
        is: a few comparisons)."""
        self._last_t = now_s
        armed = self.fc.commander.armed
        if armed != self._armed:
            self._armed = armed
            self._arming(now_s, armed)
        elif self.file is None and self._param("LOG_DISARMED") >= 0.5 \
                and self._param("LOG_BACKEND_TYPE") >= 0.5:
            self._open(now_s)
        f = self.file
        if f is None:
            return
        if now_s < self._due and not self._gps_new():
            return
        try:
            self._write_due(now_s, status, f)
        except Exception:            # the log never stops the flight
            self.errors += 1
            if self.errors == 1:
                log.exception("flight log: a message could not be written")

    # ------------------------------------------------------------------ log lifetime
    def _arming(self, t: float, armed: bool) -> None:
        if armed:
            if self.file is None and self._param("LOG_BACKEND_TYPE") >= 0.5:
                self._open(t)
            if self.file is not None:
                self.file.write(F.pack(F.EV, self._us(t), EV_ARMED))
        else:
            if self.file is not None:
                if self._landed is False and self.fc.commander.landed == LandedState.ON_GROUND:
                    self.file.write(F.pack(F.EV, self._us(t), EV_LAND_COMPLETE))  # the same tick
                    self._landed = True
                self.file.write(F.pack(F.EV, self._us(t), EV_DISARMED))
                if self._param("LOG_DISARMED") < 0.5:
                    self.close()

    def _open(self, t: float) -> None:
        self.file = LogFile(self.folder, int(self._param("LOG_MAX_FILES")), self._us(t))
        self.files.append(self.file.path)
        self.file.write(F.pack(F.MSG, self._us(t), "ArduCopter V4.7.0-dev (fc-sim)"))
        self.file.write(F.pack(F.MSG, self._us(t), "Frame: QUAD/PLUS"))
        self._param_version = -1
        self._param_values = {}
        self._mission_version = None
        self._mode = None
        self._landed = None
        for k in self._next:
            self._next[k] = t
        self._due = t

    def close(self) -> None:
        if self.file is not None:
            self.file.close()
            self.file = None

    def _gps_new(self) -> bool:
        s = self.fc.last_truth
        raw = s.sensors if s is not None else ()
        return bool(raw) and raw[S_GPS_T] != self._gps_t

    # ------------------------------------------------------------------ messages
    def _write_due(self, t: float, given, f: LogFile) -> None:
        """What is due at t; the snapshot (FlightStatus) is asked for only when a message
        needs it (10 Hz; the IMU, the estimate and the GPS come from the FC's sample)."""
        us = self._us(t)
        nxt = self._next
        mask = int(self._param("LOG_BITMASK"))
        fast = bool(mask & ATTITUDE_FAST)
        needs = t >= nxt["med"] or (fast and t >= nxt["fast"]) or self._param_version < 0
        s = None
        if needs:
            s = given if given is not None else (
                self._status_fn() if self._status_fn is not None else None)
            if s is None:
                return
        self._write(t, us, s, mask, fast, f)

    def _write(self, t: float, us: int, s, mask: int, fast: bool, f: LogFile) -> None:
        out: list[bytes] = []
        if self._param_version < 0 or t >= self._next["slow"]:
            # every parameter when a log starts, then the changes, looked for once a second
            # (a learnt one, MOT_THST_HOVER, changes every tick; its changes are logged so)
            if self.fc.params.version != self._param_version:
                self._params(us, out)
        mode = self.fc.commander.mode
        if mode != self._mode:
            self._mode = mode
            out.append(F.pack(F.MODE, us, int(mode), int(mode), 0))
        landed = self.fc.commander.landed == LandedState.ON_GROUND
        if self._landed is not None and landed != self._landed:
            out.append(F.pack(F.EV, us, EV_LAND_COMPLETE if landed else EV_NOT_LANDED))
        self._landed = landed
        if mask & CMD_BIT:
            self._mission(us, out)
        nxt = self._next
        if fast and t >= nxt["fast"]:
            nxt["fast"] = t + FAST_DT
            self._attitude(us, s, out)
        elif not fast and t >= nxt["med"] and mask & ATTITUDE_MED:
            self._attitude(us, s, out)
        if t >= nxt["med"]:
            nxt["med"] = t + MED_DT
            self._medium(us, s, mask, out)
        if t >= nxt["imu"]:
            nxt["imu"] = t + IMU_DT
            if mask & IMU_BIT:
                self._imu(us, self.fc.last_sample, out)
        if t >= nxt["slow"]:
            nxt["slow"] = t + SLOW_DT
            out.append(F.pack(F.POWR, us, 5.0, 0.0, 3, 3, 0))
            self._performance(us, out)
        if self._gps_new():
            raw = self.fc.last_truth.sensors
            self._gps_t = raw[S_GPS_T]
            if mask & GPS_BIT:
                self._gps(us, raw, out)
        self._due = min(nxt["med"], nxt["imu"], nxt["slow"], nxt["fast"] if fast else math.inf)
        if out:
            f.write(b"".join(out))

    def _params(self, us: int, out: list[bytes]) -> None:
        store = self.fc.params
        self._param_version = store.version
        values = store.as_dict()
        for name, v in values.items():
            if self._param_values.get(name) != v:
                out.append(F.pack(F.PARM, us, name, v, store.spec(name).default))
        self._param_values = values

    def _mission(self, us: int, out: list[bytes]) -> None:
        """CMD for every stored item (AP_Mission's: MAVLink command, params, position as
        lat/lon/alt above home, frame 3 MAV_FRAME_GLOBAL_RELATIVE_ALT)."""
        items = self.fc.commander.mission.items   # a new tuple at every upload
        if items is self._mission_version:
            return
        self._mission_version = items
        for it in items:
            lat = lon = alt = 0.0
            if it.pos_ned_m is not None and not it.keep_xy:
                lat, lon, _ = ned_to_lla(it.pos_ned_m, self.home_lla)
            if it.pos_ned_m is not None:
                alt = -it.pos_ned_m[2]
            out.append(F.pack(F.CMD, us, len(items), it.seq, int(it.command), *it.params,
                              lat, lon, alt, 3))

    def _attitude(self, us: int, s, out: list[bytes]) -> None:
        fc = self.fc
        roll, pitch, yaw = s.sample.euler_rad
        ref = fc.shaped()                      # alt, roll, pitch, yaw × (value, rate, accel)
        out.append(F.pack(F.ATT, us, D(ref[3]), D(roll), D(ref[6]), D(pitch),
                          D(ref[9]) % 360.0, D(yaw) % 360.0, 3 if s.nav is not None else 0))
        p, q, r = s.sample.gyro_b_rad_s
        u = s.control
        tau = fc.full_output_torques()
        out.append(F.pack(F.RATE, us, D(ref[4]), D(p), u.torque_b_nm[0] / tau[0], D(ref[7]), D(q),
                          u.torque_b_nm[1] / tau[1], D(ref[10]), D(r), u.torque_b_nm[2] / tau[2],
                          ref[2], -s.sample.accel_b_m_s2[2] - fc.model.gravity_m_s2,
                          u.thrust_n / fc._max_thrust_n, u.thrust_n / fc._max_thrust_n))
        self._abs(us, s, ref, out)

    def _abs(self, us: int, s, ref, out: list[bytes]) -> None:
        fc = self.fc
        e = fc.estimates()
        x = fc.extension_estimates()
        out.append(F.pack(F.ABSE, us, e.eps1, e.eps2, e.rho, e.eta, e.mu, *x))
        g = fc.params.get
        h, v = -s.sample.pos_ned_m[2], -s.sample.vel_ned_m_s[2]
        z1 = h - ref[0]
        z2 = v + g("ABS_C1") * z1 + e.eps1 * h - ref[1]
        rates = body_rates_to_euler_rates(s.sample.euler_rad, s.sample.gyro_b_rad_s)
        zs = [z1, z2]
        for (axis, gain), rate in zip(((9, "ABS_C3"), (3, "ABS_C5"), (6, "ABS_C7")),
                                      (rates[2], rates[0], rates[1])):
            angle = s.sample.euler_rad[{9: 2, 3: 0, 6: 1}[axis]]
            za = wrap_pi(angle - ref[axis])
            zs += [za, rate + g(gain) * za - ref[axis + 1]]
        out.append(F.pack(F.ABSZ, us, *zs))
        laws = fc.last_laws
        u = s.control
        out.append(F.pack(F.ABSU, us, *laws, u.thrust_n, *u.torque_b_nm,
                          0 if s.limits is NO_LIMITS else limits_code(s.limits)))

    def _medium(self, us: int, s, mask: int, out: list[bytes]) -> None:
        fc = self.fc
        smp = s.sample
        raw = smp.sensors
        ref = fc.shaped()
        if mask & CTUN_BIT:
            frac = s.control.thrust_n / fc._max_thrust_n
            tilt = math.cos(smp.euler_rad[0]) * math.cos(smp.euler_rad[1])
            baro = raw[S_BARO_ALT] if raw else math.nan
            out.append(F.pack(F.CTUN, us, frac, 1.0 / max(tilt, 0.5), frac,
                              fc.commander.hover_frac, ref[0], -smp.pos_ned_m[2], baro, 0.0,
                              0.0, 0.0, ref[1] * 100.0, -smp.vel_ned_m_s[2] * 100.0))
        if mask & NTUN_BIT:
            tgt = s.target_pos_ned_m or (math.nan, math.nan, math.nan)
            pn, pe, pd = smp.pos_ned_m
            vn, ve, vd = smp.vel_ned_m_s
            nan = math.nan
            out.append(F.pack(F.PSC, us, tgt[0], tgt[1], pn, pe, nan, nan, vn, ve, nan, nan,
                              nan, nan))
            for m, i, p, v in ((F.PSCN, 0, pn, vn), (F.PSCE, 1, pe, ve), (F.PSCD, 2, pd, vd)):
                out.append(F.pack(m, us, tgt[i], tgt[i], p, nan, nan, v, nan, nan, nan))
        if mask & CURRENT_BIT and math.isfinite(smp.battery_v):
            out.append(F.pack(F.BAT, us, 0, smp.battery_v, smp.battery_v, smp.battery_a,
                              smp.battery_used_mah, math.nan, 25.0, 0.0,
                              max(s.battery_remaining_pct, 0), 1, 0))
        if mask & IMU_BIT:
            nav = s.nav                # EKF3's innovation test ratios (1: at the gate)
            if nav is not None:
                out.append(F.pack(F.XKF4, us, 0, nav.velocity_ratio, nav.pos_horiz_ratio,
                                  nav.pos_vert_ratio, nav.compass_ratio, 0.0, 0.0, 0.0, 0.0,
                                  0, nav.flags & 0xFF, nav.flags, 0, 0))
        if mask & RCOUT_BIT:
            lo, hi = fc.model.omega_min_rad_s, fc.model.omega_max_rad_s
            pwm = [omega_to_pwm(w, lo, hi, s.armed) for w in s.motor_omega_rad_s]
            out.append(F.pack(F.RCOU, us, *pwm, *([0] * 10)))
        if mask & COMPASS_BIT and raw:
            if raw[S_MAG_T] >= 0.0:
                mx, my, mz = (raw[S_MAG + i] * 1000.0 for i in range(3))
                out.append(F.pack(F.MAG, us, 0, mx, my, mz, 0, 0, 0, 0, 0, 0, 1,
                                  self._us(raw[S_MAG_T])))
            if raw[S_BARO_T] >= 0.0:
                alt = raw[S_BARO_ALT]
                press = 101325.0 * (1.0 - 2.25577e-5 * (alt + self.home_lla[2])) ** 5.25588
                out.append(F.pack(F.BARO, us, 0, alt, alt + self.home_lla[2], press, 25.0,
                                  -smp.vel_ned_m_s[2], int(raw[S_BARO_T] * 1000), 0.0, 25.0, 1,
                                  press))

    def _performance(self, us: int, out: list[bytes]) -> None:
        """PM once a second, as AP_Scheduler: the loop rate, the ticks more than a period
        late (NLon) and the worst lateness as MaxT (µs), from the loop's statistics."""
        s = self._status_fn() if self._status_fn is not None else None
        if s is None:
            return
        tm = s.timing
        rate = round(1.0 / self.fc.dt_s)
        out.append(F.pack(F.PM, us, rate, tm.missed_deadlines, tm.ticks % 65536,
                          tm.lateness_max_s * 1e6, 0, 0, 0, 0, 0, 0, 0, 0, 0,
                          tm.lateness_p99_s * 1e6))

    def _imu(self, us: int, smp, out: list[bytes]) -> None:
        if smp is None:
            return
        raw = smp.sensors
        if raw:
            out.append(F.pack(F.IMU, us, 0, *raw[S_GYRO:S_GYRO + 3], *raw[S_ACC:S_ACC + 3], 0,
                              0, 25.0, 1, 1, 500, 500))
        roll, pitch, yaw = smp.euler_rad
        vn, ve, vd = smp.vel_ned_m_s
        pn, pe, pd = smp.pos_ned_m
        out.append(F.pack(F.XKF1, us, 0, D(roll), D(pitch), D(yaw) % 360.0, vn, ve, vd, vd,
                          pn, pe, pd, 0.0, 0.0, 0.0, 0.0))

    def _gps(self, us: int, raw, out: list[bytes]) -> None:
        n, e, d = raw[S_GPS_POS:S_GPS_POS + 3]
        vn, ve, vd = raw[S_GPS_VEL:S_GPS_VEL + 3]
        fix = int(raw[S_GPS_FIX])
        lat, lon, alt = ned_to_lla((n, e, d), self.home_lla)
        gps_s = self.unix_at_zero_s + raw[S_GPS_T] - GPS_EPOCH_UNIX_S
        week = int(gps_s // 604800)
        ms = int((gps_s - week * 604800) * 1000)
        out.append(F.pack(F.GPS, us, 0, fix, ms, week, int(raw[S_GPS_SATS]), 1.21, lat, lon,
                          alt, math.hypot(vn, ve), D(math.atan2(ve, vn)) % 360.0, -vd, 0.0, 1))


__all__ = ["FlightLogger"]
