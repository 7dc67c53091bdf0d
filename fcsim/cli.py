"""``fc-sim``: the command-line entry point. Wires fc, mixer, sitl and mavlink_bridge; nothing imports it.

Default: start the plant process, run the flight-controller loop at 500 Hz in real
time, and serve MAVLink 2 on udpout:127.0.0.1:14550 (where QGroundControl
listens) until Ctrl-C. ``--in-process`` instead flies the built-in take-off/step/
hover scenario in one process, with no sockets, and prints what happened.
"""
from __future__ import annotations

import contextlib
import math
import signal
import sys
import threading
import time
from typing import TYPE_CHECKING

from fcsim.cpu_idle import snapshot

# before the imports below: fc-sim's pinning choice counts other jobs' work from here
CPU_AT_IMPORT = snapshot()

import click  # noqa: E402  (after the snapshot)

from vehicle.airframe import DEFAULT_PLANT_AIRFRAME_FILE, load_airframe
from vehicle.geometry import FRAMES, frame_by_name

if TYPE_CHECKING:
    from fc.params import ParamStore

DEFAULT_HOME = (-35.363261, 149.165230, 584.0)  # ArduPilot SITL's default (CMAC), deg, deg, m AMSL
DEFAULT_GCS = "udpout:127.0.0.1:14550"


def _parse_params(items: tuple[str, ...], store: ParamStore) -> ParamStore:
    from fc.params import ParamError
    for item in items:
        name, sep, value = item.partition("=")
        if not sep:
            raise click.BadParameter(f"{item!r}: expected NAME=VALUE", param_hint="--param")
        try:
            store.set(name.strip().upper(), value)
        except ParamError as exc:
            raise click.BadParameter(str(exc), param_hint="--param") from None
    return store


def _parse_home(text: str) -> tuple[float, float, float]:
    try:
        lat, lon, alt = (float(x) for x in text.split(","))
    except ValueError:
        raise click.BadParameter(f"{text!r}: expected LAT,LON,ALT (deg, deg, m)",
                                 param_hint="--home") from None
    if not (math.isfinite(lat) and math.isfinite(lon) and math.isfinite(alt)) or abs(lat) > 90 \
            or abs(lon) > 180 or not -500 <= alt <= 10000:
        raise click.BadParameter(f"{text!r}: out of range", param_hint="--home")
    return lat, lon, alt


def _parse_addr(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    if host not in ("127.0.0.1", "localhost") or not port.isdigit() or not 0 < int(port) < 65536:
        raise click.BadParameter(f"{text!r}: expected 127.0.0.1:PORT", param_hint="--plant-addr")
    return "127.0.0.1", int(port)


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--rate", "rate_hz", type=click.FloatRange(50.0, 2000.0), default=500.0,
              show_default=True, help="Controller rate, Hz.")
@click.option("--speedup", type=click.FloatRange(0.0, 1000.0), default=1.0, show_default=True,
              help="1 = real time, N = N times faster, 0 = as fast as lockstep allows.")
@click.option("--plant", type=click.Choice(["rigid_body", "thesis"]), default="rigid_body",
              show_default=True, help="Plant model.")
@click.option("--frame", type=click.Choice(sorted(FRAMES)), default="plus", show_default=True,
              help="Rotor layout.")
@click.option("--backend", "backend", type=click.Choice(["auto", "python", "numba"]),
              default="auto", show_default=True,
              help="Control laws and plant integrator: numba = compiled kernels, bit-identical "
                   "to the pure-Python reference; auto = numba if it is installed, else python.")
@click.option("--plant-backend", "plant_backend", type=click.Choice(["python", "numba", "auto"]),
              default=None,
              help="The plant process's rigid-body integrator alone [default: --backend].")
@click.option("--params", "parm_file", type=click.Path(exists=True, dir_okay=False), default=None,
              help="ArduPilot .parm file loaded at start.")
