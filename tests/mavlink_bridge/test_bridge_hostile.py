"""Hostile input: every handled message type with arbitrary field values, garbage, floods.

Messages are built from the dialect's message classes with arbitrary values in every
field (NaN, ±inf, huge floats, every integer of the field's type: unknown enum values
included), packed with a pymavlink packer and fed to the bridge's receive path
(``MavlinkBridge.feed``). A recording handler checks that every Command it is given
holds finite numbers only; the bridge must never raise and must answer every command.
"""
from __future__ import annotations

import dataclasses
import math
import multiprocessing
import random
import socket
import threading
import time

from hypothesis import HealthCheck, given, settings, strategies as st

from mavlink_bridge.dialect import mavlink as ml, mavutil, packer  # sets MAVLINK20 first
from fc.commands import ACCEPTED, CommandResult, LoadMission
from fc.params import ParamStore
from mavlink_bridge import links as links_mod
from mavlink_bridge.bridge import MavlinkBridge
from test_bridge_sockets import HOME, fixed_status, free_udp_port, wait_ack

HANDLED = ["HEARTBEAT", "COMMAND_LONG", "COMMAND_INT", "SET_MODE", "SET_POSITION_TARGET_LOCAL_NED",
           "SET_POSITION_TARGET_GLOBAL_INT", "SET_ATTITUDE_TARGET", "MANUAL_CONTROL", "PARAM_SET",
           "PARAM_REQUEST_READ", "PARAM_REQUEST_LIST", "REQUEST_DATA_STREAM", "TIMESYNC",
           "MISSION_COUNT", "MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_REQUEST_LIST",
           "MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT",
           "MISSION_ACK"]
CLASSES = {c.msgname: c for c in ml.mavlink_map.values()}
INT_RANGES = {"uint8_t": (0, 2**8 - 1), "int8_t": (-2**7, 2**7 - 1), "uint16_t": (0, 2**16 - 1),
              "int16_t": (-2**15, 2**15 - 1), "uint32_t": (0, 2**32 - 1),
              "int32_t": (-2**31, 2**31 - 1), "uint64_t": (0, 2**64 - 1),
              "int64_t": (-2**63, 2**63 - 1)}
SUPPORTED_CMDS = [400, 22, 21, 20, 17, 176, 178, 179, 115, 511, 510, 512, 520, 410, 300, 224]
MODES = [0, 2, 3, 4, 5, 6, 9, 17]

floats32 = st.one_of(st.floats(width=32), st.sampled_from([math.nan, math.inf, -math.inf, 3.4e38,
                                                           -3.4e38, 0.0, -1.0, 1.0, 1e-45]))


def _int_strategy(name: str, ftype: str):
    lo, hi = INT_RANGES[ftype]
    if name in ("target_system", "target", "target_component"):
        return st.sampled_from([0, 1, 1, 1, 2, 255])           # mostly for us
    if name == "command":
        return st.one_of(st.sampled_from(SUPPORTED_CMDS), st.integers(lo, hi))
    if name == "custom_mode":
        return st.one_of(st.sampled_from(MODES), st.integers(lo, hi))
    if name in ("x", "y", "lat_int", "lon_int") and ftype == "int32_t":
        return st.one_of(st.integers(lo, hi), st.integers(-900_000_000, 900_000_000))
    if name in ("seq", "count"):
        return st.one_of(st.integers(0, 5), st.integers(lo, hi))
    return st.one_of(st.integers(lo, hi), st.integers(max(lo, -3), min(hi, 30)))


def message_strategy(mtype: str):
    cls = CLASSES[mtype]
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths))
    parts = []
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes):
        n = lengths.get(name, 0)
        if ftype == "char":
            s = st.one_of(st.sampled_from([b"ANGLE_MAX", b"WPNAV_SPEED", b"SYSID_THISMAV"]),
                          st.binary(max_size=n or 1))
        elif ftype in ("float", "double"):
            s = st.lists(floats32, min_size=n, max_size=n) if n else floats32
        else:
            base = _int_strategy(name, ftype)
            s = st.lists(base, min_size=n, max_size=n) if n else base
        parts.append(s)
    return st.tuples(*parts).map(lambda vals: cls(*vals))


ALL_MESSAGES = st.one_of(*[message_strategy(t) for t in HANDLED])


