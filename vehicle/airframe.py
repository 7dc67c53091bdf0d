"""Airframe parameters: thesis Table 3-1 in consistent SI units, plus motor limits.

The printed units of Table 3-1 are wrong (see ``docs/control.md``, "Departures");
the values are used as printed with the units below. Motor limits and the motor
time constant are not in the thesis; they are this project's choice, justified in
``docs/plant.md``.

Users edit a copy of ``airframe_thesis.toml`` and load it with ``load_airframe``.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, fields, replace
from pathlib import Path

DEFAULT_AIRFRAME_FILE = Path(__file__).with_name("airframe_thesis.toml")
# what fc-sim's plant flies when no airframe is named: Table 3-1 with the rotor drag it
# leaves out (docs/plant.md, "Wind, turbulence and drag"); the controller keeps Table 3-1
DEFAULT_PLANT_AIRFRAME_FILE = Path(__file__).with_name("airframe_thesis_rotor_drag.toml")


@dataclass(frozen=True, slots=True)
class Airframe:
    """Physical parameters of the quadrotor. Every field SI, unit in the name."""

    mass_kg: float = 0.486                 # m, Table 3-1 (486 g)
    arm_m: float = 0.25                    # d, Table 3-1 (25 cm): rotor to centre of mass
    kp_n_s2_rad2: float = 2.9842e-5        # Kp, thrust coefficient, F = Kp·ω², N/(rad/s)²
    kd_nm_s2_rad2: float = 3.232e-7        # Kd, rotor drag-torque coefficient, N·m/(rad/s)²
    ix_kg_m2: float = 3.8278e-3            # Ix, Table 3-1
    iy_kg_m2: float = 3.8288e-3            # Iy, Table 3-1
    iz_kg_m2: float = 7.6566e-3            # Iz, Table 3-1
    jr_kg_m2: float = 2.8385e-5            # Jr, rotor inertia, Table 3-1
    kfax_nm_s2_rad2: float = 5.567e-4      # Kfax, aerodynamic friction torque, N·m/(rad/s)²
    kfay_nm_s2_rad2: float = 5.567e-4      # Kfay
    kfaz_nm_s2_rad2: float = 6.354e-4      # Kfaz (Table 3-1; the MATLAB listing's 6.534e-4 is a typo)
    kftx_n_s_m: float = 5.567e-4           # Kftx, translational drag, N/(m/s)
    kfty_n_s_m: float = 5.567e-4           # Kfty
    kftz_n_s_m: float = 6.354e-4           # Kftz
    gravity_m_s2: float = 9.81             # g (the MATLAB listing uses 9.8)
    omega_min_rad_s: float = 0.0           # lowest rotor speed the ESC holds while armed, rad/s
    omega_max_rad_s: float = 400.0         # highest rotor speed, rad/s (thrust/weight = 4)
    motor_tau_s: float = 0.02              # first-order motor time constant, s
    # rotor (momentum) drag: F = -k_rd·Σ|ω_i|·(air velocity across the discs), N per
    # (m/s)·(rad/s) = kg/rad, at the rotor plane rotor_height_m above the centre of mass
    # (sitl.models.rigid_body); Table 3-1 has none (0)
    rotor_drag_kg_rad: float = 0.0
    rotor_height_m: float = 0.0
    # per-rotor factors on Kp and Kd (motor order 1..4): a plant property, e.g. a weak
    # motor or a worn prop; the controller's model has none (its mixer refuses them)
    rotor_kp_scale: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    rotor_kd_scale: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    # centre of mass off the frame's centre (FRD body axes, m): a plant property, e.g. a
    # battery mounted forward; the rotor arms are measured from the frame centre and the
    # inertias are about the centre of mass. The controller's model has none (its mixer
    # refuses it)
    cg_x_m: float = 0.0
    cg_y_m: float = 0.0

    @property
    def kt_m(self) -> float:
        """Kt = Kd/Kp, yaw torque per newton of rotor thrust, m (ERRATA eq. 3-11)."""
        return self.kd_nm_s2_rad2 / self.kp_n_s2_rad2

    @property
    def weight_n(self) -> float:
        return self.mass_kg * self.gravity_m_s2

    @property
    def hover_omega_rad_s(self) -> float:
        """ω_hover = sqrt(m·g / (4·Kp)) ≈ 200 rad/s for Table 3-1."""
        return math.sqrt(self.weight_n / (4.0 * self.kp_n_s2_rad2))

    @property
    def max_thrust_n(self) -> float:
        """Thrust of the four rotors at omega_max (the per-rotor Kp factors included), N."""
        return sum(self.rotor_kp_scale) * self.kp_n_s2_rad2 * self.omega_max_rad_s**2

    @property
    def uniform_rotors(self) -> bool:
        """True when every rotor has the airframe's Kp and Kd (no per-rotor factor) and the
        centre of mass is the frame's centre."""
        return (self.rotor_kp_scale == UNIFORM and self.rotor_kd_scale == UNIFORM
                and self.cg_x_m == 0.0 and self.cg_y_m == 0.0)

    def validate(self) -> "Airframe":
        """Raise ValueError unless every field is finite and physically possible."""
        for name in ROTOR_SCALE_FIELDS:
            v = getattr(self, name)
            if not (isinstance(v, tuple) and len(v) == 4
                    and all(isinstance(x, (int, float)) and math.isfinite(x) and x > 0.0
                            for x in v)):
                raise ValueError(f"airframe field {name} must be 4 finite numbers > 0 "
                                 f"(motors 1..4), got {v!r}")
        for f in fields(self):
            if f.name in ROTOR_SCALE_FIELDS:
                continue
            v = getattr(self, f.name)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"airframe field {f.name} must be a finite number, got {v!r}")
        positive = ("mass_kg", "arm_m", "kp_n_s2_rad2", "kd_nm_s2_rad2", "ix_kg_m2",
                    "iy_kg_m2", "iz_kg_m2", "gravity_m_s2", "omega_max_rad_s")
        for name in positive:
            if getattr(self, name) <= 0.0:
                raise ValueError(f"airframe field {name} must be > 0, got {getattr(self, name)}")
        for f in fields(self):
            if (f.name not in ROTOR_SCALE_FIELDS and f.name not in SIGNED_FIELDS
                    and getattr(self, f.name) < 0.0):
                raise ValueError(f"airframe field {f.name} must be >= 0")
        if math.hypot(self.cg_x_m, self.cg_y_m) >= 0.5 * self.arm_m:
            raise ValueError("the centre of mass (cg_x_m, cg_y_m) must lie within half the "
                             "arm of the frame's centre")
        if self.omega_min_rad_s >= self.omega_max_rad_s:
            raise ValueError("omega_min_rad_s must be below omega_max_rad_s")
        if self.max_thrust_n <= self.weight_n:
            raise ValueError("omega_max_rad_s gives less thrust than the weight: cannot hover")
        return self


