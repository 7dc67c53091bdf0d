"""vehicle.shm_link: the shared-memory channel between two real processes, its blocking
fallback, lost wake-up recovery, peer exit, layout and cleanup."""
import os
import struct
import subprocess
import sys
import time

import pytest

from vehicle import shm_file, shm_link
from vehicle.shm_file import (CAPACITY, MAGIC, OFF_REQ_DATA, OFF_REQ_LEN, OFF_REQ_SEQ, SIZE,
                              ShmUnsupported, shm_supported, sweep_stale)
from vehicle.shm_link import PeerGone, ShmChannel

pytestmark = pytest.mark.skipif(not shm_supported(), reason="shm link needs x86-64 and /dev/shm")

# The peer: attach, answer each request with its bytes reversed; b"stop" ends it.
# argv: path, spin_s, ring (1/0), delay_s before each answer, exit_without_answer (1/0),
# spin_yield (1/0)
PEER = r"""
import sys, time
from vehicle.shm_link import ShmChannel
path, spin_s, delay_s = sys.argv[1], float(sys.argv[2]), float(sys.argv[4])
ring, mute = sys.argv[3] == "1", sys.argv[5] == "1"
ch = ShmChannel.attach(path, spin_s=spin_s, spin_yield=sys.argv[6] == "1")
print("attached", flush=True)
while True:
    data = ch.recv(30.0)
    if data is None or data == b"stop" or mute:
        break
    if delay_s:
        time.sleep(delay_s)
    ch.send(data[::-1], ring=ring)
print(" ".join(f"{k}={v}" for k, v in ch.counters().items()), flush=True)
ch.close()
"""