@click.option("--param", "params", multiple=True, metavar="NAME=VALUE",
              help="Set one parameter (repeatable; after --params).")
@click.option("--param-store", "param_store", type=click.Path(dir_okay=False), default=None,
              metavar="FILE", help="Parameter store (.parm) loaded at start and rewritten after "
              "each PARAM_SET [default: $XDG_STATE_HOME/fc-sim/sysid<N>.parm, else "
              "~/.local/state/fc-sim/sysid<N>.parm; N = --sysid or 1]. Not used by --in-process.")
@click.option("--no-param-store", "no_param_store", is_flag=True,
              help="Neither load nor save a parameter store.")
@click.option("--airframe", "airframe_file", type=click.Path(exists=True, dir_okay=False),
              default=None, help="Airframe TOML (default: thesis Table 3-1).")
@click.option("--plant-airframe", "plant_airframe_file",
              type=click.Path(exists=True, dir_okay=False), default=None,
              help="Airframe TOML the plant flies, while the controller keeps --airframe's "
                   "(model mismatch; per-rotor rotor_kp_scale/rotor_kd_scale and a centre of "
                   "mass offset cg_x_m/cg_y_m allowed) "
                   "[default: the --airframe file; without one, Table 3-1 with rotor drag, "
                   "vehicle/airframe_thesis_rotor_drag.toml].")
@click.option("--home", "home_text", default=",".join(map(str, DEFAULT_HOME)), show_default=True,
              metavar="LAT,LON,ALT", help="Home / local origin, deg, deg, m AMSL.")
@click.option("--gcs", "gcs", multiple=True, metavar="CONNECTION",
              help=f"MAVLink endpoint, pymavlink syntax (repeatable). Default {DEFAULT_GCS}.")
@click.option("--sysid", type=click.IntRange(1, 255), default=None,
              help="MAVLink system id (default: SYSID_THISMAV, 1).")
@click.option("--duration", "duration_s", type=click.FloatRange(0.0, 1e7, min_open=True),
              default=None, help="Simulated seconds to fly (default: until Ctrl-C).")
@click.option("--log", "log_dir", type=click.Path(file_okay=False), default=None,
              help="Write a per-tick flight log (flight.csv) to this folder.")
@click.option("--bin-dir", "bin_dir", type=click.Path(file_okay=False), default="logs",
              show_default=True,
              help="Folder of the DataFlash logs (.BIN, one per arming as ArduCopter's: "
                   "LOG_DISARMED, LOG_BITMASK, LOG_BACKEND_TYPE 0 for none), numbered as "
                   "ArduPilot numbers them; ground stations download them over MAVLink.")
@click.option("--signing-key-file", "signing_key_file", type=click.Path(exists=True, dir_okay=False),
              default=None, help="MAVLink 2 signing key: 64 hex chars or a passphrase (SHA-256, "
              "as MAVProxy's 'signing setup'). Unsigned commands are then refused.")
@click.option("--tlog", "tlog_path", type=click.Path(dir_okay=False), default=None,
              help="Write a MAVLink telemetry log (.tlog) here (with --log: DIR/flight.tlog).")
@click.option("--plant-addr", "plant_addr", default=None, metavar="127.0.0.1:PORT",
              help="Attach to a plant already running (sitl-plant) instead of starting one.")
@click.option("--plant-link", "plant_link", type=click.Choice(["shm", "udp"]), default=None,
              help="Transport to the plant fc-sim starts: shared memory or loopback UDP "
                   "[default: shm on x86-64 Linux with /dev/shm, else udp; --plant-addr: udp].")
@click.option("--cpu-affinity", "cpu_affinity", type=click.Choice(["split", "same", "none"]),
              default=None,
              help="Pin fc-sim and its plant: split = one CPU each, same = both on one CPU, "
                   "none = leave it to the scheduler [default: split for shm at --speedup 0 "
                   "when 2 CPUs are idle at start, else none; pinning needs 2 usable CPUs].")
