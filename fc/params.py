"""Every tunable of the flight controller in one table: name, default, range, unit, meaning.

The table is what the MAVLink parameter protocol serves (names ≤ 16 characters).
Where ArduCopter has the same parameter its name, unit and meaning are used, so a
script that sets it behaves the same on a real vehicle (e.g. ANGLE_MAX in
centidegrees, WPNAV_SPEED in cm/s); the backstepping laws and the thesis's
adaptation get the prefix ``ABS_``. Values are stored in the table's unit and
converted to SI exactly once, in ``controller_gains``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

from fc.laws.altitude import AltitudeGains
from fc.laws.attitude import AngleGains
from fc.laws.cascaded_pid import CascadeGains, PidGains
from fc.laws.estimates import EffectivenessGains
from fc.safety.hover import HOVER_MAX, HOVER_MIN
from vehicle.airframe import THESIS_AIRFRAME, Airframe
from vehicle.param_spec import I8, I16, I32, ParamSpec  # noqa: F401 (re-exported)
from vehicle.world import WORLD_SPECS

from fc.estimation.params import EKF_SPECS


def hover_prior(airframe: Airframe) -> float:
    """MOT_THST_HOVER's default for a controller that believes ``airframe``: its weight as a
    fraction of its maximum thrust (Table 3-1: 4.77 N of 19.1 N = 0.2496), within the
    learner's bounds. Only the prior the first flight starts from (ArduCopter's default is
    0.35, a typical quadrotor's): MOT_HOVER_LEARN learns the vehicle's own value."""
    return min(max(airframe.weight_n / airframe.max_thrust_n, HOVER_MIN), HOVER_MAX)


HOVER_DEFAULT = hover_prior(THESIS_AIRFRAME)
_ALT, _ANG = AltitudeGains(), AngleGains()   # the laws' default gains: ABS_C1..C8, ABS_LAM1
_PID = CascadeGains()                          # ArduCopter's defaults: ATC_*, PSC_*Z_*
_EFF = EffectivenessGains()                    # the extension beyond the thesis: ABS_EFF*


def _rate_pid_specs(axis: str, g: PidGains) -> tuple[ParamSpec, ...]:
    """ArduCopter's ATC_RAT_<axis>_* (AC_AttitudeControl_Multi): units and ranges as its."""
    n = f"ATC_RAT_{axis}"
    what = {"RLL": "roll", "PIT": "pitch", "YAW": "yaw"}[axis]
    return (
        ParamSpec(f"{n}_P", g.p, 0.0, 1.0, "-", f"{what} rate P (normalised output per rad/s)"),
        ParamSpec(f"{n}_I", g.i, 0.0, 2.0, "-", f"{what} rate I (per rad)"),
        ParamSpec(f"{n}_D", g.d, 0.0, 0.05, "-", f"{what} rate D (per rad/s/s)"),
        ParamSpec(f"{n}_IMAX", g.imax, 0.0, 1.0, "-", f"{what} rate integrator limit"),
        ParamSpec(f"{n}_FLTT", g.fltt_hz, 0.0, 100.0, "Hz", f"{what} rate target filter (0: none)"),
        ParamSpec(f"{n}_FLTE", g.flte_hz, 0.0, 100.0, "Hz", f"{what} rate error filter (0: none)"),
        ParamSpec(f"{n}_FLTD", g.fltd_hz, 0.0, 100.0, "Hz", f"{what} rate derivative filter (0: none)"),
    )


