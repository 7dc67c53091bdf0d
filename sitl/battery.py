"""A deterministic LiPo battery for the plant (model and parameters: ``docs/plant.md``, "Battery").

* Open-circuit voltage per cell from the state of charge (``ocv_cell_v``): a monotone,
  piecewise-linear resting-voltage curve, 4.20 V full, 3.30 V empty, with the knee
  below 10 %. Below 0 % (more charge drawn than the capacity) it stays at 3.30 V.
* Terminal voltage ``V = OCV(SoC) - I·R`` with ``R = cells · r_cell_ohm``.
* Current ``I = I_motors + I_avionics``, ``I_motors = P / V`` with the electrical motor
  power ``P = Σ Kd·|ω_i|³ / η`` (the rotor drag torque ``Kd·ω²`` times ``ω``, over the
  motor+ESC efficiency). ``I_motors·(OCV - I·R) = P`` is solved exactly (a quadratic),
  so the reported V and I are consistent with the sag.
* Charge used ``mAh += I·dt / 3.6`` once per plant step (explicit Euler).

No noise, no temperature, no recovery dynamics: the same rotor speeds and steps give
the same readings bit for bit. The battery never limits the thrust (the FC's
failsafe must act, not the plant).

One source (``vehicle.jit``): the equations are the ``@jitable`` kernels ``ocv_cell_v``,
``motor_power``, ``pack_current`` and ``battery_step`` (on a flat buffer with offsets, a
list or a float64 array). ``Battery`` runs them in Python (the thesis plant's pack);
the rigid-body plant runs ``battery_step`` inside its step (``sitl.plant_kernel``),
interpreted or compiled. Where CPython raises (``abs(w) ** 3`` overflowing, a division
by zero) the kernels return an error bit instead and the Python side raises the same
exception (``raise_battery_error``).
"""
from __future__ import annotations

import math
import struct
import tomllib
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Sequence

from vehicle.jit import jitable

# Resting (open-circuit) voltage of one LiPo cell, V, against the state of charge.
# The commonly published LiPo resting-voltage chart (4.20 V at 100 %, about 3.84 V at
# 50 %, a steep knee below 10 %), with 3.30 V at 0 %: the voltage at which a pack is
# considered empty; real cells fall off a cliff below it.
OCV_SOC = (0.00, 0.05, 0.10, 0.20, 0.30, 0.40, 0.50, 0.60, 0.70, 0.80, 0.90, 1.00)
OCV_CELL_V = (3.30, 3.61, 3.69, 3.73, 3.77, 3.80, 3.84, 3.87, 3.95, 4.02, 4.11, 4.20)
CELL_FULL_V = OCV_CELL_V[-1]
CELL_EMPTY_V = OCV_CELL_V[0]


@jitable
def ocv_cell_v(soc):
    """Open-circuit voltage of one cell, V, at state of charge ``soc`` (clamped to [0, 1])."""
    if not soc > 0.0:          # also NaN -> empty
        return CELL_EMPTY_V
    if soc >= 1.0:
        return CELL_FULL_V
    i = 1
    while not OCV_SOC[i] > soc:   # bisect_right(OCV_SOC, soc)
        i += 1
    s0, s1 = OCV_SOC[i - 1], OCV_SOC[i]
    v0, v1 = OCV_CELL_V[i - 1], OCV_CELL_V[i]
    return v0 + (v1 - v0) * (soc - s0) / (s1 - s0)