@click.option("--scenario", "scenario_file", type=click.Path(exists=True, dir_okay=False),
              default=None, help="JSON commands applied at simulation times (see fcsim/scenario.py).")
@click.option("--seed", "seed", type=int, default=0, show_default=True,
              help="Seed of the random processes of the plant fc-sim starts (the turbulence of "
                   "SIM_WIND_TURB): the same seed, the same flight.")
@click.option("--in-process", "in_process", is_flag=True,
              help="Fly the built-in take-off/step/hover demo in one process and report.")
def main(rate_hz, speedup, plant, frame, parm_file, params, airframe_file, home_text, gcs, sysid,
         duration_s, log_dir, plant_addr, scenario_file, in_process, param_store=None,
         no_param_store=False, signing_key_file=None, tlog_path=None,
         plant_backend=None, plant_link=None, cpu_affinity=None, backend="auto",
         plant_airframe_file=None, seed=0, bin_dir="logs") -> None:
    """Fly the thesis's adaptive backstepping controller, reachable over MAVLink like an ArduCopter."""
    airframe, plant_airframe, plant_airframe_file = _airframes(airframe_file,
                                                                plant_airframe_file, plant_addr)
    home = _parse_home(home_text)
    from fc.backend import resolve_backend
    try:
        fc_backend = resolve_backend(backend)
        plant_backend = resolve_backend(plant_backend or backend)
    except ImportError as exc:
        raise click.BadParameter(str(exc), param_hint="--backend") from None
    if in_process:
        store, _ = _param_store(airframe, home, parm_file, params, None, True)
        _in_process_demo(store, airframe, plant, frame, rate_hz, duration_s or 20.0,
                         fc_backend, plant_backend, plant_airframe, plant_airframe_file)
        return
    addr = _parse_addr(plant_addr) if plant_addr else None
    if addr is not None and plant_link == "shm":
        raise click.BadParameter("--plant-addr attaches over UDP; it excludes --plant-link shm",
                                 param_hint="--plant-link")
    if plant_link == "shm":
        from vehicle.shm_file import ShmUnsupported, check_supported
        try:
            check_supported()
        except ShmUnsupported as exc:
            raise click.BadParameter(str(exc), param_hint="--plant-link") from None
    endpoints = list(gcs) if gcs else ([] if scenario_file else [DEFAULT_GCS])
    from mavlink_bridge.endpoints import check_endpoint
    for ep in endpoints:
        try:
            check_endpoint(ep)
        except ValueError as exc:
            raise click.BadParameter(str(exc), param_hint="--gcs") from None
    # the plant process starts first (its interpreter, numpy and numba load while fc-sim
    # loads its own: it was the last to be ready), then fc-sim goes on the air (boot
    # HEARTBEATs, as ArduPilot while it initialises) before the flight controller's
    # modules load (fcsim/startup.py); anything refused from here on stops the plant
    from fcsim.startup import PlantStart, open_ground
    with _fc_sim_process():      # SIGTERM unwinds the start; numba imported lean
        plant_start = PlantStart(plant, frame, plant_backend, speedup > 0,
                                 plant_airframe_file or airframe_file, addr, plant_link,
                                 cpu_affinity, speedup, seed, CPU_AT_IMPORT)
        ground = None
        try:
            store, storage = _param_store(airframe, home, parm_file, params, param_store,
                                          no_param_store, sysid)
            scenario = None
            if scenario_file:
                from fcsim.scenario import load_scenario
                try:
                    scenario = load_scenario(scenario_file)
                except (OSError, ValueError) as exc:
                    raise click.BadParameter(str(exc), param_hint="--scenario") from None
            signing_key = None
            if signing_key_file:                     # the key itself never on the command line
                from mavlink_bridge.signing import KeyFileError, load_key_file
                try:
                    signing_key = load_key_file(signing_key_file)
                except KeyFileError as exc:
                    raise click.BadParameter(str(exc), param_hint="--signing-key-file") from None
            if tlog_path is None and log_dir:
                import os
                tlog_path = os.path.join(log_dir, "flight.tlog")
            ground = open_ground(endpoints, int(store.get("SYSID_THISMAV")), signing_key,
                                 tlog_path, log_dir)
            from fcsim.sitl_run import run_sitl
        except BaseException:
            if ground is not None:
                ground.close()
            plant_start.abort()
            raise
        code = run_sitl(store, airframe, plant, frame, rate_hz, speedup, home, endpoints,
                        duration_s, scenario, ground=ground, plant_start=plant_start,
                        param_storage=storage, signing_key=signing_key,
                        plant_backend=plant_backend, fc_backend=fc_backend,
                        plant_airframe_file=plant_airframe_file, plant_airframe=plant_airframe,
                        bin_dir=bin_dir)
    sys.exit(code)


