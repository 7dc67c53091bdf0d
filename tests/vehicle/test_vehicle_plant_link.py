"""Plant-link codec: round trips, the documented byte layout, and every rejection."""
from __future__ import annotations

import math
from dataclasses import replace
import struct

import pytest
from hypothesis import given
from hypothesis import strategies as st

from vehicle.plant_link import (MAGIC, STATE_SIZE, SERVO_SIZE, VERSION, ByeFrame, HelloFrame, LinkError,
                                ServoFrame, StateFrame, decode, encode_bye, encode_hello,
                                decode_state_reply, encode_servo, encode_state)
from vehicle.types import SensorSample, VehicleState

finite = st.floats(allow_nan=False, allow_infinity=False)
vec3 = st.tuples(finite, finite, finite)
vec4 = st.tuples(finite, finite, finite, finite)
u64 = st.integers(min_value=0, max_value=2**64 - 1)

# The layout, written out again from docs/plant_link.md (independent of the codec).
HEADER = "<IHHQ"
SERVO = "<IHHQdddddI"
STATE = "<IHHQ" + "d" * 59 + "I"   # v5: 35 values, then 24 raw sensor values
STATE_V1 = "<IHHQ" + "d" * 32 + "I"   # version 1: no battery fields


def _servo_raw(dt_s: float, omega: tuple, magic: int = MAGIC, version: int = VERSION,
               msg_type: int = 1, frame: int = 7) -> bytes:
    return struct.pack(SERVO, magic, version, msg_type, frame, dt_s, *omega, 0)


@given(u64, finite, vec4)
def test_servo_round_trip(frame, dt_s, omega):
    data = encode_servo(frame, dt_s, omega)
    assert len(data) == SERVO_SIZE == struct.calcsize(SERVO) == 60
    assert decode(data) == ServoFrame(frame, dt_s, omega, 0)
    assert struct.unpack(SERVO, data) == (MAGIC, VERSION, 1, frame, dt_s, *omega, 0)


@given(u64, finite, vec3, vec3, vec3, vec3, vec4, st.booleans(), vec3, vec3, vec3, vec3, vec3,
       vec3)
def test_state_round_trip(frame, t, pos, vel, eul, rates, rotor, on_ground,
                          s_pos, s_vel, s_eul, s_gyro, s_acc, batt):
    state = VehicleState(t, pos, vel, eul, rates, rotor, on_ground)
    sample = SensorSample(t, s_pos, s_vel, s_eul, s_gyro, s_acc, rotor, on_ground, *batt)
    data = encode_state(frame, state, sample)
    assert VERSION == 5
    assert len(data) == STATE_SIZE == struct.calcsize(STATE) == 492
    msg = decode(data)
    assert msg == StateFrame(frame, state, sample)
    # bit-exact, including the sign of zero
    assert struct.pack("<17d", msg.state.time_s, *msg.state.pos_ned_m, *msg.state.vel_ned_m_s,
                       *msg.state.euler_rad, *msg.state.rates_b_rad_s,
                       *msg.state.rotor_omega_rad_s) == data[16:16 + 17 * 8]
    assert struct.unpack(STATE, data)[-1] == (1 if on_ground else 0)


def test_state_field_order_matches_the_spec():
    state = VehicleState(1.0, (2.0, 3.0, 4.0), (5.0, 6.0, 7.0), (8.0, 9.0, 10.0),
                         (11.0, 12.0, 13.0), (14.0, 15.0, 16.0, 17.0), True)
    sample = SensorSample(1.0, (18.0, 19.0, 20.0), (21.0, 22.0, 23.0), (24.0, 25.0, 26.0),
                          (27.0, 28.0, 29.0), (30.0, 31.0, 32.0), state.rotor_omega_rad_s, True,
                          33.0, 34.0, 35.0)
    data = encode_state(9, state, sample)
    v = struct.unpack(STATE, data)
    assert v[:4] == (MAGIC, VERSION, 2, 9)
    assert v[4:39] == tuple(float(i) for i in range(1, 36)) and v[63] == 1
    # the battery fields at the documented offsets 272, 280, 288; no raw sensors: NaN
    # from 296; flags at 488
    assert struct.unpack_from("<3d", data, 272) == (33.0, 34.0, 35.0)
    assert all(math.isnan(x) for x in struct.unpack_from("<24d", data, 296))
    assert struct.unpack_from("<I", data, 488) == (1,)
    raw = tuple(100.0 + i for i in range(24))
    with_raw = replace(sample, sensors=raw)
    data = encode_state(9, state, with_raw)
    assert struct.unpack_from("<24d", data, 296) == raw
    assert decode(data).sample == with_raw and decode(data).sample.sensors == raw