@dataclass(frozen=True, slots=True)
class BatteryParams:
    """Battery parameters (SI unless the name says otherwise).

    cells: cells in series (3 = 3S, 12.6 V full).
    capacity_mah: rated capacity, mAh.
    r_cell_ohm: internal resistance of one cell, Ω (pack: cells·r_cell_ohm).
    motor_efficiency: η, electrical -> shaft power of motor and ESC, (0, 1].
    avionics_a: constant current of the FC, receiver, GPS, ..., A.
    initial_soc: state of charge at start, [0, 1] (the charge-used counter starts at 0
        anyway, as a real current sensor's does).
    """

    cells: int = 3
    capacity_mah: float = 2200.0
    r_cell_ohm: float = 0.015
    motor_efficiency: float = 0.7
    avionics_a: float = 0.3
    initial_soc: float = 1.0

    def validate(self) -> "BatteryParams":
        """Raise ValueError unless every parameter is finite and physically possible."""
        if isinstance(self.cells, bool) or not isinstance(self.cells, int) or self.cells < 1:
            raise ValueError(f"battery cells must be an integer >= 1, got {self.cells!r}")
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"battery {f.name} must be a finite number, got {v!r}")
        if self.capacity_mah <= 0.0:
            raise ValueError(f"battery capacity_mah must be > 0, got {self.capacity_mah}")
        if self.r_cell_ohm < 0.0 or self.avionics_a < 0.0:
            raise ValueError("battery r_cell_ohm and avionics_a must be >= 0")
        if not 0.0 < self.motor_efficiency <= 1.0:
            raise ValueError(f"battery motor_efficiency must be in (0, 1], got {self.motor_efficiency}")
        if not 0.0 <= self.initial_soc <= 1.0:
            raise ValueError(f"battery initial_soc must be in [0, 1], got {self.initial_soc}")
        return self

    @property
    def resistance_ohm(self) -> float:
        return self.cells * self.r_cell_ohm

    @property
    def full_v(self) -> float:
        return self.cells * CELL_FULL_V

    @property
    def empty_v(self) -> float:
        return self.cells * CELL_EMPTY_V


DEFAULT_BATTERY = BatteryParams()


@dataclass(frozen=True, slots=True)
class BatteryReading:
    """What a battery monitor (voltage and current sensor) reads: V, A, mAh used since start."""

    voltage_v: float
    current_a: float
    used_mah: float


# ------------------------------------------------------------------------- kernels
# the battery block of the packed parameters (pack_battery; sitl.plant_kernel puts it
# at P_BATTERY): cells, capacity (mAh), initial SoC, pack resistance (Ω), η, avionics
# current (A), the airframe's Kd, then its 4 per-rotor Kd factors b_i
B_CELLS, B_CAP, B_SOC0, B_RES, B_EFF, B_AV, B_KD, B_BKD = 0, 1, 2, 3, 4, 5, 6, 7
N_BATTERY = B_BKD + 4
# the battery state (3 floats at an offset): mAh used, then the last reading's V and A
S_USED, S_VOLT, S_AMP = 0, 1, 2
# battery_step's error bits (where the Python arithmetic raises)
ST_OVERFLOW = 2          # abs(w) ** 3 overflowed: OverflowError
ST_ZERO_DIV = 4          # the current divided by zero: ZeroDivisionError


def _cube_max() -> float:
    """The largest float a whose a ** 3 is finite (libm pow; beyond it CPython's
    ``abs(w) ** 3`` raises OverflowError), found by bisection on the bit patterns."""
    def bits(v):
        return struct.unpack("<q", struct.pack("<d", v))[0]

    def value(i):
        return struct.unpack("<d", struct.pack("<q", i))[0]

    lo, hi = bits(1.0), bits(math.inf)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        try:
            finite = math.isfinite(math.pow(value(mid), 3.0))
        except OverflowError:
            finite = False
        lo, hi = (mid, hi) if finite else (lo, mid)
    return value(lo)


CUBE_MAX = _cube_max()


@jitable
def motor_power(w1, w2, w3, w4, b1, b2, b3, b4, kd, eff):
    """Electrical power of the motors, W: Σ τ_i·|ω_i| / η with τ_i = Kd·b_i·ω_i², and
    False instead where CPython's ``abs(w) ** 3`` overflows (libm pow, not w·w·w: the
    last bit differs). An infinite or NaN speed is no overflow (inf ** 3 is inf)."""
    a1, a2, a3, a4 = abs(w1), abs(w2), abs(w3), abs(w4)
    if ((a1 > CUBE_MAX and a1 != math.inf) or (a2 > CUBE_MAX and a2 != math.inf)
            or (a3 > CUBE_MAX and a3 != math.inf) or (a4 > CUBE_MAX and a4 != math.inf)):
        return 0.0, False
    # sum(...) in Python starts from the integer 0: 0 + a == a for the a >= 0 here
    return (b1 * math.pow(a1, 3.0) + b2 * math.pow(a2, 3.0) + b3 * math.pow(a3, 3.0)
            + b4 * math.pow(a4, 3.0)) * kd / eff, True