@contextlib.contextmanager
def _fc_sim_process():
    """What fc-sim's start sets in its process, for the call (the CLI run in a test's
    process leaves nothing behind): SIGTERM, until the loop's own handler
    (fcsim.sitl_run), unwinds the start so that the handlers stop the plant (its default,
    die at once, left the plant loading on, orphaned, for ~0.4 s of a CPU: a script
    stopping fc-sim on its first HEARTBEAT, as row 4a of tools/bench.py does); and numba
    is imported without scipy and yaml (``vehicle.jit.lean_numba_import``: no thread of
    fc-sim imports either)."""
    from vehicle import jit
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _terminated_while_starting) if main_thread \
        else None
    lean = jit.lean_numba_import(True)
    try:
        yield
    finally:
        jit.lean_numba_import(lean)
        if main_thread and previous is not None:   # None: a handler not set from Python
            signal.signal(signal.SIGTERM, previous)


def _terminated_while_starting(signum, _frame):
    """SIGTERM before the loop runs: exit 128 + signum through fc-sim's clean-up (its
    ``except BaseException`` blocks stop the plant and close the links); a second signal
    is ignored so that the clean-up finishes."""
    signal.signal(signum, signal.SIG_IGN)
    raise SystemExit(128 + signum)


def _airframes(airframe_file, plant_airframe_file, plant_addr):
    """(the controller's airframe, the plant's, the plant's file) from the options."""
    try:
        airframe = load_airframe(airframe_file)
    except (OSError, ValueError) as exc:
        raise click.BadParameter(str(exc), param_hint="--airframe") from None
    if not airframe.uniform_rotors:
        raise click.BadParameter(
            f"{airframe_file}: rotor_kp_scale/rotor_kd_scale and cg_x_m/cg_y_m describe a "
            "plant, not the "
            "controller's model: pass this file with --plant-airframe", param_hint="--airframe")
    plant_airframe = airframe
    if plant_airframe_file is None and airframe_file is None and not plant_addr:
        plant_airframe_file = str(DEFAULT_PLANT_AIRFRAME_FILE)   # the vehicle is not the model
    if plant_airframe_file:
        if plant_addr:
            raise click.BadParameter("a plant started elsewhere (--plant-addr) flies its own "
                                     "airframe: give it to sitl-plant --airframe",
                                     param_hint="--plant-airframe")
        try:
            plant_airframe = load_airframe(plant_airframe_file)
        except (OSError, ValueError) as exc:
            raise click.BadParameter(str(exc), param_hint="--plant-airframe") from None
    return airframe, plant_airframe, plant_airframe_file


