"""A campaign file (TOML): what varies, which scenarios and controllers fly, how many
samples. Parsed into a frozen ``Campaign``; anything malformed is a ``CampaignError``
that names the key.

    name = "airframes"
    seed = 1
    samples = 200          # sample indices 0 .. samples-1
    chunk = 20             # samples per task (and per result file)
    scenarios = ["takeoff_hover", "step_north"]
    controllers = ["adaptive", "fixed"]

    [vary]                 # factors on the controller's airframe (Table 3-1)
    mass = {rel = 0.3}     # uniform in [0.7, 1.3]
    inertia = {rel = 0.3}  # ix, iy, iz, each its own draw
    kp = {rel = 0.2}       # kp1 .. kp4: each rotor's thrust constant
    kd = {rel = 0.2}       # kd1 .. kd4: each rotor's drag constant
    motor_lag = {range = [1.0, 3.0]}
    arm = {rel = 0.1}
    wind_speed = {range = [0.0, 8.0]}    # m/s, from wind_dir (deg), turbulence (m/s):
    wind_dir = {range = [0.0, 360.0]}    # absolute values (not factors), 0 when not varied
    cg_x = {range = [-0.02, 0.02]}       # m, centre of mass off the frame centre (signed)
    latency = {range = [0, 2]}           # ticks, a whole number drawn from lo..hi
    gyro_bias = {range = [-0.02, 0.02]}  # rad/s, on the laws' rate feedback, each axis
    level_bias = {range = [-2.0, 2.0]}   # deg, on the laws' roll and pitch
    att_noise = {range = [0.0, 0.1]}     # deg, standard deviation (also pos_noise m,
                                         # vel_noise m/s, gyro_noise rad/s)
"""
from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

# what a sample can draw: factors on a field of the plant's airframe (1 when not varied),
# then the world's absolute values (0 when not varied: calm air)
AIRFRAME_FACTORS = ("mass", "ix", "iy", "iz", "kp1", "kp2", "kp3", "kp4", "kd1", "kd2", "kd3",
                    "kd4", "motor_lag", "arm")
WORLD_VALUES = ("wind_speed", "wind_dir", "turbulence")     # m/s, deg (from), m/s
# absolute values of the plant and of the loop (0 when not varied): the centre of mass
# offset (m, FRD), the control-loop latency (ticks), and the errors on the laws' feedback
# (sitl.feedback_errors): rate-gyro biases (rad/s), level biases (deg) and the noise's
# standard deviations (m, m/s, deg, rad/s)
LOOP_VALUES = ("cg_x", "cg_y", "latency", "gyro_bias_x", "gyro_bias_y", "gyro_bias_z",
               "level_bias_roll", "level_bias_pitch", "pos_noise", "vel_noise", "att_noise",
               "gyro_noise")
VALUES = WORLD_VALUES + LOOP_VALUES
SIGNED = ("cg_x", "cg_y", "gyro_bias_x", "gyro_bias_y", "gyro_bias_z", "level_bias_roll",
          "level_bias_pitch")
INTEGER = ("latency",)
LIMITS = {"cg_x": 0.05, "cg_y": 0.05, "latency": 10, "gyro_bias_x": 1.0, "gyro_bias_y": 1.0,
          "gyro_bias_z": 1.0, "level_bias_roll": 20.0, "level_bias_pitch": 20.0,
          "pos_noise": 10.0, "vel_noise": 10.0, "att_noise": 20.0, "gyro_noise": 1.0}
FACTORS = AIRFRAME_FACTORS + VALUES
GROUPS = {"inertia": ("ix", "iy", "iz"), "kp": ("kp1", "kp2", "kp3", "kp4"),
          "kd": ("kd1", "kd2", "kd3", "kd4"), "cg": ("cg_x", "cg_y"),
          "gyro_bias": ("gyro_bias_x", "gyro_bias_y", "gyro_bias_z"),
          "level_bias": ("level_bias_roll", "level_bias_pitch")}
MAX_SAMPLES = 10_000_000


class CampaignError(ValueError):
    """A campaign file that cannot be flown, with the reason."""


@dataclass(frozen=True)
class Uniform:
    """A factor uniform in [lo, hi]."""
    lo: float
    hi: float


@dataclass(frozen=True)
class Campaign:
    name: str
    seed: int
    samples: int
    chunk: int
    scenarios: tuple[str, ...]
    controllers: tuple[str, ...]
    vary: tuple[tuple[str, Uniform], ...]      # in FACTORS order

    def to_dict(self) -> dict:
        """A plain dict that ``parse_campaign`` reads back to an equal Campaign (what a
        task carries to a worker)."""
        return {"name": self.name, "seed": self.seed, "samples": self.samples,
                "chunk": self.chunk, "scenarios": list(self.scenarios),
                "controllers": list(self.controllers),
                "vary": {n: {"range": [u.lo, u.hi]} for n, u in self.vary}}


