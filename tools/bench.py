#!/usr/bin/env python3
"""Benchmarks of the emulator, measured in one run, written as ``docs/benchmarks.md``.

    python tools/bench.py [--quick] [--out docs/benchmarks.md]

Measures (every network socket on 127.0.0.1; "fast" = the numba backend when numba is
installed, as fc-sim's ``--backend auto`` picks it):

0. the numba kernels' start-up: cached load, and a cold compile into an empty cache;
1. the in-process closed loop at 500 Hz, a take-off / step / hover scenario of 60 s
   of simulated time: ``fcsim.closed_loop.simulate`` + ``position_tick`` (laws only;
   compiled it runs as one kernel), and ``fc.loop.FlightLoop`` (commander, laws, mixer)
   against an ``InProcessPlantPort`` at speedup 0, each fast and pure Python:
   real-time factor = sim s / wall s;
2. the same scenario through the two-process lockstep (``fc-sim --speedup 0
   --scenario FILE``, no MAVLink endpoint): fc-sim's defaults, shm pinned and not,
   UDP fast and pure Python; beside the raw IPC ceilings of this machine (UDP echo
   server process, blocking send/recv, 60 B and 300 B, not pinned, one core, two cores;
   the shared-memory channel's echo, pinned and not), as a ratio;
3. real time (speedup 1): lateness median, p99, max, deadlines > 1 ms late, and the
   drift of simulation time against the wall clock (fc-sim's wiring -- FlightLoop,
   ShmPlantPort, a ``sitl-plant --shm`` child -- run in this process to read every
   tick's lateness);
4. the wall time of a complete scripted flight with pymavlink against ``fc-sim
   --speedup 0 --gcs udpout:...``, from the script's first connection to disarm;
5. ``sitl.batch.BatchPlant`` at N = 1, 100, 1000, numba and numpy: µs per vehicle-step;
6. peak RSS (VmHWM) of the FC and plant processes of item 2 (and of item 4);
7. RotorPy, if installed (``pip install -e '.[rotorpy]'``), against the laws-only loop.

and profiles (cProfile) one in-process run and the FC tick of the two-process path.
``--quick`` shortens every run (for the smoke test); its figures are not the ones
to publish.
"""
from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"  # pymavlink picks MAVLink 2 at import (what fc-sim speaks)

import argparse  # noqa: E402
import cProfile  # noqa: E402
import datetime  # noqa: E402
import importlib.util  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import pstats  # noqa: E402
import re  # noqa: E402
import shlex  # noqa: E402
import socket  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402
import traceback  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

from fc.flight_controller import FlightController  # noqa: E402
from fc.loop import FlightLoop  # noqa: E402
from fc.params import ParamStore, controller_gains  # noqa: E402
from fcsim.closed_loop import SimConfig, position_tick, simulate  # noqa: E402
from fcsim.inprocess_port import InProcessPlantPort  # noqa: E402
from fcsim.scenario import ScenarioLink, load_scenario  # noqa: E402
from fcsim.scenarios import Leg, setpoint_at  # noqa: E402
from sitl import Plant  # noqa: E402
from sitl import process as plant_process  # noqa: E402
from sitl.batch import BatchPlant  # noqa: E402
from vehicle.airframe import THESIS_AIRFRAME  # noqa: E402
from vehicle.geometry import PLUS  # noqa: E402
from vehicle.types import PositionSetpoint  # noqa: E402

RATE_HZ = 500.0
DT = 1.0 / RATE_HZ
HOME = (-35.363261, 149.165230, 584.0)   # fc-sim's default home
LOOPBACK = "127.0.0.1"
FAST = "numba" if importlib.util.find_spec("numba") is not None else "python"

# The scenario of items 1-3: take off to 5 m, step 5 m north, turn, hover.
SCENARIO = [
    {"t": 0.5, "cmd": "mode", "mode": "GUIDED"},
    {"t": 1.0, "cmd": "arm"},
    {"t": 1.5, "cmd": "takeoff", "alt": 5.0},
    {"t": 8.0, "cmd": "goto", "ned": [5.0, 0.0, -5.0]},
    {"t": 16.0, "cmd": "yaw", "rad": 0.5},
]
LEGS = (  # the same flight for the laws-only loop (no commander: setpoints at the same times)
    Leg(0.0, PositionSetpoint((0.0, 0.0, -5.0), yaw_rad=0.0), "take off to 5 m"),
    Leg(8.0, PositionSetpoint((5.0, 0.0, -5.0), yaw_rad=0.0), "step 5 m north"),
    Leg(16.0, PositionSetpoint((5.0, 0.0, -5.0), yaw_rad=0.5), "turn and hover"),
)

