"""Process helpers of the kernel builds and the loop: libc's prctl on Linux, a child that
ends with its parent, the lowest CPU priority."""
from __future__ import annotations

import os
import sys
import threading


def linux_prctl():
    """libc's ``prctl`` on Linux, else None (``ctypes.CDLL(None)`` itself raises TypeError
    on Windows; macOS's libc has no prctl)."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        import ctypes
        return ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError, TypeError):
        return None


def die_with_parent(parent_pid: int) -> None:
    """End this process when ``parent_pid`` (the process that started it) ends, however it
    ends: a compile child must not outlive an fc-sim or a plant stopped by its PID (it
    would compile on for seconds as an orphan). Linux: the kernel sends SIGKILL
    (``PR_SET_PDEATHSIG``); elsewhere a daemon thread looks at the parent every 0.2 s."""
    import signal
    prctl = linux_prctl()
    if prctl is not None and prctl(1, int(signal.SIGKILL), 0, 0, 0) == 0:   # PR_SET_PDEATHSIG
        if os.getppid() != parent_pid:                    # it ended before the prctl
            os._exit(1)
        return

    def watch() -> None:
        import time
        while os.getppid() == parent_pid:
            time.sleep(0.2)
        os._exit(1)
    threading.Thread(target=watch, daemon=True, name="parent-watch").start()


def lowest_priority() -> None:
    """This process gets a CPU only when nothing else wants it (Linux SCHED_IDLE; else
    nice 19): a compile beside a paced loop must not delay its wake-ups (measured: a
    compile at normal priority on each of 2 cores made the loop's period 2.2-2.5 ms
    instead of 2 ms, seconds behind real time within 10 s)."""
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    except (AttributeError, OSError):
        try:
            os.nice(19)
        except OSError:
            pass
