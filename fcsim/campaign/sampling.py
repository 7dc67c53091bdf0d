"""Sample ``index`` of a campaign: each varied factor drawn from its own stream, seeded by
(campaign seed, index, the factor's name), so a sample is the same whatever else the
campaign varies, on any machine, in any order; and the plant airframe it gives."""
from __future__ import annotations

import zlib
from dataclasses import replace

import numpy as np

from vehicle.airframe import THESIS_AIRFRAME, Airframe

from fcsim.campaign.spec import FACTORS, Campaign


def draw(c: Campaign, index: int) -> dict[str, float]:
    """{factor: value} of sample ``index`` (every factor of FACTORS; 1.0 when not varied)."""
    if not 0 <= index < c.samples:
        raise IndexError(f"sample {index} of a campaign of {c.samples}")
    out = {f: 1.0 for f in FACTORS}
    for name, u in c.vary:
        rng = np.random.default_rng([c.seed, index, zlib.crc32(name.encode())])
        out[name] = u.lo + (u.hi - u.lo) * float(rng.random())
    return out


def airframe_of(sample: dict[str, float], base: Airframe = THESIS_AIRFRAME) -> Airframe:
    """The plant's airframe of a sample: ``base`` with its factors applied."""
    return replace(
        base, mass_kg=base.mass_kg * sample["mass"], ix_kg_m2=base.ix_kg_m2 * sample["ix"],
        iy_kg_m2=base.iy_kg_m2 * sample["iy"], iz_kg_m2=base.iz_kg_m2 * sample["iz"],
        motor_tau_s=base.motor_tau_s * sample["motor_lag"], arm_m=base.arm_m * sample["arm"],
        rotor_kp_scale=tuple(sample[f"kp{i}"] for i in range(1, 5)),
        rotor_kd_scale=tuple(sample[f"kd{i}"] for i in range(1, 5))).validate()
