"""Shared-memory transport of the FC <-> plant lockstep link (spec: ``docs/plant_link.md``,
section "Shared-memory transport").

It carries the very datagrams of ``vehicle.plant_link`` (the codec is unchanged),
one request slot (FC -> plant) and one reply slot (plant -> FC) in a 4096-byte file
in ``/dev/shm`` mapped by both processes. No sockets on the hot path: a writer
copies the payload, then its length, then bumps the slot's sequence counter; the
reader spins on that counter for a bounded budget (``spin_s``) and only then blocks
on a doorbell (a 1-byte datagram on an abstract AF_UNIX socket, rung only when the
reader has raised its "waiting" flag), polling with a short timeout (``block_s``) so a
lost wake-up costs at most ``block_s`` and is counted.

Memory ordering. The payload must be visible before the new counter. Every store
here is a plain CPU store issued in program order by CPython (slice copy into the
mmap, then an aligned 8-byte store through a ``memoryview`` cast to 'Q'), and a
reader loads the counter before the payload. x86-64 keeps stores in order and loads
in order (TSO), so a reader that sees the new counter sees the whole payload. Other
architectures (ARM, POWER) do not, and Python offers no fence: ``create``/``attach``
refuse any machine but x86-64 (``platform.machine()``) with ``ShmUnsupported``,
and ``fc-sim`` then falls back to UDP. TSO does allow a store followed by a load of
another address to be reordered; that is the one race of the doorbell (writer:
store counter, load flag; reader: store flag, load counter) and why the blocking
wait has a timeout: a missed ring is recovered after ``block_s`` and counted in
``lost_wakeups``.

Lifetime. The FC creates the file (``ShmChannel.create``: a unique name
``qdst-link-<creator pid>-<random>``, O_EXCL, mode 0600) and the plant attaches by path
(``ShmChannel.attach``). Once the plant has said it is attached the creator unlinks
the name (``unlink``): the mappings stay valid, so from then on nothing can leak
whichever process is killed, by SIGKILL too. Before that, a creator that exits
normally or by SIGTERM unlinks in ``close``; an attacher whose creator is gone
unlinks in ``close`` (the survivor cleans up); and ``create`` first removes every
``qdst-link-<pid>-*`` whose pid is no longer alive (``sweep_stale``). The file itself
(layout, name, creation, the checks on attach) is ``vehicle.shm_file``.
"""
from __future__ import annotations

import mmap
import os
import select
import socket
import time

from vehicle.shm_file import (CAPACITY, OFF_CLIENT_WAITING, OFF_CREATOR_PID, OFF_REP_DATA,
                              OFF_REP_LEN, OFF_REP_SEQ, OFF_REQ_DATA, OFF_REQ_LEN, OFF_REQ_SEQ,
                              OFF_SERVER_WAITING, SHM_DIR, SIZE, _pid_alive, attach_file,
                              create_file)

DEFAULT_SPIN_S = 200e-6     # spin budget before blocking, s
DEFAULT_BLOCK_S = 1e-3      # longest blocking poll (bounds the cost of a lost wake-up), s

CLIENT = "client"           # the FC: writes requests, reads replies
SERVER = "server"           # the plant: reads requests, writes replies


class PeerGone(ConnectionError):
    """The peer process exited (its pidfd became readable) while we waited."""


def _doorbell_name(path: str, role: str) -> bytes:
    return b"\0qdst-shm/" + os.path.basename(path).encode() + b"/" + role.encode()


