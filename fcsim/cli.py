"""``fc-sim``: the command-line entry point. Wires fc, mixer and sitl; nothing imports it.

Until the MAVLink bridge flies it, the default action is the in-process closed
loop: take off from the ground, step north, turn, hover, and print what happened.
"""
from __future__ import annotations

import math
import sys
import time

import click
import numpy as np

from fc.params import ParamError, ParamStore, controller_gains
from fcsim.closed_loop import SimConfig, position_tick, simulate
from fcsim.scenarios import setpoint_at, takeoff_step_hover
from vehicle.airframe import load_airframe
from vehicle.geometry import FRAMES, frame_by_name


def _parse_params(items: tuple[str, ...]) -> ParamStore:
    store = ParamStore()
    for item in items:
        name, sep, value = item.partition("=")
        if not sep:
            raise click.BadParameter(f"{item!r}: expected NAME=VALUE", param_hint="--param")
        try:
            store.set(name.strip().upper(), value)
        except ParamError as exc:
            raise click.BadParameter(str(exc), param_hint="--param") from None
    return store


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--rate", "rate_hz", type=click.FloatRange(50.0, 5000.0), default=500.0,
              show_default=True, help="Controller rate, Hz.")
@click.option("--plant", type=click.Choice(["rigid_body", "thesis"]), default="rigid_body",
              show_default=True, help="Plant model.")
@click.option("--frame", type=click.Choice(sorted(FRAMES)), default="plus", show_default=True,
              help="Rotor layout.")
@click.option("--duration", "duration_s", type=click.FloatRange(0.1, 3600.0), default=20.0,
              show_default=True, help="Simulated seconds.")
@click.option("--airframe", "airframe_file", type=click.Path(exists=True, dir_okay=False),
              default=None, help="Airframe TOML (default: thesis Table 3-1).")
@click.option("--param", "params", multiple=True, metavar="NAME=VALUE",
              help="Set a flight-controller parameter (repeatable).")
@click.option("--alt", "alt_m", type=click.FloatRange(0.5, 100.0), default=2.0, show_default=True,
              help="Take-off altitude, m.")
def main(rate_hz: float, plant: str, frame: str, duration_s: float, airframe_file: str | None,
         params: tuple[str, ...], alt_m: float) -> None:
    """Fly the thesis's adaptive backstepping controller in the closed loop and report."""
    store = _parse_params(params)
    try:
        airframe = load_airframe(airframe_file)
    except (OSError, ValueError) as exc:
        raise click.BadParameter(str(exc), param_hint="--airframe") from None
    gains = controller_gains(store)
    cfg = SimConfig(plant_model=plant, rate_hz=rate_hz, airframe=airframe,
                    geometry=frame_by_name(frame))
    legs = takeoff_step_hover(alt_m)
    if plant == "thesis":
        click.echo("note: the thesis plant has no ground; the flight starts at 0 m in the air")
    click.echo(f"fc-sim: {plant} plant, {frame} frame, controller {rate_hz:g} Hz, "
               f"{duration_s:g} s simulated (in-process loop)")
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
    click.echo(f"  altitude estimate eps1 {log['eps1'][-1]:.3f} 1/s; "
               f"wall time {wall:.2f} s = {duration_s / wall:.1f}x real time")
    if not np.all(np.isfinite(omega)):
        click.echo("error: non-finite rotor speeds", err=True)
        sys.exit(1)


if __name__ == "__main__":
    main()
