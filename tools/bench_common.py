"""What the rows of tools/bench.py share: the scenario, the ``Bench`` that collects the rows,
and fc-sim run as a child process (``FcSimRun``)."""
from __future__ import annotations

import importlib.util
import json
import math
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from fcsim.scenarios import Leg
from vehicle.types import PositionSetpoint

ROOT = Path(__file__).resolve().parents[1]
TREE = ROOT      # the tree whose fc-sim FcSimRun launches (bench_compare: another revision)
RATE_HZ = 500.0
DT = 1.0 / RATE_HZ
HOME = (-35.363261, 149.165230, 584.0)   # fc-sim's default home
LOOPBACK = "127.0.0.1"
FAST = "numba" if importlib.util.find_spec("numba") is not None else "python"

# The scenario of items 1-3: take off to 5 m, step 5 m north, turn, hover (armed once the
# estimator is ready, about 1 s after the start).
SCENARIO = [
    {"t": 0.5, "cmd": "mode", "mode": "GUIDED"},
    {"t": 2.0, "cmd": "arm"},
    {"t": 2.5, "cmd": "takeoff", "alt": 5.0},
    {"t": 8.0, "cmd": "goto", "ned": [5.0, 0.0, -5.0]},
    {"t": 16.0, "cmd": "yaw", "rad": 0.5},
]
LEGS = (  # the same flight for the laws-only loop (no commander: setpoints at the same times)
    Leg(0.0, PositionSetpoint((0.0, 0.0, -5.0), yaw_rad=0.0), "take off to 5 m"),
    Leg(8.0, PositionSetpoint((5.0, 0.0, -5.0), yaw_rad=0.0), "step 5 m north"),
    Leg(16.0, PositionSetpoint((5.0, 0.0, -5.0), yaw_rad=0.5), "turn and hover"),
)

EXIT_RE = re.compile(r"fc-sim: (\d+) ticks, sim time ([\d.]+) s; period mean ([\d.]+) us")


@dataclass
class Row:
    key: str
    what: str
    result: str = "not measured"
    target: str = "—"
    status: str = "—"          # met / missed / — / skipped / error
    how: str = ""


@dataclass
class Bench:
    quick: bool
    rows: dict[str, Row] = field(default_factory=dict)
    loads: list[tuple[str, tuple[float, float, float], float]] = field(default_factory=list)
    profiles: list[tuple[str, str, list[tuple]]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)
    tmp: Path = field(default_factory=lambda: Path(tempfile.mkdtemp(prefix="fc-bench-")))

    def row(self, key: str, what: str, result: str, target: str = "—", status: str = "—",
            how: str = "") -> None:
        self.rows[key] = Row(key, what, result, target, status, how)
        print(f"  [{key}] {what}: {result}" + (f"  (target {target}: {status})"
                                                if target != "—" else ""), flush=True)

    def load(self, label: str) -> None:
        """The load average and the reference loop's time now (``reference_ms``)."""
        self.loads.append((label, os.getloadavg(), reference_ms()))


REFERENCE_N = 3_000_000


def reference_ms() -> float:
    """A fixed pure-Python loop (REFERENCE_N additions) in this process, best of 3, ms: how
    fast this shared machine is at the moment (its host's other tenants do not show in
    the load average; the same loop has taken from about 70 to 400 ms here)."""
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        s = 0
        for i in range(REFERENCE_N):
            s += i
        best = min(best, time.perf_counter() - t0)
    return best * 1e3


def met(ok: bool) -> str:
    return "met" if ok else "missed"


def fmt_cmd(argv: list[str]) -> str:
    parts = ["python" if a == sys.executable else "EMPTY_DIR" if "fc-bench-logs-" in a else a
             for a in argv]
    return shlex.join(parts)


def write_scenario(b: Bench) -> Path:
    path = b.tmp / "takeoff_step_hover.json"
    path.write_text(json.dumps(SCENARIO, indent=1))
    return path


def vm_hwm_kb(pid: int) -> int | None:
    try:
        m = re.search(r"VmHWM:\s+(\d+) kB", Path(f"/proc/{pid}/status").read_text())
    except OSError:
        return None
    return int(m.group(1)) if m else None


def children_of(pid: int) -> list[int]:
    out: list[int] = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out += [int(x) for x in (task / "children").read_text().split()]
        except (OSError, ValueError):
            pass
    return out


PACKAGES = ("vehicle", "mixer", "fc", "sitl", "fcsim", "mavlink_bridge", "dataflash")
_COMPILED_TREES: set[Path] = set()


