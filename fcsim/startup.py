"""fc-sim's start-up, in the order that puts the vehicle on the air soonest.

``fcsim.cli`` calls these as soon as the command line is read, before the flight
controller's modules are imported (about 0.2 s of imports, then numba's kernels):

1. ``open_ground``: the MAVLink endpoints (``mavlink_bridge.boot.BootLinks``: a boot
   HEARTBEAT on each at once, as ArduPilot while it initialises), the telemetry log and
   the flight log. An endpoint or a path that cannot be opened is a clear error before
   any plant process exists.
2. ``PlantStart``: the plant process, launched from a thread (its interpreter, numpy and
   numba start while this process imports the flight controller), pinned as
   ``choose_cpus`` says.

``fcsim.sitl_run.run_sitl`` then builds the flight controller and the bridge (which takes
the boot links over), waits for the plant and flies. Whatever fails in between closes
what was opened and stops the plant by its PID.
"""
from __future__ import annotations

import os
import threading
from dataclasses import dataclass

import click

from fcsim.cpu_idle import CpuSnapshot, idle_cpus
from sitl import process as plant_process
from vehicle.shm_file import shm_supported
from vehicle.shm_link import DEFAULT_SPIN_S, ShmChannel


def choose_cpus(cpu_affinity: str | None, link: str, speedup: float = 0.0,
                since: CpuSnapshot | None = None) -> tuple[int | None, int | None, str]:
    """(fc-sim's CPU, the plant's CPU, the mode applied) for --cpu-affinity.

    Default: "split" for shm at speedup 0 when the machine has two CPUs to spare (the
    usable CPUs were together at least 1.5 CPUs idle, by other processes, since the
    snapshot ``since`` (fcsim.cli's, at its import: no wait) or else over the next
    IDLE_SAMPLE_S, from /proc/stat (``fcsim.cpu_idle``): both ends busy-spin on their
    counter, one core each), else "none". A
    pinned process cannot move off a CPU another job keeps busy: measured, split then
    halves the lockstep rate, and paced runs gain nothing from pinning but lateness. udp
    measured no gain from pinning ("split" costs it a cross-CPU wake-up per datagram,
    "same" is no consistent gain; docs/plant_link.md, "Measured cost"). Pinning needs at
    least 2 usable CPUs; with fewer it is "none" whatever was asked.
    """
    try:
        usable = sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        usable = []
    mode = cpu_affinity
    if mode is None:
        mode = ("split" if link == "shm" and speedup == 0 and len(usable) >= 2
                and idle_cpus(usable, since=since) >= 1.5 else "none")
    if mode == "none" or len(usable) < 2:
        return None, None, "none"
    if mode == "same":
        return usable[0], usable[0], mode
    return usable[0], usable[1], mode


@dataclass
class Ground:
    """What fc-sim opens first: boot links (None without endpoints), telemetry log, flight log."""

    boot: object = None
    tlog: object = None
    flog: object = None

    def close(self) -> None:
        """Close what was not handed over (boot links the bridge took are already empty)."""
        for part in (self.boot, self.tlog, self.flog):
            if part is not None:
                part.close()


def open_ground(endpoints: list[str], sysid: int, signing_key: bytes | None,
                tlog_path: str | None, log_dir: str | None) -> Ground:
    """Open the MAVLink endpoints (boot HEARTBEATs from now on), the telemetry log (only
    with an endpoint: it records the links) and the flight log; ClickException naming what
    cannot be opened (and nothing left open)."""
    ground = Ground()
    try:
        if endpoints:
            from mavlink_bridge.boot import BootLinks
            from mavlink_bridge.dialect import EndpointError
            try:
                ground.boot = BootLinks(endpoints, sysid, signing_key=signing_key)
            except EndpointError as exc:
                raise click.ClickException(str(exc)) from None
            if tlog_path:
                from mavlink_bridge.tlog import TlogWriter
                try:
                    ground.tlog = TlogWriter(tlog_path)
                except OSError as exc:
                    raise click.ClickException(f"cannot open the telemetry log {tlog_path}: "
                                               f"{exc}") from None
        if log_dir:
            from fcsim.flight_log import FlightLog
            try:
                ground.flog = FlightLog(log_dir)
            except OSError as exc:
                raise click.ClickException(f"cannot write the flight log in {log_dir}: "
                                           f"{exc}") from None
    except BaseException:
        ground.close()
        raise
    return ground


