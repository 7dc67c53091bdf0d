"""What the flight controller reports each tick: the snapshot the MAVLink bridge encodes.

Plain SI types; the bridge converts to MAVLink units (degE7, mm, cm/s, cdeg, PWM).
"""
from __future__ import annotations

import dataclasses
import enum
from dataclasses import dataclass, field

from fc.commands import FlightMode
from fc.laws.estimates import AdaptiveEstimates
from vehicle.types import ControlOutput, MixerLimits, SensorSample, Vec3, Vec4


class LandedState(enum.IntEnum):
    """MAV_LANDED_STATE numbers."""

    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class SystemStatus(enum.IntEnum):
    """MAV_STATE numbers."""

    BOOT = 1
    CALIBRATING = 2
    STANDBY = 3
    ACTIVE = 4
    CRITICAL = 5
    EMERGENCY = 6
    POWEROFF = 7


class Severity(enum.IntEnum):
    """MAV_SEVERITY numbers."""

    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6
    DEBUG = 7


@dataclass(frozen=True, slots=True)
class StatusText:
    severity: Severity
    text: str


@dataclass(frozen=True, slots=True)
class LoopTiming:
    """Timing of the fixed-rate loop (wall clock), measured by the runner."""

    ticks: int = 0
    missed_deadlines: int = 0        # ticks that started more than one period late
    period_mean_s: float = 0.0       # mean wall time between tick starts
    lateness_median_s: float = 0.0
    lateness_p99_s: float = 0.0
    lateness_max_s: float = 0.0
    plant_retransmits: int = 0


@dataclass(frozen=True, slots=True)
class FlightStatus:
    """One tick's snapshot for telemetry."""

    time_s: float                      # simulation time of the sample, s
    armed: bool
    mode: FlightMode
    landed: LandedState
    system_status: SystemStatus
    sample: SensorSample               # the state estimate the controller used
    home_ned_m: Vec3
    control: ControlOutput
    motor_omega_rad_s: Vec4            # commanded rotor speeds, rad/s
    limits: MixerLimits
    prearm_ok: bool
    prearm_reason: str
    plant_link_ok: bool
    target_pos_ned_m: Vec3 | None = None
    target_yaw_rad: float | None = None
    estimates: AdaptiveEstimates = field(default_factory=AdaptiveEstimates)
    timing: LoopTiming = field(default_factory=LoopTiming)
    speed_m_s: float = 5.0             # current horizontal speed target
    mission_count: int = 0             # items in the stored mission (excluding home)
    mission_current: int = 0           # seq of the current mission item (0: none)
    battery_remaining_pct: int = -1    # from BATT_CAPACITY and the charge used (-1: unknown)
    failsafe: str = ""                 # active failsafes, e.g. "gcs,battery" ("" none)
    fence_enabled: bool = False
    mission_finished: bool = False     # the last mission item was completed
    mission_state: int | None = None   # MISSION_CURRENT.mission_state (None: derive it)
    truth: SensorSample | None = None  # the simulator's ideal sample (SIMSTATE), None: unknown
    nav: object = None                 # the estimator's EstimatorStatus (None: not flying on it)
    wind_ned_m_s: Vec3 = (0.0, 0.0, 0.0)   # the FC's wind estimate (WIND), NED m/s


def fast_frozen_init(cls):
    """Give a frozen, slotted dataclass an ``__init__`` that stores through the slot descriptors.

    The generated frozen ``__init__`` calls ``object.__setattr__`` once per field (about
    0.2 µs each); the slots' own ``__set__`` is about half that. Same signature, same
    defaults and default factories; everything else (eq, hash, repr, frozen
    ``__setattr__``, ``dataclasses.replace``) is the dataclass's.
    """
    fields = dataclasses.fields(cls)
    ns: dict[str, object] = {"_MISSING": dataclasses.MISSING}
    params, body = [], []
    for f in fields:
        ns["_set_" + f.name] = cls.__dict__[f.name].__set__
        if f.default is not dataclasses.MISSING:
            ns["_dflt_" + f.name] = f.default
            params.append(f"{f.name}=_dflt_{f.name}")
        elif f.default_factory is not dataclasses.MISSING:
            ns["_fact_" + f.name] = f.default_factory
            params.append(f"{f.name}=_MISSING")
            body.append(f"    if {f.name} is _MISSING:\n        {f.name} = _fact_{f.name}()")
        else:
            params.append(f.name)
        body.append(f"    _set_{f.name}(self, {f.name})")
    exec(f"def __init__(self, {', '.join(params)}):\n" + "\n".join(body), ns)
    init = ns["__init__"]
    init.__qualname__ = f"{cls.__qualname__}.__init__"
    init.__doc__ = cls.__init__.__doc__
    cls.__init__ = init
    return cls


fast_frozen_init(FlightStatus)     # built every few ticks by the flight loop