def _dist(name: str, spec) -> Uniform:
    if not isinstance(spec, dict) or len(spec) != 1 or not set(spec) <= {"rel", "range"}:
        raise CampaignError(f"vary.{name}: give {{rel = r}} or {{range = [lo, hi]}}")
    members = GROUPS.get(name, (name,))
    value = members[0] in VALUES
    if "rel" in spec:
        if value:
            raise CampaignError(f"vary.{name} is a value, not a factor: give {{range = [lo, hi]}}")
        r = spec["rel"]
        if not isinstance(r, (int, float)) or not 0.0 <= r < 1.0:
            raise CampaignError(f"vary.{name}.rel must be a number in [0, 1), got {r!r}")
        return Uniform(1.0 - float(r), 1.0 + float(r))
    rng = spec["range"]
    signed = members[0] in SIGNED
    if (not isinstance(rng, list) or len(rng) != 2
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in rng)
            or not (signed or (0.0 <= rng[0] if value else 0.0 < rng[0])) or rng[0] > rng[1]):
        low = "lo" if signed else "0 <= lo" if value else "0 < lo"
        raise CampaignError(f"vary.{name}.range must be [lo, hi] with {low} <= hi, got {rng!r}")
    limit = LIMITS.get(members[0])
    if limit is not None and max(abs(rng[0]), abs(rng[1])) > limit:
        raise CampaignError(f"vary.{name}.range must lie within ±{limit:g}, got {rng!r}")
    if members[0] in INTEGER and not all(float(x).is_integer() for x in rng):
        raise CampaignError(f"vary.{name}.range must be two whole numbers, got {rng!r}")
    return Uniform(float(rng[0]), float(rng[1]))


def parse_campaign(d: dict, scenarios=(), controllers=()) -> Campaign:
    """The Campaign of a parsed TOML table; ``scenarios``/``controllers``: the names that
    exist (checked when given)."""
    if not isinstance(d, dict):
        raise CampaignError("a campaign is a table")
    known = {"name", "seed", "samples", "chunk", "scenarios", "controllers", "vary"}
    extra = set(d) - known
    if extra:
        raise CampaignError(f"unknown key {sorted(extra)[0]!r} (known: {', '.join(sorted(known))})")

    def integer(key, lo, default=None):
        v = d.get(key, default)
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= MAX_SAMPLES:
            raise CampaignError(f"{key} must be an integer in [{lo}, {MAX_SAMPLES}], got {v!r}")
        return v

    def names(key, allowed):
        v = d.get(key)
        if not isinstance(v, list) or not v or not all(isinstance(x, str) for x in v):
            raise CampaignError(f"{key} must be a non-empty list of names")
        bad = [x for x in v if allowed and x not in allowed]
        if bad:
            raise CampaignError(f"unknown {key[:-1]} {bad[0]!r} (known: {', '.join(allowed)})")
        if len(set(v)) != len(v):
            raise CampaignError(f"{key} names one twice")
        return tuple(v)

    name = d.get("name", "campaign")
    if not isinstance(name, str) or not name:
        raise CampaignError("name must be a non-empty string")
    seed = d.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise CampaignError(f"seed must be a non-negative integer, got {seed!r}")
    samples = integer("samples", 1)
    chunk = integer("chunk", 1, default=min(samples, 50))
    vary_in = d.get("vary", {})
    if not isinstance(vary_in, dict):
        raise CampaignError("vary must be a table")
    vary: dict[str, Uniform] = {}
    for key, spec in vary_in.items():
        if key not in FACTORS and key not in GROUPS:
            raise CampaignError(f"vary.{key}: unknown factor (known: "
                                f"{', '.join((*GROUPS, *FACTORS))})")
        u = _dist(key, spec)
        for member in GROUPS.get(key, (key,)):
            if member in vary:
                raise CampaignError(f"vary.{key}: {member} is varied twice")
            vary[member] = u
    return Campaign(name, seed, samples, chunk, names("scenarios", tuple(scenarios)),
                    names("controllers", tuple(controllers)),
                    tuple((f, vary[f]) for f in FACTORS if f in vary))


def load_campaign(path: str | Path, scenarios=(), controllers=()) -> Campaign:
    try:
        with open(path, "rb") as fh:
            d = tomllib.load(fh)
    except OSError as exc:
        raise CampaignError(f"cannot read {path}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise CampaignError(f"{path}: not TOML: {exc}") from None
    return parse_campaign(d, scenarios, controllers)
