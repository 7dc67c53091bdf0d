"""A MavlinkBridge driven by a background thread for the socket tests of this folder.

Each test module builds its status snapshots its own way (``status_fn``); the loop,
the recording handler, the lock and the shutdown are the same everywhere.
"""
from __future__ import annotations

import threading
import time
from typing import Callable

from fc.commands import ACCEPTED, CommandResult, Result
from fc.params import ParamStore
from fc.status import FlightStatus
from mavlink_bridge.bridge import MavlinkBridge

HOME = (47.397742, 8.545594, 488.0)


class BridgeHarness:
    """Bridge + recording handler (types in ``deny`` are DENIED) + a thread that calls
    poll/send_telemetry every ~2 ms wall, advancing simulation time by ``dt_s``."""

    def __init__(self, endpoints: list[str], status_fn: Callable[[float], FlightStatus],
                 dt_s: float = 0.01, params: ParamStore | None = None, **bridge_kw) -> None:
        self.commands: list = []
        self.deny: set[type] = set()
        self.deny_say = False          # the refusal's reason goes out as a STATUSTEXT
        self.params = params if params is not None else ParamStore()
        self.status_fn = status_fn
        self.dt_s = dt_s
        self.bridge = MavlinkBridge(endpoints, params=self.params, home_lla=HOME,
                                    handler=self.handle, **bridge_kw)
        self.sim_s = 0.0
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def handle(self, cmd) -> CommandResult:
        self.commands.append(cmd)
        if type(cmd) in self.deny:
            return CommandResult(Result.DENIED, "not now", self.deny_say)
        return ACCEPTED

    def _run(self) -> None:
        while not self._stop.is_set():
            with self._lock:
                status = self.status_fn(self.sim_s)
                self.bridge.poll(self.sim_s, status)
                self.bridge.send_telemetry(self.sim_s, status)
                self.sim_s += self.dt_s
            time.sleep(0.002)

    def call(self, fn, *a):
        with self._lock:
            return fn(*a)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        self.bridge.close()