def test_state_battery_nan_means_no_monitor():
    sample = SensorSample(0.5, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3)  # battery NaN
    got = decode(encode_state(3, VehicleState(0.5), sample)).sample
    assert math.isnan(got.battery_v) and math.isnan(got.battery_a)
    assert math.isnan(got.battery_used_mah)
    assert got == sample   # decodes as the default NaN object: compares equal


def test_version_1_frames_are_rejected():
    v1_state = struct.pack(STATE_V1, MAGIC, 1, 2, 4, *([0.0] * 32), 0)
    for data in (v1_state, _servo_raw(0.002, (1.0,) * 4, version=1),
                 struct.pack(HEADER, MAGIC, 1, 3, 0), struct.pack(HEADER, MAGIC, 1, 5, 0)):
        with pytest.raises(LinkError, match="version mismatch"):
            decode(data)


def test_hello_and_bye():
    assert decode(encode_hello()) == HelloFrame(0)
    assert decode(encode_bye()) == ByeFrame(0)
    assert encode_hello() == struct.pack(HEADER, MAGIC, VERSION, 3, 0)
    assert encode_bye() == struct.pack(HEADER, MAGIC, VERSION, 5, 0)
    assert decode(struct.pack(HEADER, MAGIC, VERSION, 3, 42)) == HelloFrame(42)  # frame carried, ignored


@pytest.mark.parametrize("data, match", [
    (b"", "shorter"),
    (b"\x54\x53\x44\x51", "shorter"),
    (_servo_raw(0.002, (1.0,) * 4, magic=0x12345678), "magic"),
    (_servo_raw(0.002, (1.0,) * 4, version=1), "version mismatch"),
    (_servo_raw(0.002, (1.0,) * 4, version=2), "version mismatch"),   # a v2 peer (no WORLD)
    (_servo_raw(0.002, (1.0,) * 4, version=3), "version mismatch"),   # a v3 peer (no sensors)
    (_servo_raw(0.002, (1.0,) * 4, version=4), "version mismatch"),   # a v4 peer (no accuracies)
    (_servo_raw(0.002, (1.0,) * 4, version=6), "version mismatch"),
    (_servo_raw(0.002, (1.0,) * 4, msg_type=4), "unknown"),
    (_servo_raw(0.002, (1.0,) * 4, msg_type=99), "unknown"),
    (_servo_raw(0.002, (1.0,) * 4)[:-1], "60 bytes"),
    (_servo_raw(0.002, (1.0,) * 4) + b"\0", "60 bytes"),
    (_servo_raw(0.002, (1.0,) * 4, msg_type=2), "492 bytes"),  # a SERVO-sized STATE
    (struct.pack(STATE_V1, MAGIC, VERSION, 2, 4, *([0.0] * 32), 0), "492 bytes"),  # v1 size, this header
    (struct.pack("<IHHQ" + "d" * 35 + "I", MAGIC, VERSION, 2, 4, *([0.0] * 35), 0),
     "492 bytes"),                                              # v3 size, this header
    (struct.pack(HEADER, MAGIC, VERSION, 3, 0) + b"\0", "HELLO"),
    (struct.pack(HEADER, MAGIC, VERSION, 5, 0)[:-1], "shorter"),
])
def test_malformed_datagrams_raise_link_error(data, match):
    with pytest.raises(LinkError, match=match):
        decode(data)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_servo_is_rejected(bad):
    with pytest.raises(LinkError, match="non-finite"):
        decode(_servo_raw(bad, (200.0,) * 4))
    for i in range(4):
        omega = [200.0] * 4
        omega[i] = bad
        with pytest.raises(LinkError, match="non-finite"):
            decode(_servo_raw(0.002, tuple(omega)))
        with pytest.raises(LinkError):  # and the FC side refuses to send it
            encode_servo(1, 0.002, tuple(omega))
    with pytest.raises(LinkError):
        encode_servo(1, bad, (200.0,) * 4)


def test_encode_rejects_out_of_range_and_wrong_shape():
    assert issubclass(LinkError, ValueError)
    with pytest.raises(LinkError):
        encode_servo(-1, 0.002, (0.0,) * 4)
    with pytest.raises(LinkError):
        encode_servo(2**64, 0.002, (0.0,) * 4)
    with pytest.raises(LinkError):
        encode_servo(1, 0.002, (0.0,) * 3)
    with pytest.raises(LinkError):
        encode_state(1, VehicleState(0.0, pos_ned_m=(0.0, 0.0)),
                     SensorSample(0.0, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3))