def _finite_or_allowed_nan(obj, path="") -> list[str]:
    bad = []
    if isinstance(obj, float):
        nan_ok = "items[" in path and ".params[" in path     # MAVLink's "default" NaN
        if math.isinf(obj) or (math.isnan(obj) and not nan_ok):
            bad.append(path)
    elif dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        for f in dataclasses.fields(obj):
            bad += _finite_or_allowed_nan(getattr(obj, f.name), f"{path}.{f.name}")
    elif isinstance(obj, (tuple, list)):
        for i, x in enumerate(obj):
            bad += _finite_or_allowed_nan(x, f"{path}[{i}]")
    return bad


class RecordingBridge(MavlinkBridge):
    """Records every message sent, per link index."""

    def __init__(self, *a, **kw):
        self.sent: list = []
        super().__init__(*a, **kw)

    def _send(self, link, msg) -> None:
        if msg is not None:
            self.sent.append(msg)
        super()._send(link, msg)


class Recorder:
    def __init__(self):
        self.commands = []
        self.violations = []

    def handle(self, cmd) -> CommandResult:
        self.commands.append(cmd)
        bad = _finite_or_allowed_nan(cmd, type(cmd).__name__)
        if bad:
            self.violations.append((cmd, bad))
        if isinstance(cmd, LoadMission):
            for it in cmd.mission.items:
                if it.pos_ned_m is not None:
                    assert all(math.isfinite(x) for x in it.pos_ned_m)
        return ACCEPTED


_CACHE: dict = {}


def make_bridge(signing_key=None):
    rec = Recorder()
    b = RecordingBridge([f"udpout:127.0.0.1:{free_udp_port()}"], params=ParamStore(),
                        home_lla=HOME, handler=rec.handle, signing_key=signing_key)
    return b, rec


def shared():
    if "b" not in _CACHE:
        _CACHE["b"] = make_bridge()
        _CACHE["t"] = 0.0
    return _CACHE["b"]


GCS = packer(255, 190)


@settings(max_examples=1500, deadline=None, suppress_health_check=list(HealthCheck))
@given(ALL_MESSAGES)
def test_every_handled_message_with_arbitrary_values(msg):
    b, rec = shared()
    _CACHE["t"] += 0.01
    t = _CACHE["t"]
    errors_before = b.stats["errors"] + b.stats["handler_errors"]
    b.sent.clear()
    buf = msg.pack(GCS)
    b.feed(buf, t, fixed_status(t))
    assert rec.violations == []
    assert b.stats["errors"] + b.stats["handler_errors"] == errors_before
    assert b.stats["nonfinite_blocked"] == 0          # decoders refused it before _call
    mtype = msg.get_type()
    if mtype in ("COMMAND_LONG", "COMMAND_INT"):
        for_us = msg.target_system in (0, 1) and msg.target_component in (0, 1)
        acks = [m for m in b.sent if m.get_type() == "COMMAND_ACK"]
        if for_us:
            assert len(acks) == 1 and acks[0].command == msg.command, (msg, acks)
            assert acks[0].target_system == 255
        else:
            assert acks == []
    if mtype == "SET_MODE" and msg.target_system in (0, 1):
        acks = [m for m in b.sent if m.get_type() == "COMMAND_ACK"]
        assert len(acks) == 1 and acks[0].command == ml.MAVLINK_MSG_ID_SET_MODE
    if mtype == "PARAM_SET" and msg.target_system in (0, 1) and msg.target_component in (0, 1):
        name = msg.param_id.decode("ascii", "replace") if isinstance(msg.param_id, bytes) \
            else msg.param_id
        name = name.split("\x00")[0][:16]
        if name in b.params.names:
            vals = [m for m in b.sent if m.get_type() == "PARAM_VALUE"]
            assert len(vals) == 1 and math.isfinite(vals[0].param_value)
            assert vals[0].param_value == b.params.get(name) or \
                abs(vals[0].param_value - b.params.get(name)) <= 1e-6 * abs(b.params.get(name))


@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=700))
def test_random_bytes_never_raise(data):
    b, rec = shared()
    before = b.stats["errors"]
    b.feed(data, 1.0, fixed_status(1.0))
    b.feed(data, 1.0, fixed_status(1.0), datagram=False)       # as a byte stream too
    assert b.stats["errors"] == before and rec.violations == []


@settings(max_examples=300, deadline=None)
@given(ALL_MESSAGES, st.integers(0, 300), st.integers(0, 255), st.booleans())
def test_corrupted_and_truncated_frames(msg, pos, value, truncate):
    b, rec = shared()
    buf = bytearray(msg.pack(GCS))
    i = pos % len(buf)
    if truncate:
        buf = buf[:i]
    elif buf[i] != value:
        buf[i] = value
    bad_before = b.stats["bad"]
    b.feed(bytes(buf), 1.0, fixed_status(1.0))
    assert rec.violations == []
    if truncate and i > 0:
        assert b.stats["bad"] > bad_before                        # counted, never silent


