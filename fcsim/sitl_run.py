"""Wire the two-process SITL: plant process, flight-controller loop, MAVLink links."""
from __future__ import annotations

import os
import signal
import threading
import time

import click

from fc.runtime.flight_controller import FlightController
from fc.runtime.loop import FlightLoop
from fc.params import ParamStore
from fc.runtime.plant_port import PlantLostError, UdpPlantPort
from fc.runtime.shm_plant_port import ShmPlantPort
from sitl import process as plant_process
from vehicle.airframe import Airframe
from vehicle.geometry import frame_by_name
from vehicle.jit import kernel_cache_warm
from vehicle.shm_file import shm_supported
from vehicle.shm_link import DEFAULT_SPIN_S, ShmChannel

__version__ = (0, 1, 0)


def _param_set(fc: FlightController, param_storage, name: str, value: float) -> None:
    fc.params_changed()
    if param_storage is not None:
        param_storage.record(name, value)


IDLE_SAMPLE_S = 0.05  # how long choose_cpus watches the CPUs before it pins anything


def idle_cpus(cpus: list[int], window_s: float = IDLE_SAMPLE_S) -> float:
    """How many of ``cpus`` were idle over the next window_s, summed (0..len(cpus)), from
    /proc/stat; len(cpus) if it cannot be read (then nothing is known to be busy)."""
    def sample() -> dict[int, tuple[int, int]]:
        out = {}
        with open("/proc/stat") as fh:
            for line in fh:
                name, *fields = line.split()
                if name.startswith("cpu") and name[3:].isdigit() and int(name[3:]) in cpus:
                    v = [int(x) for x in fields[:8]]
                    out[int(name[3:])] = (v[3] + v[4], sum(v))  # idle + iowait, all
        return out
    try:
        a = sample()
        time.sleep(window_s)
        b = sample()
    except (OSError, ValueError, IndexError):
        return float(len(cpus))
    idle = 0.0
    for cpu in cpus:
        if cpu in a and cpu in b and b[cpu][1] > a[cpu][1]:
            idle += (b[cpu][0] - a[cpu][0]) / (b[cpu][1] - a[cpu][1])
        else:
            idle += 1.0
    return idle


def choose_cpus(cpu_affinity: str | None, link: str, speedup: float = 0.0
                ) -> tuple[int | None, int | None, str]:
    """(fc-sim's CPU, the plant's CPU, the mode applied) for --cpu-affinity.

    Default: "split" for shm at speedup 0 when the machine has two CPUs to spare (the
    usable CPUs were together at least 1.5 CPUs idle over IDLE_SAMPLE_S just now, from
    /proc/stat: both ends busy-spin on their counter, one core each), else "none". A pinned process cannot move off a CPU another job keeps
    busy: measured, split then halves the lockstep rate, and paced runs gain nothing
    from pinning but lateness. udp measured no gain from pinning ("split" costs it a
    cross-CPU wake-up per datagram, "same" is no consistent gain; docs/plant_link.md,
    "Measured cost"). Pinning needs at least 2 usable CPUs; with fewer it is "none"
    whatever was asked.
    """
    try:
        usable = sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        usable = []
    mode = cpu_affinity
    if mode is None:
        mode = ("split" if link == "shm" and speedup == 0 and len(usable) >= 2
                and idle_cpus(usable) >= 1.5 else "none")
    if mode == "none" or len(usable) < 2:
        return None, None, "none"
    if mode == "same":
        return usable[0], usable[0], mode
    return usable[0], usable[1], mode


def _start_shm_plant(args: list[str], spin_yield: bool, plant_cpu: int | None
                     ) -> tuple[ShmPlantPort, object]:
    """Create the channel, start the plant on it, unlink the name once the plant has
    attached; (port, plant process). spin_yield: both ends spin with sched_yield() (they
    may share a CPU: a busy spin would hold it from the peer it waits for)."""
    channel = ShmChannel.create(spin_s=DEFAULT_SPIN_S, spin_yield=spin_yield)
    try:
        proc = plant_process.start_shm(channel.path, *args, "--shm-spin-us",
                                       f"{DEFAULT_SPIN_S * 1e6:g}",
                                       *(["--shm-spin-yield"] if spin_yield else []),
                                       cpu=plant_cpu)
    except BaseException:
        channel.close()
        raise
    channel.unlink()  # both ends have it mapped: from now on nothing can be left behind
    try:
        return ShmPlantPort(channel, proc.pid), proc
    except BaseException:
        proc.kill()
        plant_process.stop(proc)
        channel.close()
        raise


def _stop_started_plant(starter, started: dict) -> None:
    """After a failure before the loop: wait for the plant's start, then stop it by its PID."""
    if starter is None:
        return
    starter.join()
    port, proc = started.get("port"), started.get("proc")
    if port is not None:
        port.close()
    if proc is not None:
        proc.terminate()
        plant_process.stop(proc)