@given(st.binary(max_size=300))
def test_decode_never_raises_anything_but_link_error(data):
    try:
        decode(data)
    except LinkError:
        pass


@given(u64, finite, vec3, vec3, vec3, vec3, vec4, st.booleans(), vec3, vec3, vec3, vec3, vec3,
       st.tuples(finite | st.just(math.nan), finite | st.just(math.nan), finite))
def test_decode_state_reply_is_decode_without_the_frame_object(
        frame, t, pos, vel, eul, rates, rotor, on_ground, s_pos, s_vel, s_eul, s_gyro, s_acc,
        batt):
    state = VehicleState(t, pos, vel, eul, rates, rotor, on_ground)
    sample = SensorSample(t, s_pos, s_vel, s_eul, s_gyro, s_acc, rotor, on_ground, *batt)
    data = encode_state(frame, state, sample)
    msg = decode(data)
    got = decode_state_reply(data)
    assert got == (msg.frame, msg.state, msg.sample)
    assert repr(got) == repr((frame, msg.state, msg.sample))   # NaN battery fields too
    assert decode_state_reply(data, want_state=False) == (frame, None, msg.sample)
    assert repr(decode_state_reply(bytearray(data), False)[2]) == repr(msg.sample)


def test_decode_state_reply_of_other_datagrams():
    assert decode_state_reply(encode_servo(3, 0.002, (1.0,) * 4)) is None
    assert decode_state_reply(encode_hello()) is None and decode_state_reply(encode_bye()) is None
    state = VehicleState(0.0, pos_ned_m=(0.0, 0.0, 0.0))
    sample = SensorSample(0.0, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3)
    good = encode_state(1, state, sample)
    for bad, match in ((struct.pack("<I", 0x12345678) + good[4:], "magic"),
                       (good[:4] + struct.pack("<H", 1) + good[6:], "version mismatch"),
                       (good[:6] + struct.pack("<H", 9) + good[8:], "unknown"),
                       (good[:-1], "492 bytes")):
        with pytest.raises(LinkError, match=match):
            decode_state_reply(bad)


@given(st.binary(max_size=500))
def test_decode_state_reply_never_raises_anything_but_link_error(data):
    try:
        decode_state_reply(data, want_state=False)
    except LinkError:
        pass


# ------------------------------------------------------------ non-finite STATE refused
def _state_values():
    from vehicle.plant_link import STATE_VALUE_COUNT, decode, encode_state_values
    good = [0.5 + 0.01 * i for i in range(STATE_VALUE_COUNT)]
    good[32:35] = [math.nan] * 3                       # no battery monitor: allowed
    return good, decode, encode_state_values


@pytest.mark.parametrize("index", [0, 1, 5, 8, 11, 15, 18, 22, 25, 28, 31])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_state_with_a_non_finite_value_is_refused(index, bad):
    """Time, true state, rotor speeds and sensor values must be finite (battery may be NaN)."""
    from vehicle.plant_link import decode_state_reply
    values, decode, encode = _state_values()
    ok = encode(3, values, False)
    assert decode(ok).frame == 3 and decode_state_reply(ok, False)[0] == 3
    values[index] = bad
    data = encode(3, values, False)
    with pytest.raises(LinkError, match="non-finite"):
        decode(data)
    with pytest.raises(LinkError, match="non-finite"):
        decode_state_reply(data)


def test_world_round_trips_and_refuses_bad_values():
    from vehicle.plant_link import WORLD_SIZE, WorldFrame, encode_world
    from vehicle.world import N_WORLD, WORLD_DEFAULTS
    data = encode_world(WORLD_DEFAULTS)
    assert len(data) == WORLD_SIZE == 16 + 8 * N_WORLD
    assert decode(data) == WorldFrame(WORLD_DEFAULTS, 0)
    for bad in (WORLD_DEFAULTS[:-1], (float("nan"),) * N_WORLD):
        with pytest.raises(LinkError):
            encode_world(bad)
    nan = struct.pack(f"<IHHQ{N_WORLD}d", MAGIC, VERSION, 6, 0, *([float("inf")] * N_WORLD))
    with pytest.raises(LinkError, match="non-finite"):
        decode(nan)
    with pytest.raises(LinkError, match="WORLD"):
        decode(data[:-8])
