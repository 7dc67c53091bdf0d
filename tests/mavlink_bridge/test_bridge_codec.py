"""Pure encoder/decoder tests: pymavlink MAVLink(None) pack/parse round trips, no sockets."""
from __future__ import annotations

import math
from dataclasses import replace

import pymap3d
import pytest
from hypothesis import given, settings, strategies as st

from fc.commands import (Arm, AttitudeTarget, ChangeSpeed, ConditionYaw, Disarm, FlightMode,
                         GuidedTarget, Land, ManualControl, Result, SetHome, SetMode, Takeoff)
from fc.params import ParamStore
from fc.status import FlightStatus, LandedState, Severity, SystemStatus
from mavlink_bridge import inbound, units as u
from mavlink_bridge.dialect import mavlink as ml, packer
from mavlink_bridge.params import ParamServer
from mavlink_bridge.streams import STREAM_GROUPS, StreamScheduler
from mavlink_bridge.telemetry import (CAPABILITIES, ENCODERS, TelemetryContext, base_mode,
                                      encode_statustext, sensor_bits)
from vehicle.frames import euler_to_quat
from vehicle.types import ControlOutput, MixerLimits, SensorSample

HOME = (47.397742, 8.545594, 488.0)
CTX = TelemetryContext(HOME, (100.0, 500.0), 1_700_000_000.0, (1, 2, 3))


def make_status(**kw) -> FlightStatus:
    sample = SensorSample(time_s=12.5, pos_ned_m=(10.0, -5.0, -20.0), vel_ned_m_s=(1.0, 2.0, -0.5),
                          euler_rad=(0.1, -0.05, math.radians(90.0)), gyro_b_rad_s=(0.01, 0.02, 0.03),
                          accel_b_m_s2=(0.0, 0.0, -9.80665))
    base = dict(time_s=12.5, armed=True, mode=FlightMode.GUIDED, landed=LandedState.IN_AIR,
                system_status=SystemStatus.ACTIVE, sample=sample, home_ned_m=(0.0, 0.0, 0.0),
                control=ControlOutput(12.5, 10.0, (0.0, 0.0, 0.0)),
                motor_omega_rad_s=(100.0, 300.0, 500.0, 600.0), limits=MixerLimits(),
                prearm_ok=True, prearm_reason="", plant_link_ok=True)
    base.update(kw)
    return FlightStatus(**base)


def roundtrip(msg, src=(1, 1)):
    """Pack with one MAVLink object, parse with another: what a receiver sees."""
    tx = packer(*src)
    rx = packer(255, 190)
    buf = msg.pack(tx)
    out = rx.parse_buffer(buf)
    assert out and len(out) == 1, out
    assert out[0].get_type() == msg.get_type()
    return out[0]


# ------------------------------------------------------------------ units
@given(st.floats(-90, 90))
def test_deg_e7_round_trip(deg):
    assert abs(u.e7_to_deg(u.deg_to_e7(deg)) - deg) <= 0.5e-7 + 1e-12


def test_mm_cms_cdeg():
    assert u.m_to_mm(1.2345) == 1234 or u.m_to_mm(1.2345) == 1235
    assert u.m_to_mm(-0.0015) in (-1, -2)
    assert u.m_s_to_cm_s(1.23) == 123
    assert u.m_s_to_cm_s(1e6) == 32767 and u.m_s_to_cm_s(-1e6) == -32768
    assert u.m_s_to_cm_s(math.nan) == 0
    assert u.rad_to_cdeg(math.radians(12.34)) == 1234


@given(st.floats(-20.0, 20.0))
def test_heading_range(yaw):
    h = u.heading_cdeg(yaw)
    assert 0 <= h <= 35999
    expected = math.degrees(yaw) % 360.0 * 100.0
    assert min(abs(h - expected), 36000 - abs(h - expected)) <= 0.5 + 1e-6


def test_heading_examples():
    assert u.heading_cdeg(0.0) == 0
    assert u.heading_cdeg(-math.radians(90)) == 27000
    assert u.heading_cdeg(math.radians(359.999)) == 0
    assert u.heading_deg(math.radians(-1.0)) == 359


def test_pwm():
    assert u.omega_to_pwm(100.0, 100.0, 500.0, True) == 1000
    assert u.omega_to_pwm(300.0, 100.0, 500.0, True) == 1500
    assert u.omega_to_pwm(500.0, 100.0, 500.0, True) == 2000
    assert u.omega_to_pwm(900.0, 100.0, 500.0, True) == 2000
    assert u.omega_to_pwm(300.0, 100.0, 500.0, False) == 1000