# ArduCopter's attitude and vertical controllers, flown when ABS_ENABLE is 0
# (fc.laws.cascaded_pid); names, units and defaults as ArduCopter's
CASCADE_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("ABS_ENABLE", 1, 0, 1, "-", "control laws: 1 the adaptive backstepping laws, "
              "0 ArduCopter's cascaded PID attitude and vertical controllers (ATC_*, PSC_*Z_*)",
              I8),
    ParamSpec("ATC_ANG_RLL_P", _PID.angle_roll_p, 3.0, 12.0, "1/s", "roll angle P (angle error -> rate)"),
    ParamSpec("ATC_ANG_PIT_P", _PID.angle_pitch_p, 3.0, 12.0, "1/s", "pitch angle P (angle error -> rate)"),
    ParamSpec("ATC_ANG_YAW_P", _PID.angle_yaw_p, 3.0, 12.0, "1/s", "yaw angle P (angle error -> rate)"),
    *_rate_pid_specs("RLL", _PID.roll), *_rate_pid_specs("PIT", _PID.pitch),
    *_rate_pid_specs("YAW", _PID.yaw),
    ParamSpec("PSC_VELZ_P", _PID.vel_z_p, 1.0, 8.0, "1/s", "climb rate P (climb error -> acceleration)"),
    ParamSpec("PSC_ACCZ_P", _PID.accel_z.p, 0.2, 1.5, "-", "vertical acceleration P (throttle ‰ per cm/s/s)"),
    ParamSpec("PSC_ACCZ_I", _PID.accel_z.i, 0.0, 3.0, "-", "vertical acceleration I"),
    ParamSpec("PSC_ACCZ_D", _PID.accel_z.d, 0.0, 0.4, "-", "vertical acceleration D"),
    ParamSpec("PSC_ACCZ_IMAX", _PID.accel_z.imax, 0.0, 1000.0, "d%", "vertical acceleration integrator limit (throttle ‰)"),
    ParamSpec("PSC_ACCZ_FLTE", _PID.accel_z.flte_hz, 0.0, 100.0, "Hz", "vertical acceleration error filter (0: none)"),
)



def to_integer(value: float) -> float:
    """AP_Param::set_float for an integer type: 0.01 towards the sign is added, then the
    value is truncated (1.6 -> 1, -1.6 -> -1, 2.9999 -> 3)."""
    return float(int(value + math.copysign(0.01, value)))


