"""The bridge's cheap tick: lazy status snapshots and the wall-time gate on socket reads.

What a ground tool receives per simulated second must not depend on either: these
tests compare, tick by tick, the frames a bridge with a status source sends with
those of a bridge handed a fresh status at every call.
"""
from __future__ import annotations

from dataclasses import replace

from mavlink_bridge.dialect import mavlink as ml, mavutil  # sets MAVLINK20 before any connection
from fc.commands import ACCEPTED
from fc.params import ParamStore
from fc.status import Severity, StatusText
from mavlink_bridge.bridge import MavlinkBridge

from test_bridge_sockets import HOME, fixed_status, free_udp_port, wait_ack

TICK_S = 0.002


class Capture:
    """A tlog stand-in: the message ids of every frame the bridge sends or receives."""

    def __init__(self) -> None:
        self.ids: list[int] = []

    def write(self, frame: bytes, wall_s: float | None = None) -> None:
        m = mavutil.mavlink.MAVLink(None).decode(bytearray(frame))
        self.ids.append(m.get_msgId())

    def tick(self) -> None:
        pass

    def close(self) -> None:
        pass


def _status_at(k: int):
    st = fixed_status(k * TICK_S)
    if k >= 713:                     # home moved (DO_SET_HOME) at tick 713: no stream is due
        st = replace(st, home_ned_m=(5.0, 0.0, -1.0))
    if k >= 1317:                    # the mission advanced at tick 1317: no stream is due
        st = replace(st, mission_current=2, mission_count=3)
    return st


def _fly(lazy: bool, ticks: int = 2500):
    cap = Capture()
    b = MavlinkBridge([f"udpout:127.0.0.1:{free_udp_port()}"], params=ParamStore(),
                      home_lla=HOME, handler=lambda c: ACCEPTED, tlog=cap)
    calls = []
    k = 0
    if lazy:
        def source():
            calls.append(k)
            return _status_at(k)
        b.set_status_source(source)
    per_tick = []
    try:
        for k in range(ticks):
            status = None if lazy else _status_at(k)
            b.poll(k * TICK_S, status)
            if k in (713, 1317):                 # the flight controller announces both
                b.send_statustext(StatusText(Severity.INFO, "Home set" if k == 713
                                             else "Reached command #1"))
            b.send_telemetry(k * TICK_S, status)
            per_tick.append(tuple(cap.ids))
            cap.ids.clear()
    finally:
        b.close()
    return per_tick, calls


def test_lazy_status_sends_the_same_frames_at_the_same_ticks_with_few_snapshots():
    eager, _ = _fly(lazy=False)
    lazy, calls = _fly(lazy=True)
    assert lazy == eager
    sent = [ids for ids in eager if ids]
    assert ml.MAVLINK_MSG_ID_HOME_POSITION in eager[713]
    # MISSION_CURRENT is not sent because the current item changed (ArduCopter streams it)
    assert ml.MAVLINK_MSG_ID_MISSION_CURRENT not in eager[1317]
    assert len(sent) < len(eager) / 10           # most ticks send nothing ...
    assert len(set(calls)) <= len(sent)          # ... and build no snapshot


def test_sockets_are_read_at_most_every_poll_interval():
    port = free_udp_port()
    client = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
    got = []
    b = MavlinkBridge([f"udpout:127.0.0.1:{port}"], params=ParamStore(), home_lla=HOME,
                      handler=lambda c: got.append(c) or ACCEPTED, poll_interval_s=3600.0)
    try:
        st = fixed_status(0.0)
        b.poll(0.0, st)                          # the first call reads (nothing there yet)
        b.send_telemetry(0.0, st)                # the client learns where we are
        assert client.wait_heartbeat(timeout=5) is not None
        client.arducopter_arm()
        assert wait_ack(client, ml.MAV_CMD_COMPONENT_ARM_DISARM, timeout=0.3) is None
        for k in range(1, 50):                   # within the interval: not read
            assert b.poll(k * TICK_S, st) == 0
        assert got == []
        b.poll_interval_s = 0.0                  # 0: every call reads
        handled = 0
        for k in range(50, 2000):
            handled += b.poll(k * TICK_S, st)
            if handled:
                break
        assert handled == 1 and len(got) == 1
        ack = wait_ack(client, ml.MAV_CMD_COMPONENT_ARM_DISARM, timeout=5)
        assert ack is not None and ack.result == ml.MAV_RESULT_ACCEPTED
    finally:
        b.close()
        client.close()


def test_status_none_needs_a_source():
    import pytest
    b = MavlinkBridge([f"udpout:127.0.0.1:{free_udp_port()}"], params=ParamStore(),
                      home_lla=HOME, handler=lambda c: ACCEPTED)
    try:
        with pytest.raises(ValueError):
            b.poll(0.0, None)
        with pytest.raises(ValueError):
            b.send_telemetry(0.0, None)
        b.set_status_source(lambda: fixed_status(0.0))
        b.poll(0.0, None)
        b.send_telemetry(0.0, None)
    finally:
        b.close()


def test_home_position_follows_do_set_home_on_the_next_tick():
    """ArduCopter sends HOME_POSITION as soon as home is set. With a status source the
    snapshot of the tick that handled DO_SET_HOME is built while the command is decoded,
    before home moves: the change must be looked for again on the next tick, not left to
    the next 10 Hz stream."""
    from fc.commands import SetHome

    port = free_udp_port()
    client = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
    home = [(0.0, 0.0, 0.0)]
    cap = Capture()

    def handler(cmd):
        if isinstance(cmd, SetHome):
            home[0] = tuple(cmd.home_ned_m)
        return ACCEPTED

    b = MavlinkBridge([f"udpout:127.0.0.1:{port}"], params=ParamStore(), home_lla=HOME,
                      handler=handler, tlog=cap, poll_interval_s=0.0)
    k = 0
    snapshots = {}

    def source():  # FlightLoop.current_status: built at most once per tick
        if k not in snapshots:
            snapshots[k] = replace(fixed_status(k * TICK_S), home_ned_m=home[0])
        return snapshots[k]
    b.set_status_source(source)
    sent_home_at = []
    handled_at = None
    try:
        for k in range(400):
            if k == 10:
                assert client.wait_heartbeat(timeout=5) is not None
                client.mav.command_int_send(1, 1, ml.MAV_FRAME_GLOBAL_INT, ml.MAV_CMD_DO_SET_HOME,
                                            0, 0, 0, 0, 0, 0, int(HOME[0] * 1e7) + 1000,
                                            int(HOME[1] * 1e7), HOME[2] + 2.0)
            if b.poll(k * TICK_S) and handled_at is None:
                handled_at = k
            b.send_telemetry(k * TICK_S)
            if ml.MAVLINK_MSG_ID_HOME_POSITION in cap.ids:
                sent_home_at.append(k)
            cap.ids.clear()
            if k >= 10 and handled_at is None:
                import time
                time.sleep(0.002)  # let the datagram arrive
    finally:
        b.close()
    assert handled_at is not None and home[0] != (0.0, 0.0, 0.0)
    after = [t for t in sent_home_at if t >= handled_at]
    assert after and after[0] <= handled_at + 1, (handled_at, sent_home_at)