@settings(max_examples=50)
@given(st.floats(-5000, 5000), st.floats(-5000, 5000), st.floats(-500, 100))
def test_geodetic_round_trip_vs_pymap3d(n, e, d):
    # ned_to_lla is pymap3d's algorithm on Python floats: the same to rounding (1e-9 deg
    # is 0.1 mm; the altitude, a difference of numbers near 6.4e6 m, to 1 µm)
    lat, lon, alt = u.ned_to_lla((n, e, d), HOME)
    elat, elon, ealt = pymap3d.ned2geodetic(n, e, d, *HOME)
    assert (lat, lon) == pytest.approx((elat, elon), abs=1e-9)
    assert alt == pytest.approx(ealt, abs=1e-6)
    back = u.lla_to_ned(lat, lon, alt, HOME)
    assert back == pytest.approx((n, e, d), abs=1e-4)


@pytest.mark.parametrize("home", [HOME, (-35.363261, 149.16523, 584.0), (0.0, 0.0, 0.0),
                                  (-89.99, 179.99, 5000.0), (90.0, 0.0, 0.0)])
def test_geodetic_on_the_wire_is_pymap3d_s(home):
    # what ground tools see (degE7, mm) is what pymap3d gives, also near and at a pole
    for n, e, d in ((0.0, 0.0, 0.0), (123.4, -56.7, -30.0), (-4000.0, 2500.0, 80.0)):
        lat, lon, alt = u.ned_to_lla((n, e, d), home)
        elat, elon, ealt = pymap3d.ned2geodetic(n, e, d, *home)
        assert (u.deg_to_e7(lat), u.deg_to_e7(lon), u.m_to_mm(alt)) == \
            (u.deg_to_e7(elat), u.deg_to_e7(elon), u.m_to_mm(ealt))


# ------------------------------------------------------------------ encoders
def test_heartbeat_fields():
    hb = roundtrip(ENCODERS[ml.MAVLINK_MSG_ID_HEARTBEAT](packer(), make_status(), CTX))
    assert hb.type == ml.MAV_TYPE_QUADROTOR and hb.autopilot == ml.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.custom_mode == 4 and hb.system_status == ml.MAV_STATE_ACTIVE
    assert hb.mavlink_version == 3
    for flag in (ml.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, ml.MAV_MODE_FLAG_STABILIZE_ENABLED,
                 ml.MAV_MODE_FLAG_GUIDED_ENABLED, ml.MAV_MODE_FLAG_SAFETY_ARMED):
        assert hb.base_mode & flag
    bm = base_mode(make_status(armed=False, mode=FlightMode.STABILIZE))
    assert not bm & ml.MAV_MODE_FLAG_SAFETY_ARMED and not bm & ml.MAV_MODE_FLAG_GUIDED_ENABLED
    for mode in (FlightMode.AUTO, FlightMode.RTL, FlightMode.LAND, FlightMode.LOITER):
        assert base_mode(make_status(mode=mode)) & ml.MAV_MODE_FLAG_GUIDED_ENABLED


def test_every_encoder_packs():
    st_ = make_status(target_pos_ned_m=(1.0, 2.0, -3.0), target_yaw_rad=0.5)
    for msg_id, enc in ENCODERS.items():
        m = enc(packer(), st_, CTX)
        assert m is not None, msg_id
        assert roundtrip(m).get_msgId() == msg_id


def test_global_position_int_units():
    s = make_status(home_ned_m=(0.0, 0.0, -2.0))
    m = roundtrip(ENCODERS[ml.MAVLINK_MSG_ID_GLOBAL_POSITION_INT](packer(), s, CTX))
    lat, lon, alt = pymap3d.ned2geodetic(10.0, -5.0, -20.0, *HOME)
    assert m.lat == round(lat * 1e7) and m.lon == round(lon * 1e7)
    assert m.alt == round(alt * 1000)
    assert m.relative_alt == 18000            # 20 m up, home 2 m up
    assert (m.vx, m.vy, m.vz) == (100, 200, -50)
    assert m.hdg == 9000
    assert m.time_boot_ms == 12500