@jitable
def pack_current(power, ocv, r, av):
    """Total current, A, when the motors draw ``power`` W at the sagging terminal voltage
    (``pack_current_a``), and False instead of dividing by zero."""
    e = ocv - av * r
    disc = e * e - 4.0 * r * power
    if disc < 0.0:
        num = e
        den = 2.0 * r
    else:
        num = 2.0 * power
        den = e + math.sqrt(disc)
    if den == 0.0:
        return 0.0, False
    return num / den + av, True


@jitable
def battery_step(s, so, p, po, w1, w2, w3, w4, dt):
    """One explicit Euler step of dt s at the rotor speeds w1..w4 (rad/s) on the battery
    state s[so:so + 3] (S_* layout) with the parameters p[po:po + N_BATTERY] (B_*).

    The current is computed at the charge before the step; the reported voltage is the
    terminal voltage at the charge after it under that current. Returns 0, or an error
    bit (ST_*) with nothing changed (where the Python arithmetic raises).
    """
    power, ok = motor_power(w1, w2, w3, w4, p[po + B_BKD], p[po + B_BKD + 1],
                            p[po + B_BKD + 2], p[po + B_BKD + 3], p[po + B_KD], p[po + B_EFF])
    if not ok:
        return ST_OVERFLOW
    r, av, cells, cap, soc0 = p[po + B_RES], p[po + B_AV], p[po + B_CELLS], p[po + B_CAP], \
        p[po + B_SOC0]
    current, ok = pack_current(power, cells * ocv_cell_v(soc0 - s[so + S_USED] / cap), r, av)
    if not ok:
        return ST_ZERO_DIV
    used = s[so + S_USED] + current * dt / 3.6
    s[so + S_USED] = used
    s[so + S_VOLT] = cells * ocv_cell_v(soc0 - used / cap) - current * r
    s[so + S_AMP] = current
    return 0


def pack_battery(params: BatteryParams, kd_nm_s2_rad2: float,
                 kd_scale: Sequence[float] = (1.0, 1.0, 1.0, 1.0)) -> tuple:
    """The battery block of the kernels' parameters (B_* layout); validates ``params``."""
    p = params.validate()
    return (float(p.cells), p.capacity_mah, p.initial_soc, p.resistance_ohm,
            p.motor_efficiency, p.avionics_a, float(kd_nm_s2_rad2),
            *(float(b) for b in kd_scale))


def raise_battery_error(status: int) -> None:
    """The exception the Python arithmetic raises where ``battery_step`` returned ``status``."""
    if status & ST_OVERFLOW:
        raise OverflowError(34, "Numerical result out of range")  # float ** int overflow
    raise ZeroDivisionError("float division by zero")


def motor_power_w(omega_rad_s: Sequence[float], kd_nm_s2_rad2: float, efficiency: float,
                  kd_scale: Sequence[float] = (1.0, 1.0, 1.0, 1.0)) -> float:
    """Electrical power of the motors, W (``motor_power``; b_i: the airframe's per-rotor
    ``rotor_kd_scale``). OverflowError where a cube overflows."""
    w1, w2, w3, w4 = omega_rad_s
    b1, b2, b3, b4 = kd_scale
    power, ok = motor_power(w1, w2, w3, w4, b1, b2, b3, b4, kd_nm_s2_rad2, efficiency)
    if not ok:
        raise_battery_error(ST_OVERFLOW)
    return power


def pack_current_a(power_w: float, ocv_v: float, resistance_ohm: float, avionics_a: float) -> float:
    """Total current, A, when the motors draw power_w at the sagging terminal voltage.

    Solves I_m·(E - (I_m + I_av)·R) = P for the smaller root (the stable operating
    point), written as 2P / (E' + sqrt(E'² - 4RP)), E' = E - I_av·R, which is exact for
    R = 0 too. Beyond the pack's maximum power E'²/(4R) it returns the current of the
    maximum-power point, E'/(2R). (``pack_current``; ZeroDivisionError for a zero divisor.)
    """
    current, ok = pack_current(power_w, ocv_v, resistance_ohm, avionics_a)
    if not ok:
        raise_battery_error(ST_ZERO_DIV)
    return current