UNIFORM = (1.0, 1.0, 1.0, 1.0)
ROTOR_SCALE_FIELDS = ("rotor_kp_scale", "rotor_kd_scale")
SIGNED_FIELDS = ("cg_x_m", "cg_y_m")
THESIS_AIRFRAME = Airframe()


def load_airframe(path: str | Path | None = None) -> Airframe:
    """Read an airframe TOML file (``[airframe]`` table, field names as in ``Airframe``).

    Unknown keys are an error (a typo must not silently fall back to a default).
    """
    if path is None:
        path = DEFAULT_AIRFRAME_FILE
    with open(path, "rb") as fh:
        data = tomllib.load(fh)
    table = data.get("airframe", data)
    known = {f.name for f in fields(Airframe)}
    unknown = set(table) - known
    if unknown:
        raise ValueError(f"{path}: unknown airframe keys {sorted(unknown)}; known: {sorted(known)}")
    values = {}
    for k, v in table.items():
        if k in ROTOR_SCALE_FIELDS:
            if not isinstance(v, list) or not all(isinstance(x, (int, float)) for x in v):
                raise ValueError(f"{path}: {k} must be a list of 4 numbers (motors 1..4), "
                                 f"got {v!r}")
            values[k] = tuple(float(x) for x in v)
        elif isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ValueError(f"{path}: {k} must be a number, got {v!r}")
        else:
            values[k] = float(v)
    try:
        return replace(Airframe(), **values).validate()
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