def test_gps_vfr_attitude_servo():
    s = make_status()
    g = roundtrip(ENCODERS[ml.MAVLINK_MSG_ID_GPS_RAW_INT](packer(), s, CTX))
    assert g.fix_type == 3 and g.satellites_visible == 12 and g.vel == round(math.hypot(1, 2) * 100)
    assert g.cog == round(math.degrees(math.atan2(2.0, 1.0)) * 100)
    v = roundtrip(ENCODERS[ml.MAVLINK_MSG_ID_VFR_HUD](packer(), s, CTX))
    assert v.heading == 90 and v.climb == pytest.approx(0.5)
    a = roundtrip(ENCODERS[ml.MAVLINK_MSG_ID_ATTITUDE](packer(), s, CTX))
    assert a.roll == pytest.approx(0.1) and a.yawspeed == pytest.approx(0.03)
    sv = roundtrip(ENCODERS[ml.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW](packer(), s, CTX))
    assert (sv.servo1_raw, sv.servo2_raw, sv.servo3_raw, sv.servo4_raw) == (1000, 1500, 2000, 2000)
    sv0 = ENCODERS[ml.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW](packer(), replace(s, armed=False), CTX)
    assert (sv0.servo1_raw, sv0.servo4_raw) == (1000, 1000)
    t = roundtrip(ENCODERS[ml.MAVLINK_MSG_ID_SYSTEM_TIME](packer(), s, CTX))
    assert t.time_boot_ms == 12500 and t.time_unix_usec == int((1_700_000_000.0 + 12.5) * 1e6)


def test_sys_status_and_battery_honest():
    s = make_status(prearm_ok=False)
    m = roundtrip(ENCODERS[ml.MAVLINK_MSG_ID_SYS_STATUS](packer(), s, CTX))
    assert m.voltage_battery == 65535 and m.current_battery == -1 and m.battery_remaining == -1
    assert m.onboard_control_sensors_present & ml.MAV_SYS_STATUS_PREARM_CHECK
    assert not m.onboard_control_sensors_health & ml.MAV_SYS_STATUS_PREARM_CHECK
    _, _, health = sensor_bits(make_status(prearm_ok=True))
    assert health & ml.MAV_SYS_STATUS_PREARM_CHECK and health & ml.MAV_SYS_STATUS_SENSOR_GPS
    _, _, health = sensor_bits(make_status(plant_link_ok=False))
    assert not health & ml.MAV_SYS_STATUS_SENSOR_3D_GYRO
    b = roundtrip(ENCODERS[ml.MAVLINK_MSG_ID_BATTERY_STATUS](packer(), s, CTX))
    assert list(b.voltages) == [65535] * 10 and b.battery_remaining == -1
    assert not m.onboard_control_sensors_present & ml.MAV_SYS_STATUS_SENSOR_BATTERY  # no monitor


def _with_battery(volts, amps, used_mah, **kw) -> FlightStatus:
    s = make_status(**kw)
    return replace(s, sample=replace(s.sample, battery_v=volts, battery_a=amps,
                                     battery_used_mah=used_mah))


def test_sys_status_and_battery_status_report_the_battery_in_mavlink_units():
    s = _with_battery(11.4567, 1.5349, 123.6, battery_remaining_pct=94)
    m = roundtrip(ENCODERS[ml.MAVLINK_MSG_ID_SYS_STATUS](packer(), s, CTX))
    assert m.voltage_battery == 11457 and m.current_battery == 153 and m.battery_remaining == 94
    for bits in (m.onboard_control_sensors_present, m.onboard_control_sensors_enabled,
                 m.onboard_control_sensors_health):
        assert bits & ml.MAV_SYS_STATUS_SENSOR_BATTERY
    b = roundtrip(ENCODERS[ml.MAVLINK_MSG_ID_BATTERY_STATUS](packer(), s, CTX))
    assert list(b.voltages) == [11457] + [65535] * 9    # pack voltage in cell 0 (no cell sensing)
    assert b.current_battery == 153 and b.current_consumed == 124 and b.battery_remaining == 94
    assert b.type == ml.MAV_BATTERY_TYPE_LIPO and b.battery_function == ml.MAV_BATTERY_FUNCTION_ALL
    assert b.temperature == 32767 and b.energy_consumed == -1
    # remaining unknown to the FC (no battery_remaining_pct): -1, the voltage still sent
    u = _with_battery(12.6, 0.3, 0.0, battery_remaining_pct=-1)
    assert roundtrip(ENCODERS[ml.MAVLINK_MSG_ID_SYS_STATUS](packer(), u, CTX)).battery_remaining == -1
    assert roundtrip(ENCODERS[ml.MAVLINK_MSG_ID_BATTERY_STATUS](packer(), u, CTX)).battery_remaining == -1
    # a stale reading (plant link lost) or a battery failsafe: present, not healthy
    for bad in (_with_battery(11.0, 2.0, 10.0, plant_link_ok=False),
                _with_battery(11.0, 2.0, 10.0, failsafe="gcs,battery")):
        m = roundtrip(ENCODERS[ml.MAVLINK_MSG_ID_SYS_STATUS](packer(), bad, CTX))
        assert m.onboard_control_sensors_present & ml.MAV_SYS_STATUS_SENSOR_BATTERY
        assert not m.onboard_control_sensors_health & ml.MAV_SYS_STATUS_SENSOR_BATTERY


