"""A campaign sample as an ``fc-sim`` flight, to look at over MAVLink: the files fc-sim
needs and the command that flies them.

    DIR/plant.toml      the sample's airframe (``--plant-airframe``; the controller keeps
                        Table 3-1)
    DIR/params.parm     the controller's parameters and the sample's world (``--params``)
    DIR/scenario.json   the scenario's setpoints as GUIDED commands (``--scenario``)

It is the same airframe, controller and world, not the same flight: fc-sim flies the whole
vehicle (its estimator on the plant's sensors, the commander's GUIDED take-off and targets,
the mixer's limits), where the campaign's loop flies the laws on the true state. What fc-sim
has no counterpart for is listed in ``Replay.not_replayed`` (the loop's latency, the level
bias and the noise on the laws' feedback; a gyro bias becomes the plant's SIM_GYR1_BIAS_*,
which the estimator then sees).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, fields
from pathlib import Path

from fcsim.campaign.flight import (ALT_M, CONTROLLERS, GUST_M_S, GUST_TC_S, LEG_S, SCENARIOS,
                                   SQUARE, STEP_M, STEP_T_S)
from fcsim.campaign.sampling import airframe_of, world_of
from fcsim.param_storage import save_params
from vehicle.airframe import ROTOR_SCALE_FIELDS
from vehicle.world import WORLD_DEFAULTS, WORLD_PARAMS

# the scenario's time 0: GUIDED at 0.5 s, arm at 3 s (the estimator is ready about 1-2 s
# after the start; before, ArduCopter's pre-arm check refuses), take off at 3.5 s
TAKEOFF_T_S = 3.5
LOOP_ONLY = ("latency", "level_bias_roll", "level_bias_pitch", "pos_noise", "vel_noise",
             "att_noise", "gyro_noise")


@dataclass(frozen=True)
class Replay:
    folder: Path
    command: str
    duration_s: float
    not_replayed: tuple[str, ...]     # the sample's values fc-sim has no counterpart for


def _commands(scenario: str) -> list[dict]:
    t0 = TAKEOFF_T_S
    out = [{"t": 0.5, "cmd": "mode", "mode": "GUIDED"}, {"t": t0 - 0.5, "cmd": "arm"},
           {"t": t0, "cmd": "takeoff", "alt": ALT_M}]
    if scenario == "step_north":
        out.append({"t": t0 + STEP_T_S, "cmd": "goto", "ned": [STEP_M, 0.0, -ALT_M], "yaw": 0.0})
    elif scenario == "square":
        for leg, (n, e) in enumerate(SQUARE[1:]):
            out.append({"t": t0 + STEP_T_S + leg * LEG_S, "cmd": "goto", "ned": [n, e, -ALT_M],
                        "yaw": 0.0})
    out.append({"t": t0 + SCENARIOS[scenario].duration_s, "cmd": "land"})
    return out


def write_flight(folder: str | Path, sample: dict[str, float], scenario: str, controller: str,
                 seed: int = 0) -> Replay:
    """Write the three files into ``folder`` (made if missing); ValueError for a scenario
    fc-sim cannot fly as a vehicle (the thesis §5.5 cases fly the attitude laws alone)."""
    sc = SCENARIOS[scenario]
    overrides = CONTROLLERS[controller]
    if sc.case is not None or overrides is None:
        raise ValueError(f"{scenario} with {controller} flies the laws alone (no position "
                         "loop, no commander): fc-sim cannot fly it as a vehicle")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    af = airframe_of(sample)
    lines = ["# a campaign sample's plant airframe (fcsim/campaign/replay.py)", "[airframe]"]
    for f in fields(af):
        v = getattr(af, f.name)
        lines.append(f"{f.name} = {list(v)!r}" if f.name in ROTOR_SCALE_FIELDS
                     else f"{f.name} = {float(v)!r}")
    (folder / "plant.toml").write_text("\n".join(lines) + "\n", encoding="utf-8")
    params = {k: float(v) for k, v in overrides.items()}
    world = None
    if scenario == "gust":
        world = world_of(dict(sample, wind_speed=GUST_M_S), SIM_WIND_TC=GUST_TC_S)
    elif sc.windy:
        world = world_of(sample)
    if world is not None:
        params.update({n: v for n, v, d in zip(WORLD_PARAMS, world, WORLD_DEFAULTS) if v != d})
    for axis in ("x", "y", "z"):
        if sample[f"gyro_bias_{axis}"] != 0.0:
            params[f"SIM_GYR1_BIAS_{axis.upper()}"] = sample[f"gyro_bias_{axis}"]
    save_params(folder / "params.parm", params)
    (folder / "scenario.json").write_text(json.dumps(_commands(scenario), indent=1) + "\n",
                                          encoding="utf-8")
    duration = TAKEOFF_T_S + sc.duration_s + 20.0     # and the landing (LAND_SPEED 0.5 m/s)
    command = (f"fc-sim --plant-airframe {folder / 'plant.toml'} --params "
               f"{folder / 'params.parm'} --scenario {folder / 'scenario.json'} --seed {seed} "
               f"--no-param-store --duration {duration:g}")
    missing = tuple(k for k in LOOP_ONLY if sample[k] != 0.0)
    return Replay(folder, command, duration, missing)
