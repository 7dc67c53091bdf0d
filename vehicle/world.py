"""The simulated world's parameters, shared by the flight controller and the plant.

ArduPilot keeps its SITL's ``SIM_*`` parameters in the vehicle's own parameter table, so
a ground station or a test script sets the wind with PARAM_SET like any parameter. fc-sim
does the same: ``fc.params`` lists these specs (names, units, ranges and defaults as
ArduPilot SITL's), the flight controller never reads them, and the loop hands every
change to the plant over the plant link's WORLD datagram (``vehicle.plant_link``), whose
values are in ``WORLD_PARAMS`` order. The plant's models (``sitl.wind``) say what each
one does.
"""
from __future__ import annotations

# numba: kernel constants (vehicle.jit hashes this file into the kernels' cache key)

from vehicle.param_spec import I8, I16, I32, ParamSpec


WORLD_SPECS = (
    ParamSpec("SIM_WIND_SPD", 0.0, 0.0, 50.0, "m/s", "simulated wind speed"),
    ParamSpec("SIM_WIND_DIR", 180.0, -360.0, 360.0, "deg",
              "direction the simulated wind comes from (true)"),
    ParamSpec("SIM_WIND_DIR_Z", 0.0, -90.0, 90.0, "deg",
              "simulated wind's vertical direction: 0 horizontal, 90 pure updraft"),
    ParamSpec("SIM_WIND_TURB", 0.0, 0.0, 20.0, "m/s",
              "simulated turbulence intensity (Dryden, sigma of the horizontal gusts)"),
    ParamSpec("SIM_WIND_TC", 5.0, 0.0, 100.0, "s",
              "time over which a change of the simulated wind takes effect"),
    ParamSpec("SIM_WIND_T", 0, 0, 2, "-",
              "simulated wind profile below SIM_WIND_T_ALT: 0 square law, 1 none, "
              "2 linear (SIM_WIND_T_COEF)", I8),
    ParamSpec("SIM_WIND_T_ALT", 60.0, 1.0, 10000.0, "m",
              "altitude at which the simulated wind reaches full strength"),
    ParamSpec("SIM_WIND_T_COEF", 0.01, -1.0, 1.0, "1/s",
              "linear wind profile: speed changes by (altitude - SIM_WIND_T_ALT) x this"),
    ParamSpec("SIM_ENGINE_FAIL", 0, 0, 15, "-",
              "mask of the motors (bit 0: motor 1) whose thrust SIM_ENGINE_MUL scales", I32),
    ParamSpec("SIM_ENGINE_MUL", 0.0, 0.0, 1.0, "-",
              "thrust of the motors in SIM_ENGINE_FAIL is multiplied by this factor"),
    ParamSpec("SIM_SHOVE_X", 0.0, -100.0, 100.0, "m/s/s", "acceleration of shove, body x"),
    ParamSpec("SIM_SHOVE_Y", 0.0, -100.0, 100.0, "m/s/s", "acceleration of shove, body y"),
    ParamSpec("SIM_SHOVE_Z", 0.0, -100.0, 100.0, "m/s/s", "acceleration of shove, body z"),
    ParamSpec("SIM_SHOVE_TIME", 0, 0, 60000, "ms",
              "shove for this long from now (back to 0 once done, as ArduPilot)", I32),
    ParamSpec("SIM_TWIST_X", 0.0, -100.0, 100.0, "rad/s/s", "rotational acceleration of twist, x"),
    ParamSpec("SIM_TWIST_Y", 0.0, -100.0, 100.0, "rad/s/s", "rotational acceleration of twist, y"),
    ParamSpec("SIM_TWIST_Z", 0.0, -100.0, 100.0, "rad/s/s", "rotational acceleration of twist, z"),
    ParamSpec("SIM_TWIST_TIME", 0, 0, 60000, "ms",
              "twist for this long from now (back to 0 once done, as ArduPilot)", I32),
    # the sensors (sitl.sensor_models): ArduPilot SITL's names, units and defaults
    ParamSpec("SIM_GYR1_RND", 0.0, 0.0, 100.0, "deg/s",
              "gyro noise amplitude with the motors on, scaled by throttle (uniform)"),
    ParamSpec("SIM_GYR1_BIAS_X", 0.0, -10.0, 10.0, "rad/s", "gyro bias, x"),
    ParamSpec("SIM_GYR1_BIAS_Y", 0.0, -10.0, 10.0, "rad/s", "gyro bias, y"),
    ParamSpec("SIM_GYR1_BIAS_Z", 0.0, -10.0, 10.0, "rad/s", "gyro bias, z"),
    ParamSpec("SIM_ACC1_RND", 0.0, 0.0, 100.0, "m/s/s",
              "accelerometer noise amplitude with the motors on (uniform)"),
    ParamSpec("SIM_ACC1_BIAS_X", 0.0, -10.0, 10.0, "m/s/s", "accelerometer bias, x"),
    ParamSpec("SIM_ACC1_BIAS_Y", 0.0, -10.0, 10.0, "m/s/s", "accelerometer bias, y"),
    ParamSpec("SIM_ACC1_BIAS_Z", 0.0, -10.0, 10.0, "m/s/s", "accelerometer bias, z"),
    ParamSpec("SIM_DRIFT_SPEED", 0.05, 0.0, 10.0, "deg/s/min",
              "gyro drift rate of change (a triangle wave on every axis)"),
    ParamSpec("SIM_DRIFT_TIME", 5.0, 0.0, 1000.0, "min", "gyro drift: period of one full cycle"),
    ParamSpec("SIM_INS_THR_MIN", 0.1, 0.0, 1.0, "-",
              "throttle above which the IMU noise of the motors (SIM_*_RND) applies"),
    ParamSpec("SIM_BARO_RND", 0.2, 0.0, 100.0, "m", "barometer noise amplitude (uniform)"),
    ParamSpec("SIM_BARO_DRIFT", 0.0, -10.0, 10.0, "m/s", "barometer altitude drift rate"),
    ParamSpec("SIM_BARO_DISABLE", 0, 0, 1, "-", "1: the barometer stops reporting", I8),
    ParamSpec("SIM_BARO_GLITCH", 0.0, -10000.0, 10000.0, "m",
              "barometer glitch: altitude offset"),
    ParamSpec("SIM_GPS1_ENABLE", 1, 0, 1, "-", "0: the GPS loses its fix and stops", I8),
    ParamSpec("SIM_GPS1_LAG_MS", 100, 0, 250, "ms", "GPS lag", I16),
    ParamSpec("SIM_GPS1_HZ", 5, 1, 20, "Hz", "GPS update rate", I8),
    ParamSpec("SIM_GPS1_NUMSATS", 10, 0, 50, "-", "number of satellites the GPS has in view",
              I8),
    ParamSpec("SIM_GPS1_NOISE", 0.0, 0.0, 100.0, "m",
              "amplitude of the GPS altitude error (a slow sine, as ArduPilot)"),
    ParamSpec("SIM_GPS1_GLTCH_X", 0.0, -1.0, 1.0, "deg", "GPS glitch: latitude offset"),
    ParamSpec("SIM_GPS1_GLTCH_Y", 0.0, -1.0, 1.0, "deg", "GPS glitch: longitude offset"),
    ParamSpec("SIM_GPS1_GLTCH_Z", 0.0, -1000.0, 1000.0, "m", "GPS glitch: altitude offset"),
    ParamSpec("SIM_GPS1_VERR_X", 0.0, 0.0, 100.0, "m/s", "GPS velocity error amplitude, north"),
    ParamSpec("SIM_GPS1_VERR_Y", 0.0, 0.0, 100.0, "m/s", "GPS velocity error amplitude, east"),
    ParamSpec("SIM_GPS1_VERR_Z", 0.0, 0.0, 100.0, "m/s", "GPS velocity error amplitude, down"),
    ParamSpec("SIM_GPS1_ACC", 0.3, 0.0, 100.0, "m",
              "the GPS's reported horizontal and vertical accuracy (hAcc, vAcc)"),
    ParamSpec("SIM_GPS1_JAM", 0, 0, 1, "-",
              "1: GPS jamming (ArduPilot's SIM_GPS::simulate_jamming: the fix lost for 1-6 s, "
              "then a position wandering in 200 m steps and flickering satellites, fix, "
              "velocity and accuracies)", I8),
    ParamSpec("SIM_MAG_RND", 0.0, 0.0, 10000.0, "mGauss", "compass noise amplitude (uniform)"),
    ParamSpec("SIM_OPOS_LAT", -35.363261, -90.0, 90.0, "deg",
              "latitude of the simulation's origin (fc-sim --home sets it)"),
)
WORLD_PARAMS = tuple(s.name for s in WORLD_SPECS)
WORLD_DEFAULTS = tuple(float(s.default) for s in WORLD_SPECS)
N_WORLD = len(WORLD_SPECS)
# offsets of the values in a WORLD datagram and in the plant's packed world block
(WP_SPD, WP_DIR, WP_DIR_Z, WP_TURB, WP_TC, WP_TYPE, WP_T_ALT, WP_T_COEF, WP_ENGINE_FAIL,
 WP_ENGINE_MUL, WP_SHOVE_X, WP_SHOVE_Y, WP_SHOVE_Z, WP_SHOVE_TIME, WP_TWIST_X, WP_TWIST_Y,
 WP_TWIST_Z, WP_TWIST_TIME,
 WP_GYR_RND, WP_GYR_BIAS, _, _, WP_ACC_RND, WP_ACC_BIAS, _, _, WP_DRIFT_SPEED, WP_DRIFT_TIME,
 WP_INS_THR_MIN, WP_BARO_RND, WP_BARO_DRIFT, WP_BARO_DISABLE, WP_BARO_GLITCH, WP_GPS_ENABLE,
 WP_GPS_LAG_MS, WP_GPS_HZ, WP_GPS_NUMSATS, WP_GPS_NOISE, WP_GPS_GLTCH, _, _, WP_GPS_VERR, _, _,
 WP_GPS_ACC, WP_GPS_JAM, WP_MAG_RND, WP_OPOS_LAT) = range(N_WORLD)