def _close_ground(bridge, tlog, flog) -> None:
    """Close what run_sitl opened before the plant: the bridge (which closes its tlog),
    else a tlog of its own, and the flight log; None for what was not opened."""
    if bridge is not None:
        bridge.close()
    elif tlog is not None:
        tlog.close()
    if flog is not None:
        flog.close()


def airframe_banner(controller, plant_airframe, plant_airframe_file: str | None) -> str:
    """What the banner says of the airframes: the plant's own only when it differs."""
    if plant_airframe_file is None:
        return f"airframe mass {controller.mass_kg:g} kg (plant and controller)"
    return (f"plant airframe {plant_airframe_file} (mass {plant_airframe.mass_kg:g} kg), "
            f"controller airframe mass {controller.mass_kg:g} kg")


def run_sitl(store: ParamStore, airframe: Airframe, plant: str, frame: str,
             airframe_file: str | None, rate_hz: float, speedup: float,
             home: tuple[float, float, float], endpoints: list[str], duration_s: float | None,
             log_dir: str | None, plant_addr: tuple[str, int] | None, scenario,
             param_storage=None, signing_key: bytes | None = None,
             tlog_path: str | None = None, plant_backend: str = "python",
             plant_link: str | None = None, cpu_affinity: str | None = None,
             fc_backend: str = "python", plant_airframe_file: str | None = None,
             plant_airframe: Airframe | None = None) -> int:
    """Run fc-sim's main job; returns the process exit code.

    plant_link: "shm", "udp" or None (shm when fc-sim starts the plant and the machine
    supports it, else udp). cpu_affinity: "split", "same", "none" or None (split for shm
    at speedup 0 when two CPUs are idle, else none); see ``choose_cpus``.

    ``param_storage`` (fcsim.param_storage.ParamStorage or None): each accepted PARAM_SET
    is saved to it synchronously (atomic file replace), after fc.params_changed(); so is a
    learnt parameter when the commander saves it (MOT_THST_HOVER with MOT_HOVER_LEARN 2).

    plant_airframe_file, plant_airframe: the airframe the plant process flies
    (``--plant-airframe``) and its contents; None: ``airframe_file``, the controller's.
    """
    def compiled(seconds: float) -> None:
        if seconds > 2.0:
            click.echo(f"fc-sim: control-law kernels compiled in {seconds:.0f} s (first run "
                       "after an install; numba caches them for the next runs); flying on "
                       "them from the next tick", err=True)
    # the compiled laws load in a thread from now on, while the plant process starts and the
    # ground links open. Paced (speedup > 0), the first ticks fly on the python path of the
    # same code meanwhile, so the vehicle answers at once; as fast as possible (speedup 0)
    # the loop waits for them (throughput is what counts there), and so does the plant
    defer = speedup > 0
    cold = fc_backend == "numba" and not kernel_cache_warm()
    fc = FlightController(store, airframe, frame_by_name(frame), rate_hz, backend=fc_backend,
                          defer_compile=True, on_compiled=compiled)
    if param_storage is not None:
        fc.commander.on_param_saved = param_storage.record
    proc = None
    link = plant_link or ("udp" if plant_addr is not None or not shm_supported() else "shm")
    if link == "shm" and plant_addr is not None:
        raise ValueError("a plant at an address is reached over UDP, not shm")
    fc_cpu, plant_cpu, affinity = choose_cpus(cpu_affinity, link, speedup)
    # a busy spin only when each end has a CPU of its own; else spin with sched_yield()
    spin_yield = affinity != "split"
    if fc_cpu is not None:
        os.sched_setaffinity(0, {fc_cpu})
    # the plant process starts in a thread (its start-up overlaps the ground side's); an
    # endpoint or a path that cannot be opened is then a clear error, and the plant is
    # stopped by its PID before fc-sim exits
    started: dict = {}
    starter = None
    if plant_addr is None:
        # the child plant exits by itself 3 s after the FC stops sending (over shm at
        # once when the FC exits, even killed)
        args = ["--model", plant, "--frame", frame, "--idle-timeout", "3",
                "--backend", plant_backend if plant == "rigid_body" else "python",
                "--defer-compile" if defer else "--no-defer-compile"]
        if plant_airframe_file or airframe_file:
            args += ["--airframe", plant_airframe_file or airframe_file]

        def start_plant() -> None:
            try:
                if link == "shm":
                    started["port"], started["proc"] = _start_shm_plant(args, spin_yield,
                                                                        plant_cpu)
                else:
                    started["proc"], started["addr"] = plant_process.start(*args, cpu=plant_cpu)
            except BaseException as exc:  # noqa: BLE001 - raised again in the main thread
                started["error"] = exc
        starter = threading.Thread(target=start_plant, daemon=True, name="plant-start")
        starter.start()
    links: list = []
    bridge = tlog = flog = None
    try:
        if tlog_path and endpoints:   # a telemetry log records the MAVLink links
            from mavlink_bridge.tlog import TlogWriter
            try:
                tlog = TlogWriter(tlog_path)
            except OSError as exc:
                raise click.ClickException(f"cannot open the telemetry log {tlog_path}: "
                                           f"{exc}") from None
        if endpoints:
            from mavlink_bridge.bridge import MavlinkBridge
            from mavlink_bridge.dialect import EndpointError
            try:
                bridge = MavlinkBridge(
                    endpoints, sysid=int(store.get("SYSID_THISMAV")), params=store,
                    home_lla=home, handler=fc.commander.handle,
                    on_param_set=lambda n, v: _param_set(fc, param_storage, n, v),
                    version=__version__,
                    omega_range_rad_s=(airframe.omega_min_rad_s, airframe.omega_max_rad_s),
                    signing_key=signing_key, tlog=tlog)
            except EndpointError as exc:
                raise click.ClickException(str(exc)) from None
            links.append(bridge)
        if log_dir:
            from fcsim.flight_log import FlightLog
            try:
                flog = FlightLog(log_dir)
            except OSError as exc:
                raise click.ClickException(f"cannot write the flight log in {log_dir}: "
                                           f"{exc}") from None
    except BaseException:
        _close_ground(bridge, tlog, flog)
        _stop_started_plant(starter, started)
        raise
    port = None
    code, timing = 0, None
    try:
        if starter is not None:
            starter.join()
            proc, port = started.get("proc"), started.get("port")
            if "error" in started:
                raise started["error"]
            if link == "shm":
                where = f"over shm {port.channel.path}"
            else:
                plant_addr = started["addr"]
        if link == "udp":
            port = UdpPlantPort(plant_addr)
            where = f"at {plant_addr[0]}:{plant_addr[1]}"
        scen = None
        if scenario is not None:
            from fcsim.scenario import ScenarioLink
            scen = ScenarioLink(scenario, fc.commander.handle)
            links.append(scen)
        loop = FlightLoop(fc, port, links, speedup, on_tick=flog.on_tick if flog else None)

        def stop(_signum=None, _frame=None):
            loop.stop()
        signal.signal(signal.SIGINT, stop)
        signal.signal(signal.SIGTERM, stop)
        gcs_where = ", ".join(endpoints) if endpoints else "no MAVLink endpoint"
        pinned = ("" if fc_cpu is None else f", fc-sim on CPU {fc_cpu}"
                  + ("" if plant_cpu is None else f", plant on CPU {plant_cpu}"))
        click.echo(f"fc-sim: {plant} plant {where}"
                   f"{f' (pid {proc.pid})' if proc else ''}, {rate_hz:g} Hz, speedup "
                   f"{speedup:g}, MAVLink on {gcs_where}{pinned}; backends: laws {fc.backend}, "
                   f"plant {plant_backend if plant == 'rigid_body' else 'python'}; "
                   + (airframe_banner(airframe, plant_airframe or airframe, plant_airframe_file)
                      if proc is not None else f"controller airframe mass {airframe.mass_kg:g} "
                      "kg (the plant at the address flies its own)"), err=True)
        if cold:
            click.echo("fc-sim: compiling the numba kernels for the first time (about 20 s)"
                       + ("; flying on the python path of the same code meanwhile" if defer
                          else ""), err=True)
        if not defer:
            fc.wait_compiled()
        try:
            timing = loop.run(duration_s)
        except PlantLostError as exc:
            click.echo(f"fc-sim: plant not reachable at start: {exc}", err=True)
            code = 3
    finally:  # whatever happened after the links were opened: close all, stop the plant
        if port is not None:
            try:
                port.bye()
            except OSError:
                pass
            port.close()
        _close_ground(bridge, tlog, flog)
        if proc is not None:
            if port is None:        # never got as far as a port: no BYE was sent
                proc.terminate()
            plant_process.stop(proc)
    if timing is not None:
        s = fc.last_sample
        click.echo(
            f"fc-sim: {timing.ticks} ticks, sim time {s.time_s if s else 0.0:.3f} s; period mean "
            f"{timing.period_mean_s * 1e6:.1f} us, lateness median "
            f"{timing.lateness_median_s * 1e6:.1f} us p99 {timing.lateness_p99_s * 1e6:.1f} us "
            f"max {timing.lateness_max_s * 1e6:.1f} us, missed deadlines {timing.missed_deadlines}, "
            f"plant retransmits {timing.plant_retransmits}", err=True)
        if isinstance(port, ShmPlantPort):
            c = port.link_counters()
            click.echo(f"fc-sim: shm plant link: {c['received']} replies, {c['spin_hits']} found "
                       f"spinning, {c['blocked']} blocking waits, {c['lost_wakeups']} lost "
                       f"wake-ups", err=True)
        if s is not None:
            click.echo(f"fc-sim: final NED ({s.pos_ned_m[0]:.3f}, {s.pos_ned_m[1]:.3f}, "
                       f"{s.pos_ned_m[2]:.3f}) m, armed {fc.commander.armed}, mode "
                       f"{fc.commander.mode.name}", err=True)
        if scen is not None:
            for t, cmd, res in scen.results:
                if not res.ok:
                    click.echo(f"fc-sim: scenario t={t:.3f} {cmd} -> {res.result.name} "
                               f"{res.reason}", err=True)
    return code