def _param_store(airframe, home, parm_file, params, param_store, no_param_store, sysid=None):
    """(the ParamStore, its ParamStorage or None): defaults < store < --params < --param
    (no store with no_param_store: --no-param-store, and --in-process)."""
    from fc.params import ParamStore
    store = ParamStore.for_airframe(airframe)
    storage = None
    if not no_param_store:
        from fcsim.param_storage import ParamStorage, ParamStoreError, default_store_path
        storage = ParamStorage(param_store or default_store_path(sysid or 1))
        try:
            unknown = storage.load_into(store)
        except ParamStoreError as exc:
            raise click.ClickException(str(exc)) from None
        if unknown:
            click.echo(f"--param-store: skipped {len(unknown)} parameters this vehicle does not "
                       f"have: {', '.join(unknown[:10])}{' ...' if len(unknown) > 10 else ''}",
                       err=True)
    if parm_file:
        from fcsim.parm_file import load_parm_file
        try:
            unknown = load_parm_file(parm_file, store)
        except (OSError, ValueError) as exc:
            raise click.BadParameter(str(exc), param_hint="--params") from None
        if unknown:
            click.echo(f"--params: skipped {len(unknown)} parameters this vehicle does not have: "
                       f"{', '.join(unknown[:10])}{' ...' if len(unknown) > 10 else ''}", err=True)
    _parse_params(params, store)
    store.set("SIM_OPOS_LAT", home[0])   # the simulation's origin (the GPS glitch's degrees)
    if sysid is not None:
        store.set("SYSID_THISMAV", sysid)
    return store, storage


def _in_process_demo(store: ParamStore, airframe, plant: str, frame: str, rate_hz: float,
                     duration_s: float, fc_backend: str = "python",
                     plant_backend: str = "python", plant_airframe=None,
                     plant_airframe_file: str | None = None) -> None:
    from fcsim.sitl_run import airframe_banner
    from fc.params import controller_gains
    gains = controller_gains(store)
    plant_airframe = plant_airframe or airframe
    import numpy as np   # the in-process demo's imports: not on fc-sim's start-up path
    from fcsim.closed_loop import SimConfig, position_tick, simulate
    from fcsim.scenarios import setpoint_at, takeoff_step_hover
    cfg = SimConfig(plant_model=plant, rate_hz=rate_hz, airframe=plant_airframe,
                    controller_model=airframe, geometry=frame_by_name(frame),
                    fc_backend=fc_backend,
                    plant_backend=plant_backend if plant == "rigid_body" else "python")
    legs = takeoff_step_hover(2.0)
    if plant == "thesis":
        click.echo("note: the thesis plant has no ground; the flight starts at 0 m in the air")
    click.echo(f"fc-sim: {plant} plant, {frame} frame, controller {rate_hz:g} Hz, "
               f"{duration_s:g} s simulated (in-process loop); "
               + airframe_banner(airframe, plant_airframe, plant_airframe_file))
    t0 = time.perf_counter()
    log = simulate(cfg, position_tick(cfg, gains, lambda t: setpoint_at(legs, t)), duration_s)
    wall = time.perf_counter() - t0
    t = log["t"]
    for i, leg in enumerate(legs):
        if leg.start_s >= duration_s:
            break
        end = legs[i + 1].start_s if i + 1 < len(legs) else duration_s
        k = min(int(round(min(end, duration_s) * rate_hz)) - 1, t.size - 1)
        sp = leg.setpoint.pos_ned_m
        err = math.dist((log["n"][k], log["e"][k], log["d"][k]), sp)
        click.echo(f"  {leg.start_s:5.1f}-{end:5.1f} s  {leg.label:<28} -> at "
                   f"N {log['n'][k]:6.2f}  E {log['e'][k]:6.2f}  alt {-log['d'][k]:5.2f} m  "
                   f"yaw {math.degrees(log['yaw'][k]):6.1f} deg  (error {err:.3f} m)")
    omega = np.stack([log[f"w{i}"] for i in range(1, 5)])
    click.echo(f"  rotor speeds {omega.min():.0f}..{omega.max():.0f} rad/s "
               f"(limits {airframe.omega_min_rad_s:g}..{airframe.omega_max_rad_s:g}); "
               f"mixer saturated {100 * log['sat'].mean():.1f} % of ticks")
    click.echo(f"  wall time {wall:.2f} s = {duration_s / wall:.1f}x real time")


if __name__ == "__main__":
    main()