PARAM_SPECS: tuple[ParamSpec, ...] = (
    # --- adaptive backstepping (thesis ch. 4; gains are not given in the thesis) ---
    ParamSpec("ABS_C1", _ALT.c1, 0.1, 500.0, "1/s", "altitude step-1 gain c1 (eq. 4-6)"),
    ParamSpec("ABS_C2", _ALT.c2, 0.1, 500.0, "1/s", "altitude step-2 gain c2 (eq. 4-10)"),
    ParamSpec("ABS_C3", _ANG.c_a, 0.1, 500.0, "1/s", "yaw step-1 gain c3 (eq. 4-17)"),
    ParamSpec("ABS_C4", _ANG.c_b, 0.1, 500.0, "1/s", "yaw step-2 gain c4 (eq. 4-20)"),
    ParamSpec("ABS_C5", _ANG.c_a, 0.1, 500.0, "1/s", "roll step-1 gain c5 (eq. 4-25)"),
    ParamSpec("ABS_C6", _ANG.c_b, 0.1, 500.0, "1/s", "roll step-2 gain c6 (eq. 4-21)"),
    ParamSpec("ABS_C7", _ANG.c_a, 0.1, 500.0, "1/s", "pitch step-1 gain c7 (eq. 4-30)"),
    ParamSpec("ABS_C8", _ANG.c_b, 0.1, 500.0, "1/s", "pitch step-2 gain c8 (eq. 4-26)"),
    ParamSpec("ABS_LAM1", _ALT.lam, 1e-5, 1e3, "-", "altitude inverse adaptation gain λ1 (thesis: 1)"),
    ParamSpec("ABS_LAM2", 1.0, 1e-6, 1e3, "-", "yaw inverse adaptation gain λ2 (thesis value)"),
    ParamSpec("ABS_LAM3", 1.0, 1e-6, 1e3, "-", "roll inverse adaptation gain λ3 (thesis value)"),
    ParamSpec("ABS_LAM4", 1.0, 1e-6, 1e3, "-", "pitch inverse adaptation gain λ4 (thesis value)"),
    ParamSpec("ABS_ALT_LAW", 1, 0, 1, "-", "altitude update law: 0 thesis (ε̂, ε̂2), 1 tuning function", I8),
    ParamSpec("ABS_ALT_NORM", 1.0, 0.0, 100.0, "1/m^2", "tuning-law regressor normalisation ν"),
    ParamSpec("ABS_ADAPT", 1, 0, 1, "-", "adaptation on (1) or off (0)", I8),
    ParamSpec("ABS_EPS_MAX", 20.0, 0.0, 1e3, "1/s", "projection bound on |ε̂|, |ε̂2|"),
    ParamSpec("ABS_ANG_EST_MAX", 50.0, 0.0, 1e4, "1/s^2", "projection bound on |ρ̂2|, |η̂2|, |μ̂2|"),
    ParamSpec("ABS_ATT_WN", 25.0, 1.0, 200.0, "rad/s", "attitude command-filter natural frequency"),
    ParamSpec("ABS_ALT_WN", 4.0, 0.5, 200.0, "rad/s", "altitude command-filter natural frequency"),
    ParamSpec("ABS_YAW_WN", 4.0, 0.5, 200.0, "rad/s", "yaw command-filter natural frequency"),
    # --- position loop (ArduCopter names and units) ---
    ParamSpec("PSC_POSXY_P", 1.0, 0.0, 10.0, "1/s", "horizontal position P gain (pos error -> velocity)"),
    ParamSpec("PSC_VELXY_P", 2.0, 0.0, 20.0, "1/s", "horizontal velocity P gain (velocity error -> accel)"),
    ParamSpec("PSC_VELXY_I", 0.5, 0.0, 20.0, "1/s^2", "horizontal velocity I gain"),
    ParamSpec("PSC_VELXY_IMAX", 300.0, 0.0, 1000.0, "cm/s/s", "horizontal velocity integrator limit"),
    ParamSpec("PSC_POSZ_P", 1.0, 0.0, 10.0, "1/s", "altitude P gain used for climb-rate limiting"),
    ParamSpec("ANGLE_MAX", 3000.0, 1000.0, 8000.0, "cdeg", "maximum lean angle", I16),
    ParamSpec("WPNAV_SPEED", 500.0, 10.0, 2000.0, "cm/s", "horizontal speed target"),
    ParamSpec("WPNAV_ACCEL", 250.0, 50.0, 500.0, "cm/s/s", "horizontal acceleration limit"),
    ParamSpec("WPNAV_SPEED_UP", 250.0, 10.0, 1000.0, "cm/s", "climb speed target"),
    ParamSpec("WPNAV_SPEED_DN", 150.0, 10.0, 500.0, "cm/s", "descent speed target"),
    # --- flight modes and arming (ArduCopter names, units and meanings) ---
    ParamSpec("SYSID_THISMAV", 1, 1, 255, "-", "MAVLink system id of this vehicle", I16),
    ParamSpec("SYSID_MYGCS", 255, 1, 255, "-", "system id of the ground station whose heartbeats the GCS failsafe watches", I16),
    ParamSpec("RTL_ALT", 1500.0, 200.0, 300000.0, "cm", "RTL return altitude above home (0: current)", I32),
    ParamSpec("RTL_LOIT_TIME", 5000.0, 0.0, 60000.0, "ms", "RTL loiter time above home before landing", I32),
    ParamSpec("LAND_SPEED", 50.0, 30.0, 200.0, "cm/s", "final descent speed", I16),
    ParamSpec("PILOT_SPEED_UP", 250.0, 50.0, 500.0, "cm/s", "pilot maximum climb rate", I16),
    ParamSpec("PILOT_SPEED_DN", 150.0, 0.0, 500.0, "cm/s", "pilot maximum descent rate (0: PILOT_SPEED_UP)", I16),
    ParamSpec("LOIT_SPEED", 1250.0, 20.0, 3500.0, "cm/s", "LOITER maximum horizontal speed"),
    ParamSpec("ACRO_Y_RATE", 90.0, 1.0, 500.0, "deg/s", "pilot yaw rate at full stick"),
    ParamSpec("DISARM_DELAY", 10.0, 0.0, 127.0, "s", "auto-disarm on the ground after this (0: never)", I8),
    ParamSpec("GUID_TIMEOUT", 3.0, 0.1, 5.0, "s", "GUIDED velocity/attitude target timeout"),
    ParamSpec("MOT_SPIN_ARM", 0.10, 0.0, 0.2, "-", "armed idle rotor speed, fraction of the speed range"),
    ParamSpec("MOT_SPIN_MIN", 0.15, 0.0, 0.3, "-",
              "least rotor speed while flying, fraction of the speed range (the mixer's floor)"),
    ParamSpec("MOT_THST_HOVER", HOVER_DEFAULT, 0.125, 0.6875, "-",
              "thrust to hover, fraction of the maximum thrust (learnt with MOT_HOVER_LEARN)"),
    ParamSpec("MOT_HOVER_LEARN", 2, 0, 2, "-",
              "hover thrust learning: 0 off, 1 learn, 2 learn and save on disarm", I8),
    ParamSpec("FS_PLANT_ACTION", 1, 0, 1, "-", "plant link lost: 0 cut motors and disarm, 1 land", I8),
    # --- failsafes (ArduCopter names, units, meanings; defaults: docs/safety.md) ---
    ParamSpec("FS_GCS_ENABLE", 1, 0, 7, "-", "GCS heartbeat lost: 0 off, 1 RTL, 2 RTL (removed), 3 SmartRTL or RTL, 4 SmartRTL or LAND, 5 LAND, 6 DO_LAND_START or RTL, 7 BRAKE or LAND", I8),
    ParamSpec("FS_OPTIONS", 16, 0, 63, "-", "failsafe options bitmask: 2 continue AUTO on GCS loss, 8 continue landing, 16 continue pilot-controlled modes on GCS loss", I32),
    ParamSpec("FS_GCS_TIMEOUT", 5.0, 2.0, 120.0, "s", "GCS heartbeat timeout (wall-clock seconds)"),
    ParamSpec("BATT_CAPACITY", 2200.0, 0.0, 1e6, "mAh", "battery capacity (0: unknown)", I32),
    ParamSpec("BATT_LOW_VOLT", 10.5, 0.0, 100.0, "V", "low-battery voltage (0: off)"),
    ParamSpec("BATT_CRT_VOLT", 10.0, 0.0, 100.0, "V", "critical-battery voltage (0: off)"),
    ParamSpec("BATT_LOW_MAH", 0.0, 0.0, 1e6, "mAh", "low-battery remaining capacity (0: off)"),
    ParamSpec("BATT_CRT_MAH", 0.0, 0.0, 1e6, "mAh", "critical-battery remaining capacity (0: off)"),
    ParamSpec("BATT_LOW_TIMER", 10.0, 0.0, 120.0, "s", "below a threshold this long before acting", I8),
    ParamSpec("BATT_FS_LOW_ACT", 2, 0, 7, "-", "low battery: 0 none, 1 LAND, 2 RTL, 3 SmartRTL or RTL, 4 SmartRTL or LAND, 5 terminate, 6 DO_LAND_START or RTL, 7 BRAKE or LAND", I8),
    ParamSpec("BATT_FS_CRT_ACT", 1, 0, 7, "-", "critical battery: as BATT_FS_LOW_ACT", I8),
    ParamSpec("BATT_ARM_VOLT", 0.0, 0.0, 100.0, "V", "minimum voltage to arm (0: no check)"),
    ParamSpec("FENCE_ENABLE", 1, 0, 1, "-", "geofence on (1) or off (0)", I8),
    ParamSpec("FENCE_TYPE", 3, 0, 15, "-", "bitmask: 1 maximum altitude, 2 circle around home", I8),
    ParamSpec("FENCE_ALT_MAX", 100.0, 10.0, 1000.0, "m", "fence maximum altitude above home"),
    ParamSpec("FENCE_RADIUS", 300.0, 30.0, 10000.0, "m", "fence circle radius around home"),
    ParamSpec("FENCE_MARGIN", 2.0, 1.0, 10.0, "m", "distance inside the fence that clears a breach"),
    ParamSpec("MIS_TOTAL", 1, 0, 32766, "-", "number of mission items, home included (set by uploads; read-only here)", I16, True),
    ParamSpec("FENCE_ACTION", 1, 0, 5, "-", "fence breach: 0 report only, 1 RTL or LAND, 2 LAND, 3 SmartRTL or RTL or LAND, 4 BRAKE or LAND, 5 SmartRTL or LAND", I8),
)

