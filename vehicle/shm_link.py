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
``qdst-link-<pid>-*`` whose pid is no longer alive (``sweep_stale``).
"""
from __future__ import annotations

import mmap
import os
import platform
import re
import secrets
import select
import socket
import struct
import time

from vehicle.plant_link import MAX_DATAGRAM

SHM_DIR = "/dev/shm"
NAME_PREFIX = "qdst-link-"
_NAME_RE = re.compile(r"^qdst-link-(\d+)-[0-9a-f]+$")

MAGIC = 0x4D485351          # bytes b"QSHM" little-endian
VERSION = 1
SIZE = 4096                 # file size, bytes
CAPACITY = MAX_DATAGRAM     # payload bytes per slot (512)

# Byte offsets (all little-endian; counters, lengths and flags are aligned u64 so a
# single mov reads or writes them). 64-byte lines keep each writer's fields apart.
OFF_MAGIC = 0               # u32 MAGIC
OFF_VERSION = 4             # u16 VERSION
OFF_CAPACITY = 8            # u32 payload capacity of each slot (512)
OFF_CREATOR_PID = 16        # u64 pid of the creator (the FC)
OFF_ATTACHED_PID = 24       # u64 pid of the attacher (the plant), 0 until attached
OFF_REQ_SEQ = 64            # u64 request counter, written by the FC (last)
OFF_REQ_LEN = 72            # u64 request length, bytes
OFF_REQ_DATA = 128          # request payload, CAPACITY bytes (128..639)
OFF_REP_SEQ = 640           # u64 reply counter, written by the plant (last)
OFF_REP_LEN = 648           # u64 reply length, bytes
OFF_REP_DATA = 704          # reply payload, CAPACITY bytes (704..1215)
OFF_SERVER_WAITING = 1216   # u64 1 while the plant blocks on its doorbell
OFF_CLIENT_WAITING = 1280   # u64 1 while the FC blocks on its doorbell

_HEADER = struct.Struct("<IHxxIxxxxQQ")  # magic, version, capacity, creator pid, attached pid

DEFAULT_SPIN_S = 200e-6     # spin budget before blocking, s
DEFAULT_BLOCK_S = 1e-3      # longest blocking poll (bounds the cost of a lost wake-up), s
SUPPORTED_MACHINES = ("x86_64", "AMD64")

CLIENT = "client"           # the FC: writes requests, reads replies
SERVER = "server"           # the plant: reads requests, writes replies


class ShmUnsupported(OSError):
    """This machine cannot run the shared-memory transport (not x86-64, no /dev/shm)."""


class PeerGone(ConnectionError):
    """The peer process exited (its pidfd became readable) while we waited."""


def check_supported(directory: str = SHM_DIR) -> None:
    """Raise ShmUnsupported unless the store order it relies on (x86-64 TSO) and
    ``directory`` are there."""
    machine = platform.machine()
    if machine not in SUPPORTED_MACHINES:
        raise ShmUnsupported(f"the shared-memory plant link relies on x86-64 store ordering; "
                             f"this machine is {machine!r} (use --plant-link udp)")
    if not os.path.isdir(directory):
        raise ShmUnsupported(f"{directory} does not exist (use --plant-link udp)")


def shm_supported(directory: str = SHM_DIR) -> bool:
    try:
        check_supported(directory)
    except ShmUnsupported:
        return False
    return True


def _pid_alive(pid: int) -> bool:
    """True if a process pid exists and is not a zombie."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            stat = fh.read()
        return stat[stat.rindex(b")") + 2:stat.rindex(b")") + 3] != b"Z"
    except (OSError, ValueError):
        return True


def sweep_stale(directory: str = SHM_DIR) -> list[str]:
    """Remove ``qdst-link-<pid>-*`` files whose creator pid is dead; the paths removed."""
    removed = []
    try:
        names = os.listdir(directory)
    except OSError:
        return removed
    for name in names:
        m = _NAME_RE.match(name)
        if m and not _pid_alive(int(m.group(1))):
            path = os.path.join(directory, name)
            try:
                os.unlink(path)
                removed.append(path)
            except OSError:
                pass
    return removed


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
        check_supported(directory)
        sweep_stale(directory)
        pid = os.getpid()
        while True:
            path = os.path.join(directory, f"{NAME_PREFIX}{pid}-{secrets.token_hex(8)}")
            try:
                fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o600)
                break
            except FileExistsError:
                continue
        try:
            os.ftruncate(fd, SIZE)  # zero-filled: counters and flags start at 0
            os.pwrite(fd, _HEADER.pack(MAGIC, VERSION, CAPACITY, pid, 0), 0)
        except BaseException:
            os.close(fd)
            os.unlink(path)
            raise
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
        check_supported(os.path.dirname(path) or ".")
        fd = os.open(path, os.O_RDWR)
        try:
            st = os.fstat(fd)
            head = os.pread(fd, _HEADER.size, 0)
            if st.st_size != SIZE or len(head) != _HEADER.size:
                raise ValueError(f"{path} is not a plant-link channel (size {st.st_size})")
            magic, version, capacity, _creator, attached = _HEADER.unpack(head)
            if magic != MAGIC or version != VERSION or capacity != CAPACITY:
                raise ValueError(f"{path} is not a version-{VERSION} plant-link channel")
            if attached and _pid_alive(attached):
                raise ValueError(f"{path} is already attached by pid {attached}")
            os.pwrite(fd, struct.pack("<Q", os.getpid()), OFF_ATTACHED_PID)
        except BaseException:
            os.close(fd)
            raise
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