# Row keys, in table order (the smoke test checks that every one is in the markdown).
ROWS = (
    "0a", "0b",
    "1a", "1b", "1c", "1d",
    "2a", "2b", "2c", "2l", "2m", "2d", "2e", "2f", "2g", "2h", "2i", "2j", "2n", "2o", "2k",
    "3a", "3b", "3c", "3d", "3e",
    "4",
    "5a", "5b", "5c", "5d", "5e", "5f",
    "6a", "6b", "6c", "6d",
    "7",
    "8",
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
    loads: list[tuple[str, tuple[float, float, float]]] = field(default_factory=list)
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
        self.loads.append((label, os.getloadavg()))


def met(ok: bool) -> str:
    return "met" if ok else "missed"


def fmt_cmd(argv: list[str]) -> str:
    parts = ["python" if a == sys.executable else a for a in argv]
    return shlex.join(parts)


# --------------------------------------------------------------------------- machine
def machine() -> dict[str, str]:
    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import pymavlink
    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:
        affinity = os.cpu_count() or 1
    try:
        mem_kb = int(re.search(r"MemTotal:\s+(\d+)", Path("/proc/meminfo").read_text()).group(1))
        mem = f"{mem_kb / 1024 / 1024:.1f} GiB"
    except (OSError, AttributeError):
        mem = "unknown"
    return {
        "CPU": cpu,
        "cores": f"{os.cpu_count()} logical, {affinity} usable by this process",
        "memory": mem,
        "OS": f"{platform.system()} {platform.release()}",
        "Python": platform.python_version() + f" ({platform.python_implementation()})",
        "numpy": np.__version__,
        "pymavlink": getattr(pymavlink, "__version__", "unknown"),
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
    }


# --------------------------------------------------------------------------- helpers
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


class FcSimRun:
    """fc-sim as a child process: stderr collected by a thread, VmHWM of it and its plant polled."""

    def __init__(self, args: list[str]) -> None:
        self.argv = [sys.executable, "-m", "fcsim.cli", "--no-param-store", *args]
        self.lines: list[str] = []
        self.banner = threading.Event()
        self.plant_pid: int | None = None
        self.hwm: dict[str, int] = {}
        self.t_start = time.perf_counter()
        self.proc = subprocess.Popen(self.argv, cwd=ROOT, stdout=subprocess.DEVNULL,
                                     stderr=subprocess.PIPE, text=True)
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

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._reader.join(5)
        if self.plant_pid is not None:   # fc-sim stops its plant; make sure, by its PID
            try:
                os.kill(self.plant_pid, 0)
                time.sleep(0.5)
                os.kill(self.plant_pid, 15)
            except (ProcessLookupError, PermissionError):
                pass

    def exit_line(self) -> re.Match | None:
        for line in self.lines:
            m = EXIT_RE.search(line)
            if m:
                return m
        return None


# --------------------------------------------------------------------------- 1
def bench_kernels(b: Bench) -> None:
    """numba start-up: cached load (this process) and a cold compile (fresh cache, a child)."""
    from fcsim.kernels import warm_up
    t0 = time.perf_counter()
    parts = warm_up()
    total = time.perf_counter() - t0
    b.row("0a", "numba kernels: cached load (import numba + load every kernel)",
          f"{total:.2f} s (" + "; ".join(f"{k} {v:.2f} s" for k, v in parts.items()) + ")",
          how="`fcsim.kernels.warm_up()` in the bench process, numba's on-disk cache warm; "
              "fc-sim pays the laws' share at start, its plant the plant's")
    if b.quick:
        b.row("0b", "numba kernels: cold compile (first run after an install)",
              "skipped (--quick)", status="skipped")
        return
    with tempfile.TemporaryDirectory(prefix="fc-bench-numba-") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "fcsim.kernels"], cwd=ROOT, env=env, check=True,
                       capture_output=True, text=True)
        cold = time.perf_counter() - t0
    b.row("0b", "numba kernels: cold compile (first run after an install)",
          f"{cold:.1f} s, once; cached afterwards (row 0a)",
          how="`NUMBA_CACHE_DIR=<empty dir> python -m fcsim.kernels` (includes interpreter "
              "start-up)")


def _laws_only(sim_s: float, backend: str) -> tuple[float, tuple]:
    gains = controller_gains(ParamStore())
    cfg = SimConfig(rate_hz=RATE_HZ, fc_backend=backend, plant_backend=backend)
    t0 = time.perf_counter()
    log = simulate(cfg, position_tick(cfg, gains, lambda t: setpoint_at(LEGS, t)), sim_s)
    wall = time.perf_counter() - t0
    return wall, (log["n"][-1], log["e"][-1], -log["d"][-1])


def _full_fc(b: Bench, sim_s: float, backend: str) -> tuple[float, FlightController]:
    fc = FlightController(ParamStore(), THESIS_AIRFRAME, PLUS, RATE_HZ, backend=backend)
    port = InProcessPlantPort(Plant("rigid_body", backend=backend))
    scen = ScenarioLink(load_scenario(write_scenario(b)), fc.commander.handle)
    loop = FlightLoop(fc, port, [scen], speedup=0)
    t0 = time.perf_counter()
    loop.run(sim_s)
    return time.perf_counter() - t0, fc


def bench_in_process(b: Bench, sim_s: float) -> None:
    ticks = sim_s * RATE_HZ
    for key, backend in (("1a", FAST), ("1c", "python")):
        wall, end = _laws_only(sim_s, backend)
        rtf = sim_s / wall
        what = ("in-process closed loop, laws only (`simulate` + `position_tick`), 500 Hz, "
                + ("compiled (numba laws and plant: the whole loop in one kernel)"
                   if backend == "numba" else "pure-Python reference"))
        b.row(key, what,
              f"{rtf:.1f}x real time ({sim_s:g} s sim in {wall:.2f} s wall, "
              f"{wall / ticks * 1e6:.1f} µs/tick; ends at N {end[0]:.2f} E {end[1]:.2f} "
              f"alt {end[2]:.2f} m)", "≥ 300x", met(rtf >= 300),
              f"`simulate(SimConfig(rate_hz=500, fc_backend='{backend}', plant_backend="
              f"'{backend}'), position_tick(...), {sim_s:g})`, in the bench process")
    for key, backend in (("1b", FAST), ("1d", "python")):
        wall, fc = _full_fc(b, sim_s, backend)
        rtf = sim_s / wall
        s = fc.last_sample
        b.row(key, f"in-process full FC (`FlightLoop` + `InProcessPlantPort`, speedup 0, "
              f"scenario), backend {backend}",
              f"{rtf:.1f}x real time ({wall / ticks * 1e6:.1f} µs/tick; ends at "
              f"N {s.pos_ned_m[0]:.2f} E {s.pos_ned_m[1]:.2f} alt {-s.pos_ned_m[2]:.2f} m, "
              f"mode {fc.commander.mode.name})", "≥ 300x", met(rtf >= 300),
              f"`FlightLoop(FlightController(backend='{backend}'), InProcessPlantPort(Plant("
              f"backend='{backend}')), [ScenarioLink], speedup=0).run({sim_s:g})`, in the "
              "bench process")


# --------------------------------------------------------------------------- 2
ECHO_SERVER = r"""
import socket, sys
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind(("127.0.0.1", 0))
reply = int(sys.argv[1])
print(s.getsockname()[1], flush=True)
buf = bytes(reply)
while True:
    data, addr = s.recvfrom(2048)
    if data == b"q":
        break
    s.sendto(buf if reply else data, addr)
"""


