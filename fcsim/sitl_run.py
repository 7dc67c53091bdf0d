"""Wire the two-process SITL: plant process, flight-controller loop, MAVLink links."""
from __future__ import annotations

import signal
import threading
import time

import click

from fc.runtime.flight_controller import FlightController
from fc.runtime.kernels import AOT_MODULE, KERNEL_ENTRIES
from fc.runtime.loop import FlightLoop
from fc.params import ParamStore
from fc.runtime.plant_port import PlantLostError, UdpPlantPort
from fc.runtime.shm_plant_port import ShmPlantPort
from fcsim.startup import Ground, PlantStart
from sitl import process as plant_process
from vehicle.airframe import Airframe
from vehicle.geometry import frame_by_name
from vehicle import aot
from vehicle.jit import kernel_cache_warm

__version__ = (0, 1, 0)


def _param_set(fc: FlightController, param_storage, name: str, value: float) -> None:
    fc.params_changed()
    if param_storage is not None:
        param_storage.record(name, value)


def _report_plant_compile(t0: float, timeout_s: float = 600.0) -> None:
    """On a first run, after the laws' compile (a thread of its own): wait until the
    plant's child has put its kernel in numba's cache too, and say so, so a user knows the
    whole first-run compile is over (the plant switches to it by itself)."""
    from sitl.plant import KERNEL_ENTRIES as PLANT_ENTRIES    # only on a first run
    deadline = time.perf_counter() + timeout_s
    while not kernel_cache_warm(PLANT_ENTRIES):
        if time.perf_counter() > deadline:
            return
        time.sleep(0.2)
    click.echo(f"fc-sim: plant kernel compiled {time.perf_counter() - t0:.0f} s after the "
               "start; every kernel is cached now", err=True)


def airframe_banner(controller, plant_airframe, plant_airframe_file: str | None) -> str:
    """What the banner says of the airframes: the plant's own only when it differs."""
    if plant_airframe_file is None:
        return f"airframe mass {controller.mass_kg:g} kg (plant and controller)"
    return (f"plant airframe {plant_airframe_file} (mass {plant_airframe.mass_kg:g} kg), "
            f"controller airframe mass {controller.mass_kg:g} kg")