def _start_shm_plant(args: list[str], spin_yield: bool, plant_cpu: int | None,
                     on_spawn=None) -> tuple[ShmChannel, object]:
    """Create the channel, start the plant on it, unlink the name once the plant has
    attached; (channel, plant process). spin_yield: both ends spin with sched_yield()
    (they may share a CPU: a busy spin would hold it from the peer it waits for).
    on_spawn: called with the process as soon as it exists (``sitl.process._launch``)."""
    channel = ShmChannel.create(spin_s=DEFAULT_SPIN_S, spin_yield=spin_yield)
    try:
        proc = plant_process.start_shm(channel.path, *args, "--shm-spin-us",
                                       f"{DEFAULT_SPIN_S * 1e6:g}",
                                       *(["--shm-spin-yield"] if spin_yield else []),
                                       cpu=plant_cpu, on_spawn=on_spawn)
    except BaseException:
        channel.close()
        raise
    channel.unlink()  # both ends have it mapped: from now on nothing can be left behind
    return channel, proc


class PlantStart:
    """The plant process fc-sim starts (or none, for a plant at ``plant_addr``), launched
    in a thread at construction; ``result()`` waits for it.

    The link is ``plant_link``, else shm when fc-sim starts the plant and the machine
    supports it, else udp. fc-sim itself is pinned here (before its other threads start)
    when ``choose_cpus`` says so. The child plant exits by itself 3 s after the FC stops
    sending (over shm at once when the FC exits, even killed).
    """

    def __init__(self, plant: str, frame: str, plant_backend: str, defer_compile: bool,
                 airframe_file: str | None, plant_addr: tuple[str, int] | None = None,
                 plant_link: str | None = None, cpu_affinity: str | None = None,
                 speedup: float = 0.0, seed: int = 0,
                 cpu_since: CpuSnapshot | None = None) -> None:
        self.plant_addr = plant_addr
        self.link = plant_link or ("udp" if plant_addr is not None or not shm_supported()
                                   else "shm")
        if self.link == "shm" and plant_addr is not None:
            raise ValueError("a plant at an address is reached over UDP, not shm")
        self.fc_cpu, self.plant_cpu, self.affinity = choose_cpus(cpu_affinity, self.link,
                                                                 speedup, cpu_since)
        # a busy spin only when each end has a CPU of its own; else spin with sched_yield()
        self.spin_yield = self.affinity != "split"
        if self.fc_cpu is not None:
            os.sched_setaffinity(0, {self.fc_cpu})
        self._started: dict = {}
        self._spawned = None          # the plant's process as soon as it exists (abort)
        self._thread = None
        if plant_addr is None:
            args = ["--model", plant, "--frame", frame, "--idle-timeout", "3",
                    "--backend", plant_backend if plant == "rigid_body" else "python",
                    "--defer-compile" if defer_compile else "--no-defer-compile"]
            if airframe_file:
                args += ["--airframe", airframe_file]
            if seed:
                args += ["--seed", str(int(seed))]    # the world's turbulence (sitl.wind)
            self._thread = threading.Thread(target=self._start, args=(args,), daemon=True,
                                            name="plant-start")
            self._thread.start()

    def _start(self, args: list[str]) -> None:
        def spawned(proc) -> None:
            self._spawned = proc
        try:
            if self.link == "shm":
                self._started["channel"], self._started["proc"] = _start_shm_plant(
                    args, self.spin_yield, self.plant_cpu, spawned)
            else:
                self._started["proc"], self._started["addr"] = plant_process.start(
                    *args, cpu=self.plant_cpu, on_spawn=spawned)
        except BaseException as exc:  # noqa: BLE001 - raised again by result()
            self._started["error"] = exc

    def result(self) -> tuple[object, object, tuple[str, int] | None]:
        """(plant process or None, shm channel or None, UDP address or None) once the
        plant has started; raises what its start raised."""
        if self._thread is not None:
            self._thread.join()
        if "error" in self._started:
            raise self._started["error"]
        return (self._started.get("proc"), self._started.get("channel"),
                self._started.get("addr", self.plant_addr))

    def abort(self) -> None:
        """After a failure before the loop (a refused option, SIGTERM while fc-sim starts):
        stop the plant by its PID at once, even while it still loads (it would otherwise
        load on, ~0.4 s of a CPU, before it noticed), then wait for the start thread and
        close the channel."""
        if self._thread is None:
            return
        spawned = self._spawned
        if spawned is not None and self._thread.is_alive():
            spawned.terminate()       # its announcement never comes: the thread ends
        self._thread.join()
        channel, proc = self._started.pop("channel", None), self._started.pop("proc", None)
        if channel is not None:
            channel.close()
        if proc is not None:
            proc.terminate()
            plant_process.stop(proc)


def start_shm_plant_port(args: list[str], spin_yield: bool = True,
                         plant_cpu: int | None = None) -> tuple[object, object]:
    """A plant process on a new shm channel and the FC's port to it: (``ShmPlantPort``,
    process), for tools that wire a loop themselves (tools/bench_*.py); the caller stops
    the process by its PID."""
    from fc.runtime.shm_plant_port import ShmPlantPort
    channel, proc = _start_shm_plant(args, spin_yield, plant_cpu)
    try:
        return ShmPlantPort(channel, proc.pid), proc
    except BaseException:
        channel.close()
        proc.kill()
        plant_process.stop(proc)
        raise