def ping_pong(n: int, size: int, reply: int, pin: tuple[int, int] | None) -> float:
    """Microseconds per blocking round trip to an echo server process (optionally pinned)."""
    srv = subprocess.Popen([sys.executable, "-c", ECHO_SERVER, str(reply)],
                           stdout=subprocess.PIPE, text=True)
    own = os.sched_getaffinity(0)
    try:
        port = int(srv.stdout.readline())
        if pin is not None:
            os.sched_setaffinity(srv.pid, {pin[0]})
            os.sched_setaffinity(0, {pin[1]})
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind((LOOPBACK, 0))
        sock.connect((LOOPBACK, port))
        sock.settimeout(5.0)
        msg = bytes(size)
        send, recv = sock.send, sock.recv
        for _ in range(min(1000, n)):   # warm-up
            send(msg)
            recv(2048)
        t0 = time.perf_counter()
        for _ in range(n):
            send(msg)
            recv(2048)
        wall = time.perf_counter() - t0
        sock.send(b"q")
        sock.close()
        return wall / n * 1e6
    finally:
        os.sched_setaffinity(0, own)
        try:
            srv.wait(2)
        except subprocess.TimeoutExpired:
            srv.terminate()
            srv.wait()


def lockstep_run(b: Bench, key: str, what: str, sim_s: float, extra: list[str]
                 ) -> tuple[float | None, dict]:
    scen = write_scenario(b)
    args = ["--speedup", "0", "--duration", f"{sim_s:g}", "--scenario", str(scen), *extra]
    run = FcSimRun(args)
    how = f"`{fmt_cmd(run.argv).replace(str(scen), 'takeoff_step_hover.json')}`"
    rc = run.wait(max(120.0, sim_s * 5))
    wall = time.perf_counter() - run.t_start
    m = run.exit_line()
    if rc != 0 or m is None:
        b.errors.append(f"{key}: fc-sim failed: " + " | ".join(run.lines[-5:]))
        b.row(key, what, "error: fc-sim failed", "≥ 100x", "error", how)
        return None, run.hwm
    ticks, simt, period_us = int(m.group(1)), float(m.group(2)), float(m.group(3))
    rtf = DT * 1e6 / period_us
    banner = next((ln for ln in run.lines if ln.startswith("fc-sim:") and "plant" in ln), "")
    chosen = re.search(r"(over shm|at 127)", banner)
    pinned = re.search(r"fc-sim on CPU \d+(, plant on CPU \d+)?", banner)
    b.row(key, what,
          f"{rtf:.1f}x real time (tick period mean {period_us:.1f} µs over {ticks} ticks; "
          f"{simt / wall:.1f}x counting process start-up, {wall:.2f} s wall; link "
          f"{'shm' if chosen and chosen.group(1) == 'over shm' else 'udp'}, "
          f"{pinned.group(0) if pinned else 'not pinned'})",
          "≥ 100x", met(rtf >= 100), how + " (RTF = 2 ms / the exit line's period mean)")
    return rtf, dict(run.hwm)


def bench_lockstep(b: Bench, sim_s: float, n_rtt: int) -> None:
    cpus = sorted(os.sched_getaffinity(0))
    lock_rtf, hwm = lockstep_run(b, "2a", "two-process lockstep, fc-sim's defaults (`--backend "
                                 "auto`: numba; shm link; CPU pinning chosen at start)", sim_s, [])
    how = "`/proc/PID/status` polled every 50 ms while row 2a runs"
    b.row("6a", "peak RSS (VmHWM), FC process of row 2a",
          f"{hwm['fc'] / 1024:.1f} MiB" if "fc" in hwm else "not read",
          how=how + " (numba and LLVM account for most of it: the pure-Python FC is ~34 MiB)")
    b.row("6b", "peak RSS (VmHWM), plant process of row 2a",
          f"{hwm['plant'] / 1024:.1f} MiB" if "plant" in hwm else "not read",
          how=how + " (plant PID from fc-sim's banner or `/proc/PID/task/*/children`)")
    if len(cpus) >= 2:
        lockstep_run(b, "2b", "two-process lockstep, numba, shm, one CPU each", sim_s,
                     ["--backend", "numba", "--plant-link", "shm", "--cpu-affinity", "split"])
    else:
        b.row("2b", "two-process lockstep, numba, shm, one CPU each", "skipped: one usable core",
              status="skipped")
    lockstep_run(b, "2c", "two-process lockstep, numba, shm, not pinned", sim_s,
                 ["--backend", "numba", "--plant-link", "shm", "--cpu-affinity", "none"])
    lockstep_run(b, "2l", "two-process lockstep, numba, UDP, not pinned", sim_s,
                 ["--backend", "numba", "--plant-link", "udp", "--cpu-affinity", "none"])
    lockstep_run(b, "2m", "two-process lockstep, pure Python, UDP, not pinned (the previous "
                 "release's configuration)", sim_s,
                 ["--backend", "python", "--plant-link", "udp", "--cpu-affinity", "none"])

    configs = [("2d", "60 B echo, not pinned", 60, 0, None),
               ("2e", "300 B echo, not pinned", 300, 0, None),
               ("2f", "60 B out / 300 B back (the plant link's sizes), not pinned", 60, 300, None),
               ("2g", "60 B echo, both on one core", 60, 0, (cpus[0], cpus[0])),
               ("2h", "300 B echo, both on one core", 300, 0, (cpus[0], cpus[0]))]
    if len(cpus) >= 2:
        configs += [("2i", "60 B echo, two cores", 60, 0, (cpus[0], cpus[1])),
                    ("2j", "300 B echo, two cores", 300, 0, (cpus[0], cpus[1]))]
    else:
        for key, what in (("2i", "60 B echo, two cores"), ("2j", "300 B echo, two cores")):
            b.row(key, f"UDP ping-pong ceiling, {what}", "skipped: one usable core",
                  status="skipped")
    pin_how = "echo server `python -c ...` on 127.0.0.1, client `send`/`recv` in the bench process"
    ceil: dict[str, float] = {}
    for key, what, size, reply, pin in configs:
        rtt = ping_pong(n_rtt, size, reply, pin)
        ceiling = 1e6 / (RATE_HZ * rtt)
        ceil[key] = ceiling
        pinned = (f"; `sched_setaffinity` server CPU {pin[0]}, client CPU {pin[1]}"
                  if pin else "")
        b.row(key, f"UDP ping-pong ceiling, {what}",
              f"{rtt:.1f} µs per round trip → ceiling {ceiling:.0f}x real time at 500 Hz "
              "(1 / (500 · RTT))", how=f"{n_rtt} blocking round trips, {pin_how}{pinned}")
    from vehicle.shm_link import pingpong_us
    shm_configs = [("2o", "not pinned, spin with sched_yield (fc-sim's mode when not pinned)",
                    None, True)]
    if len(cpus) >= 2:
        shm_configs.insert(0, ("2n", "one CPU each, busy spin (fc-sim's `--cpu-affinity split`)",
                               (cpus[0], cpus[1]), False))
    else:
        b.row("2n", "shm ping-pong ceiling, one CPU each", "skipped: one usable core",
              status="skipped")
    for key, what, pin, spin_yield in shm_configs:
        rtt = pingpong_us(n_rtt, 60, 300, pin, spin_yield=spin_yield)
        ceiling = 1e6 / (RATE_HZ * rtt)
        ceil[key] = ceiling
        b.row(key, f"shared-memory ping-pong ceiling, 60 B out / 300 B back, {what}",
              f"{rtt:.1f} µs per round trip → ceiling {ceiling:.0f}x real time at 500 Hz",
              how=f"`vehicle.shm_link.pingpong_us({n_rtt}, 60, 300, cpus={pin}, "
                  f"spin_yield={spin_yield})`: an echo child on the fc-sim channel")
    best = max((v for k, v in ceil.items() if k in ("2n", "2o")), default=None)
    if lock_rtf is not None and best is not None:
        b.row("2k", "lockstep RTF / IPC ceiling",
              f"2a / best shm ceiling = {lock_rtf / best:.2f}; 2a / UDP 2f = "
              f"{lock_rtf / ceil['2f']:.2f} (the rest of each tick is FC and plant compute "
              "and the Python around them: see the profiles)", how="ratio of the figures above")
    else:
        b.row("2k", "lockstep RTF / IPC ceiling", "not computed", status="error")