def test_battery_cell_fields_split_above_uint16():
    from mavlink_bridge.telemetry import battery_cell_fields
    assert battery_cell_fields(12.6) == [12600] + [65535] * 9
    assert battery_cell_fields(100.0) == [65534, 100000 - 65534] + [65535] * 8
    assert battery_cell_fields(math.nan) == [65535] * 10


def test_position_target_only_with_target():
    enc = ENCODERS[ml.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED]
    assert enc(packer(), make_status(), CTX) is None
    m = roundtrip(enc(packer(), make_status(target_pos_ned_m=(1.0, 2.0, -3.0)), CTX))
    assert (m.x, m.y, m.z) == (1.0, 2.0, -3.0) and m.type_mask & ml.POSITION_TARGET_TYPEMASK_YAW_IGNORE


def test_autopilot_version():
    m = roundtrip(ENCODERS[ml.MAVLINK_MSG_ID_AUTOPILOT_VERSION](packer(), None, CTX))
    assert m.flight_sw_version >> 24 == 1 and (m.flight_sw_version >> 16) & 0xFF == 2
    assert (m.flight_sw_version >> 8) & 0xFF == 3
    assert m.capabilities == CAPABILITIES
    assert m.capabilities & ml.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert m.capabilities & ml.MAV_PROTOCOL_CAPABILITY_MISSION_INT      # mission protocol
    assert m.capabilities & ml.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT    # legacy MISSION_ITEM
    assert not m.capabilities & (ml.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
                                 | ml.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)


def test_statustext_is_cut_to_50_bytes_like_arducopter():
    short = roundtrip(encode_statustext(packer(), Severity.INFO, "hello"))
    assert short.text == "hello" and short.id == 0 and short.chunk_seq == 0
    long = roundtrip(encode_statustext(packer(), Severity.WARNING, "x" * 120))
    assert long.text == "x" * 50 and long.id == 0 and long.severity == Severity.WARNING
    # a UTF-8 character that would straddle byte 50 is dropped, not split
    cut = roundtrip(encode_statustext(packer(), Severity.INFO, "y" * 49 + "\u00e9z"))
    assert cut.text == "y" * 49


# ------------------------------------------------------------------ inbound
GCS = packer(255, 190)


def cmd_long(command, *p, ts=1, tc=1):
    p = list(p) + [0.0] * (7 - len(p))
    return roundtrip(GCS.command_long_encode(ts, tc, command, 0, *p), src=(255, 190))


def decode(msg, status=None):
    return inbound.decode_command(inbound.command_args(msg), status or make_status(), HOME, ParamStore())


def test_arm_force_magic():
    assert decode(cmd_long(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1)) == Arm(force=False)
    assert decode(cmd_long(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196)) == Arm(force=True)
    assert decode(cmd_long(ml.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)) == Disarm(force=True)
    assert decode(cmd_long(ml.MAV_CMD_COMPONENT_ARM_DISARM, 0.5)).result == Result.DENIED
    assert decode(cmd_long(ml.MAV_CMD_COMPONENT_ARM_DISARM, math.nan)).result == Result.DENIED