def run_sitl(store: ParamStore, airframe: Airframe, plant: str, frame: str, rate_hz: float,
             speedup: float, home: tuple[float, float, float], endpoints: list[str],
             duration_s: float | None, scenario, *, ground: Ground, plant_start: PlantStart,
             param_storage=None, signing_key: bytes | None = None,
             plant_backend: str = "python", fc_backend: str = "python",
             plant_airframe_file: str | None = None,
             plant_airframe: Airframe | None = None, bin_dir: str | None = None) -> int:
    """Run fc-sim's main job; returns the process exit code.

    ``param_storage`` (fcsim.param_storage.ParamStorage or None): each accepted PARAM_SET
    is saved to it synchronously (atomic file replace), after fc.params_changed(); so is a
    learnt parameter when the commander saves it (MOT_THST_HOVER with MOT_HOVER_LEARN 2).

    plant_airframe_file, plant_airframe: the airframe file the plant process flies and
    its contents (for the banner); None: the controller's.

    ground, plant_start (``fcsim.startup``): the ground side opened and the plant process
    launched already, with the link and CPUs chosen there (fc-sim does both before it
    imports this module: the vehicle is on the air at once and the plant starts while the
    flight controller loads). The bridge takes the boot links over.

    bin_dir: the DataFlash logs' folder (``dataflash.logger.FlightLogger``; None: none);
    the bridge serves them to ground stations (LOG_REQUEST_LIST, ...).
    """
    builder: list = []       # the child that builds the modules ahead of time, if any

    def build_ahead() -> None:
        # paced, the CPU is mostly idle: build what the next start loads in a millisecond
        # (vehicle.aot) instead of importing numba. Not at speedup 0: the loop wants it all.
        # From a thread of its own that waits for the child: Linux ends the child with the
        # thread that started it (vehicle.procs.die_with_parent), not the loader's thread
        if speedup > 0 and fc_backend == "numba" and not builder:
            builder.append(None)
            threading.Thread(target=build_and_report, daemon=True, name="aot-build").start()

    def build_and_report() -> None:
        from fcsim.kernels import AOT_MODULES, build_aot_in_background
        t0 = time.perf_counter()
        child = build_aot_in_background()
        if child is None:
            return
        builder.append(child)
        # not when fc-sim stopped it (killed: returncode -9)
        if child.wait() == 0 and not aot.missing(tuple(AOT_MODULES)):
            click.echo(f"fc-sim: kernels built ahead of time in {time.perf_counter() - t0:.0f}"
                       " s, beside the flight; the next starts load them without numba",
                       err=True)

    def compiled(seconds: float) -> None:
        build_ahead()
        # only a compile says so: a load from the cache that was slow (a busy machine) is
        # not "the first run after an install", and must not print before the banner
        if cold:
            click.echo(f"fc-sim: control-law kernels compiled in {seconds:.0f} s (first run "
                       "after an install; numba caches them for the next runs); flying on "
                       "them from the next tick", err=True)
            if own_compiled_plant:
                threading.Thread(target=_report_plant_compile, args=(fc_started,),
                                 daemon=True, name="plant-compile-report").start()
    # the compiled laws load in a thread from now on, while the plant process starts. Paced
    # (speedup > 0), the first ticks fly on the python path of the same code meanwhile, so
    # the vehicle answers at once; as fast as possible (speedup 0) the loop waits for them:
    # measured, the python path there only slows the load it competes with for the GIL,
    # and so for the plant (pinned to one CPU with a spinning link, a plant still loading
    # halved the lockstep rate: docs/benchmarks.md, 2026-12-17)
    defer = speedup > 0
    cold = (fc_backend == "numba" and aot.load(AOT_MODULE) is None
            and not kernel_cache_warm(KERNEL_ENTRIES))
    fc_started = time.perf_counter()
    # a plant process of our own that flies the compiled kernel: its compile is reported too
    own_compiled_plant = (plant_start.plant_addr is None and plant == "rigid_body"
                          and plant_backend == "numba")
    fc_cpu, plant_cpu = plant_start.fc_cpu, plant_start.plant_cpu
    links: list = []
    bridge = port = proc = None
    try:
        fc = FlightController(store, airframe, frame_by_name(frame), rate_hz,
                              backend=fc_backend, defer_compile=True, on_compiled=compiled)
        if fc.kernels == "aot":      # the plant's module may still be missing
            build_ahead()
        if param_storage is not None:
            fc.commander.on_param_saved = param_storage.record
        logger = None
        if bin_dir is not None:
            from dataflash.logger import FlightLogger
            logger = FlightLogger(fc, bin_dir, home)
        if ground.boot is not None:
            from mavlink_bridge.bridge import MavlinkBridge
            bridge = MavlinkBridge(
                endpoints, sysid=int(store.get("SYSID_THISMAV")), params=store,
                home_lla=home, handler=fc.commander.handle,
                on_param_set=lambda n, v: _param_set(fc, param_storage, n, v),
                version=__version__,
                omega_range_rad_s=(airframe.omega_min_rad_s, airframe.omega_max_rad_s),
                signing_key=signing_key, tlog=ground.tlog,
                connections=ground.boot.handover(), logs=logger)
            ground.tlog = None                    # the bridge closes it
            links.append(bridge)
        if logger is not None:
            links.append(logger)
        proc, channel, plant_addr = plant_start.result()
        if channel is not None:
            try:
                port = ShmPlantPort(channel, proc.pid)
            except BaseException:
                channel.close()
                raise
            where = f"over shm {channel.path}"
        else:
            port = UdpPlantPort(plant_addr)
            where = f"at {plant_addr[0]}:{plant_addr[1]}"
    except BaseException:
        if bridge is not None:
            bridge.close()
        ground.close()
        if proc is None:
            plant_start.abort()
        else:
            proc.terminate()
            plant_process.stop(proc)
        raise
    flog = ground.flog
    code, timing = 0, None
    try:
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
                   f"plant {plant_backend if plant == 'rigid_body' else 'python'}"
                   f"{' (laws built ahead of time)' if fc.kernels == 'aot' else ''}; "
                   + (airframe_banner(airframe, plant_airframe or airframe, plant_airframe_file)
                      if proc is not None else f"controller airframe mass {airframe.mass_kg:g} "
                      "kg (the plant at the address flies its own)"), err=True)
        if cold:
            click.echo("fc-sim: compiling the numba kernels for the first time (15-20 s on "
                       "two cores, in child processes)"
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
        if bridge is not None:
            bridge.close()          # and its telemetry log
        if logger is not None:
            logger.close()          # the DataFlash log being written
        ground.close()              # the flight log
        if proc is not None:
            plant_process.stop(proc)
        for child in builder:       # a build not finished is done again at the next start
            if child is not None:
                aot.stop_builder(child)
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