# Telemetry stream rates per MAVLink link, ArduCopter's SRn_* (4.6 and before; 4.7 calls them
# MAV<n+1>_*, accepted as aliases by the parameter server): SRn is fc-sim's n-th --gcs
# link. ArduCopter's defaults are all 0 (nothing streams until asked:
# examples/arducopter_defaults.parm); fc-sim's let a ground station see the vehicle at once.
STREAM_RATE_DEFAULTS_HZ = (("RAW_SENS", 0), ("EXT_STAT", 2), ("RC_CHAN", 4), ("RAW_CTRL", 0),
                           ("POSITION", 10), ("EXTRA1", 10), ("EXTRA2", 4), ("EXTRA3", 1),
                           ("PARAMS", 0), ("ADSB", 0))
STREAM_LINKS = 7        # SR0..SR6
PARAM_SPECS += tuple(
    ParamSpec(f"SR{n}_{group}", hz, 0, 400, "Hz", f"link {n}: {group} stream rate", I16)
    for n in range(STREAM_LINKS) for group, hz in STREAM_RATE_DEFAULTS_HZ)
# the simulated world's SIM_* parameters (ArduPilot SITL's): the plant's, handed to it over
# the plant link; the flight controller never reads them (vehicle/world.py)
PARAM_SPECS += WORLD_SPECS
PARAM_SPECS += EKF_SPECS        # the onboard estimator's (fc/estimation/params.py)
PARAM_SPECS += CASCADE_SPECS    # last: the indices before them stay as they were
# the extension beyond the thesis: the effectiveness-adaptive laws (docs/control.md)
EXTENSION_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("ABS_EFF", 1 if _EFF.enabled else 0, 0, 1, "-",
              "extension: also adapt the control effectiveness (thrust and inertias) and a "
              "constant torque per axis (docs/control.md)", I8),
    ParamSpec("ABS_EFF_LAM", _EFF.lam, 1e-3, 1e4, "rad^2/s^2", "inverse adaptation gain of the angles' effectiveness σ̂"),
    ParamSpec("ABS_EFF_LAMZ", _EFF.lam_z, 1e-3, 1e4, "m^2/s^2", "inverse adaptation gain of the thrust effectiveness σ̂z"),
    ParamSpec("ABS_EFF_MAX", _EFF.ratio_max, 1.01, 10.0, "-", "effectiveness estimates kept in [1/max, max] of the model's"),
    ParamSpec("ABS_DIST_LAM", _EFF.dist_lam, 1e-4, 1e3, "s", "inverse adaptation gain of the constant-torque estimates δ̂"),
    ParamSpec("ABS_DIST_MAX", _EFF.dist_max_rad_s2, 0.0, 1e4, "1/s^2", "projection bound on |δ̂|"),
)
PARAM_SPECS += EXTENSION_SPECS
# the flight log (dataflash/: ArduPilot's AP_Logger parameters, ArduCopter's defaults)
LOG_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("LOG_BACKEND_TYPE", 1, 0, 7, "-", "log backends: bit 0 files in the log folder (0: no logs)", I8),
    ParamSpec("LOG_BITMASK", 176126, 0, 2**31 - 1, "-",
              "what is logged (ArduCopter's bits: 1 ATTITUDE_FAST, 2 ATTITUDE_MED, 4 GPS, 16 CTUN, "
              "32 NTUN, 128 IMU, 256 CMD, 512 CURRENT, 1024 RCOUT, 8192 COMPASS)", I32),
    ParamSpec("LOG_DISARMED", 0, 0, 1, "-", "log while disarmed too (0: one log per arming)", I8),
    ParamSpec("LOG_MAX_FILES", 500, 2, 1000, "-", "logs kept in the folder (the oldest go first)", I16),
)
PARAM_SPECS += LOG_SPECS
# the attitude controller's yaw target slew (AC_AttitudeControl's; after the rest, so the
# indices above stay as they were)
PARAM_SPECS += (
    ParamSpec("ATC_SLEW_YAW", 6000.0, 500.0, 18000.0, "cdeg/s",
              "yaw target slew rate: the fastest a CONDITION_YAW turns (its param2 0 = this)"),
)
SPEC_BY_NAME: dict[str, ParamSpec] = {s.name: s for s in PARAM_SPECS}