def test_takeoff_land_rtl_loiter_mode():
    assert decode(cmd_long(ml.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10)) == Takeoff(10.0)
    for bad in (math.nan, math.inf, -1.0, 0.0, 1e6):
        r = decode(cmd_long(ml.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, bad))
        assert isinstance(r, inbound.Refused) and r.result == Result.DENIED
    assert decode(cmd_long(ml.MAV_CMD_NAV_LAND)) == Land()
    assert decode(cmd_long(ml.MAV_CMD_NAV_LOITER_UNLIM)) == SetMode(FlightMode.LOITER)
    assert decode(cmd_long(ml.MAV_CMD_DO_SET_MODE, 1, 4)) == SetMode(4)
    assert decode(cmd_long(ml.MAV_CMD_DO_SET_MODE, 0, 4)).result == Result.DENIED
    assert decode(cmd_long(ml.MAV_CMD_DO_SET_MODE, 1, math.nan)).result == Result.DENIED
    assert decode(cmd_long(ml.MAV_CMD_DO_MOUNT_CONTROL)).result == Result.UNSUPPORTED


def test_change_speed():
    assert decode(cmd_long(ml.MAV_CMD_DO_CHANGE_SPEED, 1, 7.5, -1)) == ChangeSpeed(7.5, 1)
    assert isinstance(decode(cmd_long(ml.MAV_CMD_DO_CHANGE_SPEED, 1, -1)), inbound.NoChange)
    assert decode(cmd_long(ml.MAV_CMD_DO_CHANGE_SPEED, 1, -2)) == ChangeSpeed(5.0, 1)
    assert decode(cmd_long(ml.MAV_CMD_DO_CHANGE_SPEED, 2, -2)) == ChangeSpeed(2.5, 2)
    assert decode(cmd_long(ml.MAV_CMD_DO_CHANGE_SPEED, 1, math.inf)).result == Result.DENIED
    assert decode(cmd_long(ml.MAV_CMD_DO_CHANGE_SPEED, 7, 3)).result == Result.DENIED


def test_set_home():
    s = make_status()
    assert decode(cmd_long(ml.MAV_CMD_DO_SET_HOME, 1)) == SetHome(s.sample.pos_ned_m)
    lat, lon, alt = pymap3d.ned2geodetic(100.0, 50.0, -3.0, *HOME)
    r = decode(cmd_long(ml.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, lat, lon, alt))
    # COMMAND_LONG carries lat/lon as float32: ~1 m resolution
    assert r.home_ned_m == pytest.approx((100.0, 50.0, -3.0), abs=1.0)
    ci = roundtrip(GCS.command_int_encode(1, 1, ml.MAV_FRAME_GLOBAL_INT, ml.MAV_CMD_DO_SET_HOME, 0, 0,
                                          0, 0, 0, 0, round(lat * 1e7), round(lon * 1e7), alt),
                   src=(255, 190))
    r = decode(ci)
    assert r.home_ned_m == pytest.approx((100.0, 50.0, -3.0), abs=0.02)
    assert decode(cmd_long(ml.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, math.nan, lon, alt)).result == Result.DENIED
    assert decode(cmd_long(ml.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, 95.0, lon, alt)).result == Result.DENIED


def test_condition_yaw():
    r = decode(cmd_long(ml.MAV_CMD_CONDITION_YAW, 90, 30, -1, 1))
    assert r == ConditionYaw(math.radians(90), math.radians(30), -1, True)
    assert decode(cmd_long(ml.MAV_CMD_CONDITION_YAW, math.nan)).result == Result.DENIED


def test_stream_commands_decode():
    assert decode(cmd_long(ml.MAV_CMD_SET_MESSAGE_INTERVAL, 30, 20000)) == inbound.SetMessageInterval(30, 20000)
    assert decode(cmd_long(ml.MAV_CMD_REQUEST_MESSAGE, 148)) == inbound.RequestMessage(148)
    assert decode(cmd_long(ml.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)) == inbound.RequestMessage(148)
    assert decode(cmd_long(ml.MAV_CMD_SET_MESSAGE_INTERVAL, 30, -5)).result == Result.DENIED


def test_target_filtering():
    assert inbound.addressed_to_us(0, 0, 1, 1) and inbound.addressed_to_us(1, 1, 1, 1)
    assert inbound.addressed_to_us(1, None, 1, 1)
    assert not inbound.addressed_to_us(2, 1, 1, 1) and not inbound.addressed_to_us(1, 5, 1, 1)


def local_target(frame, mask, pos=(0, 0, 0), vel=(0, 0, 0), acc=(0, 0, 0), yaw=0.0, yaw_rate=0.0):
    return roundtrip(GCS.set_position_target_local_ned_encode(0, 1, 1, frame, mask, *pos, *vel, *acc,
                                                              yaw, yaw_rate), src=(255, 190))


