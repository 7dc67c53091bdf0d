"""Start ``sitl-plant`` as a child process, learn its port (or attach it to a shared-memory
channel), stop it by its PID."""
from __future__ import annotations

import contextlib
import os
import subprocess
import sys
from typing import Callable, Iterator

READY_PREFIX = "sitl-plant listening on "


def alive(pid: int) -> bool:
    """Process ``pid`` exists and is not a zombie (a zombie runs nothing: it waits to be
    reaped). Linux (/proc); False where /proc is missing."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rpartition(")")[2].split()[0] != "Z"
    except (OSError, IndexError):
        return False


def _launch(argv: list[str], cpu: int | None, on_spawn: Callable | None = None
            ) -> tuple[subprocess.Popen, str]:
    """Start ``python -m sitl.server ARGV`` (pinned to ``cpu`` if given); (process, what it
    announced after READY_PREFIX). ``on_spawn(process)`` is called as soon as it exists,
    before its announcement (a caller in another thread can then stop it while it loads).
    Raises RuntimeError (after killing it) if it does not announce itself."""
    proc = subprocess.Popen([sys.executable, "-m", "sitl.server", *argv],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        if on_spawn is not None:
            on_spawn(proc)
        if cpu is not None:
            try:
                os.sched_setaffinity(proc.pid, {cpu})
            except OSError:
                pass  # already gone: reported below
        line = proc.stdout.readline() if proc.stdout else ""
    except BaseException:  # e.g. Ctrl-C while it starts: never leave it behind
        proc.kill()
        stop(proc, 1.0)
        raise
    if not line.startswith(READY_PREFIX):
        proc.kill()
        err = proc.stderr.read() if proc.stderr else ""
        stop(proc, 1.0)
        raise RuntimeError(f"plant process did not start: {line!r} {err!r}")
    return proc, line[len(READY_PREFIX):].strip()


def start(*args: str, cpu: int | None = None, on_spawn: Callable | None = None
          ) -> tuple[subprocess.Popen, tuple[str, int]]:
    """Start the plant server on an ephemeral loopback port; return (process, address).

    ``args`` are extra ``sitl-plant`` options (``--model``, ``--idle-timeout``, ...).
    cpu: pin the process to this CPU (``os.sched_setaffinity``), or None. on_spawn: called
    with the process as soon as it exists (``_launch``).
    Raises RuntimeError (after killing it) if the server does not announce its port.
    """
    proc, where = _launch(["--bind", "127.0.0.1:0", *args], cpu, on_spawn)
    host, _, port = where.rpartition(":")
    return proc, (host, int(port))


def start_shm(path: str, *args: str, cpu: int | None = None,
              on_spawn: Callable | None = None) -> subprocess.Popen:
    """Start the plant server on the shared-memory channel at ``path`` (made by
    ``vehicle.shm_link.ShmChannel.create``); return the process once it has attached.

    Raises RuntimeError (after killing it) if the server does not announce itself.
    """
    proc, where = _launch(["--shm", path, *args], cpu, on_spawn)
    if where != f"shm:{path}":
        proc.kill()
        stop(proc, 1.0)
        raise RuntimeError(f"plant process announced {where!r}, expected shm:{path}")
    return proc


def stop(proc: subprocess.Popen, timeout_s: float = 3.0) -> int:
    """Wait for the process to exit, terminate it after timeout_s, kill it if it still lives."""
    try:
        try:
            return proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.terminate()
            try:
                return proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                proc.kill()
                return proc.wait()
    finally:
        for fh in (proc.stdout, proc.stderr):
            if fh is not None:
                fh.close()


@contextlib.contextmanager
def running(*args: str) -> Iterator[tuple[subprocess.Popen, int]]:
    """Context manager: a plant server for the block; yields (process, port); terminated after."""
    proc, (_host, port) = start(*args)
    try:
        yield proc, port
    finally:
        if proc.poll() is None:
            proc.terminate()
        stop(proc, 3.0)


@contextlib.contextmanager
def running_shm(*args: str, spin_s: float | None = None, spin_yield: bool = True
                ) -> Iterator[tuple[subprocess.Popen, object]]:
    """Context manager: a plant server on a new shared-memory channel for the block; yields
    (process, the channel's client end, ``vehicle.shm_link.ShmChannel``, name already
    unlinked); terminated and closed after. spin_s, spin_yield: both ends' spinning."""
    from vehicle.shm_link import DEFAULT_SPIN_S, ShmChannel
    spin = DEFAULT_SPIN_S if spin_s is None else spin_s
    channel = ShmChannel.create(spin_s=spin, spin_yield=spin_yield)
    try:
        proc = start_shm(channel.path, *args, "--shm-spin-us", f"{spin * 1e6:g}",
                         *(["--shm-spin-yield"] if spin_yield else []))
        channel.unlink()
        try:
            yield proc, channel
        finally:
            if proc.poll() is None:
                proc.terminate()
            stop(proc, 3.0)
    finally:
        channel.close()