class Peer:
    def __init__(self, ch, spin_s=200e-6, ring=True, delay_s=0.0, mute=False, spin_yield=False):
        self.proc = subprocess.Popen(
            [sys.executable, "-c", PEER, ch.path, str(spin_s), "1" if ring else "0", str(delay_s),
             "1" if mute else "0", "1" if spin_yield else "0"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert self.proc.stdout.readline().strip() == "attached", self.proc.stderr.read()

    def stop(self, ch=None):
        if ch is not None and self.proc.poll() is None:
            ch.send(b"stop")
        try:
            out, err = self.proc.communicate(timeout=30)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.communicate()
        return out, err


@pytest.fixture
def channel():
    ch = ShmChannel.create()
    yield ch
    ch.close()
    assert not os.path.exists(ch.path)


def test_round_trips_spinning(channel):
    peer = Peer(channel)
    channel.unlink()  # both mapped: the name is no longer needed
    assert not os.path.exists(channel.path)
    try:
        for i in range(2000):
            msg = i.to_bytes(4, "little") + bytes(56) + b"x" * (i % 200)
            channel.send(msg)
            assert channel.recv(10.0) == msg[::-1]
        big = bytes(range(256)) * 2  # a full slot
        assert len(big) == CAPACITY
        channel.send(big)
        assert channel.recv(10.0) == big[::-1]
    finally:
        out, err = peer.stop(channel)
    assert peer.proc.returncode == 0, err
    assert channel.received == 2001 and channel.skipped == 0 and channel.timeouts == 0
    assert "received=2002" in out  # 2001 requests + stop


def test_round_trips_yield_spinning_on_one_cpu(channel):
    """Both ends on one CPU, spinning with sched_yield(): each lets the other run."""
    old = os.sched_getaffinity(0)
    cpu = min(old)
    channel.spin_yield = True
    peer = Peer(channel, spin_yield=True)
    try:
        os.sched_setaffinity(peer.proc.pid, {cpu})
        os.sched_setaffinity(0, {cpu})
        for i in range(500):
            channel.send(i.to_bytes(8, "little"))
            assert channel.recv(10.0) == i.to_bytes(8, "little")[::-1]
    finally:
        os.sched_setaffinity(0, old)
        out, err = peer.stop(channel)
    assert peer.proc.returncode == 0, err
    assert channel.received == 500
    assert channel.ready_hits + channel.spin_hits + channel.blocked == 500 and channel.timeouts == 0


def test_blocking_fallback_both_sides(channel):
    """spin 0 on both ends and a slow peer: a wait that finds nothing blocks and is woken
    by the doorbell.

    Each end pauses before it answers, so the other end is normally waiting already; a
    wait can still find its message there on arrival when this loaded machine deschedules
    a process at the wrong moment (counted as ``ready_hits``), hence "most", not "all".
    """
    channel.spin_s = 0.0
    peer = Peer(channel, spin_s=0.0, delay_s=0.002)
    try:
        for i in range(50):
            time.sleep(0.001)  # the peer is normally blocked by now
            channel.send(bytes([i]) * 60)
            assert channel.recv(10.0) == bytes([i]) * 60
    finally:
        out, err = peer.stop(channel)
    assert peer.proc.returncode == 0, err
    assert channel.spin_hits == 0 and channel.timeouts == 0
    assert channel.blocked + channel.ready_hits == 50 and channel.blocked >= 40
    assert channel.wakeups + channel.lost_wakeups >= channel.blocked  # rung (or recovered)
    assert channel.wakeups > 0
    peer_counts = {k: int(v) for k, v in (kv.split("=") for kv in out.split())}
    assert peer_counts["received"] == 51 and peer_counts["spin_hits"] == 0  # 50 + stop
    assert peer_counts["blocked"] + peer_counts["ready_hits"] == 51
    assert peer_counts["blocked"] >= 40 and peer_counts["doorbells"] > 0


def test_lost_wakeup_recovered_by_the_poll_timeout(channel):
    """A peer that never rings: each wait ends on its block_s poll timeout and is counted."""
    channel.spin_s, channel.block_s = 0.0, 0.005
    peer = Peer(channel, ring=False, delay_s=0.02)
    try:
        for i in range(5):
            channel.send(b"ping %d" % i)
            assert channel.recv(10.0) == (b"ping %d" % i)[::-1]
    finally:
        peer.stop(channel)
    assert channel.wakeups == 0 and channel.timeouts == 0
    assert channel.blocked + channel.ready_hits == 5 and channel.blocked >= 3
    assert channel.lost_wakeups == channel.blocked  # every blocking wait ended on its timeout


def test_recv_times_out_with_none(channel):
    peer = Peer(channel, mute=True)
    channel.send(b"hello")  # read, never answered
    peer.stop()
    channel.spin_s = 0.0
    assert channel.recv(0.05) is None and channel.timeouts == 1


def test_peer_exit_ends_the_wait(channel):
    peer = Peer(channel, mute=True)
    channel.watch_peer(peer.proc.pid)
    channel.send(b"never answered")
    with pytest.raises(PeerGone):
        channel.recv(60.0)  # ends when the peer exits, long before 60 s
    peer.stop()


def test_layout_and_header(channel):
    with open(channel.path, "rb") as fh:
        raw = fh.read()
    assert len(raw) == SIZE
    magic, version, capacity = struct.unpack_from("<IHxxI", raw, 0)
    assert (magic, version, capacity) == (MAGIC, 1, 512) and raw[:4] == b"QSHM"
    assert struct.unpack_from("<Q", raw, 16)[0] == os.getpid()
    channel.send(b"abc")
    with open(channel.path, "rb") as fh:
        raw = fh.read()
    assert struct.unpack_from("<QQ", raw, OFF_REQ_SEQ) == (1, 3)
    assert OFF_REQ_LEN == OFF_REQ_SEQ + 8 and raw[OFF_REQ_DATA:OFF_REQ_DATA + 3] == b"abc"
    assert oct(os.stat(channel.path).st_mode & 0o777) == "0o600"


def test_attach_refuses_what_is_not_a_channel(tmp_path):
    bogus = tmp_path / "qdst-link-1-00"
    bogus.write_bytes(bytes(SIZE))
    with pytest.raises(ValueError):
        ShmChannel.attach(str(bogus))
    with pytest.raises(OSError):
        ShmChannel.attach(str(tmp_path / "missing"))


def test_refused_on_other_architectures(monkeypatch, tmp_path):
    monkeypatch.setattr(shm_file.platform, "machine", lambda: "aarch64")
    assert not shm_supported()
    with pytest.raises(ShmUnsupported, match="x86-64"):
        ShmChannel.create(directory=str(tmp_path))


def test_sweep_removes_files_of_dead_creators_only(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = tmp_path / f"qdst-link-{dead.pid}-0123abcd"
    live = tmp_path / f"qdst-link-{os.getpid()}-0123abcd"
    other = tmp_path / f"unrelated-{dead.pid}"
    for p in (stale, live, other):
        p.write_bytes(b"")
    assert sweep_stale(str(tmp_path)) == [str(stale)]
    assert not stale.exists() and live.exists() and other.exists()
    # create() sweeps first
    stale.write_bytes(b"")
    ch = ShmChannel.create(directory=str(tmp_path))
    ch.close()
    assert not stale.exists() and not os.path.exists(ch.path)


CREATOR = r"""
import sys, time
from vehicle.shm_link import ShmChannel
ch = ShmChannel.create(directory=sys.argv[1])
print(ch.path, flush=True)
time.sleep(60)
"""


def test_attacher_removes_the_name_when_the_creator_was_killed(tmp_path):
    """The creator SIGKILLed before it unlinked: the surviving attacher cleans up."""
    proc = subprocess.Popen([sys.executable, "-c", CREATOR, str(tmp_path)],
                            stdout=subprocess.PIPE, text=True)
    try:
        path = proc.stdout.readline().strip()
        ch = ShmChannel.attach(path)
        assert ch.creator_pid == proc.pid
    finally:
        proc.kill()
        proc.wait()
        proc.stdout.close()
    assert os.path.exists(path)
    ch.close()
    assert not os.path.exists(path)


def test_attacher_leaves_the_name_of_a_live_creator(channel):
    ch = ShmChannel.attach(channel.path)  # same process: creator alive
    ch.close()
    assert os.path.exists(channel.path)


def test_pingpong_ceiling_helper():
    assert shm_link.pingpong_us(200) > 0.0