IGN_VEL_ACC_YAWRATE = 0x9F8      # vx vy vz ax ay az yaw_rate ignored
IGN_POS_ACC_YAW = 0x5C7          # x y z ax ay az yaw ignored


def test_type_mask_position_only_and_velocity_only():
    s = make_status()
    t = inbound.decode_position_target_local(local_target(1, IGN_VEL_ACC_YAWRATE | 1024, pos=(5, 6, -7)), s)
    assert t == GuidedTarget(pos_ned_m=(5.0, 6.0, -7.0))
    t = inbound.decode_position_target_local(local_target(1, IGN_POS_ACC_YAW, vel=(1, 2, 3), yaw_rate=0.5), s)
    assert t.pos_ned_m is None and t.vel_ned_m_s == (1.0, 2.0, 3.0) and t.acc_ned_m_s2 is None
    assert t.yaw_rad is None and t.yaw_rate_rad_s == 0.5
    # one position bit set ignores the whole position (as ArduCopter masks it)
    t = inbound.decode_position_target_local(local_target(1, 0b1111_1111_1001, pos=(5, 6, -7)), s)
    assert isinstance(t, inbound.Refused)           # everything ignored


def test_offset_and_body_frames():
    s = make_status()                                # at (10, -5, -20), yaw 90 deg (east)
    t = inbound.decode_position_target_local(local_target(7, IGN_VEL_ACC_YAWRATE | 1024, pos=(1, 2, 3)), s)
    assert t.pos_ned_m == pytest.approx((11.0, -3.0, -17.0))
    t = inbound.decode_position_target_local(local_target(9, IGN_VEL_ACC_YAWRATE, pos=(2, 0, 0), yaw=0.1), s)
    assert t.pos_ned_m == pytest.approx((10.0, -3.0, -20.0))      # 2 m forward = east
    assert t.yaw_rad == pytest.approx(math.radians(90) + 0.1)
    t = inbound.decode_position_target_local(local_target(8, IGN_POS_ACC_YAW, vel=(1, 0, 0.5)), s)
    assert t.vel_ned_m_s == pytest.approx((0.0, 1.0, 0.5))


def test_setpoint_nan_refused():
    s = make_status()
    for pos in ((math.nan, 0, 0), (0, math.inf, 0), (1e9, 0, 0)):
        r = inbound.decode_position_target_local(local_target(1, IGN_VEL_ACC_YAWRATE | 1024, pos=pos), s)
        assert isinstance(r, inbound.Refused)
    r = inbound.decode_position_target_local(local_target(1, IGN_POS_ACC_YAW, vel=(math.nan, 0, 0)), s)
    assert isinstance(r, inbound.Refused)
    r = inbound.decode_position_target_local(local_target(12, 0), s)     # unsupported frame
    assert isinstance(r, inbound.Refused) and r.result == Result.UNSUPPORTED


def test_global_target_relative_and_amsl():
    s = make_status(home_ned_m=(0.0, 0.0, -2.0))
    lat, lon, _ = pymap3d.ned2geodetic(30.0, 40.0, 0.0, *HOME)
    msg = roundtrip(GCS.set_position_target_global_int_encode(
        0, 1, 1, ml.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, IGN_VEL_ACC_YAWRATE | 1024,
        round(lat * 1e7), round(lon * 1e7), 10.0, 0, 0, 0, 0, 0, 0, 0, 0), src=(255, 190))
    t = inbound.decode_position_target_global(msg, s, HOME)
    assert t.pos_ned_m == pytest.approx((30.0, 40.0, -12.0), abs=0.02)
    msg = roundtrip(GCS.set_position_target_global_int_encode(
        0, 1, 1, ml.MAV_FRAME_GLOBAL_INT, IGN_VEL_ACC_YAWRATE | 1024,
        round(lat * 1e7), round(lon * 1e7), HOME[2] + 5.0, 0, 0, 0, 0, 0, 0, 0, 0), src=(255, 190))
    t = inbound.decode_position_target_global(msg, s, HOME)
    assert t.pos_ned_m == pytest.approx((30.0, 40.0, -5.0), abs=0.02)