def param_specs(airframe: Airframe = THESIS_AIRFRAME) -> tuple[ParamSpec, ...]:
    """The table with the defaults that depend on the controller's airframe (MOT_THST_HOVER:
    ``hover_prior``); PARAM_SPECS itself is the table for Table 3-1."""
    if airframe == THESIS_AIRFRAME:
        return PARAM_SPECS
    return tuple(replace(s, default=hover_prior(airframe)) if s.name == "MOT_THST_HOVER" else s
                 for s in PARAM_SPECS)


class ParamError(ValueError):
    """A parameter set was refused; the stored value is unchanged."""


class ParamStore:
    """Current values of the parameter table. ``set`` validates; a refused set changes nothing.

    ``version`` counts accepted sets, so a reader can cache values it derives from
    the table and refresh them only when the version moved.
    """

    def __init__(self, specs: tuple[ParamSpec, ...] = PARAM_SPECS,
                 overrides: dict[str, float] | None = None) -> None:
        self._specs = specs
        self._by_name = {s.name: s for s in specs}
        self._values = {s.name: float(s.default) for s in specs}
        self.version = 0
        for name, value in (overrides or {}).items():
            self.set(name, value)

    @classmethod
    def for_airframe(cls, airframe: Airframe,
                     overrides: dict[str, float] | None = None) -> "ParamStore":
        """The store of a controller that believes ``airframe`` (``param_specs``)."""
        return cls(param_specs(airframe), overrides)

    @property
    def names(self) -> list[str]:
        return [s.name for s in self._specs]

    def spec(self, name: str) -> ParamSpec:
        try:
            return self._by_name[name]
        except KeyError:
            raise ParamError(f"unknown parameter {name!r}") from None

    def get(self, name: str) -> float:
        try:
            return self._values[name]
        except KeyError:
            raise ParamError(f"unknown parameter {name!r}") from None

    def index(self, name: str) -> int:
        self.spec(name)
        return self.names.index(name)

    def set(self, name: str, value: float) -> float:
        spec = self.spec(name)
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise ParamError(f"{name}: {value!r} is not a number") from None
        if not math.isfinite(value):
            raise ParamError(f"{name}: {value} is not finite")
        if spec.integer:
            value = to_integer(value)
        if not spec.minimum <= value <= spec.maximum:
            raise ParamError(f"{name}: {value:g} outside [{spec.minimum:g}, {spec.maximum:g}] "
                             f"{spec.unit}")
        self._values[name] = value
        self.version += 1
        return value

    def as_dict(self) -> dict[str, float]:
        return dict(self._values)


