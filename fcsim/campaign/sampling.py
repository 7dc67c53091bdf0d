"""Sample ``index`` of a campaign: each varied factor drawn from its own stream, seeded by
(campaign seed, index, the factor's name), so a sample is the same whatever else the
campaign varies, on any machine, in any order; and the plant airframe it gives."""
from __future__ import annotations

import zlib
from dataclasses import replace

import numpy as np

from vehicle.airframe import DEFAULT_PLANT_AIRFRAME_FILE, Airframe, load_airframe
from vehicle.world import WORLD_DEFAULTS, WORLD_PARAMS

from fcsim.campaign.spec import AIRFRAME_FACTORS, FACTORS, WORLD_VALUES, Campaign

# the airframe the factors scale: fc-sim's default plant (Table 3-1 with the rotor drag it
# leaves out, which the wind acts through); the controller believes Table 3-1
BASE_AIRFRAME = load_airframe(DEFAULT_PLANT_AIRFRAME_FILE)


def draw(c: Campaign, index: int) -> dict[str, float]:
    """{factor: value} of sample ``index`` (every factor of FACTORS; 1.0 when not varied)."""
    if not 0 <= index < c.samples:
        raise IndexError(f"sample {index} of a campaign of {c.samples}")
    out = {f: (0.0 if f in WORLD_VALUES else 1.0) for f in FACTORS}
    for name, u in c.vary:
        rng = np.random.default_rng([c.seed, index, zlib.crc32(name.encode())])
        out[name] = u.lo + (u.hi - u.lo) * float(rng.random())
    return out


def airframe_of(sample: dict[str, float], base: Airframe = BASE_AIRFRAME) -> Airframe:
    """The plant's airframe of a sample: ``base`` with its factors applied."""
    return replace(
        base, mass_kg=base.mass_kg * sample["mass"], ix_kg_m2=base.ix_kg_m2 * sample["ix"],
        iy_kg_m2=base.iy_kg_m2 * sample["iy"], iz_kg_m2=base.iz_kg_m2 * sample["iz"],
        motor_tau_s=base.motor_tau_s * sample["motor_lag"], arm_m=base.arm_m * sample["arm"],
        rotor_kp_scale=tuple(sample[f"kp{i}"] for i in range(1, 5)),
        rotor_kd_scale=tuple(sample[f"kd{i}"] for i in range(1, 5))).validate()


def world_of(sample: dict[str, float]) -> tuple[float, ...] | None:
    """The SIM_* parameters of a sample's world (vehicle.world order), None in calm air:
    SIM_WIND_SPD, SIM_WIND_DIR, SIM_WIND_TURB, and SIM_WIND_T 1 (no altitude profile: the
    drawn speed blows at the flight's height)."""
    if all(sample[v] == 0.0 for v in WORLD_VALUES):
        return None
    w = dict(zip(WORLD_PARAMS, WORLD_DEFAULTS))
    w.update(SIM_WIND_SPD=sample["wind_speed"], SIM_WIND_DIR=sample["wind_dir"],
             SIM_WIND_TURB=sample["turbulence"], SIM_WIND_T=1.0)
    return tuple(float(w[n]) for n in WORLD_PARAMS)


__all__ = ["AIRFRAME_FACTORS", "BASE_AIRFRAME", "airframe_of", "draw", "world_of"]