def test_bad_datagram_cannot_eat_the_next():
    b, rec = make_bridge()
    arm = GCS.command_long_encode(1, 1, ml.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    fake_header = b"garbage" + bytes([0xFD, 0xFF, 0x00, 0x00, 0x01, 0x02, 0x03])
    b.feed(fake_header, 1.0, fixed_status(1.0))
    b.feed(arm.pack(GCS), 1.0, fixed_status(1.0))
    assert len(rec.commands) == 1 and b.stats["bad_truncated"] >= 1
    # a datagram holding a fake header, then a valid frame: the frame is found as well
    b.feed(bytes([0xFD, 0xC8]) + arm.pack(GCS), 1.0, fixed_status(1.0))
    assert len(rec.commands) == 2
    # a bad CRC, an unknown message id
    crc = bytearray(arm.pack(GCS))
    crc[-1] ^= 0xFF
    b.feed(bytes(crc), 1.0, fixed_status(1.0))
    unknown = bytearray(arm.pack(GCS))
    unknown[7:10] = (0xEE, 0xEE, 0x0E)
    b.feed(bytes(unknown), 1.0, fixed_status(1.0))
    assert b.stats["bad_crc"] == 1 and b.stats["bad_unknown_id"] == 1 and len(rec.commands) == 2
    b.close()


def test_garbage_datagram_then_command_over_udp():
    """Over a real socket: the first arm after a fake-header datagram is answered."""
    port = free_udp_port()
    client = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
    rec = Recorder()
    b = MavlinkBridge([f"udpout:127.0.0.1:{port}"], params=ParamStore(), home_lla=HOME,
                      handler=rec.handle)
    stop = threading.Event()

    def run():
        t = 0.0
        while not stop.is_set():
            st_ = fixed_status(t)
            b.poll(t, st_)
            b.send_telemetry(t, st_)
            t += 0.01
            time.sleep(0.002)
    th = threading.Thread(target=run, daemon=True)
    th.start()
    try:
        assert client.wait_heartbeat(timeout=5) is not None
        for _ in range(5):
            client.write(b"\x00junk" + bytes([0xFD, 0xF0, 0, 0, 7]))
            client.arducopter_arm()
            ack = wait_ack(client, ml.MAV_CMD_COMPONENT_ARM_DISARM, timeout=2.0)
            assert ack is not None and ack.result == ml.MAV_RESULT_ACCEPTED
        assert b.stats["bad_truncated"] >= 5
    finally:
        stop.set()
        th.join(2)
        b.close()
        client.close()


# ------------------------------------------------------------------ flood
FLOOD_RATE = 10_000        # messages per second
FLOOD_S = 3.0
TICK_S = 0.002             # 500 Hz


def _flood_sender(port: int, rate: int, duration_s: float, ready) -> None:
    """In its own process (so that it does not compete with the loop for the GIL)."""
    rng = random.Random(7)
    mav = packer(255, 190)
    valid = [
        mav.heartbeat_encode(ml.MAV_TYPE_GCS, 8, 0, 0, 0),
        mav.command_long_encode(1, 1, 400, 0, math.nan, 0, 0, 0, 0, 0, 0),
        mav.command_long_encode(1, 1, 31999, 0, 0, 0, 0, 0, 0, 0, 0),
        mav.set_position_target_local_ned_encode(0, 1, 1, 1, 0, math.inf, 0, 0, 0, 0, 0, 0, 0,
                                                 0, 0, 0),
        mav.manual_control_encode(1, 0, 0, 500, 0, 0),
        mav.param_request_read_encode(1, 1, b"ANGLE_MAX", -1),
        mav.command_long_encode(2, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0),
    ]
    frames = [m.pack(mav) for m in valid]
    garbage = [bytes(rng.randrange(256) for _ in range(rng.randrange(1, 120))) for _ in range(20)]
    garbage += [b"\xfd\xff" + g for g in garbage[:10]]
    pool = frames * 3 + garbage
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    ready.set()
    batch = rate // 100
    sent = 0
    t0 = time.perf_counter()
    for k in range(int(duration_s * 100)):
        for _ in range(batch):
            try:
                s.sendto(pool[rng.randrange(len(pool))], ("127.0.0.1", port))
                sent += 1
            except OSError:
                pass
        delay = t0 + (k + 1) * 0.01 - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
    s.close()


def _run_loop(b, seconds: float):
    """poll() + send_telemetry() at 500 Hz against a deadline schedule; (ticks, missed,
    lateness, handled, CPU seconds of each poll, the most messages one poll handled, the
    most reads one poll made on the link)."""
    ticks = missed = handled = 0
    lateness, poll_cpu = [], []
    most_handled = most_reads = 0
    link = b._links[0]
    reads = [0]
    recv = link.conn.recv

    def counted_recv(*args):
        reads[0] += 1
        return recv(*args)
    link.conn.recv = counted_recv
    cpu = time.thread_time
    t0 = time.perf_counter()
    k = 0
    try:
        while time.perf_counter() - t0 < seconds:
            target = t0 + k * TICK_S
            delay = target - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            late = time.perf_counter() - target
            lateness.append(late)
            ticks += 1
            if late > TICK_S:
                missed += 1
                k += int(late // TICK_S)      # skip the slots we cannot make, as a loop would
            sim = k * TICK_S
            st_ = fixed_status(sim)
            c0, reads[0] = cpu(), 0
            n = b.poll(sim, st_)
            poll_cpu.append(cpu() - c0)
            handled += n
            most_handled, most_reads = max(most_handled, n), max(most_reads, reads[0])
            b.send_telemetry(sim, st_)
            k += 1
    finally:
        link.conn.recv = recv
    lateness.sort()
    poll_cpu.sort()
    return ticks, missed, lateness, handled, poll_cpu, most_handled, most_reads


def test_flood_does_not_stall_the_loop():
    port = free_udp_port()
    rec = Recorder()
    b = MavlinkBridge([f"udpin:127.0.0.1:{port}"], params=ParamStore(), home_lla=HOME,
                      handler=rec.handle)
    try:
        # the machine's own noise first (2 cores, maybe shared), then the flood
        bt, bm, *_ = _run_loop(b, 1.0)
        ctx = multiprocessing.get_context("fork")
        ready = ctx.Event()
        sender = ctx.Process(target=_flood_sender, args=(port, FLOOD_RATE, FLOOD_S, ready),
                             daemon=True)
        sender.start()
        assert ready.wait(10)
        ticks, missed, lateness, handled, poll_cpu, most_handled, most_reads = _run_loop(
            b, FLOOD_S)
        sender.join(10)
    finally:
        b.close()
    frac, base = missed / ticks, bm / bt
    print(f"\nflood: baseline {bt} ticks {bm} missed ({100 * base:.2f} %); flood {ticks} ticks, "
          f"{missed} missed ({100 * frac:.2f} %), lateness median "
          f"{lateness[len(lateness) // 2] * 1e6:.0f} us p99 {lateness[int(len(lateness) * 0.99)] * 1e6:.0f}"
          f" us max {lateness[-1] * 1e6:.0f} us; handled {handled} messages, "
          f"{b.stats['datagrams']} datagrams, bad {b.stats['bad']}, refused {b.stats['refused']}, "
          f"ignored_other_target {b.stats['ignored_other_target']}, "
          f"cap {links_mod.MAX_MESSAGES_PER_POLL}/poll; poll CPU p99 "
          f"{poll_cpu[int(len(poll_cpu) * 0.99)] * 1e6:.0f} us max {poll_cpu[-1] * 1e6:.0f} us")
    assert rec.violations == [] and b.stats["errors"] == 0
    assert handled > 1000, "the bridge stopped reading"
    # The loop keeps its 500 Hz under the flood because a poll's work is bounded: at most
    # MAX_MESSAGES_PER_POLL messages handled and MAX_READS_PER_POLL datagrams read per link
    # and poll, whatever is waiting (counted, not timed: this shared machine's timing is
    # not the bridge's; the poll's CPU time is printed above, ~0.6 ms p99 measured, 4.4 ms
    # without the caps, which handle a whole backlog in one poll).
    assert most_handled <= links_mod.MAX_MESSAGES_PER_POLL, most_handled
    assert most_reads <= links_mod.MAX_READS_PER_POLL, most_reads
    assert most_handled >= links_mod.MAX_MESSAGES_PER_POLL // 2, "the flood never filled a poll"
    # a loop that stalls outright would also show here (a bound loose enough for load)
    assert frac < 0.25 + 2 * base, f"{100 * frac:.1f} % of ticks late (idle {100 * base:.1f} %)"


def test_fuzz_target_plain_mode():
    """fuzz/fuzz_bridge_parser.py without atheris: a few thousand mutated inputs."""
    import os
    import subprocess
    import sys
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    r = subprocess.run([sys.executable, os.path.join(root, "fuzz", "fuzz_bridge_parser.py"),
                        "--plain", "3000", "--seed", "1"], capture_output=True, text=True,
                       timeout=120, cwd=root)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "3000 inputs, no finding" in r.stdout