def test_attitude_target():
    q = euler_to_quat(0.1, -0.2, 1.0)
    msg = roundtrip(GCS.set_attitude_target_encode(0, 1, 1, 0b0000_0111, q, 0, 0, 0, 0.6), src=(255, 190))
    t = inbound.decode_attitude_target(msg)
    assert isinstance(t, AttitudeTarget)
    assert (t.roll_rad, t.pitch_rad, t.yaw_rad) == pytest.approx((0.1, -0.2, 1.0), abs=1e-5)
    assert t.thrust_frac == pytest.approx(0.6)
    msg = roundtrip(GCS.set_attitude_target_encode(0, 1, 1, 0b0000_0011, q, 0, 0, 0.4, 0.5), src=(255, 190))
    t = inbound.decode_attitude_target(msg)
    assert t.yaw_rad is None and t.yaw_rate_rad_s == pytest.approx(0.4)
    for thrust, qq in ((1.5, q), (math.nan, q), (0.5, (0, 0, 0, 0))):
        msg = roundtrip(GCS.set_attitude_target_encode(0, 1, 1, 7, qq, 0, 0, 0, thrust), src=(255, 190))
        assert isinstance(inbound.decode_attitude_target(msg), inbound.Refused)


def test_manual_control():
    msg = roundtrip(GCS.manual_control_encode(1, 500, -1000, 250, 1000, 0), src=(255, 190))
    assert inbound.decode_manual_control(msg) == ManualControl(0.5, -1.0, 0.25, 1.0)
    msg = roundtrip(GCS.manual_control_encode(1, 2000, 0, 500, 0, 0), src=(255, 190))
    assert isinstance(inbound.decode_manual_control(msg), inbound.Refused)
    msg = roundtrip(GCS.manual_control_encode(1, 0, 0, -5, 0, 0), src=(255, 190))
    assert isinstance(inbound.decode_manual_control(msg), inbound.Refused)


def test_legacy_set_mode():
    msg = roundtrip(GCS.set_mode_encode(1, ml.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6), src=(255, 190))
    assert inbound.decode_set_mode(msg) == SetMode(6)
    msg = roundtrip(GCS.set_mode_encode(1, 0, 6), src=(255, 190))
    assert isinstance(inbound.decode_set_mode(msg), inbound.Refused)


