"""Start ``sitl-plant`` as a child process, learn its port, stop it by its PID."""
from __future__ import annotations

import contextlib
import subprocess
import sys
from typing import Iterator

READY_PREFIX = "sitl-plant listening on "


def start(*args: str) -> tuple[subprocess.Popen, tuple[str, int]]:
    """Start the plant server on an ephemeral loopback port; return (process, address).

    ``args`` are extra ``sitl-plant`` options (``--model``, ``--idle-timeout``, ...).
    Raises RuntimeError (after killing it) if the server does not announce its port.
    """
    proc = subprocess.Popen([sys.executable, "-m", "sitl.server", "--bind", "127.0.0.1:0", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = proc.stdout.readline() if proc.stdout else ""
    if not line.startswith(READY_PREFIX):
        proc.kill()
        err = proc.stderr.read() if proc.stderr else ""
        stop(proc, 1.0)
        raise RuntimeError(f"plant process did not start: {line!r} {err!r}")
    host, _, port = line[len(READY_PREFIX):].strip().rpartition(":")
    return proc, (host, int(port))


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
