"""Frozen, slotted dataclasses built without their generated ``__init__``.

``slot_setters(cls, names)`` gives the slot descriptors' setters of such a class, so a
hot path can fill a new object's slots directly (``object.__new__`` plus the setters):
a frozen dataclass's ``__init__`` goes through ``object.__setattr__`` per field and costs
about twice as much. ``new_vehicle_state`` and ``new_sensor_sample`` are the positional
constructors of ``vehicle.types.VehicleState`` and ``SensorSample`` built so (the plant
link's decode, the plant's readers, the estimator); ``fc.laws.tick`` builds its
MotorCommand so. The objects are the same (type, fields, equality, hash, repr); if a
class changes its fields, the plain constructor is used.
"""
from __future__ import annotations

from dataclasses import fields

from vehicle.types import SensorSample, VehicleState


def slot_setters(cls, names: tuple[str, ...]):
    """The slot descriptors' setters of the frozen, slotted dataclass ``cls``, or None if
    it no longer has exactly the fields ``names`` (as slots) and no ``__post_init__``."""
    if (tuple(f.name for f in fields(cls)) != names or getattr(cls, "__slots__", None) != names
            or hasattr(cls, "__post_init__")):
        return None
    return [getattr(cls, n).__set__ for n in names]


# Positional constructors of VehicleState and SensorSample that fill the slots directly
# (object.__new__ + the slot descriptors): the generated __init__ of a frozen dataclass
# goes through object.__setattr__ per field and costs about twice as much. The result
# is the same object (type, fields, equality, hash, repr). If the classes change, the
# plain constructors are used.
_new = object.__new__
_vs = slot_setters(VehicleState, ("time_s", "pos_ned_m", "vel_ned_m_s", "euler_rad",
                                   "rates_b_rad_s", "rotor_omega_rad_s", "on_ground"))
_ss = slot_setters(SensorSample, ("time_s", "pos_ned_m", "vel_ned_m_s", "euler_rad",
                                   "gyro_b_rad_s", "accel_b_m_s2", "rotor_omega_rad_s",
                                   "on_ground", "battery_v", "battery_a", "battery_used_mah",
                                   "sensors"))
if _vs is None:
    new_vehicle_state = VehicleState
else:
    _v0, _v1, _v2, _v3, _v4, _v5, _v6 = _vs

    def new_vehicle_state(time_s, pos_ned_m, vel_ned_m_s, euler_rad, rates_b_rad_s,
                          rotor_omega_rad_s, on_ground) -> VehicleState:
        """VehicleState(...) (all seven fields, positional), built without its __init__."""
        o = _new(VehicleState)
        _v0(o, time_s)
        _v1(o, pos_ned_m)
        _v2(o, vel_ned_m_s)
        _v3(o, euler_rad)
        _v4(o, rates_b_rad_s)
        _v5(o, rotor_omega_rad_s)
        _v6(o, on_ground)
        return o
if _ss is None:
    new_sensor_sample = SensorSample
else:
    _s0, _s1, _s2, _s3, _s4, _s5, _s6, _s7, _s8, _s9, _s10, _s11 = _ss

    def new_sensor_sample(time_s, pos_ned_m, vel_ned_m_s, euler_rad, gyro_b_rad_s,
                          accel_b_m_s2, rotor_omega_rad_s, on_ground, battery_v, battery_a,
                          battery_used_mah, sensors=()) -> SensorSample:
        """SensorSample(...) (all twelve fields, positional), built without its __init__."""
        o = _new(SensorSample)
        _s0(o, time_s)
        _s1(o, pos_ned_m)
        _s2(o, vel_ned_m_s)
        _s3(o, euler_rad)
        _s4(o, gyro_b_rad_s)
        _s5(o, accel_b_m_s2)
        _s6(o, rotor_omega_rad_s)
        _s7(o, on_ground)
        _s8(o, battery_v)
        _s9(o, battery_a)
        _s10(o, battery_used_mah)
        _s11(o, sensors)
        return o