# --------------------------------------------------------------------------- 3
def bench_real_time(b: Bench, sim_s: float) -> None:
    from fcsim.sitl_run import _start_shm_plant
    port, proc = _start_shm_plant(["--model", "rigid_body", "--frame", "plus", "--idle-timeout",
                                   "3", "--backend", FAST], True, None)
    fc = FlightController(ParamStore(), THESIS_AIRFRAME, PLUS, RATE_HZ, backend=FAST)
    scen = ScenarioLink(load_scenario(write_scenario(b)), fc.commander.handle)
    marks: list[tuple[float, float]] = []     # (wall perf_counter, sim time) of every tick

    def on_tick(sim_t, _state, _cmd):
        marks.append((time.perf_counter(), sim_t))
    loop = FlightLoop(fc, port, [scen], speedup=1.0, on_tick=on_tick)
    b.load("real time, start")
    try:
        timing = loop.run(sim_s)
    finally:
        port.bye()
        port.close()
        plant_process.stop(proc)
    b.load("real time, end")
    late = np.array(loop.meter._late) * 1e6        # µs, every tick (window 100 000 ticks)
    n = late.size
    over1 = int((late > 1000.0).sum())
    med, p99, mx = float(np.median(late)), float(np.percentile(late, 99)), float(late.max())
    m = np.array(marks)
    offset = m[:, 0] - m[:, 1]                  # wall − sim, s; constant when nothing drifts
    k = min(500, max(1, len(offset) // 4))
    drift_us = -(float(np.median(offset[-k:])) - float(np.median(offset[:k]))) * 1e6
    span = float(m[-1, 1] - m[0, 1])
    raw_us = ((m[-1, 1] - m[0, 1]) - (m[-1, 0] - m[0, 0])) * 1e6
    how = (f"`FlightLoop(speedup=1).run({sim_s:g})`, `FlightController(backend='{FAST}')` + "
           "`ShmPlantPort` against a `sitl-plant --shm` child, not pinned (fc-sim's wiring at "
           "--speedup 1, without the MAVLink bridge) in the bench process; `loop.meter._late`")
    b.row("3a", "real time: lateness median", f"{med:.1f} µs ({n} ticks)", "≤ 5 µs",
          met(med <= 5.0), how)
    b.row("3b", "real time: lateness p99", f"{p99:.1f} µs", how=how)
    b.row("3c", "real time: lateness max", f"{mx:.1f} µs", how=how)
    b.row("3d", "real time: deadlines > 1 ms late",
          f"{over1} of {n} ({100.0 * over1 / n:.3f} %); > 1 period (2 ms) late: "
          f"{timing.missed_deadlines}", "≤ 1 %", met(over1 <= 0.01 * n), how)
    b.row("3e", "real time: drift of sim time against the wall clock",
          f"{drift_us:+.1f} µs after {span:.3f} s ({drift_us / max(span, 1e-9):+.2f} ppm): change "
          f"of the median (sim − wall) offset from the first {k} to the last {k} ticks; "
          f"last tick against the first alone: {raw_us:+.1f} µs",
          "zero (|drift| ≤ 1 period)", met(abs(drift_us) <= DT * 1e6),
          how + "; wall = `perf_counter` after each tick (`on_tick`)")


# --------------------------------------------------------------------------- 4
def bench_scripted_flight(b: Bench) -> None:
    import mission as msn
    import mission_files as mf
    import mission_stored as ms
    from pymavlink import mavutil
    ml = mavutil.mavlink

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((LOOPBACK, 0))
        gcs_port = s.getsockname()[1]
    link = msn.Link(f"udpin:{LOOPBACK}:{gcs_port}", quiet=True)
    run = FcSimRun(["--speedup", "0", "--gcs", f"udpout:{LOOPBACK}:{gcs_port}"])
    how = (f"`{fmt_cmd(run.argv)}` + a pymavlink script (`tools/mission.py` Link/upload/"
           "download) in the bench process")
    phases: list[tuple[str, float]] = []
    info: dict[str, object] = {}
    try:
        if not run.banner.wait(30) or run.proc.poll() is not None:
            raise RuntimeError("fc-sim did not start: " + " | ".join(run.lines[-5:]))
        t0 = time.perf_counter()
        boot = {}

        def mark(name):
            phases.append((name, time.perf_counter()))

        track = link._track

        def track_boot(msg):   # simulation time (time_boot_ms) of every message from the vehicle
            tb = getattr(msg, "time_boot_ms", None)
            if tb is not None:
                boot.setdefault("first", tb)
                boot["last"] = tb
            track(msg)
        link._track = track_boot
        recv = link.recv

        def set_mode(name):
            custom = {v: k for k, v in mavutil.mode_mapping_acm.items()}[name]
            res = link.command(ml.MAV_CMD_DO_SET_MODE, ml.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                               custom)
            if res != ml.MAV_RESULT_ACCEPTED:
                raise RuntimeError(f"mode {name} refused: {res}")

        link.wait_vehicle(15)
        ts, tc = link.target_system, link.target_component
        mark("HEARTBEAT")
        # all parameters
        got: dict[int, float] = {}
        count = None
        link.m.mav.param_request_list_send(ts, tc)
        deadline = time.monotonic() + 30
        while count is None or len(got) < count:
            if time.monotonic() > deadline:
                raise RuntimeError(f"parameters: {len(got)} of {count}")
            msg = recv({"PARAM_VALUE"}, 0.5)
            if msg is None:
                for i in range(count or 0):
                    if i not in got:
                        link.m.mav.param_request_read_send(ts, tc, b"", i)
                continue
            count = msg.param_count
            got[msg.param_index] = msg.param_value
        info["params"] = count
        mark(f"download {count} parameters")
        set_mode("GUIDED")
        mark("GUIDED (COMMAND_ACK)")
        deadline = time.monotonic() + 60
        while link.command(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1) != ml.MAV_RESULT_ACCEPTED:
            if time.monotonic() > deadline:
                raise RuntimeError("arming refused for 60 s")
            time.sleep(0.05)
        mark("arm (COMMAND_ACK)")
        res = link.command(ml.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, 5.0)
        if res != ml.MAV_RESULT_ACCEPTED:
            raise RuntimeError(f"takeoff refused: {res}")

        def wait_pos(pred, what, timeout=60.0):
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline:
                msg = recv({"LOCAL_POSITION_NED"}, 1.0)
                if msg is not None and pred(msg):
                    return msg
            raise RuntimeError(f"{what}: not reached")
        wait_pos(lambda p: p.z <= -4.75, "take-off to 5 m")
        mark("take off to 5 m (within 0.25 m)")
        link.m.mav.set_position_target_local_ned_send(
            0, ts, tc, ml.MAV_FRAME_LOCAL_NED, 0x0DF8, 5.0, 0.0, -5.0, 0, 0, 0, 0, 0, 0, 0, 0)
        wait_pos(lambda p: math.dist((p.x, p.y, p.z), (5.0, 0.0, -5.0)) < 0.5, "goto (5, 0, -5)")
        mark("fly to (5, 0, -5) NED (within 0.5 m)")
        rel = ml.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        import pymap3d
        items = [mf.home_item(*HOME)]
        for n_m, e_m in ((10, 0), (10, 10), (0, 10), (0, 0)):
            lat, lon, _ = pymap3d.ned2geodetic(n_m, e_m, 0.0, *HOME)
            items.append(mf.Item(len(items), rel, ml.MAV_CMD_NAV_WAYPOINT, param4=math.nan,
                                 x=mf.deg_to_e7(lat), y=mf.deg_to_e7(lon), z=5.0))
        items.append(mf.Item(len(items), rel, ml.MAV_CMD_NAV_LAND, param4=math.nan, z=0.0))
        res = msn.upload(link, items)
        if res != ml.MAV_MISSION_ACCEPTED:
            raise RuntimeError(f"mission upload: {msn.result_name(res)}")
        back = msn.download(link)
        diff = ms.mission_diff(items, back)      # both as ArduCopter stores them
        if diff:
            raise RuntimeError("mission read back differs from the upload: " + "; ".join(diff))
        mark("upload + read back a 4-corner 10 m square (+ NAV_LAND)")
        set_mode("AUTO")
        link.armed = True
        reached = []
        deadline = time.monotonic() + 120
        while link.armed or not reached:
            if time.monotonic() > deadline:
                raise RuntimeError(f"mission did not end (reached {reached})")
            msg = recv({"MISSION_ITEM_REACHED", "HEARTBEAT", "LOCAL_POSITION_NED"}, 1.0)
            if msg is not None and msg.get_type() == "MISSION_ITEM_REACHED":
                reached.append(msg.seq)
        mark("fly the square in AUTO, land, disarm")
        wall = time.perf_counter() - t0
        info["reached"] = reached
        sim_s = (boot.get("last", 0) - boot.get("first", 0)) / 1000.0
        prev = t0
        steps = []
        for name, t in phases:
            steps.append(f"{name} {(t - prev) * 1e3:.0f} ms")
            prev = t
        b.row("4", "scripted flight at full speed, first connection → disarm",
              f"{wall:.2f} s wall ({sim_s:.1f} s of simulated flight; waypoints reached "
              f"{reached})", "≤ 1.2 s (ArduPilot SITL at speedup 50: 2.3 s)",
              met(wall <= 1.2), how)
        b.notes.append("Scripted flight (row 4), wall time per step: " + "; ".join(steps) + ".")
    except Exception as exc:  # noqa: BLE001 - a failed flight is reported, not fatal
        b.errors.append(f"4: {exc}")
        b.row("4", "scripted flight at full speed, first connection → disarm",
              f"error: {exc}", "≤ 1.2 s (ArduPilot SITL at speedup 50: 2.3 s)", "error", how)
    finally:
        hwm = dict(run.hwm)
        link.close()
        run.stop()
    b.row("6c", "peak RSS (VmHWM), FC process of item 4 (with the MAVLink bridge)",
          f"{hwm['fc'] / 1024:.1f} MiB" if "fc" in hwm else "not read",
          how="`/proc/PID/status` polled while item 4 runs")
    b.row("6d", "peak RSS (VmHWM), plant process of item 4",
          f"{hwm['plant'] / 1024:.1f} MiB" if "plant" in hwm else "not read",
          how="`/proc/PLANT_PID/status` polled while item 4 runs")


# --------------------------------------------------------------------------- 5
def bench_batch(b: Bench, seconds: float) -> None:
    hover = THESIS_AIRFRAME.hover_omega_rad_s
    rows = [("5a", 1, FAST), ("5b", 100, FAST), ("5c", 1000, FAST),
            ("5d", 1, "numpy"), ("5e", 100, "numpy"), ("5f", 1000, "numpy")]
    for key, n, backend in rows:
        plant = BatchPlant(n, backend=backend if backend != "python" else "numpy")
        cmd = np.full((n, 4), hover * 1.01)
        for _ in range(20):   # warm-up (the kernel's cache load is row 0a)
            plant.step(cmd, DT)
        steps, t0, c0 = 0, time.perf_counter(), time.process_time()
        while True:
            for _ in range(50):
                plant.step(cmd, DT)
            steps += 50
            wall = time.perf_counter() - t0
            if wall >= seconds:
                break
        cpu = time.process_time() - c0
        per_vs = wall / (steps * n) * 1e6
        judged = key == "5c"
        b.row(key, f"batch plant (`BatchPlant`), N = {n}, backend {plant.backend}",
              f"{per_vs:.3f} µs per vehicle-step wall ({wall / steps * 1e6:.1f} µs per step of "
              f"all N; CPU time {cpu / (steps * n) * 1e6:.3f} µs)",
              "≤ 0.5 µs" if judged else "—", met(per_vs <= 0.5) if judged else "—",
              f"`BatchPlant({n}, backend='{plant.backend}').step(omega, 0.002)` × {steps}, "
              "RK4, 1 sub-step")
    for backend in ("python", FAST):
        p = Plant("rigid_body", backend=backend)
        w = (hover * 1.01,) * 4
        n_steps = 2000 if b.quick else 10000
        p.step(w, DT)
        t0 = time.perf_counter()
        for _ in range(n_steps):
            p.step(w, DT)
        b.notes.append(f"For comparison, the scalar `sitl.Plant('rigid_body', backend="
                       f"'{backend}').step` costs "
                       f"{(time.perf_counter() - t0) / n_steps * 1e6:.1f} µs per step.")


# --------------------------------------------------------------------------- 8
def _per_call_us(fn, n: int) -> float:
    """Best of 3 runs of n calls, µs per call (unprofiled)."""
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, time.perf_counter() - t0)
    return best / n * 1e6


def bench_components(b: Bench) -> None:
    """The two-process tick's parts, unprofiled, against the 20 µs budget of 100x."""
    from sitl.server import Lockstep
    from vehicle.plant_link import decode_state_reply, encode_servo
    n = 2000 if b.quick else 20000
    fc = FlightController(ParamStore(), THESIS_AIRFRAME, PLUS, RATE_HZ, backend=FAST)
    port = InProcessPlantPort(Plant("rigid_body", backend=FAST))
    scen = ScenarioLink(load_scenario(write_scenario(b)), fc.commander.handle)
    FlightLoop(fc, port, [scen], speedup=0).run(12.0)      # flying, hovering at 5 m
    sample = fc.last_sample
    omega = fc.last_cmd.omega_rad_s
    thrust = fc.last_cmd.achieved.thrust_n
    tick = _per_call_us(lambda: fc.tick(sample, None, True), n)
    feedback = fc._feedback(fc.last_cmd)
    commander = _per_call_us(lambda: fc.commander.step(sample, feedback), n)
    # what the tick does after its publish callback has sent the SERVO (the MotorCommand
    # of the kernel's result): off the critical path, it overlaps the plant step
    from fc import laws_jit
    r = (0, *omega, thrust, 0.0, 0.0, 0.0, thrust, 0.0, 0.0, 0.0, 0)
    after = _per_call_us(lambda: laws_jit.motor_command(r, 1.0), n) if FAST == "numba" else 0.0
    tick -= after
    plant = Plant("rigid_body", backend=FAST)
    lock = Lockstep(plant)
    frame = [lock.last_frame]

    def handle():
        frame[0] += 1
        lock.handle(encode_servo(frame[0], DT, omega))
    servo = _per_call_us(lambda: encode_servo(7, DT, omega), n)
    plant_us = _per_call_us(handle, n) - servo      # handle() encodes its SERVO first
    datagram = plant.state_datagram(frame[0])
    dec = _per_call_us(lambda: decode_state_reply(datagram, False), n)
    parts = [("FlightController.tick up to its SERVO (commander, laws kernel; the MotorCommand, "
              f"{after:.1f} µs, is built after the SERVO is out, while the plant steps)", tick),
             ("(of which Commander.step", commander),
             ("plant side: Lockstep.handle (SERVO decode, plant_tick, STATE in place)",
              plant_us),
             ("FC side: encode_servo + decode_state_reply(STATE) into the SensorSample (the "
              "true state is decoded only for a flight log)", servo + dec)]
    rtt = b.rows.get("2n") or b.rows.get("2o")
    m = re.match(r"([\d.]+) µs", rtt.result) if rtt else None
    link = float(m.group(1)) if m else None
    total = tick + plant_us + servo + dec + (link or 0.0)
    period = re.search(r"tick period mean ([\d.]+) µs", b.rows["2a"].result) \
        if "2a" in b.rows else None
    rest = (float(period.group(1)) - total) if period else None
    text = "; ".join(f"{k} {v:.1f} µs" for k, v in parts).replace("µs; (of", "µs (of", 1)
    text = text.replace(f"Commander.step {commander:.1f} µs;", f"Commander.step {commander:.1f} µs);")
    text += (f"; shm round trip (row {rtt.key}) {link:.1f} µs" if link is not None else "")
    text += f" → {total:.1f} µs of the 20 µs budget"
    if rest is not None:
        text += (f"; row 2a's {float(period.group(1)):.1f} µs tick leaves {rest:+.1f} µs for the "
                 "loop itself (bookkeeping, the ground links are served while the plant steps)")
    b.row("8", f"two-process tick, part by part (unprofiled, backend {FAST}, hovering)", text,
          "≤ 20 µs in all (100x)", met(total <= 20.0),
          f"best of 3 × {n} calls of each part in the bench process, after 12 s of the scenario")


# --------------------------------------------------------------------------- 7
ROTORPY_WHAT = ("RotorPy on a comparable hover-and-step scenario (reference: 1.2-1.8x at 500 Hz), "
                "against this emulator's laws-only loop on the same scenario")


def fast_sim_kwargs() -> dict:
    """SimConfig fields selecting the fastest available backends."""
    return {"fc_backend": FAST, "plant_backend": FAST}


def rotorpy_rtf(sim_s: float) -> tuple[float, tuple[float, float, float]]:
    """RotorPy 3 (its Crazyflie, SE3 controller): hover at the origin, step to (1, 0, 1) m, 500 Hz."""
    from rotorpy.controllers.quadrotor_control import SE3Control
    from rotorpy.environments import Environment
    from rotorpy.trajectories.hover_traj import HoverTraj
    from rotorpy.vehicles.crazyflie_params import quad_params
    from rotorpy.vehicles.multirotor import Multirotor
    x0 = {"x": np.zeros(3), "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]),
          "w": np.zeros(3), "wind": np.zeros(3), "rotor_speeds": np.full(4, 1788.53)}
    env = Environment(vehicle=Multirotor(quad_params, initial_state=x0),
                      controller=SE3Control(quad_params),
                      trajectory=HoverTraj(x0=np.array([1.0, 0.0, 1.0])), sim_rate=int(RATE_HZ))
    t0 = time.perf_counter()
    res = env.run(t_final=sim_s, use_mocap=False, terminate=False, plot=False,
                  animate_bool=False, verbose=False)
    wall = time.perf_counter() - t0
    end = res["state"]["x"][-1]
    return sim_s / wall, (float(end[0]), float(end[1]), float(end[2]))


def bench_rotorpy(b: Bench, sim_s: float) -> None:
    how = ("`pip install -e '.[rotorpy]'` (RotorPy 3 and its dependencies: cvxopt, pandas, "
           "gymnasium, ...); `rotorpy.environments.Environment(Multirotor(crazyflie), "
           f"SE3Control, HoverTraj((1, 0, 1)), sim_rate=500).run(t_final={sim_s:g})` from rest "
           "at the origin, in the bench process; ours: `simulate` + `position_tick` from the "
           f"ground to (1, 0, -1) m NED, {sim_s:g} s, fastest backend")
    if importlib.util.find_spec("rotorpy") is None:
        b.row("7", ROTORPY_WHAT, "skipped: RotorPy is not installed (it is optional: "
              "`pip install -e '.[rotorpy]'`)", "—", "skipped", how)
        return
    rp_rtf, rp_end = rotorpy_rtf(sim_s)
    gains = controller_gains(ParamStore())
    cfg = SimConfig(rate_hz=RATE_HZ, **fast_sim_kwargs())
    legs = (Leg(0.0, PositionSetpoint((1.0, 0.0, -1.0), yaw_rad=0.0), "step"),)
    t0 = time.perf_counter()
    log = simulate(cfg, position_tick(cfg, gains, lambda t: setpoint_at(legs, t)), sim_s)
    ours = sim_s / (time.perf_counter() - t0)
    b.row("7", ROTORPY_WHAT,
          f"RotorPy {rp_rtf:.2f}x real time (ends at x {rp_end[0]:.2f} y {rp_end[1]:.2f} "
          f"z {rp_end[2]:.2f} m); ours {ours:.1f}x (ends at N {log['n'][-1]:.2f} alt "
          f"{-log['d'][-1]:.2f} m): ratio {ours / rp_rtf:.0f}", "—", "measured", how)


# --------------------------------------------------------------------------- profiles
def _label(key: tuple) -> str:
    filename, line, func = key
    if filename == "~":
        return func
    p = Path(filename)
    try:
        rel = p.resolve().relative_to(ROOT)
        name = str(rel)
    except ValueError:
        parts = p.parts
        name = "/".join(parts[parts.index("site-packages") + 1:]) if "site-packages" in parts \
            else p.name
    return f"{name}:{line} {func}"


def top_functions(prof: cProfile.Profile, ticks: int, n: int = 14) -> tuple[float, list[tuple]]:
    st = pstats.Stats(prof).stats
    total = sum(v[2] for v in st.values())
    rows = sorted(st.items(), key=lambda kv: kv[1][2], reverse=True)[:n]
    out = [(_label(k), v[1] / ticks, v[2] / ticks * 1e6, v[3] / ticks * 1e6, 100 * v[2] / total)
           for k, v in rows]
    return total / ticks * 1e6, out


def bench_profiles(b: Bench, sim_s: float) -> None:
    ticks = int(round(sim_s * RATE_HZ))
    fc = FlightController(ParamStore(), THESIS_AIRFRAME, PLUS, RATE_HZ, backend=FAST)
    port = InProcessPlantPort(Plant("rigid_body", backend=FAST))
    scen = ScenarioLink(load_scenario(write_scenario(b)), fc.commander.handle)
    loop = FlightLoop(fc, port, [scen], speedup=0)
    prof = cProfile.Profile()
    prof.runcall(loop.run, sim_s)
    total, rows = top_functions(prof, ticks)
    b.profiles.append((f"In-process full FC, backend {FAST} (row 1b), {ticks} ticks "
                       f"({sim_s:g} s sim), {total:.0f} µs per tick under cProfile",
                       "The compiled kernels show as single calls (`fly_position`, "
                       "`plant_tick`); everything else is the Python around them.", rows))

    from fcsim.sitl_run import _start_shm_plant
    port, proc = _start_shm_plant(["--model", "rigid_body", "--frame", "plus", "--idle-timeout",
                                   "3", "--backend", FAST], True, None)
    fc = FlightController(ParamStore(), THESIS_AIRFRAME, PLUS, RATE_HZ, backend=FAST)
    scen = ScenarioLink(load_scenario(write_scenario(b)), fc.commander.handle)
    loop = FlightLoop(fc, port, [scen], speedup=0)
    prof = cProfile.Profile()
    try:
        prof.runcall(loop.run, sim_s)
    finally:
        port.bye()
        port.close()
        plant_process.stop(proc)
    total, rows = top_functions(prof, ticks)
    b.profiles.append((f"FC process of the two-process path (`FlightLoop` + `ShmPlantPort` "
                       f"against a `sitl-plant --shm` child, backend {FAST}, speedup 0, "
                       f"scenario), {ticks} ticks, {total:.0f} µs per tick under cProfile",
                       "The FC waits for the plant's reply in the shm channel's `_wait` "
                       "(spinning, with sched_yield since nothing is pinned here): that covers "
                       "the plant's step and the two hand-overs.", rows))


# --------------------------------------------------------------------------- markdown
def markdown(b: Bench, mach: dict[str, str], command: str, wall_s: float) -> str:
    L = ["# Benchmarks", "",
         "Generated by `tools/bench.py` (do not edit by hand; rerun it whenever a hot path "
         "changes).", "",
         f"Command: `{command}`" + ("  (**--quick**: shortened runs, not the published "
                                    "figures)" if b.quick else ""), "",
         f"Whole run: {wall_s:.0f} s wall.", "",
         "## Machine", "", "| | |", "|---|---|"]
    L += [f"| {k} | {v} |" for k, v in mach.items()]
    L += ["", "Load average (1, 5, 15 min; `os.getloadavg()`; other sessions share this "
          "machine, so the figures carry their noise):", ""]
    L += [f"- {label}: {la[0]:.2f}, {la[1]:.2f}, {la[2]:.2f}" for label, la in b.loads]
    L += ["", "## Results", "",
          "RTF = real-time factor = simulated seconds / wall seconds. Everything at 500 Hz, "
          "the rigid-body plant, the '+' frame, default parameters.", "",
          "The scenario of rows 1-3: GUIDED at 0.5 s, arm at 1 s, take off to 5 m at 1.5 s, "
          "go to (5, 0, -5) NED at 8 s, yaw to 0.5 rad at 16 s, hover to the end "
          "(rows 1a and 1c fly the same setpoints through the position loop without the "
          "commander). \"numba\" rows run the compiled kernels, bit-identical to the "
          "pure-Python reference (tests/fc/test_fc_tick_golden.py runs both).",
          "", "| # | measurement | result | target | met? | how |", "|---|---|---|---|---|---|"]
    for key in ROWS:
        r = b.rows.get(key) or Row(key, "(not run)", "not measured", status="error")
        cells = [r.key, r.what, r.result, r.target, r.status, r.how or "—"]
        L.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    judged = [b.rows[k] for k in ROWS if k in b.rows and b.rows[k].status in ("met", "missed")]
    L += ["", "Targets in this run: met "
          + (", ".join(r.key for r in judged if r.status == "met") or "none")
          + "; missed " + (", ".join(r.key for r in judged if r.status == "missed") or "none")
          + ". Rows 1c, 1d and 2m are the pure-Python reference, shown for the ratio; row 8 "
            "adds up the two-process tick's parts."]
    if b.notes or b.errors:
        L += ["", "Notes:", ""]
        L += [f"- {n}" for n in b.notes]
        L += [f"- ERROR {e}" for e in b.errors]
    L += ["", "## Where the time goes per tick (cProfile)", "",
          "cProfile adds a fixed cost to every Python call, so the per-tick totals below are "
          "larger than the unprofiled ones in the table; the ranking is what counts. `own` = "
          "time in the function itself, `cum` = with its callees.", ""]
    for title, note, rows in b.profiles:
        L += [f"### {title}", ""]
        if note:
            L += [note, ""]
        L += ["| function | calls/tick | own µs/tick | cum µs/tick | own % |",
              "|---|---|---|---|---|"]
        L += [f"| `{f}` | {c:.1f} | {own:.1f} | {cum:.1f} | {pct:.1f} |"
              for f, c, own, cum, pct in rows]
        L.append("")
    return "\n".join(L).rstrip() + "\n"


# --------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short runs (smoke test)")
    ap.add_argument("--out", default=str(ROOT / "docs" / "benchmarks.md"),
                    help="markdown file to write (default docs/benchmarks.md)")
    args = ap.parse_args(argv)
    q = args.quick
    b = Bench(q)
    t_all = time.perf_counter()
    mach = machine()
    print("machine: " + "; ".join(f"{k} {v}" for k, v in mach.items()), flush=True)
    b.load("start")
    sections = [
        ("0 numba kernels", lambda: bench_kernels(b)),
        ("1 in-process", lambda: bench_in_process(b, 5.0 if q else 60.0)),
        ("2 two-process lockstep + UDP ceiling + RSS",
         lambda: bench_lockstep(b, 5.0 if q else 60.0, 2000 if q else 20000)),
        ("3 real time", lambda: bench_real_time(b, 5.0 if q else 60.0)),
        ("4 scripted flight", lambda: bench_scripted_flight(b)),
        ("5 batch plant", lambda: bench_batch(b, 0.2 if q else 1.0)),
        ("7 RotorPy", lambda: bench_rotorpy(b, 1.0 if q else 5.0)),
        ("8 tick parts", lambda: bench_components(b)),
        ("profiles", lambda: bench_profiles(b, 2.0 if q else 10.0)),
    ]
    for name, fn in sections:
        print(f"== {name}", flush=True)
        try:
            fn()
        except Exception as exc:  # noqa: BLE001 - report and go on with the next section
            traceback.print_exc()
            b.errors.append(f"{name}: {type(exc).__name__}: {exc}")
        b.load(f"after {name}")
    wall = time.perf_counter() - t_all
    shown = [a for a in (argv if argv is not None else sys.argv[1:])]
    command = "python tools/bench.py" + (" " + shlex.join(shown) if shown else "")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(markdown(b, mach, command, wall))
    print(f"wrote {out} ({wall:.0f} s)", flush=True)
    for e in b.errors:
        print(f"ERROR {e}", file=sys.stderr)
    return 1 if b.errors else 0


if __name__ == "__main__":
    sys.exit(main())
