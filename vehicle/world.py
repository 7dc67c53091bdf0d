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

from vehicle.param_spec import I8, I32, ParamSpec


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
)
WORLD_PARAMS = tuple(s.name for s in WORLD_SPECS)
WORLD_DEFAULTS = tuple(float(s.default) for s in WORLD_SPECS)
N_WORLD = len(WORLD_SPECS)
# offsets of the values in a WORLD datagram and in the plant's packed world block
(WP_SPD, WP_DIR, WP_DIR_Z, WP_TURB, WP_TC, WP_TYPE, WP_T_ALT, WP_T_COEF, WP_ENGINE_FAIL,
 WP_ENGINE_MUL, WP_SHOVE_X, WP_SHOVE_Y, WP_SHOVE_Z, WP_SHOVE_TIME, WP_TWIST_X, WP_TWIST_Y,
 WP_TWIST_Z, WP_TWIST_TIME) = range(N_WORLD)
# the one-shot pushes (ArduPilot's add_shove_forces / add_twist_forces): (x, y, z, time) each
PUSHES = (("SIM_SHOVE_TIME", WP_SHOVE_X), ("SIM_TWIST_TIME", WP_TWIST_X))


def engine_scale(values, base=(1.0, 1.0, 1.0, 1.0)) -> tuple[float, float, float, float]:
    """The per-rotor thrust factors a world's SIM_ENGINE_FAIL/SIM_ENGINE_MUL give, on top
    of an airframe's own ``base`` (rotor_kp_scale)."""
    mask, mul = int(values[WP_ENGINE_FAIL]), float(values[WP_ENGINE_MUL])
    return tuple(a * mul if mask >> i & 1 else a for i, a in enumerate(base))