@dataclass(frozen=True, slots=True)
class PositionGains:
    pos_p_1_s: float = 1.0
    vel_p_1_s: float = 2.0
    vel_i_1_s2: float = 0.5
    vel_i_max_m_s2: float = 3.0
    max_tilt_rad: float = math.radians(30.0)
    max_speed_xy_m_s: float = 5.0
    max_accel_xy_m_s2: float = 2.5
    climb_max_m_s: float = 2.5
    descent_max_m_s: float = 1.5
    pos_z_p_1_s: float = 1.0


@dataclass(frozen=True, slots=True)
class ControllerGains:
    """All gains of ``fc.laws.controller`` in SI, built from a ParamStore."""

    altitude: AltitudeGains = AltitudeGains()
    yaw: AngleGains = AngleGains()
    roll: AngleGains = AngleGains()
    pitch: AngleGains = AngleGains()
    position: PositionGains = PositionGains()
    att_filter_wn_rad_s: float = 25.0
    alt_filter_wn_rad_s: float = 4.0
    yaw_filter_wn_rad_s: float = 4.0
    # acceleration limits of the shaped references (inf: unlimited), units/s²
    alt_accel_limit_m_s2: float = math.inf
    att_accel_limit_rad_s2: float = math.inf
    yaw_accel_limit_rad_s2: float = math.inf
    # which laws fly (ABS_ENABLE): the backstepping laws, or ArduCopter's cascaded PID
    backstepping: bool = True
    cascade: CascadeGains = CascadeGains()
    effectiveness: EffectivenessGains = EffectivenessGains()