# ------------------------------------------------------------------ streams and params
def test_scheduler_rates_and_interval():
    s = StreamScheduler()
    counts: dict[int, int] = {}
    for i in range(1000):                                    # 10 s at 100 Hz
        for m in s.due(i * 0.01):
            counts[m] = counts.get(m, 0) + 1
    assert counts[ml.MAVLINK_MSG_ID_ATTITUDE] == 100 and counts[ml.MAVLINK_MSG_ID_HEARTBEAT] == 10
    assert counts[ml.MAVLINK_MSG_ID_VFR_HUD] == 40 and ml.MAVLINK_MSG_ID_HOME_POSITION not in counts
    assert s.set_interval_us(ml.MAVLINK_MSG_ID_ATTITUDE, 50_000)
    assert s.interval_us(ml.MAVLINK_MSG_ID_ATTITUDE) == 50_000
    n = sum(ml.MAVLINK_MSG_ID_ATTITUDE in s.due(10.0 + i * 0.01) for i in range(100))
    assert n == 20
    assert s.set_interval_us(ml.MAVLINK_MSG_ID_ATTITUDE, -1)
    assert s.interval_us(ml.MAVLINK_MSG_ID_ATTITUDE) == -1
    assert s.set_interval_us(ml.MAVLINK_MSG_ID_ATTITUDE, 0)
    assert s.interval_us(ml.MAVLINK_MSG_ID_ATTITUDE) == 100_000
    assert not s.set_interval_us(ml.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 1000)
    assert s.interval_us(ml.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == 0
    assert ml.MAVLINK_MSG_ID_ATTITUDE in s.due(0.0)             # time went backwards: restart


class _ReferenceScheduler(StreamScheduler):
    """The scheduler without its shortcut: every stream looked at on every call."""

    def due(self, now_s):
        self._next_min_s = -math.inf
        return super().due(now_s)


def test_scheduler_at_500_hz_sends_exactly_what_the_full_scan_sends():
    fast, ref = StreamScheduler(), _ReferenceScheduler()
    seen = []
    for k in range(6000):                               # 12 s of 500 Hz ticks
        t = k * 0.002 if k < 4000 else (k - 4000) * 0.002   # time goes back at 8 s
        if k == 1234:
            for s in (fast, ref):
                s.set_interval_us(ml.MAVLINK_MSG_ID_ATTITUDE, 25_000)
        if k == 2345:
            for s in (fast, ref):
                s.set_rate_hz(ml.MAVLINK_MSG_ID_RAW_IMU, 50.0)
        due = fast.due(t)
        assert due == ref.due(t), k
        seen.append(bool(due))
        if not due:
            assert fast.next_due_s() > t
    assert 0 < sum(seen) < len(seen) / 2                # most ticks have nothing due


def test_stream_groups_cover_defaults():
    assert ml.MAVLINK_MSG_ID_ATTITUDE in STREAM_GROUPS[ml.MAV_DATA_STREAM_EXTRA1]
    assert ml.MAVLINK_MSG_ID_SYS_STATUS in STREAM_GROUPS[ml.MAV_DATA_STREAM_EXTENDED_STATUS]
    assert set(STREAM_GROUPS[ml.MAV_DATA_STREAM_ALL]) >= set(STREAM_GROUPS[ml.MAV_DATA_STREAM_POSITION])


def test_param_server():
    store = ParamStore()
    seen = []
    srv = ParamServer(store, lambda n, v: seen.append((n, v)))
    cursor, got = 0, []
    while cursor is not None:
        msgs, cursor = srv.burst(packer(), cursor, 7)
        got += [roundtrip(m) for m in msgs]
    assert [m.param_index for m in got] == list(range(len(store.names)))
    assert {m.param_count for m in got} == {len(store.names)}
    assert [m.param_id for m in got] == store.names
    types = {m.param_id: m.param_type for m in got}      # ArduCopter 4.7's, read from its SITL
    assert (types["FS_GCS_ENABLE"], types["ANGLE_MAX"], types["RTL_ALT"], types["WPNAV_SPEED"],
            types["SR0_POSITION"], types["MIS_TOTAL"]) == (
        ml.MAV_PARAM_TYPE_INT8, ml.MAV_PARAM_TYPE_INT16, ml.MAV_PARAM_TYPE_INT32,
        ml.MAV_PARAM_TYPE_REAL32, ml.MAV_PARAM_TYPE_INT16, ml.MAV_PARAM_TYPE_INT16)
    int_msg = next(m for m in got if m.param_id == "ABS_ADAPT")
    assert int_msg.param_type == ml.MAV_PARAM_TYPE_INT8 and int_msg.param_value == 1.0
    # a fraction for an integer parameter: truncated after +0.01 (AP_Param::set_float)
    frac = roundtrip(GCS.param_set_encode(1, 1, b"FS_GCS_ENABLE", 1.6, 9), src=(255, 190))
    assert srv.set(packer(), frac).text is None and store.get("FS_GCS_ENABLE") == 1.0
    frac = roundtrip(GCS.param_set_encode(1, 1, b"FS_GCS_ENABLE", 2.9999, 9), src=(255, 190))
    assert srv.set(packer(), frac).text is None and store.get("FS_GCS_ENABLE") == 3.0
    seen.clear()
    ro = roundtrip(GCS.param_set_encode(1, 1, b"MIS_TOTAL", 12, 4), src=(255, 190))
    reply = srv.set(packer(), ro)            # the vehicle's own count: refused, said why
    assert reply.text is not None and store.get("MIS_TOTAL") == 1.0 and not seen
    bad = roundtrip(GCS.param_set_encode(1, 1, b"ABS_C1", 1e6, ml.MAV_PARAM_TYPE_REAL32), src=(255, 190))
    reply = srv.set(packer(), bad)
    assert reply.messages[0].param_value == store.spec("ABS_C1").default and reply.text is not None \
        and not seen
    ok = roundtrip(GCS.param_set_encode(1, 1, b"ABS_C1", 25.0, ml.MAV_PARAM_TYPE_REAL32), src=(255, 190))
    reply = srv.set(packer(), ok)
    assert reply.messages[0].param_value == 25.0 and seen == [("ABS_C1", 25.0)]
    unknown = roundtrip(GCS.param_set_encode(1, 1, b"NOPE", 1.0, 9), src=(255, 190))
    reply = srv.set(packer(), unknown)
    assert reply.messages == [] and reply.text is not None
    lam = roundtrip(GCS.param_set_encode(1, 1, b"ABS_LAM1", 1e-5, 9), src=(255, 190))
    assert srv.set(packer(), lam).text is None and store.get("ABS_LAM1") == 1e-5
