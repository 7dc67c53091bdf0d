"""Wire the two-process SITL: plant process, flight-controller loop, MAVLink links."""
from __future__ import annotations

import signal

import click

from fc.flight_controller import FlightController
from fc.loop import FlightLoop
from fc.params import ParamStore
from fc.plant_port import PlantLostError, UdpPlantPort
from sitl import process as plant_process
from vehicle.airframe import Airframe
from vehicle.geometry import frame_by_name

__version__ = (0, 1, 0)


def _param_set(fc: FlightController, param_storage, name: str, value: float) -> None:
    fc.params_changed()
    if param_storage is not None:
        param_storage.record(name, value)


def run_sitl(store: ParamStore, airframe: Airframe, plant: str, frame: str,
             airframe_file: str | None, rate_hz: float, speedup: float,
             home: tuple[float, float, float], endpoints: list[str], duration_s: float | None,
             log_dir: str | None, plant_addr: tuple[str, int] | None, scenario,
             param_storage=None, signing_key: bytes | None = None,
             tlog_path: str | None = None, plant_backend: str = "python") -> int:
    """Run fc-sim's main job; returns the process exit code.

    ``param_storage`` (fcsim.param_storage.ParamStorage or None): each accepted PARAM_SET
    is saved to it synchronously (atomic file replace), after fc.params_changed().
    """
    fc = FlightController(store, airframe, frame_by_name(frame), rate_hz)
    proc = None
    if plant_addr is None:
        # the child plant exits by itself 3 s after the FC stops sending (even if the FC is killed)
        args = ["--model", plant, "--frame", frame, "--idle-timeout", "3",
                "--backend", plant_backend if plant == "rigid_body" else "python"]
        if airframe_file:
            args += ["--airframe", airframe_file]
        proc, plant_addr = plant_process.start(*args)
    port = UdpPlantPort(plant_addr)
    links = []
    bridge = None
    if endpoints:
        from mavlink_bridge.bridge import MavlinkBridge
        from mavlink_bridge.tlog import TlogWriter
        bridge = MavlinkBridge(endpoints, sysid=int(store.get("SYSID_THISMAV")), params=store,
                               home_lla=home, handler=fc.commander.handle,
                               on_param_set=lambda n, v: _param_set(fc, param_storage, n, v),
                               version=__version__,
                               omega_range_rad_s=(airframe.omega_min_rad_s, airframe.omega_max_rad_s),
                               signing_key=signing_key,
                               tlog=TlogWriter(tlog_path) if tlog_path else None)
        links.append(bridge)
    scen = None
    if scenario is not None:
        from fcsim.scenario import ScenarioLink
        scen = ScenarioLink(scenario, fc.commander.handle)
        links.append(scen)
    flog = None
    if log_dir:
        from fcsim.flight_log import FlightLog
        flog = FlightLog(log_dir)
    loop = FlightLoop(fc, port, links, speedup, on_tick=flog.on_tick if flog else None)

    def stop(_signum=None, _frame=None):
        loop.stop()
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    where = ", ".join(endpoints) if endpoints else "no MAVLink endpoint"
    click.echo(f"fc-sim: {plant} plant at {plant_addr[0]}:{plant_addr[1]}"
               f"{f' (pid {proc.pid})' if proc else ''}, {rate_hz:g} Hz, speedup "
               f"{speedup:g}, MAVLink on {where}", err=True)
    code = 0
    try:
        timing = loop.run(duration_s)
    except PlantLostError as exc:
        click.echo(f"fc-sim: plant not reachable at start: {exc}", err=True)
        timing, code = None, 3
    finally:
        try:
            port.bye()
        except OSError:
            pass
        port.close()
        if bridge is not None:
            bridge.close()
        if flog is not None:
            flog.close()
        if proc is not None:
            plant_process.stop(proc)
    if timing is not None:
        s = fc.last_sample
        click.echo(
            f"fc-sim: {timing.ticks} ticks, sim time {s.time_s if s else 0.0:.3f} s; period mean "
            f"{timing.period_mean_s * 1e6:.1f} us, lateness median "
            f"{timing.lateness_median_s * 1e6:.1f} us p99 {timing.lateness_p99_s * 1e6:.1f} us "
            f"max {timing.lateness_max_s * 1e6:.1f} us, missed deadlines {timing.missed_deadlines}, "
            f"plant retransmits {timing.plant_retransmits}", err=True)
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