def controller_gains(store: ParamStore) -> ControllerGains:
    """Convert the parameter table (its units) into SI gains for the laws."""
    g = store.get
    adapt = g("ABS_ADAPT") >= 0.5
    ang_bound = g("ABS_ANG_EST_MAX")

    def angle(ca: str, cb: str, lam: str) -> AngleGains:
        return AngleGains(g(ca), g(cb), g(lam), adapt, ang_bound)

    return ControllerGains(
        altitude=AltitudeGains(g("ABS_C1"), g("ABS_C2"), g("ABS_LAM1"),
                               "tuning" if g("ABS_ALT_LAW") >= 0.5 else "thesis",
                               g("ABS_ALT_NORM"), adapt, g("ABS_EPS_MAX")),
        yaw=angle("ABS_C3", "ABS_C4", "ABS_LAM2"),
        roll=angle("ABS_C5", "ABS_C6", "ABS_LAM3"),
        pitch=angle("ABS_C7", "ABS_C8", "ABS_LAM4"),
        position=PositionGains(
            pos_p_1_s=g("PSC_POSXY_P"), vel_p_1_s=g("PSC_VELXY_P"), vel_i_1_s2=g("PSC_VELXY_I"),
            vel_i_max_m_s2=g("PSC_VELXY_IMAX") / 100.0,
            max_tilt_rad=math.radians(g("ANGLE_MAX") / 100.0),
            max_speed_xy_m_s=g("WPNAV_SPEED") / 100.0,
            max_accel_xy_m_s2=g("WPNAV_ACCEL") / 100.0,
            climb_max_m_s=g("WPNAV_SPEED_UP") / 100.0,
            descent_max_m_s=g("WPNAV_SPEED_DN") / 100.0,
            pos_z_p_1_s=g("PSC_POSZ_P")),
        att_filter_wn_rad_s=g("ABS_ATT_WN"),
        alt_filter_wn_rad_s=g("ABS_ALT_WN"),
        yaw_filter_wn_rad_s=g("ABS_YAW_WN"),
        backstepping=g("ABS_ENABLE") >= 0.5,
        cascade=cascade_gains(store),
        effectiveness=EffectivenessGains(g("ABS_EFF") >= 0.5, g("ABS_EFF_LAM"),
                                         g("ABS_EFF_LAMZ"), g("ABS_EFF_MAX"),
                                         g("ABS_DIST_LAM"), g("ABS_DIST_MAX")),
    )


def cascade_gains(store: "ParamStore") -> CascadeGains:
    """The cascaded PID's gains (ATC_*, PSC_*Z_*) in the units fc.laws.cascaded_pid takes
    (ArduPilot's own)."""
    g = store.get

    def rate(axis: str) -> PidGains:
        n = f"ATC_RAT_{axis}"
        return PidGains(g(f"{n}_P"), g(f"{n}_I"), g(f"{n}_D"), g(f"{n}_IMAX"), g(f"{n}_FLTT"),
                        g(f"{n}_FLTE"), g(f"{n}_FLTD"))
    return CascadeGains(
        roll=rate("RLL"), pitch=rate("PIT"), yaw=rate("YAW"),
        accel_z=PidGains(g("PSC_ACCZ_P"), g("PSC_ACCZ_I"), g("PSC_ACCZ_D"), g("PSC_ACCZ_IMAX"),
                         0.0, g("PSC_ACCZ_FLTE"), 0.0),
        angle_roll_p=g("ATC_ANG_RLL_P"), angle_pitch_p=g("ATC_ANG_PIT_P"),
        angle_yaw_p=g("ATC_ANG_YAW_P"), vel_z_p=g("PSC_VELZ_P"), pos_z_p=g("PSC_POSZ_P"))


def with_feasible_accel_limits(gains: ControllerGains, airframe: Airframe,
                               margin: float = 0.5) -> ControllerGains:
    """Limit the shaped references' accelerations to ``margin`` × what the motors can give.

    Altitude: min(g, T_max/m - g) (zero thrust gives at most g down). Roll/pitch:
    d·2·F_hover / I (one rotor of the pair at zero, the other at twice hover).
    Yaw: Kt·4·F_hover / Iz (one spin direction at zero). This is command-filtered
    backstepping's answer to saturation: ask only for what can be realised, so the
    law's error coordinates stay small and the estimates do not wind up.
    """
    a = airframe
    f_hover = a.weight_n / 4.0
    alt = margin * min(a.gravity_m_s2, a.max_thrust_n / a.mass_kg - a.gravity_m_s2)
    att = margin * a.arm_m * 2.0 * f_hover / max(a.ix_kg_m2, a.iy_kg_m2)
    yaw = margin * a.kt_m * 4.0 * f_hover / a.iz_kg_m2
    return replace(gains, alt_accel_limit_m_s2=alt, att_accel_limit_rad_s2=att,
                   yaw_accel_limit_rad_s2=yaw)