def child_env(tree: Path) -> dict[str, str]:
    """The environment of an fc-sim the bench launches from ``tree``: its sources first on
    the path, and Python's own bytecode cache on, as a user's Python has it. This machine's
    environment sets PYTHONDONTWRITEBYTECODE=1, with which every launch compiled fc-sim's
    ~180 modules from source again: 0.05-0.2 s of each start (rows 4a, 4b) that no user's
    second launch pays. The tree's bytecode is written once, before its first launch
    (``compileall``; ``__pycache__`` is ignored by git)."""
    tree = Path(tree)
    env = dict(os.environ, PYTHONPATH=str(tree))
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    if tree not in _COMPILED_TREES:
        subprocess.run([sys.executable, "-m", "compileall", "-q",
                        *(str(tree / p) for p in PACKAGES)], env=env, check=False,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        _COMPILED_TREES.add(tree)
    return env


class FcSimRun:
    """fc-sim as a child process: stderr collected by a thread, VmHWM of it and its plant polled."""

    def __init__(self, args: list[str]) -> None:
        # each run logs into an empty folder of its own: fc-sim's default ./logs is the
        # checkout's, which fills up over bench runs while a baseline worktree's is empty
        # (a folder of 200 logs measured several µs a tick slower on a 20 s row 2a)
        self.bin_dir = tempfile.mkdtemp(prefix="fc-bench-logs-")
        self.argv = [sys.executable, "-m", "fcsim.cli", "--no-param-store",
                     "--bin-dir", self.bin_dir, *args]
        self.lines: list[str] = []
        self.banner = threading.Event()
        self.plant_pid: int | None = None
        self.hwm: dict[str, int] = {}
        env = child_env(TREE)
        self.t_start = time.perf_counter()
        self.proc = subprocess.Popen(self.argv, cwd=TREE, stdout=subprocess.DEVNULL,
                                     stderr=subprocess.PIPE, text=True, env=env)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self._poller = threading.Thread(target=self._poll, daemon=True)
        self._poller.start()

    def _read(self) -> None:
        for line in self.proc.stderr:
            self.lines.append(line.rstrip("\n"))
            if line.startswith("fc-sim:") and not self.banner.is_set():
                m = re.search(r"\(pid (\d+)\)", line)
                if m:
                    self.plant_pid = int(m.group(1))
                self.banner.set()
        self.banner.set()

    def _poll(self) -> None:
        while self.proc.poll() is None:
            pid = self.proc.pid
            plant = self.plant_pid or next(iter(children_of(pid)), None)
            for name, p in (("fc", pid), ("plant", plant)):
                if p is not None:
                    v = vm_hwm_kb(p)
                    if v is not None:
                        self.hwm[name] = max(self.hwm.get(name, 0), v)
            time.sleep(0.05)

    def wait(self, timeout_s: float) -> int:
        try:
            return self.proc.wait(timeout_s)
        finally:
            self._reader.join(5)
            self._drop_logs()

    def _drop_logs(self) -> None:
        if self.proc.poll() is not None:
            shutil.rmtree(self.bin_dir, ignore_errors=True)

    def stop(self) -> None:
        """Stop fc-sim by its PID, then every child it had (its plant) that outlives it:
        a tree whose fc-sim leaves its plant behind when it is stopped while it starts
        (row 4a stops it on its first HEARTBEAT; this tree's did until 2026-12-25) would
        otherwise leave it loading on, and the next launch, of either tree, would see a
        busy machine (and choose not to pin its CPUs)."""
        kids = set(children_of(self.proc.pid)) if self.proc.poll() is None else set()
        if self.plant_pid is not None:
            kids.add(self.plant_pid)
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._reader.join(5)
        self._drop_logs()
        # imported here, not with this module: bench_compare imports this module under an
        # older tree's path too (rows C*), whose sitl.process may lack it
        from sitl.process import alive
        for pid in kids:                 # fc-sim stops its plant; make sure, by its PID
            if alive(pid):
                time.sleep(0.5)
            if alive(pid):
                try:
                    os.kill(pid, 9)
                except (ProcessLookupError, PermissionError):
                    pass
            deadline = time.monotonic() + 5.0
            while alive(pid) and time.monotonic() < deadline:
                time.sleep(0.01)

    def exit_line(self) -> re.Match | None:
        for line in self.lines:
            m = EXIT_RE.search(line)
            if m:
                return m
        return None
