"""Wire codec of the flight-controller <-> plant lockstep link (spec: ``docs/plant_link.md``).

Pure functions, no sockets: ``fc.runtime.plant_port`` (FC side) and ``sitl.server`` (plant
side) both use them, so the two ends share one layout and neither imports the other.

Every datagram is a fixed little-endian ``struct`` layout::

    header  magic u32 = 0x51445354, version u16 = 5, msg_type u16, frame u64   (16 bytes)
    SERVO   header + dt_s f64 + omega_rad_s 4×f64 + flags u32                  (60 bytes)
    STATE   header + 59×f64 (true VehicleState, then SensorSample incl. the
            battery monitor: V, A, mAh used; NaN = no monitor; then the raw
            sensors, ``vehicle.sensor_layout``; NaN = none) + flags u32       (492 bytes)

Version 2 added the battery fields to STATE; a datagram of any other version
(e.g. a version-1 peer) is rejected with LinkError("version mismatch ...").
    HELLO   header                                                              (16 bytes)
    BYE     header                                                              (16 bytes)
    WORLD   header + the simulated world's parameters, N_WORLD×f64 in
            ``vehicle.world.WORLD_PARAMS`` order (SIM_WIND_*, SIM_ENGINE_*,
            SIM_SHOVE_*, SIM_TWIST_*, the sensors' SIM_*)                      (400 bytes)

Version 3 added WORLD (FC -> plant, answered like HELLO with the current STATE once
applied); version 4 the raw sensors to STATE and their SIM_* to WORLD; version 5 the
GPS's reported accuracies to STATE and SIM_GPS1_ACC, SIM_GPS1_JAM to WORLD; a peer of
another version is rejected at its first datagram.

Frames: NED world, FRD body, ZYX Euler angles (``vehicle.types``). Rotor speeds in
rad/s in the motor order of ``vehicle.geometry``.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from vehicle.types import SensorSample, Vec4, VehicleState
from vehicle.sensor_layout import N_SENSORS
from vehicle.slot_new import new_sensor_sample, new_vehicle_state, slot_setters
from vehicle.world import N_WORLD

MAGIC = 0x51445354          # b"TSDQ" little-endian: "QDST", quadrotor state
VERSION = 5                 # 2: battery in STATE; 3: WORLD; 4: raw sensors in STATE;
                            # 5: GPS accuracies in STATE, SIM_GPS1_ACC/JAM in WORLD

MSG_SERVO = 1               # FC -> plant
MSG_STATE = 2               # plant -> FC
MSG_HELLO = 3               # FC -> plant
MSG_BYE = 5                 # FC -> plant (4 is reserved)
MSG_WORLD = 6               # FC -> plant

STATE_FLAG_ON_GROUND = 0x1  # STATE flags bit 0

_HEADER = struct.Struct("<IHHQ")
_SERVO = struct.Struct("<IHHQ5dI")
_STATE = struct.Struct(f"<IHHQ{35 + N_SENSORS}dI")
_WORLD = struct.Struct(f"<IHHQ{N_WORLD}d")

HEADER_SIZE = _HEADER.size  # 16
SERVO_SIZE = _SERVO.size    # 60
STATE_SIZE = _STATE.size    # 492
WORLD_SIZE = _WORLD.size    # 400
MAX_DATAGRAM = 512          # receive buffer large enough for every message

_HELLO_BYTES = _HEADER.pack(MAGIC, VERSION, MSG_HELLO, 0)
_unpack_header = _HEADER.unpack_from
_unpack_state = _STATE.unpack_from
_unpack_servo = _SERVO.unpack_from
_BYE_BYTES = _HEADER.pack(MAGIC, VERSION, MSG_BYE, 0)
_isfinite = math.isfinite


def _all_finite(values) -> bool:
    """True if every value is finite: one sum on the common path, exact when it overflows."""
    return _isfinite(sum(values)) or all(map(_isfinite, values))

_nan = math.nan


# The 56 float64 values of STATE start at byte 16; the u32 flags follow them. The raw
# sensors are the last N_SENSORS values, from SENSORS_INDEX.
STATE_VALUES_OFFSET = HEADER_SIZE   # 16
SENSORS_INDEX = 35
STATE_VALUE_COUNT = SENSORS_INDEX + N_SENSORS   # 59
STATE_FLAGS_OFFSET = HEADER_SIZE + 8 * STATE_VALUE_COUNT  # 488
_FRAME = struct.Struct("<Q")


def sensors_of(v: tuple) -> tuple:
    """The raw sensor block of STATE's values ``v`` (from SENSORS_INDEX), or () when the
    plant has none (NaN there: the thesis model's plant)."""
    s = v[SENSORS_INDEX:SENSORS_INDEX + N_SENSORS]
    return s if s and s[0] == s[0] else ()


def state_from_values(v: tuple, on_ground: bool) -> VehicleState:
    """The VehicleState of STATE's 35 values ``v`` (a tuple, wire order) and its flag."""
    return new_vehicle_state(v[0], v[1:4], v[4:7], v[7:10], v[10:13], v[13:17], on_ground)


def sample_from_values(v: tuple, on_ground: bool) -> SensorSample:
    """The SensorSample of STATE's 35 values ``v`` (a tuple, wire order) and its flag.

    A NaN battery field ("no monitor") becomes the ``math.nan`` object, the
    SensorSample default, so a sample without a monitor compares equal to one built
    without battery fields.
    """
    bv, ba, bm = v[32], v[33], v[34]
    return new_sensor_sample(v[0], v[17:20], v[20:23], v[23:26], v[26:29], v[29:32], v[13:17],
                             on_ground, bv if bv == bv else _nan, ba if ba == ba else _nan,
                             bm if bm == bm else _nan, sensors_of(v))


def exact_sample_from_values(v: tuple, state: VehicleState) -> SensorSample:
    """``sample_from_values(v, state.on_ground)`` for a noise-free observation ``v`` whose
    true state is ``state`` (``state_from_values(v, ...)``): the sample's time, position,
    velocity, Euler angles, gyro and rotor speeds then equal the state's, and the sample
    shares the state's tuples instead of slicing its own."""
    bv, ba, bm = v[32], v[33], v[34]
    return new_sensor_sample(state.time_s, state.pos_ned_m, state.vel_ned_m_s, state.euler_rad,
                             state.rates_b_rad_s, v[29:32], state.rotor_omega_rad_s,
                             state.on_ground, bv if bv == bv else _nan,
                             ba if ba == ba else _nan, bm if bm == bm else _nan, sensors_of(v))


def state_values(state: VehicleState, sample: SensorSample) -> tuple:
    """The 56 STATE values of a (state, sample) pair, in wire order (NaN sensors when the
    sample has none)."""
    s, m = state, sample
    return (s.time_s, *s.pos_ned_m, *s.vel_ned_m_s, *s.euler_rad, *s.rates_b_rad_s,
            *s.rotor_omega_rad_s, *m.pos_ned_m, *m.vel_ned_m_s, *m.euler_rad, *m.gyro_b_rad_s,
            *m.accel_b_m_s2, m.battery_v, m.battery_a, m.battery_used_mah,
            *(m.sensors or _NO_SENSORS))


_NO_SENSORS = (math.nan,) * N_SENSORS


def state_template() -> bytearray:
    """A STATE datagram buffer (frame 0, values 0, flags 0) to fill in place: the values at
    ``STATE_VALUES_OFFSET`` (56 little-endian float64), the flags at ``STATE_FLAGS_OFFSET``,
    the frame with ``set_frame``."""
    return bytearray(_STATE.pack(MAGIC, VERSION, MSG_STATE, 0, *([0.0] * STATE_VALUE_COUNT), 0))


def set_frame(buf: bytearray, frame: int) -> None:
    """Write the u64 frame counter into a datagram buffer (LinkError outside u64)."""
    try:
        _FRAME.pack_into(buf, 8, frame)
    except struct.error as exc:
        raise LinkError(f"cannot encode frame {frame!r}: {exc}") from None


def encode_state_values(frame: int, values, on_ground: bool) -> bytes:
    """STATE datagram from its 56 values in wire order (``state_values``) and the flag:
    the same bytes as ``encode_state`` of the corresponding state and sample."""
    try:
        return _STATE.pack(MAGIC, VERSION, MSG_STATE, frame, *values,
                           STATE_FLAG_ON_GROUND if on_ground else 0)
    except struct.error as exc:
        raise LinkError(f"cannot encode STATE: {exc}") from None


class LinkError(ValueError):
    """A datagram (or a value to encode) that does not follow the plant-link spec."""


@dataclass(frozen=True, slots=True)
class ServoFrame:
    """SERVO: step the plant once by dt_s (s) holding omega_rad_s (rad/s, motors 1..4)."""

    frame: int
    dt_s: float
    omega_rad_s: Vec4
    flags: int = 0


@dataclass(frozen=True, slots=True)
class StateFrame:
    """STATE: the plant's true state and sensor sample after the SERVO numbered ``frame``."""

    frame: int
    state: VehicleState
    sample: SensorSample


@dataclass(frozen=True, slots=True)
class HelloFrame:
    """HELLO: ask the plant for its current state and frame counter."""

    frame: int = 0


@dataclass(frozen=True, slots=True)
class ByeFrame:
    """BYE: tell the plant process to exit."""

    frame: int = 0


@dataclass(frozen=True, slots=True)
class WorldFrame:
    """WORLD: set the simulated world's parameters (``vehicle.world.WORLD_PARAMS`` order);
    the plant applies them before its next step and answers with its current STATE."""

    values: tuple
    frame: int = 0


Frame = ServoFrame | StateFrame | HelloFrame | ByeFrame | WorldFrame


def encode_world(values) -> bytes:
    """WORLD datagram of the N_WORLD world parameters (finite; LinkError otherwise)."""
    values = tuple(float(v) for v in values)
    if len(values) != N_WORLD or not all(map(_isfinite, values)):
        raise LinkError(f"WORLD needs {N_WORLD} finite values, got {values!r}")
    return _WORLD.pack(MAGIC, VERSION, MSG_WORLD, 0, *values)


def encode_servo(frame: int, dt_s: float, omega: tuple[float, float, float, float]) -> bytes:
    """SERVO datagram. frame: u64 counter; dt_s: step, s; omega: 4 rotor speed commands, rad/s.

    Raises LinkError for a non-finite dt_s or command (NaN is never an in-band signal)
    or a frame outside u64.
    """
    if len(omega) != 4:
        raise LinkError(f"need 4 rotor speed commands, got {len(omega)}")
    w1, w2, w3, w4 = omega
    try:
        data = _SERVO.pack(MAGIC, VERSION, MSG_SERVO, frame, dt_s, w1, w2, w3, w4, 0)
    except struct.error as exc:
        raise LinkError(f"cannot encode SERVO: {exc}") from None
    if not (_isfinite(dt_s) and _isfinite(w1) and _isfinite(w2) and _isfinite(w3) and _isfinite(w4)):
        raise LinkError(f"SERVO values must be finite: dt_s={dt_s}, omega={tuple(omega)}")
    return data


def encode_state(frame: int, state: VehicleState, sample: SensorSample) -> bytes:
    """STATE datagram answering SERVO ``frame``: true state, then the sensor sample.

    The sample's time, rotor speeds and on_ground are not sent separately: they are
    the state's (as ``sitl.sensors.sense`` makes them). The battery fields
    (battery_v, battery_a, battery_used_mah) follow the accelerometer; NaN there means
    "no battery monitor" and is sent as is.
    """
    s, m = state, sample
    try:
        return _STATE.pack(
            MAGIC, VERSION, MSG_STATE, frame,
            s.time_s, *s.pos_ned_m, *s.vel_ned_m_s, *s.euler_rad, *s.rates_b_rad_s,
            *s.rotor_omega_rad_s,
            *m.pos_ned_m, *m.vel_ned_m_s, *m.euler_rad, *m.gyro_b_rad_s, *m.accel_b_m_s2,
            m.battery_v, m.battery_a, m.battery_used_mah, *(m.sensors or _NO_SENSORS),
            STATE_FLAG_ON_GROUND if s.on_ground else 0)
    except struct.error as exc:
        raise LinkError(f"cannot encode STATE: {exc}") from None


def encode_hello() -> bytes:
    """HELLO datagram (frame 0; the plant ignores it)."""
    return _HELLO_BYTES


def encode_bye() -> bytes:
    """BYE datagram (frame 0)."""
    return _BYE_BYTES


def decode(data: bytes) -> Frame:
    """Decode one datagram. Raises LinkError for a wrong size, magic, version or type,
    or a SERVO carrying a non-finite dt_s or command."""
    n = len(data)
    if n < HEADER_SIZE:
        raise LinkError(f"datagram of {n} bytes is shorter than the {HEADER_SIZE}-byte header")
    magic, version, msg_type, frame = _unpack_header(data)
    if magic != MAGIC:
        raise LinkError(f"bad magic 0x{magic:08x} (expected 0x{MAGIC:08x})")
    if version != VERSION:
        raise LinkError(f"version mismatch: datagram has version {version}, this end speaks "
                        f"{VERSION} (docs/plant_link.md)")
    if msg_type == MSG_STATE:  # the hot path (one per tick) first; types are distinct
        if n != STATE_SIZE:
            _check_size(n, STATE_SIZE, "STATE")
        v = _unpack_state(data)
        if not _all_finite(v[4:36]):
            raise LinkError("STATE carries a non-finite time, state or sensor value")
        on_ground = bool(v[_FLAGS] & STATE_FLAG_ON_GROUND)
        t = v[4]
        rotor = v[17:21]
        state = _new_state(t, v[5:8], v[8:11], v[11:14], v[14:17], rotor, on_ground)
        # a NaN battery field ("no monitor") decodes as the math.nan object, the
        # SensorSample default, so a sample without a monitor round-trips equal
        bv, ba, bm = v[36], v[37], v[38]
        sens = v[39:_FLAGS]
        sample = _new_sample(t, v[21:24], v[24:27], v[27:30], v[30:33], v[33:36], rotor,
                             on_ground, bv if bv == bv else _nan, ba if ba == ba else _nan,
                             bm if bm == bm else _nan, sens if sens[0] == sens[0] else ())
        return _new_frame(frame, state, sample)
    if msg_type == MSG_SERVO:
        _check_size(n, SERVO_SIZE, "SERVO")
        _, _, _, _, dt_s, w1, w2, w3, w4, flags = _unpack_servo(data)
        if not (_isfinite(dt_s) and _isfinite(w1) and _isfinite(w2) and _isfinite(w3)
                and _isfinite(w4)):
            raise LinkError(f"SERVO frame {frame} carries non-finite values")
        return ServoFrame(frame, dt_s, (w1, w2, w3, w4), flags)
    if msg_type == MSG_HELLO:
        _check_size(n, HEADER_SIZE, "HELLO")
        return HelloFrame(frame)
    if msg_type == MSG_BYE:
        _check_size(n, HEADER_SIZE, "BYE")
        return ByeFrame(frame)
    if msg_type == MSG_WORLD:
        _check_size(n, WORLD_SIZE, "WORLD")
        values = _WORLD.unpack(data)[4:]
        if not all(map(_isfinite, values)):
            raise LinkError("WORLD carries a non-finite value")
        return WorldFrame(values, frame)
    raise LinkError(f"unknown message type {msg_type}")


_new_state, _new_sample = new_vehicle_state, new_sensor_sample
_FLAGS = 4 + STATE_VALUE_COUNT     # the flags' index in an unpacked STATE (after the header)


def decode_state_reply(data: bytes, want_state: bool = True
                       ) -> tuple[int, VehicleState | None, SensorSample] | None:
    """``(frame, state, sample)`` of a STATE datagram, as ``decode`` would give them
    (``StateFrame``'s fields, the same values), without building the ``StateFrame`` and,
    if ``want_state`` is False, without the true ``VehicleState`` (None in its place).
    None for any other well-formed datagram; LinkError (a ValueError) as ``decode``."""
    if len(data) == STATE_SIZE:
        v = _unpack_state(data)   # any 492 bytes unpack; the header is v[0:4]
        if (v[0] == MAGIC and v[1] == VERSION and v[2] == MSG_STATE
                and _all_finite(v[4:36])):  # else decode() says what is wrong
            frame = v[3]
            on_ground = bool(v[_FLAGS] & STATE_FLAG_ON_GROUND)
            t = v[4]
            rotor = v[17:21]
            state = (_new_state(t, v[5:8], v[8:11], v[11:14], v[14:17], rotor, on_ground)
                     if want_state else None)
            bv, ba, bm = v[36], v[37], v[38]
            sens = v[39:_FLAGS]
            return frame, state, _new_sample(
                t, v[21:24], v[24:27], v[27:30], v[30:33], v[33:36], rotor, on_ground,
                bv if bv == bv else _nan, ba if ba == ba else _nan, bm if bm == bm else _nan,
                sens if sens[0] == sens[0] else ())
    msg = decode(data)   # LinkError, or a frame that is not STATE (or a STATE decode accepts)
    if type(msg) is StateFrame:
        return msg.frame, msg.state if want_state else None, msg.sample
    return None

_new = object.__new__
_sf = slot_setters(StateFrame, ("frame", "state", "sample"))
if _sf is None:
    _new_frame = StateFrame
else:
    _f0, _f1, _f2 = _sf

    def _new_frame(frame: int, state: VehicleState, sample: SensorSample) -> StateFrame:
        o = _new(StateFrame)
        _f0(o, frame)
        _f1(o, state)
        _f2(o, sample)
        return o


def _check_size(n: int, expected: int, name: str) -> None:
    if n != expected:
        raise LinkError(f"{name} datagram must be {expected} bytes, got {n}")