class Battery:
    """The pack's state (charge used) and its last reading.

    params: ``BatteryParams``. kd_nm_s2_rad2: the airframe's rotor drag-torque
    coefficient Kd. The reading starts as the pack at rest under the avionics load.

    ``voltage_v`` and ``current_a`` hold the last reading's values; ``reading`` builds
    the ``BatteryReading`` from them on first access after an update (the plant's hot
    path calls ``step`` and never builds one unless asked).
    """

    def __init__(self, params: BatteryParams, kd_nm_s2_rad2: float,
                 kd_scale: Sequence[float] = (1.0, 1.0, 1.0, 1.0)) -> None:
        self.params = params.validate()
        self.kd = float(kd_nm_s2_rad2)
        self.kd_scale = tuple(float(b) for b in kd_scale)
        self.packed = pack_battery(self.params, self.kd, self.kd_scale)
        self.reset()

    def reset(self, omega_rad_s: Sequence[float] = (0.0, 0.0, 0.0, 0.0)) -> None:
        """Back to the initial charge; reading for the rotor speeds given."""
        self.used_mah = 0.0
        self.update(omega_rad_s, 0.0)

    @property
    def soc(self) -> float:
        """State of charge, 1 full, 0 empty; negative once more than the capacity was drawn."""
        p = self.params
        return p.initial_soc - self.used_mah / p.capacity_mah

    @property
    def ocv_v(self) -> float:
        return self.params.cells * ocv_cell_v(self.soc)

    def current_for(self, omega_rad_s: Sequence[float]) -> float:
        """Current, A, the pack would deliver now at these rotor speeds (rad/s)."""
        p = self.params
        power = motor_power_w(omega_rad_s, self.kd, p.motor_efficiency, self.kd_scale)
        return pack_current_a(power, self.ocv_v, p.resistance_ohm, p.avionics_a)

    @property
    def reading(self) -> BatteryReading:
        """The last reading (built on first access after an update, then the same object)."""
        r = self._reading
        if r is None:
            r = self._reading = BatteryReading(self.voltage_v, self.current_a, self.used_mah)
        return r

    @reading.setter
    def reading(self, value: BatteryReading) -> None:
        self.voltage_v, self.current_a = value.voltage_v, value.current_a
        self._reading = value

    def update(self, omega_rad_s: Sequence[float], dt_s: float) -> BatteryReading:
        """One explicit Euler step of dt_s seconds at these rotor speeds; returns the reading
        (``battery_step``)."""
        w1, w2, w3, w4 = omega_rad_s
        self.step(w1, w2, w3, w4, dt_s)
        return self.reading

    def step(self, w1: float, w2: float, w3: float, w4: float, dt_s: float) -> None:
        """``update`` for four rotor speeds, without building the reading."""
        s = [self.used_mah, 0.0, 0.0]
        status = battery_step(s, 0, self.packed, 0, w1, w2, w3, w4, dt_s)
        if status:
            raise_battery_error(status)
        self.used_mah, self.voltage_v, self.current_a = s
        self._reading = None


def load_battery(path: str | Path | None) -> BatteryParams:
    """The optional ``[battery]`` table of an airframe TOML file (field names as in
    ``BatteryParams``); defaults for a missing file name or table. Unknown keys are an error.

    Put the airframe values under an ``[airframe]`` table when the file has a
    ``[battery]`` table (``vehicle.airframe.load_airframe`` reads only that table then).
    """
    if path is None:
        return DEFAULT_BATTERY
    with open(path, "rb") as fh:
        data = tomllib.load(fh)
    table = data.get("battery", {})
    if not isinstance(table, dict):
        raise ValueError(f"{path}: [battery] must be a table")
    known = {f.name for f in fields(BatteryParams)}
    unknown = set(table) - known
    if unknown:
        raise ValueError(f"{path}: unknown battery keys {sorted(unknown)}; known: {sorted(known)}")
    values = {k: (v if k == "cells" else float(v)) for k, v in table.items()}
    return replace(DEFAULT_BATTERY, **values).validate()