del _

# The earth's magnetic field the simulated compass reads (and the estimator expects): at
# ArduPilot's default SITL home (CMAC, -35.363 149.165) from ArduPilot's AP_Declination
# tables, held everywhere (a simplification: docs/plant.md)
MAG_INTENSITY_GAUSS = 0.580
MAG_DECLINATION_DEG = 12.80
MAG_INCLINATION_DEG = -65.77
EARTH_RADIUS_M = 6378137.0      # WGS-84 equatorial: the GPS glitch's degrees in metres
# the one-shot pushes (ArduPilot's add_shove_forces / add_twist_forces): (x, y, z, time) each
PUSHES = (("SIM_SHOVE_TIME", WP_SHOVE_X), ("SIM_TWIST_TIME", WP_TWIST_X))


def engine_scale(values, base=(1.0, 1.0, 1.0, 1.0)) -> tuple[float, float, float, float]:
    """The per-rotor thrust factors a world's SIM_ENGINE_FAIL/SIM_ENGINE_MUL give, on top
    of an airframe's own ``base`` (rotor_kp_scale)."""
    mask, mul = int(values[WP_ENGINE_FAIL]), float(values[WP_ENGINE_MUL])
    return tuple(a * mul if mask >> i & 1 else a for i, a in enumerate(base))
