"""Rows 2a-2o and 6a, 6b of tools/bench.py: the two-process lockstep (fc-sim --scenario, no
MAVLink), the raw IPC ceilings (UDP echo, shared-memory echo) and their ratio, and the
peak RSS of the processes of row 2a."""
from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
import time

from bench_common import DT, LOOPBACK, RATE_HZ, Bench, FcSimRun, fmt_cmd, met, write_scenario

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
    off, _ = lockstep_run(b, "2p", "two-process lockstep as row 2a with the DataFlash log off "
                          "(`--param LOG_BACKEND_TYPE=0`): what logging costs", sim_s,
                          ["--param", "LOG_BACKEND_TYPE=0"])
    if lock_rtf and off:
        b.notes.append(f"The DataFlash log (row 2a, on by default, the scenario arms at 2 s) "
                       f"against row 2p (off): {lock_rtf:.1f}x against {off:.1f}x real time, "
                       f"{(1.0 / lock_rtf - 1.0 / off) * 2000.0:.1f} µs per tick.")
    how = "`/proc/PID/status` polled every 50 ms while row 2a runs"
    b.row("6a", "peak RSS (VmHWM), FC process of row 2a",
          f"{hwm['fc'] / 1024:.1f} MiB" if "fc" in hwm else "not read",
          how=how + " (with the kernels built ahead of time neither process loads numba or LLVM, ~90 MiB each on the JIT: FCSIM_AOT=0; the pure-Python FC is ~34 MiB)")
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