class ShmChannel:
    """One end of the shared-memory request/reply channel.

    Use ``ShmChannel.create()`` (the FC, role CLIENT) and ``ShmChannel.attach(path)``
    (the plant, role SERVER). ``send(payload)`` publishes a message in this end's
    outgoing slot; ``recv(timeout_s)`` waits for the next message in the incoming slot
    (bytes, or None after timeout_s).

    spin_s: spin budget of a wait before it blocks, s (0: block at once).
    spin_yield: call ``os.sched_yield()`` between two looks at the counter while spinning
    (for ends that may share a CPU: the peer, or anyone else, runs first); False: a busy
    spin (fastest when each end has a CPU of its own).
    block_s: longest single blocking poll, s; a wake-up that was lost (or never rung)
    costs at most this and is counted in ``lost_wakeups``.
    peer_pid: if given, a wait ends with PeerGone as soon as that process exits (pidfd).

    Counters: ``sent``, ``received``, ``ready_hits`` (messages already there when
    ``recv`` was called: no wait at all), ``spin_hits`` (messages found while spinning),
    ``blocked`` (waits that reached the blocking phase), ``wakeups`` (doorbells
    received), ``doorbells`` (doorbells rung), ``lost_wakeups`` (a blocking poll timed
    out although the message had arrived), ``timeouts`` (recv returned None),
    ``skipped`` (counter jumped by more than one: messages overwritten unread).
    """

    def __init__(self, path: str, fd: int, role: str, creator: bool, spin_s: float,
                 block_s: float, peer_pid: int | None, spin_yield: bool = False) -> None:
        if not (spin_s >= 0.0 and block_s > 0.0):
            raise ValueError("need spin_s >= 0 and block_s > 0")
        self.path = path
        self.role = role
        self.creator = creator
        self.spin_s = float(spin_s)
        self.block_s = float(block_s)
        self.spin_yield = bool(spin_yield)
        self._unlinked = False
        self._closed = False
        try:
            self._mm = mmap.mmap(fd, SIZE, mmap.MAP_SHARED, mmap.PROT_READ | mmap.PROT_WRITE)
        finally:
            os.close(fd)
        self._q = memoryview(self._mm).cast("Q")
        q = 8  # bytes per index of self._q
        if role == CLIENT:
            tx_seq, tx_len, tx_data = OFF_REQ_SEQ, OFF_REQ_LEN, OFF_REQ_DATA
            rx_seq, rx_len, rx_data = OFF_REP_SEQ, OFF_REP_LEN, OFF_REP_DATA
            my_wait, peer_wait, peer_role = OFF_CLIENT_WAITING, OFF_SERVER_WAITING, SERVER
        else:
            tx_seq, tx_len, tx_data = OFF_REP_SEQ, OFF_REP_LEN, OFF_REP_DATA
            rx_seq, rx_len, rx_data = OFF_REQ_SEQ, OFF_REQ_LEN, OFF_REQ_DATA
            my_wait, peer_wait, peer_role = OFF_SERVER_WAITING, OFF_CLIENT_WAITING, CLIENT
        self._tx_seq_i, self._tx_len_i, self._tx_data = tx_seq // q, tx_len // q, tx_data
        self._rx_seq_i, self._rx_len_i, self._rx_data = rx_seq // q, rx_len // q, rx_data
        self._my_wait_i, self._peer_wait_i = my_wait // q, peer_wait // q
        self._tx_seq = self._tx_seq0 = self._q[self._tx_seq_i]
        self._rx_last = self._rx_last0 = self._q[self._rx_seq_i]
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self._sock.bind(_doorbell_name(path, role))
        self._sock.setblocking(False)
        self._peer_name = _doorbell_name(path, peer_role)
        self._poll = select.poll()
        self._poll.register(self._sock.fileno(), select.POLLIN)
        self._pidfd = -1
        if peer_pid is not None:
            self.watch_peer(peer_pid)
        self.ready_hits = self.spin_hits = self.blocked = 0
        self.wakeups = self.doorbells = self.lost_wakeups = self.timeouts = self.skipped = 0

    # ------------------------------------------------------------ construction
    @classmethod
    def create(cls, directory: str = SHM_DIR, spin_s: float = DEFAULT_SPIN_S,
               block_s: float = DEFAULT_BLOCK_S, peer_pid: int | None = None,
               spin_yield: bool = False) -> "ShmChannel":
        """New channel file in ``directory`` (unique name, mode 0600); this end is the CLIENT."""
        path, fd = create_file(directory)
        try:
            return cls(path, fd, CLIENT, True, spin_s, block_s, peer_pid, spin_yield)
        except BaseException:
            os.unlink(path)
            raise

    @classmethod
    def attach(cls, path: str, spin_s: float = DEFAULT_SPIN_S, block_s: float = DEFAULT_BLOCK_S,
               peer_pid: int | None = None, spin_yield: bool = False) -> "ShmChannel":
        """Map the channel at ``path`` made by ``create``; this end is the SERVER.

        Raises ValueError if the file is not such a channel, OSError if it cannot be opened.
        """
        fd = attach_file(path)
        return cls(path, fd, SERVER, False, spin_s, block_s, peer_pid, spin_yield)

    @property
    def sent(self) -> int:
        """Messages published by this end."""
        return self._tx_seq - self._tx_seq0

    @property
    def received(self) -> int:
        """Messages read (or dropped by ``discard``) by this end, counting any skipped."""
        return self._rx_last - self._rx_last0

    @property
    def creator_pid(self) -> int:
        return self._q[OFF_CREATOR_PID // 8]

    def watch_peer(self, pid: int) -> None:
        """End waits with PeerGone when process ``pid`` exits (Linux pidfd)."""
        if self._pidfd >= 0:
            self._poll.unregister(self._pidfd)
            os.close(self._pidfd)
            self._pidfd = -1
        try:
            self._pidfd = os.pidfd_open(pid)
        except ProcessLookupError:
            raise PeerGone(f"process {pid} does not exist") from None
        self._poll.register(self._pidfd, select.POLLIN)

    # ------------------------------------------------------------------ hot path
    def send(self, payload: bytes, ring: bool = True) -> None:
        """Publish ``payload`` (≤ CAPACITY bytes): payload, length, then the counter;
        ring the peer's doorbell if it is blocked (``ring=False``: never; for tests)."""
        n = len(payload)
        if n > CAPACITY:
            raise ValueError(f"payload of {n} bytes exceeds the slot's {CAPACITY}")
        q = self._q
        off = self._tx_data
        self._mm[off:off + n] = payload
        q[self._tx_len_i] = n
        self._tx_seq = seq = self._tx_seq + 1
        q[self._tx_seq_i] = seq          # the publishing store: last
        if q[self._peer_wait_i] and ring:
            try:
                self._sock.sendto(b"\x01", self._peer_name)
                self.doorbells += 1
            except OSError:
                pass  # peer not bound (yet / any more) or its queue is full: it polls anyway

    def recv(self, timeout_s: float) -> bytes | None:
        """The next message of the incoming slot, or None if none came within timeout_s.

        Raises PeerGone if the watched peer exits while nothing has arrived.
        """
        q = self._q
        i = self._rx_seq_i
        if q[i] == self._rx_last:
            if not self._wait(timeout_s):
                self.timeouts += 1
                return None
        else:
            self.ready_hits += 1         # already there when recv was called
        seq = q[i]                       # counter first, then length and payload (TSO)
        off = self._rx_data
        data = self._mm[off:off + min(q[self._rx_len_i], CAPACITY)]
        if seq != self._rx_last + 1:
            self.skipped += seq - self._rx_last - 1
        self._rx_last = seq
        return data

    def discard(self) -> None:
        """Forget any unread incoming message (the next recv waits for a newer one)."""
        self._rx_last = self._q[self._rx_seq_i]

    def _wait(self, timeout_s: float) -> bool:
        q, i, last = self._q, self._rx_seq_i, self._rx_last
        clock = time.perf_counter
        now = clock()
        deadline = now + timeout_s
        spin_end = now + min(self.spin_s, timeout_s)
        if self.spin_yield:
            yield_ = os.sched_yield
            while now < spin_end:
                if q[i] != last:
                    self.spin_hits += 1
                    return True
                yield_()  # a peer (or anyone) waiting for this CPU runs first
                now = clock()
        else:
            while now < spin_end:
                if q[i] != last:
                    self.spin_hits += 1
                    return True
                now = clock()
        self.blocked += 1
        q[self._my_wait_i] = 1
        poll, pidfd = self._poll.poll, self._pidfd
        try:
            while True:
                if q[i] != last:         # also closes the flag-then-check race
                    return True
                now = clock()
                if now >= deadline:
                    return False
                ready = poll(min(self.block_s, deadline - now) * 1e3)
                if not ready:
                    if q[i] != last:
                        self.lost_wakeups += 1
                        return True
                    continue
                for fd, _ev in ready:
                    if fd == pidfd:
                        if q[i] != last:
                            return True
                        raise PeerGone("the peer process exited")
                self._drain()
                self.wakeups += 1
        finally:
            q[self._my_wait_i] = 0

    def _drain(self) -> None:
        recv = self._sock.recv
        try:
            while True:
                recv(16)
        except (BlockingIOError, InterruptedError):
            pass
        except OSError:
            pass

    # ------------------------------------------------------------------ lifetime
    def unlink(self) -> None:
        """Remove the file's name (both mappings stay valid); idempotent."""
        if not self._unlinked:
            self._unlinked = True
            try:
                os.unlink(self.path)
            except FileNotFoundError:
                pass

    def close(self) -> None:
        """Unmap, close the doorbell; the creator unlinks the name, and so does an attacher
        whose creator is no longer alive."""
        if self._closed:
            return
        self._closed = True
        try:
            if self.creator or not _pid_alive(self.creator_pid):
                self.unlink()
        finally:
            if self._pidfd >= 0:
                os.close(self._pidfd)
                self._pidfd = -1
            self._sock.close()
            self._q.release()
            self._mm.close()

    def counters(self) -> dict[str, int]:
        return {k: getattr(self, k) for k in ("sent", "received", "ready_hits", "spin_hits",
                                              "blocked",
                                              "wakeups", "doorbells", "lost_wakeups",
                                              "timeouts", "skipped")}

    def __enter__(self) -> "ShmChannel":
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


# ---------------------------------------------------------------- ping-pong ceiling
def _echo_server(path: str, spin_s: float, spin_yield: bool) -> None:
    """Answer every request with a reply of the size it names in its first 2 bytes."""
    ch = ShmChannel.attach(path, spin_s=spin_s, spin_yield=spin_yield)
    try:
        print("ready", flush=True)
        buf = bytes(CAPACITY)
        while True:
            data = ch.recv(10.0)
            if data is None or data[:2] == b"\0\0":
                return
            ch.send(buf[:int.from_bytes(data[:2], "little")])
    finally:
        ch.close()


def pingpong_us(n: int = 20000, size_out: int = 60, size_back: int = 300,
                cpus: tuple[int, int] | None = None, spin_s: float = DEFAULT_SPIN_S,
                spin_yield: bool = False) -> float:
    """Mean shm round trip, µs, between this process and a child echo process.

    cpus: (this process's CPU, the child's CPU) for ``os.sched_setaffinity``, or None.
    The affinity of this process is restored afterwards.
    """
    import subprocess
    import sys
    old = os.sched_getaffinity(0)
    ch = ShmChannel.create(spin_s=spin_s, spin_yield=spin_yield)
    proc = subprocess.Popen([sys.executable, "-m", "vehicle.shm_link", ch.path, str(spin_s),
                             "1" if spin_yield else "0"],
                            stdout=subprocess.PIPE, text=True)
    try:
        if proc.stdout.readline().strip() != "ready":
            raise RuntimeError("shm echo process did not start")
        ch.unlink()
        ch.watch_peer(proc.pid)
        if cpus is not None:
            os.sched_setaffinity(0, {cpus[0]})
            os.sched_setaffinity(proc.pid, {cpus[1]})
        msg = size_back.to_bytes(2, "little") + bytes(size_out - 2)
        for _ in range(1000):  # warm-up
            ch.send(msg)
            ch.recv(1.0)
        t0 = time.perf_counter()
        for _ in range(n):
            ch.send(msg)
            if ch.recv(1.0) is None:
                raise RuntimeError("shm echo process stopped answering")
        return (time.perf_counter() - t0) / n * 1e6
    finally:
        os.sched_setaffinity(0, old)
        ch.send(b"\0\0")
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        proc.stdout.close()
        ch.close()


if __name__ == "__main__":
    import sys
    if len(sys.argv) == 4 and sys.argv[1] not in ("-h", "--help"):
        _echo_server(sys.argv[1], float(sys.argv[2]), sys.argv[3] == "1")
    else:
        print("usage: python -m vehicle.shm_link CHANNEL_PATH SPIN_S YIELD(0|1)  (echo server "
              "for pingpong_us); or python -c 'from vehicle.shm_link import pingpong_us; "
              "print(pingpong_us())'", file=sys.stderr)
        sys.exit(2)
