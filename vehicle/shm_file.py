"""The file of the shared-memory plant-link channel (``shm_link``): its layout (spec:
``docs/plant_link.md``, "Channel layout"), making it, checking it on attach, and removing
the files of dead creators.

The FC creates the file (``create_file``: a unique name ``qdst-link-<creator pid>-<random>``,
O_EXCL, mode 0600, the header written) after removing every ``qdst-link-<pid>-*`` whose pid
is no longer alive (``sweep_stale``); the plant opens it by path (``attach_file``: the
header checked, its pid recorded). ``check_supported`` refuses any machine but x86-64,
whose store order the channel relies on (see ``shm_link``).
"""
from __future__ import annotations

import os
import platform
import re
import secrets
import struct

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

SUPPORTED_MACHINES = ("x86_64", "AMD64")


class ShmUnsupported(OSError):
    """This machine cannot run the shared-memory transport (not x86-64, no /dev/shm)."""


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


def create_file(directory: str = SHM_DIR) -> tuple[str, int]:
    """A new channel file in ``directory`` (unique name, mode 0600, header written): (path, fd)."""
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
    return path, fd


def attach_file(path: str) -> int:
    """Open the channel file at ``path`` made by ``create_file`` and record this process as
    its attacher; the fd.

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
    return fd
